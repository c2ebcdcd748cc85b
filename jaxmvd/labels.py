"""The words the commands and the figures print: estimator and env names, counts, run sizes.

No matplotlib here: the command line imports these to print, `jaxmvd.plots` to draw.
"""
from __future__ import annotations

ESTIMATOR_LABELS = {"sf": "SF", "sf-nobaseline": "SF (no baseline)", "mvd": "MVD",
                    "mvd-uncoupled": "MVD (uncoupled)", "pathwise": "pathwise"}
# An env name (as `envs.make` takes it) -> the name a figure shows.
ENV_LABELS = {"pendulum-v0": "Pendulum-v0", "Pendulum-v0": "Pendulum-v0",
              "pendulum": "Pendulum-v1", "Pendulum-v1": "Pendulum-v1",
              "mountaincar": "MountainCarContinuous-v0",
              "MountainCarContinuous-v0": "MountainCarContinuous-v0",
              "lqr-4x2": "LQR 4x2"}
# The paper's two tasks as the generated documents' tables name them.
ENV_TITLES = {"pendulum": "Pendulum", "mountaincar": "MountainCar"}
PAPER_ENVS = tuple(ENV_TITLES)


def plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"


def runs_text(cfg) -> str:
    """'10 seeds x 3 repeats x 500 epochs'."""
    return (f"{plural(cfg.num_seeds, 'seed')} x {plural(cfg.num_repeats, 'repeat')} x "
            f"{plural(cfg.epochs, 'epoch')}")


def estimator_label(kind: str) -> str:
    """"MVD", or "SF → MVD at epoch 250" for a switch's cell name "sf>mvd@250"."""
    if ">" in kind and "@" in kind:
        first, rest = kind.split(">", 1)
        second, epoch = rest.rsplit("@", 1)
        return f"{estimator_label(first)} → {estimator_label(second)} at epoch {epoch}"
    return ESTIMATOR_LABELS.get(kind, kind)


def env_label(name: str) -> str:
    """The name a figure or document shows: ENV_LABELS', or "gymnax Reacher-misc" for the id
    "gymnax:Reacher-misc" (likewise brax:), else the name itself."""
    if name in ENV_LABELS:
        return ENV_LABELS[name]
    source, sep, env_id = name.partition(":")
    return f"{source} {env_id}" if sep and source in ("gymnax", "brax") else name


__all__ = ["ESTIMATOR_LABELS", "ENV_LABELS", "ENV_TITLES", "PAPER_ENVS", "plural", "runs_text",
           "estimator_label", "env_label"]
