"""Training with progress on stderr: Ctrl-C stops at the next chunk, SIGTERM as an interrupt,
one progress line at most every PROGRESS_SECONDS, a warning line per diverged run."""
from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
import warnings

import jax

from jaxmvd import distributed
from jaxmvd.cli.flags import TARGET_CHUNKS
from jaxmvd.config import MAX_WEIGHT_BYTES, Config
from jaxmvd.labels import plural, runs_text
from jaxmvd.result import DIVERGENCE_BOUND
from jaxmvd.sweeps import plan, sweep
from jaxmvd.trainer import train


PROGRESS_SECONDS = 2.0    # at most one progress line this often (the first and last always)


class _Null:
    def write(self, text):
        return len(text)

    def flush(self):
        pass


def info_stream():
    """Where progress and warnings go: stderr in process 0 (or a single process), nowhere in the
    others, which print only errors."""
    return sys.stderr if distributed.is_main_process() else _Null()


def quiet_nan_statistics() -> None:
    """Silence NumPy's warnings about all-NaN slices: diverged runs are NaN on purpose, are
    reported on their own, and leave a NaN (written as null) only where no run is left."""
    warnings.filterwarnings("ignore", message="Mean of empty slice", category=RuntimeWarning)
    warnings.filterwarnings("ignore", message="Degrees of freedom <= 0", category=RuntimeWarning)


@contextlib.contextmanager
def terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt, so that a killed run too leaves no half-written folder."""
    def handler(signum, frame):
        raise KeyboardInterrupt("terminated")

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def stop_at_next_chunk(stream=None):
    """The first Ctrl-C asks the training to stop at the end of the current chunk (a
    KeyboardInterrupt from the progress callback); a second one interrupts at once."""
    state, stream = {"requested": False}, stream or sys.stderr

    def handler(signum, frame):
        state["requested"] = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("interrupt: stopping after the current chunk (Ctrl-C again to stop now)",
              file=stream, flush=True)

    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, previous)


def auto_chunk(epochs: int, target_chunks: int = TARGET_CHUNKS) -> int:
    """About epochs/target_chunks epochs per chunk; a divisor of epochs where one is near,
    since a shorter last chunk is compiled again."""
    size = max(1, math.ceil(epochs / target_chunks))
    divisor = max(d for d in range(1, size + 1) if epochs % d == 0)
    return divisor if 4 * divisor >= size else size


def fmt_seconds(s) -> str:
    if s is None:
        return "--"
    s = int(round(s))
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class Progress:
    """train's callback: a line on `stream` after the first chunk, then at most every
    PROGRESS_SECONDS, and after the last; raises KeyboardInterrupt once a stop is requested."""

    def __init__(self, label: str, stop: dict, stream=None, every=PROGRESS_SECONDS):
        self.label, self.stop, self.every = label, stop, every
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.first = self.printed = None
        self.epochs_done = 0

    def __call__(self, info: dict) -> None:
        now, done, total = time.perf_counter(), info["epochs_done"], info["epochs"]
        self.epochs_done = done
        if self.stop["requested"]:
            raise KeyboardInterrupt
        eta = None
        if self.first is None:
            self.first = (now, done)
        if info.get("run_seconds") and done:  # training time so far, compile time left out
            eta = info["run_seconds"] / done * (total - done)
        elif done > self.first[1]:
            eta = (now - self.first[0]) / (done - self.first[1]) * (total - done)
        if self.printed is None or done == total or now - self.printed >= self.every:
            self.printed = now
            width = len(str(total))
            print(f"{self.label}: epoch {done:>{width}}/{total}  return {info['mean_return']:9.2f}"
                  f"  elapsed {fmt_seconds(now - self.start):>6}  ETA {fmt_seconds(eta):>6}",
                  file=self.stream, flush=True)


class SweepProgress:
    """sweep's callback: a Progress per computation, labelled [i/n] env estimator."""

    def __init__(self, stop: dict, stream=None):
        self.stop, self.stream = stop, stream or sys.stderr
        self.current, self.progress, self.where = None, None, ""

    def __call__(self, info: dict) -> None:
        if info["computation"] != self.current:
            self.current = info["computation"]
            label = f"[{info['computation']}/{info['computations']}] {info['label']}"
            self.progress = Progress(label, self.stop, self.stream)
        self.where = (f"computation {info['computation']}/{info['computations']} "
                      f"({info['label']}) at epoch {info['epochs_done']}/{info['epochs']}")
        self.progress(info)


def cell_label(cfg: Config) -> str:
    return f"{cfg.env} {cfg.cell_name}"


def train_cells(cfgs, seed: int, chunk_epochs=None, stream=None, prefix=lambda i: "",
                max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """Train each Config in turn with progress lines; KeyboardInterrupt after a Ctrl-C.

    Returns the Results. On an interrupt, the message names the cell and epoch reached.
    """
    results, stream = [], stream or info_stream()
    with stop_at_next_chunk(stream) as stop:
        for i, cfg in enumerate(cfgs):
            label = prefix(i) + cell_label(cfg)
            chunk = chunk_epochs or auto_chunk(cfg.epochs)
            print(f"{label}: {runs_text(cfg)}; compiling, then chunks of "
                  f"{plural(min(chunk, cfg.epochs), 'epoch')}",
                  file=stream, flush=True)
            progress = Progress(label, stop, stream)
            try:
                results.append(train(cfg, jax.random.key(seed), chunk_epochs=chunk,
                                     callback=progress, max_weight_bytes=max_weight_bytes))
            except KeyboardInterrupt:
                raise KeyboardInterrupt(f"{label} at epoch {progress.epochs_done}/{cfg.epochs}")
            report_diverged(results[-1], stream)
    return results


def train_sweep(cfg: Config, axes: dict, seed: int, chunk_epochs=None, stream=None,
                point_config=None, max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """jaxmvd.sweep with progress lines on `stream`; KeyboardInterrupt after a Ctrl-C."""
    stream = stream or info_stream()
    points = math.prod(len(v) for v in axes.values())
    computations = sum(len(group[3]) for group in plan(cfg, axes, None, max_weight_bytes,
                                                       point_config)[1])
    chunk = chunk_epochs or auto_chunk(cfg.epochs)
    shape = " x ".join(f"{k} {len(v)}" for k, v in axes.items() if len(v) > 1) or "1 point"
    print(f"sweep: {plural(points, 'point')} ({shape}) x {runs_text(cfg)} in "
          f"{plural(computations, 'computation')}; compiling, then chunks of "
          f"{plural(min(chunk, cfg.epochs), 'epoch')}", file=stream, flush=True)
    with stop_at_next_chunk(stream) as stop:
        progress = SweepProgress(stop, stream)
        try:
            result = sweep(cfg, jax.random.key(seed), chunk_epochs=chunk, callback=progress,
                           point_config=point_config, max_weight_bytes=max_weight_bytes,
                           **axes)
        except KeyboardInterrupt:
            raise KeyboardInterrupt(progress.where or "while compiling")
    for _, point in result.points():
        report_diverged(point, stream)
    return result


def report_diverged(result, stream=None) -> None:
    for run in result.diverged_runs():
        print(f"warning: {cell_label(result.config)}: seed {run['seed']} repeat {run['repeat']} "
              f"diverged (NaN, inf or a return or weight beyond |x| > {DIVERGENCE_BOUND:g}) in "
              f"epoch {run['epoch'] + 1} of {result.config.epochs} "
              f"(diverged_epoch={run['epoch']}); left out of the summary",
              file=stream or info_stream(), flush=True)
