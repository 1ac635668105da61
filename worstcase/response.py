"""Pulse-response matrices of a linear closed loop over a period grid.

Time invariance: the response to a unit pulse on period i is the response to a unit step
at t = 0 shifted by the period's start, minus the same shifted by its end. One simulated
step response per input channel therefore gives every column of the matrix that maps
the per-period deviations x to the output at every sample, y = R·x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers import ClosedLoop, PiecewiseConstant, simulate

from .sets import JointSet, PeriodGrid

__all__ = ["PulseResponse", "pulse_response", "to_inputs"]


class GridMismatchError(ValueError):
    """The period grid does not fit the loop's sample time or the horizon."""


@dataclass(frozen=True, slots=True, eq=False)
class PulseResponse:
    """Output samples as a linear map of the stacked per-period deviations.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s] at which ``matrix`` rows are evaluated (t0 < t ≤ horizon).
    matrix : numpy.ndarray
        Shape (n_times, n_channels·n_periods): y(t_k) = matrix[k] @ x [output unit].
    output : str
        The loop output.
    """

    t: np.ndarray
    matrix: np.ndarray
    output: str


def _samples(value: float, dt: float, what: str) -> int:
    k = round(value / dt)
    if abs(k * dt - value) > 1e-9 * max(1.0, abs(value)):
        raise GridMismatchError(f"{what}={value!r} is not an integer multiple of dt={dt!r}")
    return k


def pulse_response(loop: ClosedLoop, joint: JointSet, output: str = "df",
                   horizon: float | None = None) -> PulseResponse:
    """Build y = R·x for ``output`` over (grid.t0, horizon] (default the grid's horizon).

    The last period's value holds after the grid ends (as :class:`PiecewiseConstant` does),
    so a horizon beyond the grid sees the last deviation as a step. The result is cached on
    the loop: sets on one grid (the 16 budgets of Table 3, say) share it.
    """
    h = joint.grid.horizon if horizon is None else horizon
    g = joint.grid
    key = ("pulse", joint.names, g.t0, g.tau, g.n_periods, output, h)
    if key not in loop._cache:
        loop._cache[key] = _pulse_response(loop, joint, output, h)
    return loop._cache[key]


def _pulse_response(loop: ClosedLoop, joint: JointSet, output: str, horizon: float) -> PulseResponse:
    grid = joint.grid
    if horizon < grid.horizon - 1e-12:
        raise GridMismatchError(f"horizon={horizon!r} is before the grid's horizon={grid.horizon!r}")
    dt = loop.dt
    k0 = _samples(grid.t0, dt, "t0")
    kp = _samples(grid.tau, dt, "tau")
    kh = _samples(horizon, dt, "horizon")
    names = joint.names
    unknown = [n for n in names if n not in loop.inputs]
    if unknown:
        raise GridMismatchError(f"set channels={unknown} are not loop inputs {list(loop.inputs)}")
    eye = np.eye(len(names))
    steps = simulate(loop, {n: PiecewiseConstant(horizon, eye[:, [i]]) for i, n in enumerate(names)},
                     horizon, (output,))[output]  # (n_channels, kh + 1): unit step at t = 0
    k = np.arange(k0 + 1, kh + 1)
    starts = k0 + kp * np.arange(grid.n_periods)
    blocks = []
    for i in range(len(names)):
        s = np.concatenate([np.zeros(1), steps[i]])  # index 0 stands for "before the step"
        on = np.clip(k[:, None] - starts[None, :] + 1, 0, None)
        off = np.clip(k[:, None] - starts[None, :] - kp + 1, 0, None)
        off[:, -1] = 0  # the last value holds: a step, not a pulse
        blocks.append(s[on] - s[off])
    matrix = np.hstack(blocks)
    matrix.setflags(write=False)  # shared through the loop's cache
    return PulseResponse(k * dt, matrix, output)


def to_inputs(joint: JointSet, x: tuple[np.ndarray, ...] | np.ndarray) -> dict[str, PiecewiseConstant]:
    """Per-channel deviations on the grid → loop inputs (zero before t0, last value held)."""
    grid: PeriodGrid = joint.grid
    lead = round(grid.t0 / grid.tau)
    if abs(lead * grid.tau - grid.t0) > 1e-9:
        raise GridMismatchError(f"t0={grid.t0!r} is not a multiple of tau={grid.tau!r}")
    parts = joint.split(x)
    return {n: PiecewiseConstant(grid.tau, np.concatenate([np.zeros(lead), p])) for n, p in zip(joint.names, parts)}
