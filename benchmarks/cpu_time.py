"""CPU time per epoch of jaxmvd's trainer beside the per-step NumPy reference, in one invocation.

    python benchmarks/cpu_time.py [--epochs 500] [--reference-epochs 500] [--repeats 3]
                                  [--out benchmarks/results]

For each of the paper's four Table-2 cells (paper preset) it measures, through the public API
(`jaxmvd.train`):
- one run, and 30 vmapped runs (10 seeds x 3 repeats): wall and CPU seconds per epoch, per run
  and epoch, and the compile time apart; the 30-run cell and the reference are each measured
  --repeats times, alternately, and the medians are reported;
- the NumPy + gymnasium reference (`benchmarks/reference_numpy.py`, one run) per epoch, over
  `--reference-epochs` epochs (MountainCar's episodes end at the flag, so a short reference run
  would overstate its time per epoch). Its epoch does what the trainer's does: the variance
  probe, the training episode and the evaluation episode; the training episode's share is
  reported apart;
- the ratio reference / ours per run-epoch: wall time for the same work (the target), wall time
  of the reference's training episodes alone against ours for the whole epoch (a lower bound),
  and CPU time (ours uses every core, the reference one).
- the Numba loop (`benchmarks/reference_numba.py`, the `bench` extra), 30 runs in parallel over
  runs on 2 threads (all cores) and on 1, timed in the same alternation, against the trainer's
  second call of each repeat's compiled program (warm against warm: the Numba loop's calls
  come after its compile; the trainer's first call after its compile is reported beside it,
  and MountainCar's ratios are the issue's 1.2x targets); its compile time apart
  (a cold compile in a fresh process with an empty numba cache, and this process's first call,
  which loads numba's on-disk cache when it is warm). Without numba the Numba columns say
  "skipped" and why;
- the first `train` call of the Pendulum MVD cell in a fresh process (compile included), and in
  a second fresh process through the persistent compilation cache (a temporary folder);
Then, for Pendulum MVD, the time per run-epoch against the number of runs (1, 10, 30, 100, 300),
and the arithmetic rate the trainer achieves (its multiply-adds per step, counted from the
algorithm) beside a large jitted float32 matmul's on the same machine.

The trainer shards the runs over all JAX devices. On the CPU, unless XLA_FLAGS already says
otherwise, this script asks XLA for one host device per core (`--devices`, default: all cores),
so the runs use every core; `--devices 1` measures a single device.
It writes `cpu_time.json` and `cpu_time.md` into --out and prints the Markdown table.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from benchmark_output import write_whole

ROOT = Path(__file__).resolve().parents[1]
CELLS = [("pendulum", "sf"), ("pendulum", "mvd"), ("mountaincar", "sf"), ("mountaincar", "mvd")]
PAPER_CPU_S = {("pendulum", "sf"): 76, ("pendulum", "mvd"): 200,
               ("mountaincar", "sf"): 25, ("mountaincar", "mvd"): 75}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--epochs", type=int, default=500, help="epochs per trainer run (default 500)")
    p.add_argument("--reference-epochs", type=int, default=500,
                   help="epochs of the NumPy reference run per cell (default 500)")
    p.add_argument("--repeats", type=int, default=3,
                   help="times the 30-run cell and the reference are each measured, alternately; "
                        "the medians are reported (default 3)")
    p.add_argument("--runs", default="1,10,30,100,300",
                   help="numbers of runs for the Pendulum MVD scaling table")
    p.add_argument("--scaling-epochs", type=int, default=20,
                   help="epochs per point of the scaling table (default 20)")
    p.add_argument("--devices", type=int, default=os.cpu_count(),
                   help="host devices to ask XLA for when XLA_FLAGS does not set them "
                        "(default: all cores)")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results"),
                   help="folder for cpu_time.json and cpu_time.md")
    args = p.parse_args(argv)
    for name in ("epochs", "reference_epochs", "scaling_epochs", "devices", "repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}={getattr(args, name)} must be >= 1")
    try:
        args.runs = [int(x) for x in args.runs.split(",")]
        assert all(r >= 1 for r in args.runs)
    except (ValueError, AssertionError):
        p.error(f"--runs={args.runs!r} must be a comma list of integers >= 1")
    return args


def main(argv=None) -> None:
    args = parse(argv)
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                                   f" --xla_force_host_platform_device_count={args.devices}")
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import jax
    import jax.numpy as jnp

    import reference_numpy
    try:
        import reference_numba
        numba_skipped = None
    except ImportError as e:
        reference_numba, numba_skipped = None, str(e).splitlines()[0]
        print(f"# Numba column skipped: {numba_skipped}", flush=True)
    import jaxmvd
    from jaxmvd import Config, train
    from jaxmvd.output import cpu_model

    key = jax.random.key(0)
    devices = jax.devices()
    print(f"# {cpu_model()}, {os.cpu_count()} cores, jax {jax.__version__}, "
          f"{len(devices)} {devices[0].platform} device(s)", flush=True)

    def timed(cfg):
        # every measurement compiles, as a first call in a fresh process does: train keeps its
        # compiled programs in-process, which would hide the compile time of the repeats
        jaxmvd.clear_compile_cache()
        r = train(cfg, key)
        t = r.timings
        return dict(compile_s=t["compile_seconds"], wall_s=t["run_seconds"],
                    cpu_s=t["cpu_seconds"], runs=cfg.num_runs, epochs=cfg.epochs,
                    wall_s_per_run_epoch=t["run_seconds"] / (cfg.num_runs * cfg.epochs),
                    cpu_s_per_run_epoch=t["cpu_seconds"] / (cfg.num_runs * cfg.epochs),
                    wall_s_per_epoch=t["run_seconds"] / cfg.epochs,
                    cpu_s_per_epoch=t["cpu_seconds"] / cfg.epochs,
                    reward=r.summary()["reward_mean"])

    def warm_timed(cfg):
        # the same program again, compiled by the `timed` call before it: the steady-state
        # time the Numba loop's (whose compile is not counted either) is compared with
        r = train(cfg, key)
        t = r.timings
        return dict(wall_s=t["run_seconds"], cpu_s=t["cpu_seconds"],
                    compile_s=t["compile_seconds"],
                    wall_s_per_run_epoch=t["run_seconds"] / (cfg.num_runs * cfg.epochs),
                    cpu_s_per_run_epoch=t["cpu_seconds"] / (cfg.num_runs * cfg.epochs))

    numba_compile = numba_cold_compile = None
    if reference_numba is not None:
        numba_cold_compile = cold_numba_compile()
        numba_compile = reference_numba.compile()
        print(f"# numba: cold compile {numba_cold_compile:.1f} s (fresh process, empty cache), "
              f"this process's first call {numba_compile:.1f} s", flush=True)
    first = fresh_process_calls()
    print(f"# first train call in a fresh process (Pendulum MVD, 30 runs, incl. compile): "
          f"{first['first_call_s']:.2f} s (compile {first['first_compile_s']:.2f} s); "
          f"second process, persistent cache: {first['second_call_s']:.2f} s "
          f"(compile {first['second_compile_s']:.2f} s)", flush=True)

    def numba_timed(env, est, threads):
        r = reference_numba.run(env, est, runs=30, epochs=args.epochs, seed=0, threads=threads)
        return dict(wall_s=r["wall_s"], cpu_s=r["cpu_s"], threads=r["threads"],
                    wall_s_per_run_epoch=r["wall_s_per_run_epoch"],
                    cpu_s_per_run_epoch=r["cpu_s"] / (30 * args.epochs),
                    reward=float(r["returns"][:, -min(100, args.epochs):].mean()))

    cells, total_wall = [], 0.0
    for env, est in CELLS:
        one = timed(Config.paper(env, est, num_seeds=1, num_repeats=1, epochs=args.epochs))
        # The 30-run cell and the reference alternate --repeats times; each side reports the
        # repeat with its median wall time, so that a slow spell of a shared machine counts
        # against both alike.
        fulls, warms, refs, nb2, nb1 = [], [], [], [], []
        for _ in range(args.repeats):
            fulls.append(timed(Config.paper(env, est, epochs=args.epochs)))
            warms.append(warm_timed(Config.paper(env, est, epochs=args.epochs)))
            if reference_numba is not None:
                nb2.append(numba_timed(env, est, threads=os.cpu_count()))
                nb1.append(numba_timed(env, est, threads=1))
            refs.append(reference_numpy.run(env, est, args.reference_epochs, seed=0))
        full = median_by(fulls, lambda r: r["wall_s"])
        warm = median_by(warms, lambda r: r["wall_s"])
        ref = median_by(refs, lambda r: r["wall_s"])
        numba_cell = None
        if reference_numba is not None:
            # warm against warm: the trainer's second call of its compiled program against the
            # Numba loop's calls after its compile; the first call after the compile apart
            n2, n1 = (median_by(x, lambda r: r["wall_s"]) for x in (nb2, nb1))
            numba_cell = dict(
                all_threads=n2, one_thread=n1, trainer_warm=warm,
                trainer_over_numba=warm["wall_s_per_run_epoch"] / n2["wall_s_per_run_epoch"],
                trainer_over_numba_1thread=warm["wall_s_per_run_epoch"]
                / n1["wall_s_per_run_epoch"],
                trainer_over_numba_cpu=warm["cpu_s_per_run_epoch"] / n2["cpu_s_per_run_epoch"],
                trainer_first_call_over_numba=full["wall_s_per_run_epoch"]
                / n2["wall_s_per_run_epoch"],
                all_threads_wall_s_per_run_epoch_all=[r["wall_s_per_run_epoch"] for r in nb2],
                trainer_warm_wall_s_per_run_epoch_all=[r["wall_s_per_run_epoch"]
                                                       for r in warms],
                trainer_over_numba_paired=[w["wall_s_per_run_epoch"] / n["wall_s_per_run_epoch"]
                                           for w, n in zip(warms, nb2)])
        ratio = ref["s_per_epoch"] / full["wall_s_per_run_epoch"]
        total_wall += full["wall_s"] + full["compile_s"]
        cells.append(dict(env=env, estimator=est, one_run=one, runs30=full,
                          reference_s_per_epoch=ref["s_per_epoch"],
                          reference_cpu_s_per_epoch=ref["cpu_s_per_epoch"],
                          reference_train_s_per_epoch=ref["train_s_per_epoch"],
                          reference_part_s_per_epoch={k: v / ref["epochs"] for k, v in
                                                      ref["part_wall_s"].items()},
                          reference_epochs=args.reference_epochs, speedup_vs_reference=ratio,
                          speedup_train_only=ref["train_s_per_epoch"]
                          / full["wall_s_per_run_epoch"],
                          speedup_cpu=ref["cpu_s_per_epoch"] / full["cpu_s_per_run_epoch"],
                          paper_cpu_s_per_run=PAPER_CPU_S[(env, est)],
                          repeats=args.repeats,
                          runs30_wall_s_per_epoch_all=[r["wall_s_per_epoch"] for r in fulls],
                          numba=numba_cell,
                          reference_s_per_epoch_all=[r["s_per_epoch"] for r in refs]))
        print(f"{env:11s} {est:3s}  1 run {one['wall_s_per_epoch'] * 1e3:7.3f} ms/epoch   "
              f"30 runs {full['wall_s_per_epoch'] * 1e3:7.2f} ms/epoch "
              f"({full['wall_s_per_run_epoch'] * 1e3:6.3f} ms/run-epoch, whole cell "
              f"{full['wall_s'] + full['compile_s']:5.1f} s incl. {full['compile_s']:.1f} s "
              f"compile)   NumPy {ref['s_per_epoch'] * 1e3:6.2f} ms/epoch "
              f"({ref['train_s_per_epoch'] * 1e3:.2f} training)   x{ratio:6.1f}", flush=True)
        if numba_cell is not None:
            print(f"{'':16s}Numba {os.cpu_count()} threads "
                  f"{numba_cell['all_threads']['wall_s_per_run_epoch'] * 1e3:6.3f}, 1 thread "
                  f"{numba_cell['one_thread']['wall_s_per_run_epoch'] * 1e3:6.3f} ms/run-epoch; "
                  f"trainer / Numba {numba_cell['trainer_over_numba']:.2f}", flush=True)

    scaling = []
    for n in args.runs:
        r = timed(Config.paper("pendulum", "mvd", num_seeds=n, num_repeats=1,
                               epochs=args.scaling_epochs))
        scaling.append(r)
        print(f"pendulum mvd {n:4d} runs: {r['wall_s_per_run_epoch'] * 1e3:7.3f} ms/run-epoch "
              f"wall, {r['cpu_s_per_run_epoch'] * 1e3:7.3f} ms CPU", flush=True)

    # Arithmetic rate. Multiply-adds per run and step of Pendulum MVD, from the algorithm:
    # mu (1 contraction of the actor), V(s'), V(s+), V(s-) (3 of the critic), the two rank-8
    # block updates (1 multiply-add per weight per step each), and the evaluation episode's mu.
    features = 15 * 15 * 16                      # the padded weight tensor
    macs_per_step = features * (1 + 3 + 2 + 1)
    steps = 200
    best = min(scaling, key=lambda r: r["wall_s_per_run_epoch"])
    trainer_gflops = 2 * macs_per_step * steps / best["wall_s_per_run_epoch"] / 1e9
    a = jnp.ones((2048, 2048), jnp.float32)
    mm = jax.jit(lambda x: x @ x)
    mm(a).block_until_ready()
    t0 = time.perf_counter()
    for _ in range(5):
        mm(a).block_until_ready()
    matmul_gflops = 2 * 2048**3 * 5 / (time.perf_counter() - t0) / 1e9
    print(f"arithmetic: trainer {trainer_gflops:.1f} GFLOP/s (at {best['runs']} runs) vs "
          f"a 2048x2048 float32 matmul {matmul_gflops:.1f} GFLOP/s", flush=True)

    pmvd = next(c for c in cells if (c["env"], c["estimator"]) == ("pendulum", "mvd"))
    targets = [
        ("Pendulum MVD cell (30 runs x 500 epochs) in at most 15 s wall, incl. compile",
         pmvd["runs30"]["wall_s"] + pmvd["runs30"]["compile_s"], 15.0, "s", "<="),
        ("Pendulum MVD at least 100x the NumPy reference per run-epoch (wall, same work)",
         pmvd["speedup_vs_reference"], 100.0, "x", ">="),
        ("All four cells (30 runs each) in at most 60 s together", total_wall, 60.0, "s", "<="),
        ("First train call of Pendulum MVD in a fresh process at most 4 s, incl. compile",
         first["first_call_s"], 4.0, "s", "<="),
        ("Its compile at most 1.5 s", first["first_compile_s"], 1.5, "s", "<="),
        ("A second process through the persistent cache within 2.5 s", first["second_call_s"],
         2.5, "s", "<="),
    ]
    if pmvd["numba"] is not None:
        targets.append(("Pendulum MVD training at most 0.8x the Numba loop's time per run-epoch "
                        f"on {os.cpu_count()} threads", pmvd["numba"]["trainer_over_numba"], 0.8,
                        "x", "<="))
        for c in cells:
            if c["env"] == "mountaincar" and c["numba"] is not None:
                targets.append((f"MountainCar {c['estimator'].upper()} at most 1.2x the Numba "
                                f"loop's time per run-epoch on {os.cpu_count()} threads",
                                c["numba"]["trainer_over_numba"], 1.2, "x", "<="))
    targets = [dict(target=name, value=value, limit=limit, unit=unit,
                    met=bool(value <= limit if op == "<=" else value >= limit))
               for name, value, limit, unit, op in targets]
    if args.epochs != 500:
        for t in targets:
            t["met"] = None  # the targets are stated for 500 epochs
    out = dict(machine=dict(cpu=cpu_model(), cores=os.cpu_count(), jax=jax.__version__,
                            devices=len(devices), platform=devices[0].platform),
               epochs=args.epochs, cells=cells, scaling=scaling,
               all_cells_wall_s=total_wall, targets=targets, fresh_process=first,
               numba=dict(skipped=numba_skipped, cold_compile_s=numba_cold_compile,
                          first_call_s=numba_compile),
               load_average=os.getloadavg(),
               arithmetic=dict(trainer_gflops=trainer_gflops, matmul_gflops=matmul_gflops,
                               macs_per_run_step=macs_per_step))
    md = markdown(out)
    write_whole(Path(args.out) / "cpu_time.json", json.dumps(out, indent=2))
    write_whole(Path(args.out) / "cpu_time.md", md)
    print()
    print(md)


def cold_numba_compile() -> float:
    """Seconds numba takes to compile benchmarks/reference_numba.py's kernels in a fresh process
    with an empty cache (a temporary NUMBA_CACHE_DIR)."""
    import subprocess
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        code = "import reference_numba as r; print(r.compile())"
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT / "benchmarks", check=True,
                             capture_output=True, text=True,
                             env=dict(os.environ, NUMBA_CACHE_DIR=tmp))
    return float(out.stdout.split()[-1])


FRESH = """
import json, sys, time
t0 = time.perf_counter()
import jaxmvd
jaxmvd.enable_compilation_cache(sys.argv[1])
r = jaxmvd.train(jaxmvd.Config.paper("pendulum", "mvd"), 0)
print(json.dumps(dict(call_s=time.perf_counter() - t0, compile_s=r.timings["compile_seconds"])))
"""


def fresh_process_calls() -> dict:
    """The Pendulum MVD paper cell (30 runs, 500 epochs) as a first `train` call of a fresh
    process, twice, sharing a new persistent compilation cache: the first compiles, the second
    loads. call_s counts from before `import jaxmvd` to the Result."""
    import subprocess
    import tempfile
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("first", "second"):
            res = subprocess.run([sys.executable, "-c", FRESH, tmp], cwd=ROOT, check=True,
                                 capture_output=True, text=True)
            r = json.loads(res.stdout.strip().splitlines()[-1])
            out[f"{name}_call_s"], out[f"{name}_compile_s"] = r["call_s"], r["compile_s"]
    return out


def median_by(items, key):
    """The item with the median key (the lower middle one for an even count)."""
    ranked = sorted(items, key=key)
    return ranked[(len(ranked) - 1) // 2]


def markdown(out) -> str:
    m = out["machine"]
    lines = [f"Measured on {m['cpu']} ({m['cores']} cores), jax {m['jax']}, "
             f"{m['devices']} {m['platform']} device(s); {out['epochs']} epochs, paper preset.",
             "",
             "| cell | 1 run: ms/epoch (wall / CPU) | 30 runs: ms/epoch (wall / CPU) | "
             "30 runs: ms per run-epoch | compile s | whole cell s (30 runs, incl. compile) | "
             "NumPy ref ms/epoch (training episode) | speed-up per run-epoch: wall, same work "
             "(training only) | speed-up: CPU time |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in out["cells"]:
        o, f = c["one_run"], c["runs30"]
        lines.append(
            f"| {c['env']} {c['estimator'].upper()} | {o['wall_s_per_epoch'] * 1e3:.3f} / "
            f"{o['cpu_s_per_epoch'] * 1e3:.3f} | {f['wall_s_per_epoch'] * 1e3:.2f} / "
            f"{f['cpu_s_per_epoch'] * 1e3:.2f} | {f['wall_s_per_run_epoch'] * 1e3:.3f} | "
            f"{f['compile_s']:.1f} | {f['wall_s'] + f['compile_s']:.1f} | "
            f"{c['reference_s_per_epoch'] * 1e3:.2f} ({c['reference_train_s_per_epoch'] * 1e3:.2f})"
            f" | {c['speedup_vs_reference']:.0f}x ({c['speedup_train_only']:.0f}x) | "
            f"{c['speedup_cpu']:.0f}x |")
    lines += ["", f"The 30-run cells and the reference were each measured "
              f"{out['cells'][0]['repeats']} times, alternately; the table shows the median of "
              "each. The reference's epoch, like the trainer's, is the variance probe (10 estimates), "
              "the training episode and the evaluation episode; the training episode alone is "
              "in brackets, and its ratio compares it with our whole epoch. CPU time counts "
              "every core: the trainer uses all of them, the reference one.",
              "", f"All four cells (30 runs each, incl. compile): {out['all_cells_wall_s']:.1f} s.",
              "", "| target | measured | met |", "|---|---|---|"]
    for t in out["targets"]:
        met = "n/a (not 500 epochs)" if t["met"] is None else ("yes" if t["met"] else "**no**")
        lines.append(f"| {t['target']} | {t['value']:.2f} {t['unit']} | {met} |")
    lines += ["",
              "", "Pendulum MVD, time against the number of vmapped runs "
              f"({out['scaling'][0]['epochs']} epochs each):", "",
              "| runs | ms per run-epoch (wall) | ms per run-epoch (CPU) |", "|---|---|---|"]
    for r in out["scaling"]:
        lines.append(f"| {r['runs']} | {r['wall_s_per_run_epoch'] * 1e3:.3f} | "
                     f"{r['cpu_s_per_run_epoch'] * 1e3:.3f} |")
    a = out["arithmetic"]
    lines += ["", f"Arithmetic: the trainer does {a['macs_per_run_step']} multiply-adds per run "
              f"and step (Pendulum MVD) and reaches {a['trainer_gflops']:.1f} GFLOP/s; a 2048x2048 "
              f"float32 matmul reaches {a['matmul_gflops']:.1f} GFLOP/s on the same machine."]
    nb = out["numba"]
    lines += ["", "Side by side, ms per run-epoch, wall (CPU) (30 runs; medians; the NumPy "
              "reference is one run):", "",
              "| cell | trainer | trainer, first call after its compile | Numba, all threads | "
              "Numba, 1 thread | NumPy reference | trainer / Numba (all threads): wall (CPU) | "
              "trainer / Numba (1 thread) | first call / Numba (all threads) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for c in out["cells"]:
        f, n = c["runs30"], c["numba"]
        nbs = (("skipped",) * 3 + ("-",) * 3) if n is None else (
            f"{n['trainer_warm']['wall_s_per_run_epoch'] * 1e3:.3f} "
            f"({n['trainer_warm']['cpu_s_per_run_epoch'] * 1e3:.3f})",
            f"{n['all_threads']['wall_s_per_run_epoch'] * 1e3:.3f} "
            f"({n['all_threads']['cpu_s_per_run_epoch'] * 1e3:.3f})",
            f"{n['one_thread']['wall_s_per_run_epoch'] * 1e3:.3f} "
            f"({n['one_thread']['cpu_s_per_run_epoch'] * 1e3:.3f})",
            f"{n['trainer_over_numba']:.2f} ({n['trainer_over_numba_cpu']:.2f})",
            f"{n['trainer_over_numba_1thread']:.2f}",
            f"{n['trainer_first_call_over_numba']:.2f}")
        lines.append(f"| {c['env']} {c['estimator'].upper()} | {nbs[0]} | "
                     f"{f['wall_s_per_run_epoch'] * 1e3:.3f} ({f['cpu_s_per_run_epoch'] * 1e3:.3f})"
                     f" | {nbs[1]} | {nbs[2]} | "
                     f"{c['reference_s_per_epoch'] * 1e3:.2f} ({c['reference_cpu_s_per_epoch'] * 1e3:.2f})"
                     f" | {nbs[3]} | {nbs[4]} | {nbs[5]} |")
    if nb["skipped"]:
        lines += ["", f"Numba columns skipped: {nb['skipped']}"]
    else:
        lines += ["", f"Numba's compile: {nb['cold_compile_s']:.1f} s cold (fresh process, "
                  f"empty cache); {nb['first_call_s']:.1f} s for this process's first call "
                  "(numba's on-disk cache, when warm). Not counted in its times above. The "
                  "trainer's column is its second call of the compiled program (neither side's "
                  "compile, nor the first run after it, counted), in the same alternation; the "
                  "first call after the compile, the time of the table above, is beside it."]
    fp = out["fresh_process"]
    lines += ["", f"First `train` call of the Pendulum MVD cell in a fresh process: "
              f"{fp['first_call_s']:.2f} s including import and compile "
              f"({fp['first_compile_s']:.2f} s); a second process through the persistent "
              f"cache: {fp['second_call_s']:.2f} s (compile {fp['second_compile_s']:.2f} s).",
              "", "Load average (1, 5, 15 min) at the end: "
              + ", ".join(f"{x:.2f}" for x in out["load_average"])]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
