"""Falsification: every iterate lies in the set (polyhedral sets with ramp and budget rows), it
is deterministic for a seed, it never reports less than its linear seed, and with every limit
inactive it returns the linear engine's worst case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import Deadband, RateLimit, Saturation, lfc_dobc, lfc_limited_loop, simulate_limited
from worstcase import BudgetSet, JointSet, PeriodGrid, falsify, to_inputs, worst_peak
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
])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        falsify(lfc_limited_loop(limits=LIMITS, dt=0.02), _sets()["box"], **kwargs)
