"""The output folder of a run, written whole or not at all.

`atomic_folder(path)` yields a temporary sibling folder and renames it to `path` only when the
block finishes; an exception or Ctrl-C removes it. `write_run(folder, results)` fills a folder
with one environment's results (one `Result` per estimator):

- config.json: {"estimators": [...], "configs": {estimator: Config.to_dict()}, "seed",
  "env_info", "versions" (jax, jaxlib, jaxmvd, ...), "device" (platform, kind, name, count: the
  devices of all processes, processes), "machine" (process 0's), "command"}.
  An "estimator" here is `Config.cell_name`: the estimator, or "sf>mvd@250" for a switch.
- results.npz: per estimator every array of its `Result` that the run has (`ARRAYS`, from
  `Result.array_fields()`: returns, eval_returns, grad_variance, sigma, diverged_epoch,
  actor_weights, critic_weights, grad_snr, unbiased_grad_variance, and where they apply
  sigma_grad_variance, grad_variance_per_action, the gradient-truth arrays, env_steps), and
  `estimators` (their names). With one estimator the arrays have these plain names; with
  several, each name is prefixed by the estimator, "sf/returns", "mvd/returns", ...
  `load_results(folder)` reads either layout.
- summary.json: `Result.summary()` (reward_mean, reward_ci95, cpu_seconds_per_epoch,
  wall_seconds, compile_seconds, diverged_runs, ...), NaN written as null; with several
  estimators, {estimator: summary}.
  Where the variance probe was off (grad_variance_samples=0) its arrays (`VARIANCE_FIELDS`
  of `jaxmvd.result`) are None and left out, and summary.json says "variance_probe": "off".
- returns.png, grad_variance.png, grad_snr.png (the last two only where the variance probe
  ran): `jaxmvd.plots`; where sigma is learned,
  returns.png has the learned sigma per epoch in a second panel beside the returns, and
  sigma_grad_variance.png; where an MVD signal leaves c out (mvd_constant=False),
  unbiased_grad_variance.png; where the env has an exact gradient (the LQRs with the linear
  policy), gradient_truth.png (cosine with the true gradient and the episode estimates' SNR).
"""
from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Iterator, Sequence

import jax
import jaxlib
import numpy as np

import jaxmvd
from jaxmvd.config import Config
from jaxmvd.result import Result
from jaxmvd.sweeps import SweepResult


# The arrays results.npz holds: every array field of Result, written where the Result has it
# (not None), so an array added to Result is written and read back without a word here.
ARRAYS = tuple(Result.array_fields())


# ----------------------------------------------------------------------------------------------
# What ran where
# ----------------------------------------------------------------------------------------------
def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else what `platform` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_info() -> dict:
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    return dict(cpu_model=cpu_model(), cpu_count=os.cpu_count(), usable_cpus=usable,
                platform=platform.platform(), python=platform.python_version())


def versions() -> dict:
    return dict(jax=jax.__version__, jaxlib=jaxlib.__version__, jaxmvd=jaxmvd.__version__,
                numpy=np.__version__)


def device_info() -> dict:
    dev = jax.devices()[0]
    return dict(platform=dev.platform, kind=getattr(dev, "device_kind", ""), name=str(dev),
                count=jax.device_count(), processes=jax.process_count())


# ----------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------
def jsonable(obj):
    """obj with NumPy scalars and arrays made plain, and NaN or inf written as None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path, obj) -> None:
    with open(path, "w") as f:
        json.dump(jsonable(obj), f, indent=2, allow_nan=False)
        f.write("\n")


@contextlib.contextmanager
def atomic_folder(path) -> Iterator[Path]:
    """Yield a temporary sibling of `path`; rename it to `path` at the end, or remove it."""
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} already exists")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    try:
        os.chmod(tmp, 0o755)
        yield tmp
        os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def replace_folder(tmp, out) -> None:
    """Swap the complete folder tmp in at out, removing what was there (a `--replace`)."""
    tmp, out = Path(tmp), Path(out)
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        old.rmdir()
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def study_folder(out, replace: bool) -> Iterator[Path]:
    """`atomic_folder(out)`; with `replace`, built at out.new and swapped in for whatever is at
    out once complete (the studies' `--replace`)."""
    out = Path(out)
    tmp_out = out.with_name(out.name + ".new") if replace else out
    if replace and tmp_out.exists():
        shutil.rmtree(tmp_out)
    with atomic_folder(tmp_out) as tmp:
        yield tmp
    if replace:
        replace_folder(tmp_out, out)


def write_run(folder, results: Sequence, *, seed: int, command=None) -> None:
    """Write config.json, results.npz, summary.json and the figures into `folder`."""
    from jaxmvd import plots  # matplotlib, only where a folder is drawn
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    kinds = [r.config.cell_name for r in results]
    if len(set(kinds)) != len(kinds):
        raise ValueError(f"estimators {kinds} name a cell twice; one Result per cell")
    single = len(results) == 1

    write_json(folder / "config.json", dict(
        estimators=kinds, configs={r.config.cell_name: r.config.to_dict() for r in results},
        seed=seed, env_info=results[0].env_info, versions=versions(), device=device_info(),
        machine=machine_info(), command=list(sys.argv) if command is None else list(command)))

    arrays = {"estimators": np.array(kinds)}
    for r in results:
        prefix = "" if single else f"{r.config.cell_name}/"
        arrays.update({prefix + name: np.asarray(getattr(r, name)) for name in ARRAYS
                       if getattr(r, name, None) is not None})
    np.savez(folder / "results.npz", **arrays)

    summaries = {r.config.cell_name: r.summary() for r in results}
    write_json(folder / "summary.json", summaries[kinds[0]] if single else summaries)

    plots.plot_returns(results, folder / "returns.png")
    if plots.has_env_steps(results):  # a2c: against the simulation budget as well
        plots.plot_returns(results, folder / "returns_env_steps.png", env_steps=True)
    if any(r.grad_variance is not None for r in results):   # else the probe was off
        plots.plot_grad_variance(results, folder / "grad_variance.png")
    if any(r.sigma_grad_variance is not None for r in results):
        plots.plot_sigma_grad_variance(results, folder / "sigma_grad_variance.png")
    if any(getattr(r, "grad_snr", None) is not None for r in results):
        plots.plot_grad_snr(results, folder / "grad_snr.png")
    if any(plots.differs_from_signal(r) for r in results):
        plots.plot_unbiased_grad_variance(results, folder / "unbiased_grad_variance.png")
    if any(plots.has_truth(r) for r in results):
        plots.plot_gradient_truth(results, folder / "gradient_truth.png")


def _axis_array(values) -> np.ndarray:
    """An axis' values as an npz-able array: numbers or strings as they are, else their repr."""
    try:
        arr = np.asarray(values)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype == object:
        arr = np.array([repr(v) if not isinstance(v, str) else v for v in values])
    return arr


def write_sweep(folder, result, *, seed: int, preset: str, command=None) -> None:
    """A sweep's folder: config.json (base config, axes, seed, versions, device, machine,
    command), sweep.csv (one row per point), results.npz (every Result array with the grid's
    axes in front, and "axis/<name>" the axis values), summary.json ({"axes", "points": rows,
    "best": {"<env>/<estimator>": row}}) and sensitivity.png."""
    from jaxmvd import plots  # matplotlib, only where a folder is drawn
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    axes = {k: list(v) for k, v in result.axes.items()}
    write_json(folder / "config.json", dict(
        base_config=result.config.to_dict(), axes=axes, axis_order=list(axes),
        grid_shape=list(result.shape), seed=seed, preset=preset, timings=result.timings,
        versions=versions(), device=device_info(), machine=machine_info(),
        command=list(sys.argv) if command is None else list(command)))
    result.to_csv(folder / "sweep.csv")
    arrays = {f"axis/{k}": _axis_array(v) for k, v in result.axes.items()}
    arrays.update({name: np.asarray(a) for name, a in result.arrays.items()})
    arrays["axes"] = np.array(list(result.axes))
    np.savez(folder / "results.npz", **arrays)
    rows = result.summary()
    best = {}
    for row in rows:
        key = f"{row['env']}/{row['estimator']}"
        if math.isfinite(row["reward_mean"]) and (
                key not in best or row["reward_mean"] > best[key]["reward_mean"]):
            best[key] = row
    write_json(folder / "summary.json", dict(axes=axes, points=rows, best=best))
    plots.plot_sensitivity(result, folder / "sensitivity.png")


def load_sweep(folder):
    """A `SweepResult` from a sweep folder (config.json and results.npz), e.g. to draw its
    figure again. Point timings and env_info are not in the folder (NaN, empty); where a static axis
    changed a size, the arrays keep their padding."""
    folder = Path(folder)
    meta = json.loads((folder / "config.json").read_text())
    axes = {name: tuple(meta["axes"][name]) for name in meta["axis_order"]}
    base = Config(**meta["base_config"])
    grid = tuple(len(v) for v in axes.values())
    with np.load(folder / "results.npz") as data:
        arrays = {k: data[k] for k in data.files if not k.startswith("axis") and k != "axes"}
    configs, timings, env_info, shapes = (np.empty(grid, object) for _ in range(4))
    for index in itertools.product(*(range(n) for n in grid)):
        values = {n: v[i] for (n, v), i in zip(axes.items(), index)}
        configs[index] = base.replace(**values)
        timings[index] = dict(compile_seconds=math.nan, run_seconds=math.nan, cpu_seconds=math.nan)
        env_info[index] = {}
        shapes[index] = {k: a.shape[len(grid):] for k, a in arrays.items()}
    return SweepResult(config=base, axes=axes, arrays=arrays, configs=configs,
                       point_timings=timings, env_info=env_info, shapes=shapes,
                       timings=meta.get("timings", {}))


def load_results(folder) -> dict:
    """{estimator: {array name: array}} from a folder's results.npz, in either layout."""
    with np.load(Path(folder) / "results.npz") as data:
        kinds = [str(k) for k in data["estimators"]]
        prefix = (lambda k: "") if len(kinds) == 1 else (lambda k: f"{k}/")
        return {k: {name: data[prefix(k) + name] for name in ARRAYS
                    if prefix(k) + name in data.files} for k in kinds}


__all__ = ["atomic_folder", "replace_folder", "study_folder", "write_run", "write_sweep", "load_sweep", "load_results", "write_json", "jsonable",
           "machine_info", "versions", "device_info", "cpu_model"]
