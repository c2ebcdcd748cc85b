"""The fast path's lane groups on the CPU: the executor's vmapped groups against one lane a
group where vmapped lanes would idle (`FastAC.lanes_per_group`), on the four paper cells.

    python benchmarks/lane_groups.py [--runs 300] [--rounds 2]
                                     [--out benchmarks/results/lane_groups.md]

"vmapped": every device's 15 lanes in one vmapped group, whose episode loops run until the
group's longest episode has ended (`benchmarks/lane_use.py --vmapped` counts the idle
lane-steps); "runner": the runner's groups, one lane a group for MountainCar (Pendulum keeps
the vmapped group, so its two sides run the same program). A vmapped lane orders a few float
sums differently from a lane alone, so the results differ in their last bits and, after many
chaotic steps, in their runs; what must not change is what the runs learn. Per paper cell: the
speed, Table 2's row and Welch tests over --runs runs (`two_sides.py`). Prints a Markdown
table; --out writes it whole.
"""
from __future__ import annotations

import sys

import two_sides

SIDES = {"vmapped": {}, "runner": {}}   # the side is set in its process (prepare)


def prepare(side: str) -> str:
    """Under "vmapped", the fast path leaves its groups to the executor."""
    from jaxmvd.algorithms.fast_ac import FastAC
    if side == "vmapped":
        FastAC.lanes_per_group = lambda self, cfg, devices: None
        return "the executor's groups (one vmapped group of 15 lanes a device)"
    return "FastAC.lanes_per_group's (one lane a group for MountainCar)"


def main(argv=None) -> None:
    two_sides.main(argv, script=__file__, doc=__doc__, sides=SIDES, prepare=prepare,
                   title="The fast path's lane groups: vmapped, and the runner's",
                   out=str(two_sides.ROOT / "benchmarks" / "results" / "lane_groups.md"))


if __name__ == "__main__":
    main(sys.argv[1:])
