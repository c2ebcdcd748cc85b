"""What a parametrisation is: a named `(init, apply)` pair and its parameter count."""
from __future__ import annotations

import dataclasses
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class Parametrisation:
    name: str
    init: Callable[[Any], Any]
    apply: Callable[[Any, Any], Any]
    num_params: int


__all__ = ["Parametrisation"]
