"""Objectives that are not linear in the trajectory: ISE and IAE over the horizon.

Both are convex in the deviation x (a convex function of y = R·x), so their maximum over a
polytope sits at a vertex but finding it is NP-hard in general. The method here is a local
one — successive linear programs: linearise J at x, maximise the linearisation over the set
(an LP, or the closed form for box + budget sets), repeat; by convexity
J(x_new) ≥ J(x) + ∇J(x)·(x_new − x) ≥ J(x), so J never decreases. It runs from several
starts (the worst-peak trajectory and vertices maximising random directions) and the best
result is a **lower bound** on the worst case, never called exact.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from controllers import ClosedLoop, PiecewiseConstant, iae, ise, require_loop, simulate

from .linear import LinearMaximizer, maximize_closed_form
from .peak import worst_peak
from .response import pulse_response, to_inputs
from .sets import JointSet

__all__ = ["EnergyLowerBound", "worst_energy", "ENERGY_OBJECTIVES"]

ENERGY_OBJECTIVES = ("ISE", "IAE")


@dataclass(frozen=True, slots=True, eq=False)
class EnergyLowerBound:
    """A trajectory in the set and its ISE or IAE: a lower bound on the worst case.

    Attributes
    ----------
    objective : str
        ``"ISE"`` [unit²·s] or ``"IAE"`` [unit·s], integrated from t = 0 to the horizon.
    value : float
        The objective of ``inputs`` (re-simulated); a lower bound on the maximum over the set.
    x : tuple of numpy.ndarray
        Per-channel deviations [p.u.].
    inputs : dict[str, PiecewiseConstant]
        The trajectory as loop inputs.
    starts, iterations : int
        Number of starts and total linearisation steps.
    solve_time : float
        Wall time [s].
    method : str
        Always ``"successive_lp (lower bound)"``.
    """

    objective: str
    value: float
    x: tuple[np.ndarray, ...]
    inputs: dict[str, PiecewiseConstant]
    starts: int
    iterations: int
    solve_time: float
    method: str = "successive_lp (lower bound)"


def worst_energy(loop: ClosedLoop, joint: JointSet, objective: str = "ISE", output: str = "df",
                 horizon: float | None = None, starts: int = 4, max_iter: int = 30, seed: int = 0) -> EnergyLowerBound:
    """Lower bound on the worst ISE or IAE of ``output`` over ``joint`` by successive LPs.

    Parameters
    ----------
    starts : int
        Number of starting points: the worst-peak trajectory plus ``starts − 1`` vertices
        maximising random directions (seeded by ``seed``).
    max_iter : int
        Linearisation steps per start (each stops earlier when J stops increasing).
    """
    require_loop(loop, "worst_energy")
    if objective not in ENERGY_OBJECTIVES:
        raise ValueError(f"worst_energy: objective={objective!r} must be one of {ENERGY_OBJECTIVES}")
    if starts < 1 or max_iter < 1:
        raise ValueError(f"worst_energy: starts={starts!r} and max_iter={max_iter!r} must be >= 1")
    t_start = time.perf_counter()
    h = joint.grid.horizon if horizon is None else horizon
    pr = pulse_response(loop, joint, output, h)
    w = np.full(pr.t.size, loop.dt)
    w[-1] = loop.dt / 2  # trapezoid weights; samples up to t0 are zero
    closed = not joint.has_dynamics_limits()
    lm = None if closed else LinearMaximizer(joint)

    def argmax_linear(g: np.ndarray) -> np.ndarray:
        return (maximize_closed_form(joint, g) if closed else lm.solve(g)).stacked

    # y = R·x and Rᵀ·w by FFT convolutions of the step responses: no (samples × periods) matrix.
    def value(x: np.ndarray) -> float:
        y = pr.apply(x)
        return float(w @ (y * y)) if objective == "ISE" else float(w @ np.abs(y))

    def gradient(x: np.ndarray) -> np.ndarray:
        y = pr.apply(x)
        return pr.rmatvec(w * (2 * y if objective == "ISE" else np.sign(y)))

    rng = np.random.default_rng(seed)
    initial = [worst_peak(loop, joint, output, h).x]
    initial += [argmax_linear(rng.normal(size=joint.size)) for _ in range(starts - 1)]
    best_x, best_j, iterations = None, -np.inf, 0
    for x0 in initial:
        x = joint.stack(x0)
        j = value(x)
        for _ in range(max_iter):
            iterations += 1
            x_new = argmax_linear(gradient(x))
            j_new = value(x_new)
            if j_new <= j * (1 + 1e-12):
                break
            x, j = x_new, j_new
        if j > best_j:
            best_x, best_j = x, j
    inputs = to_inputs(joint, best_x)
    r = simulate(loop, inputs, h, (output,))
    simulated = float((ise if objective == "ISE" else iae)(r.t, r[output][0]))
    if not np.isclose(simulated, best_j, rtol=1e-6, atol=1e-12):
        from .peak import VerificationError
        raise VerificationError(f"worst_energy: {objective} computed={best_j!r} but re-simulation gives {simulated!r}")
    return EnergyLowerBound(objective, simulated, joint.split(best_x), inputs, len(initial), iterations,
                            time.perf_counter() - t_start)
