"""Falsification: every iterate lies in the set (polyhedral sets with ramp and budget rows), it
is deterministic for a seed, it never reports less than its linear seed, and with every limit
inactive it returns the linear engine's worst case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import Deadband, RateLimit, Saturation, lfc_dobc, lfc_limited_loop, simulate_limited
from worstcase import BudgetSet, JointSet, PeriodGrid, falsify, objective, to_inputs, worst_case, worst_peak
from worstcase.objectives import ObjectiveNotSupportedError
import importlib

GRID = PeriodGrid(1.0, 8.0, 0.1)
LIMITS = (Deadband("df_gov", 0.072), RateLimit("dP_DG", 1.0), Saturation("dP_DG", -0.2, 0.2))


def _sets() -> dict[str, JointSet]:
    box = JointSet((BudgetSet.paper("dP_pv", GRID, 0.165, 0.7, 1.3), BudgetSet.paper("dP_L", GRID, 0.333, 0.8, 1.2)))
    poly = JointSet((BudgetSet.paper("dP_pv", GRID, 0.165, 0.7, 1.3, ramp=0.0165, p_min=0.0, p_max=0.3),
                     BudgetSet.paper("dP_L", GRID, 0.333, 0.8, 1.2, total_variation=0.2)))
    return {"box": box, "ramp+budget+tv": poly}


@pytest.mark.parametrize("name", ["box", "ramp+budget+tv"])
def test_every_iterate_lies_in_the_set(name, monkeypatch):
    joint = _sets()[name]
    seen = []
    lead = round(GRID.t0 / GRID.tau)

    def spy(loop, inputs, horizon, outputs):  # every simulation the search runs, as a point of the set
        seen.append(joint.stack([inputs[n].values[0, lead:] for n in joint.names]))
        return simulate_limited(loop, inputs, horizon, outputs)

    monkeypatch.setattr(importlib.import_module("worstcase.falsify"), "simulate_limited", spy)
    loop = lfc_limited_loop(limits=LIMITS, dt=0.02)
    res = falsify(loop, joint, max_simulations=30)
    assert len(seen) == res.simulations >= 3
    assert all(joint.contains(x, tol=1e-9) for x in seen)
    # the reported value is the simulated peak of the reported point
    r = simulate_limited(loop, to_inputs(joint, joint.stack(res.x)), GRID.horizon, ("df",))
    assert np.max(np.abs(r["df"])) == pytest.approx(res.value, rel=1e-12)
    assert res.value >= max(res.seed_values.values()) and res.history == tuple(sorted(res.history))
    assert res.status == "lower bound only"


def test_deterministic_for_a_seed():
    joint = _sets()["box"]
    loop = lfc_limited_loop(dobc=lfc_dobc(), limits=LIMITS, dt=0.02)
    a, b = (falsify(loop, joint, max_simulations=20, seed=7) for _ in range(2))
    assert a.value == b.value and a.simulations == b.simulations
    assert all(np.array_equal(x, y) for x, y in zip(a.x, b.x))


@pytest.mark.parametrize("dobc", [None, lfc_dobc()], ids=["Integral", "DOBC"])
def test_inactive_limits_return_the_linear_worst_case(dobc):
    joint = _sets()["box"]
    wide = (Saturation("u", -math.inf, math.inf), RateLimit("dP_DG", math.inf))
    loop = lfc_limited_loop(dobc=dobc, limits=wide, dt=0.02)
    res = falsify(loop, joint, max_simulations=10)
    assert res.value == pytest.approx(worst_peak(loop.linear, joint, "df").value, rel=1e-9)


@pytest.mark.parametrize("kwargs, message", [
    ({"max_simulations": 2}, "max_simulations=2 must be an int >= 1 \\+ n_random_seeds"),
    ({"n_random_seeds": -1}, "n_random_seeds=-1 must be an int >= 0"),
    ({"trust": 0.0}, "trust=0.0"),
    ({"output": "dP"}, "output='dP' not in loop outputs"),
    ({"patience": 0}, "patience=0 must be None or an int >= 1"),
    ({"objective": "peek"}, "objective='peek' is not registered"),
])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        falsify(lfc_limited_loop(limits=LIMITS, dt=0.02), _sets()["box"], **kwargs)


def _simulated(obj: str, y: np.ndarray, dt: float) -> float:
    """The objective of a simulated output in the maximised sense, written out independently of the registry."""
    return {"peak": np.max(np.abs(y)), "nadir": -np.min(y), "rocof": np.max(np.abs(np.diff(y))) / dt}[obj]


@pytest.mark.parametrize("obj", ["nadir", "rocof"])
def test_a_peak_type_objective_is_maximised_in_its_own_sense(obj, monkeypatch):
    joint = _sets()["ramp+budget+tv"]
    seen = []
    lead = round(GRID.t0 / GRID.tau)

    def spy(loop, inputs, horizon, outputs):
        seen.append(joint.stack([inputs[n].values[0, lead:] for n in joint.names]))
        return simulate_limited(loop, inputs, horizon, outputs)

    monkeypatch.setattr(importlib.import_module("worstcase.falsify"), "simulate_limited", spy)
    loop = lfc_limited_loop(dobc=lfc_dobc(), limits=LIMITS, dt=0.02)
    res = falsify(loop, joint, objective=obj, max_simulations=30)
    assert res.objective == obj and len(seen) == res.simulations
    assert all(joint.contains(x, tol=1e-9) for x in seen)
    # the value is the point's simulated objective (nadir: the depth −min Δf > 0; RoCoF in Hz/s)
    r = simulate_limited(loop, to_inputs(joint, joint.stack(res.x)), GRID.horizon, ("df",))
    assert _simulated(obj, r["df"][0], 0.02) == pytest.approx(res.value, rel=1e-12) and res.value > 0
    assert res.value >= max(res.seed_values.values())


@pytest.mark.parametrize("obj", ["nadir", "rocof"])
def test_inactive_limits_return_the_linear_worst_case_of_the_objective(obj):
    # The linear engine reports the nadir as a minimum; the falsifier maximises its depth: value = sign × value.
    joint = _sets()["box"]
    loop = lfc_limited_loop(dobc=lfc_dobc(), limits=(RateLimit("dP_DG", math.inf),), dt=0.02)
    res = falsify(loop, joint, objective=obj, max_simulations=10)
    ref = worst_case(loop.linear, joint, obj, "df")
    assert res.value == pytest.approx(objective(obj).sign * ref.value, rel=1e-9)


@pytest.mark.parametrize("obj, message", [
    ("ISE", "falsify: objective='ISE' is an energy objective"),
    ("IAE", "falsify: objective='IAE' is an energy objective"),
    ("functional", "falsify: objective='functional' is not a peak-type objective"),
])
def test_an_objective_the_falsifier_cannot_maximise_is_refused_in_one_line(obj, message):
    with pytest.raises(ObjectiveNotSupportedError, match=message) as err:
        falsify(lfc_limited_loop(limits=LIMITS, dt=0.02), _sets()["box"], objective=obj)
    assert "\n" not in str(err.value) and "'peak', 'nadir', 'rocof'" in str(err.value)


def test_patience_truncates_the_search_where_the_best_went_stale():
    # The search is deterministic: with patience p it is the unlimited search cut at the first simulation
    # count i (after the 3 seeds) whose best equals the best p simulations earlier.
    loop = lfc_limited_loop(dobc=lfc_dobc(), limits=LIMITS, dt=0.02)
    full = falsify(loop, _sets()["box"], patience=None, max_simulations=60).history
    p = 3
    cut = next((i for i in range(p + 4, len(full) + 1) if full[i - 1] == full[i - 1 - p]), len(full))
    res = falsify(loop, _sets()["box"], patience=p, max_simulations=60)
    assert res.simulations == cut < len(full) and res.history == full[:cut]
