"""The policy's std over the epochs: a schedule (`Config.sigma_schedule` "std" or "variance"),
or learned ("learn") by the algorithm."""
from __future__ import annotations

import jax.numpy as jnp


def learns_sigma(cfg) -> bool:
    """Whether sigma is a learned parameter (sigma_schedule "learn")."""
    return cfg.sigma_schedule == "learn"


def sigma(cfg, epoch):
    """The policy's std at `epoch`: sigma (or sigma^2) linear from sigma_init to sigma_final
    (not used when sigma is learned)."""
    frac = epoch / max(cfg.epochs - 1, 1)
    if cfg.sigma_schedule == "std":
        return cfg.sigma_init + (cfg.sigma_final - cfg.sigma_init) * frac
    return jnp.sqrt(cfg.sigma_init**2 + (cfg.sigma_final**2 - cfg.sigma_init**2) * frac)


__all__ = ["learns_sigma", "sigma"]
