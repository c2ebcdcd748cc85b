"""Where the trainer's time goes, counted in XLA's compiled program: thunks per step.

    python benchmarks/thunks.py [--env pendulum] [--estimator mvd]

XLA's CPU runtime executes a compiled program as a sequence of thunks, one per fusion, copy, dot
or loop of the optimised HLO; each costs a fixed dispatch overhead on top of its work. This
script compiles `train(Config.paper(env, estimator))` (30 runs, 2 epochs: the loop bodies are
those of the 500-epoch cell) with XLA's HLO dump on, reads the optimised HLO of the trainer's
program, and prints the while-loop tree with the thunks of each loop body by kind, labelled by
what JAX traced them from (the training episode's blocks and steps, the evaluation episode, the
PRNG's rolled threefry loops), then the thunks one epoch executes per device and each part's
share (a Pendulum episode never terminates early, so its steps are the episode length; for
MountainCar, whose episodes end at the flag, the count is the upper bound).

With jaxmvd's small-loop threshold (`jaxmvd.backend.use_small_loop_kernels`) XLA compiles each
of these loops into one kernel, with no thunks inside; this script counts the thunk program XLA
makes without it (it sets JAXMVD_SMALL_LOOP_BYTES=0 unless the environment sets it), the one
the small-loop kernels replace.
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FREE = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast"}  # no thunk of their own


def parse_hlo(text: str):
    """{computation name: [instruction lines]} and the entry computation's name."""
    comps, cur, entry = {}, None, None
    for line in text.splitlines():
        if not line.startswith(" ") and line.rstrip().endswith("{"):
            m = re.match(r"^(ENTRY )?%?([\w.\-]+) ", line)
            if m:
                cur = m.group(2)
                comps[cur] = []
                entry = cur if m.group(1) else entry
                continue
        if line.startswith("}"):
            cur = None
        elif cur and " = " in line:
            comps[cur].append(line.strip())
    return comps, entry


def instructions(lines):
    """(opcode, line) of each instruction."""
    out = []
    for line in lines:
        m = re.match(r"(?:ROOT )?%?[\w.\-]+ = (?:.*?) ([a-z][a-z\-]*)\(", line)
        if m:
            out.append((m.group(1), line))
    return out


def label(comps, body: str, cond: str, depth: int) -> str:
    """What a loop is, from where it sits: the program's loop is the epochs' scan; inside an
    epoch, the loop holding a loop is the training episode's blocks (the inner one its steps),
    the 5-trip loops JAX's rolled threefry PRNG (the op_name metadata of those that keep it
    says so), and the one other loop the evaluation episode."""
    nested = any(op == "while" for op, _ in instructions(comps[body]))
    trips = trip_count(comps, cond)
    if depth == 1:
        return "epoch"
    if nested:
        return "training block (8 steps)"
    if trips == 5:  # (not every one keeps its op_name metadata after optimisation; a block's
        return "PRNG (threefry, rolled)"  # draws are in it where FastAC.draws_ahead is False)
    if depth == 3:
        return "training step"
    return "evaluation episode, per step"  # the epoch's one other loop (length trips at most)


def trip_count(comps, cond: str):
    for line in comps.get(cond, []):
        m = re.search(r"s32\[\] constant\((\d+)\)", line)
        if m:
            return int(m.group(1))
    return None


def tree(comps, name, label_="program", depth=0, rows=None, groups=False):
    """Rows (depth, label, computation, thunk counts, whiles) of the loop tree from `name`.
    groups: the program's loop is the device's lane groups one after the other (a `lax.map`,
    `trainer.lane_layout` gave more than one group), the epochs' scan inside it."""
    rows = [] if rows is None else rows
    if groups and depth == 1:
        label_ = "lane groups (one after the other)"
    ops = instructions(comps[name])
    counts = collections.Counter(op for op, _ in ops if op not in FREE)
    row = dict(depth=depth, label=label_, name=name, counts=counts, children=[])
    rows.append(row)
    for op, line in ops:
        if op == "while":
            body = re.search(r"body=%?([\w.\-]+)", line).group(1)
            cond = re.search(r"condition=%?([\w.\-]+)", line).group(1)
            inner = depth + 1 - (groups and depth >= 1)   # the depth below the groups' loop
            child = tree(comps, body, label(comps, body, cond, inner), depth + 1, rows,
                         groups)
            cond_thunks = sum(1 for o, _ in instructions(comps[cond]) if o not in FREE)
            child.update(cond_thunks=cond_thunks, trips=trip_count(comps, cond))
            row["children"].append(child)
    return row


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="pendulum", choices=["pendulum", "mountaincar"])
    p.add_argument("--estimator", default="mvd", choices=["sf", "mvd"])
    args = p.parse_args(argv)
    os.environ.setdefault("JAXMVD_SMALL_LOOP_BYTES", "0")
    dump = tempfile.mkdtemp(prefix="jaxmvd-hlo-")
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={dump} "
                               "--xla_dump_hlo_as_text --xla_dump_hlo_pass_re=^$")
    sys.path.insert(0, str(ROOT))
    import jax

    import envs
    import jaxmvd
    import jaxmvd.algorithms.fast_ac
    from jaxmvd import Config, train

    cfg = Config.paper(args.env, args.estimator, epochs=2)
    jaxmvd.clear_compile_cache()
    result = train(cfg, 0)
    files = sorted(Path(dump).glob("*jit_grouped_chunk.cpu_after_optimizations.txt"))
    if not files:
        sys.exit(f"thunks.py: no optimised HLO of the trainer's program in {dump}")
    comps, entry = parse_hlo(files[-1].read_text())
    length = result.env_info["episode_length"]
    runner = jaxmvd.algorithms.make_runner(cfg, envs.make(cfg.env))
    _, groups = jaxmvd.trainer.runner_layout(cfg, runner, jax.devices())
    root = tree(comps, entry, groups=groups > 1)
    blocks = -(-length // jaxmvd.algorithms.fast_ac.BLOCK)

    def walk(row):
        yield row
        for c in row["children"]:
            yield from walk(c)

    print(f"# {cfg.env} {cfg.estimator}, paper preset, {cfg.num_runs} runs on "
          f"{len(jax.devices())} devices; optimised HLO: {files[-1].name}")
    print("# loop tree: thunks per execution of each body (and of its condition)")
    for row in walk(root):
        kinds = ", ".join(f"{k} {v}" for k, v in row["counts"].most_common())
        trips = f", {row['trips']} trips" if row.get("trips") else ""
        cond = f" + {row['cond_thunks']} (condition)" if "cond_thunks" in row else ""
        print(f"{'  ' * row['depth']}{row['label']}: {sum(row['counts'].values())}{cond} "
              f"thunks{trips}  [{kinds}]")

    # thunks executed per epoch and device, by part
    epoch = next((r for r in walk(root) if r["label"] == "epoch"), root)
    per = collections.Counter()
    per["epoch body (reset, probe, outputs)"] = sum(epoch["counts"].values())
    for c in epoch["children"]:
        own = sum(c["counts"].values()) + c.get("cond_thunks", 0)
        if c["label"].startswith("PRNG"):
            per["PRNG (threefry loops)"] += (c["trips"] or 5) * own
        elif c["label"].startswith("evaluation"):
            per["evaluation episode"] += length * own
        elif c["label"].startswith("training block"):
            per["training blocks (flush, loop)"] += blocks * own
            for s in c["children"]:
                inner = sum(s["counts"].values()) + s.get("cond_thunks", 0)
                if s["label"].startswith("PRNG"):
                    per["PRNG (threefry loops)"] += blocks * (s["trips"] or 5) * inner
                else:
                    per["training steps"] += blocks * jaxmvd.algorithms.fast_ac.BLOCK * inner
        else:
            per[c["label"]] += own
    total = sum(per.values())
    print(f"# thunks executed per epoch and lane group ({length}-step episodes, {blocks} blocks)")
    for k, v in per.most_common():
        print(f"{k:36s} {v:7d}  {100 * v / total:5.1f}%")
    print(f"{'total':36s} {total:7d}")


if __name__ == "__main__":
    main()
