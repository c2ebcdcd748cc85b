"""XLA's small-loop kernels (`jaxmvd.backend.use_small_loop_kernels`) on and off: the speed of
the four paper cells, and whether they learn alike.

    python benchmarks/small_loops.py [--runs 300] [--rounds 2]
                                     [--out benchmarks/results/small_loops.md]

XLA reads the threshold once, when its backend starts, so each side runs in its own process:
"off" with JAXMVD_SMALL_LOOP_BYTES=0 (XLA's default), "on" with jaxmvd's default. The kernels
compute the same operations in another order in places, so the results differ in their last
bits, and after many chaotic steps in their runs; what must not change is what the runs learn.
Per paper cell: the speed, Table 2's row and Welch tests over --runs runs (`two_sides.py`).
Prints a Markdown table; --out writes it whole.
"""
from __future__ import annotations

import sys

import two_sides

SIDES = {"off": dict(JAXMVD_SMALL_LOOP_BYTES="0"), "on": dict(JAXMVD_SMALL_LOOP_BYTES="")}


def prepare(side: str) -> str:
    """How the side's process set the kernels (the environment variable did it)."""
    from jaxmvd import backend
    return f"jaxmvd's threshold set: {backend.small_loop_kernels_on()}"


def main(argv=None) -> None:
    two_sides.main(argv, script=__file__, doc=__doc__, sides=SIDES, prepare=prepare,
                   title="XLA's small-loop kernels off and on",
                   out=str(two_sides.ROOT / "benchmarks" / "results" / "small_loops.md"))


if __name__ == "__main__":
    main(sys.argv[1:])
