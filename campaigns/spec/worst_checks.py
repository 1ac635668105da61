"""Checks every worst-case source shares: its period grid and its objective (spec side, no solver import)."""

from __future__ import annotations

from .values import SpecError, choice, nonnegative, positive

__all__ = ["check_periods", "worst_objective"]


def check_periods(src) -> None:
    """Check a worst-case source's periods in place: tau, set_horizon, scale > 0, t0 >= 0, whole periods from t0 to
    set_horizon (shared by every worst-case source)."""
    for k in ("tau", "set_horizon", "scale"):
        object.__setattr__(src, k, positive(k, getattr(src, k)))
    object.__setattr__(src, "t0", nonnegative("t0", src.t0))
    if src.set_horizon <= src.t0:
        raise SpecError(f"must be > t0={src.t0!r}", key="set_horizon", value=src.set_horizon)
    ratio = (src.set_horizon - src.t0) / src.tau
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise SpecError(f"must divide set_horizon - t0 = {src.set_horizon - src.t0!r}", key="tau", value=src.tau)


def worst_objective(value: object) -> str:
    """The registered peak-type objective ``value`` names (see :mod:`worstcase.objectives`)."""
    if value == "peak":
        return "peak"  # the default needs no registry (worstcase imports cvxpy)
    from worstcase.objectives import peak_type_names

    return choice("objective", value, peak_type_names())
