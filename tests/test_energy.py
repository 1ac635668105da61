"""ISE/IAE lower bounds by successive LPs."""

import numpy as np
import pytest

from controllers import PiecewiseConstant, ise, lfc_dobc, lfc_loop, simulate
from worstcase import BudgetSet, JointSet, PeriodGrid, worst_energy, worst_peak


@pytest.fixture(scope="module")
def case():
    loop = lfc_loop(dobc=lfc_dobc(), dt=0.01)
    grid = PeriodGrid(1.0, 5.0, 0.1)
    joint = JointSet((BudgetSet.paper("dP_pv", grid, 0.165, 0.6, 1.4),
                      BudgetSet.paper("dP_L", grid, 0.333, 0.6, 1.4, ramp=0.1)))
    return loop, joint


def test_ise_lower_bound_beats_the_step_and_the_peak_trajectory(case):
    loop, joint = case
    e = worst_energy(loop, joint, "ISE", starts=2)
    step = simulate(loop, {"dP_pv": PiecewiseConstant.step(-0.066, 1.0, 0.1, 5.0)}, 5.0, ("df",))
    peak = simulate(loop, worst_peak(loop, joint).inputs, 5.0, ("df",))
    # The step (in the set) and the worst-peak trajectory (a start) can never beat the result.
    assert e.value >= ise(step.t, step["df"][0]) and e.value >= ise(peak.t, peak["df"][0]) * (1 - 1e-12)
    assert joint.contains(e.x, tol=1e-7)
    assert "lower bound" in e.method


def test_iae_value_is_resimulated(case):
    loop, joint = case
    e = worst_energy(loop, joint, "IAE", starts=1, max_iter=5)
    r = simulate(loop, e.inputs, 5.0, ("df",))
    assert e.value == pytest.approx(np.trapezoid(np.abs(r["df"][0]), r.t), rel=1e-9)


@pytest.mark.parametrize("kw,needle", [({"objective": "ITAE"}, "objective='ITAE'"),
                                       ({"starts": 0}, "starts=0")], ids=["objective", "starts"])
def test_bad_energy_arguments(case, kw, needle):
    loop, joint = case
    with pytest.raises(ValueError, match=needle):
        worst_energy(loop, joint, **kw)
