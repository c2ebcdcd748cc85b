# TEMP SHIM until merge: the core helper's jaxmvd/result.py replaces this file.
import dataclasses as _dataclasses

import numpy as _np

from jaxmvd.trainer import DIVERGENCE_BOUND, TRUTH_FIELDS, Result, within_bound  # noqa: F401

_ARRAY_FIELDS = tuple(f.name for f in _dataclasses.fields(Result)
                      if "ndarray" in str(f.type))


def _array_fields(cls=Result):
    return _ARRAY_FIELDS


Result.array_fields = classmethod(_array_fields)
