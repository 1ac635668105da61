"""Table 3 rebuilt: the paper's 16 budget steps beside the exact worst case of its own sets.

For each test (a pair of PV and load budgets) and each loop (DOBC, Integral):

``step``
    the paper's step at t0: ΔP_PV = −(printed dP_pv), ΔP_L = +(printed dP_load);
``box``
    exact worst case with per-period box = budget bounds, ΔP piecewise constant on τ;
``ramp``
    the same with a PV ramp limit (``PaperSettings.pv_ramp``);
``tv``
    the same with a total-variation budget of ``tv_swings`` full swings per channel;
``budget``
    per-period bounds wider than the budget (PV in [0, ζᵘ P_f], load in [ζˡ P_f, 2 P_f])
    with the paper's ζ on the sums, so that the budget constraint binds.

Box rows are solved twice, closed form and LP, and must agree to 1e-6 relative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from controllers import PiecewiseConstant, simulate
from worstcase import BudgetSet, JointSet, PeriodGrid, WorstCase, worst_peak

from .paper import PAPER_SETTINGS, PaperSettings, TableOutput, lfc_controllers
from .paper_tables import TableParts
from .reference import Tolerance, compare, paper_tables

__all__ = ["Table3Test", "TABLE3_TESTS", "TABLE3_PARTS", "SETS", "BUDGET_COLUMNS", "table3", "table3_part",
           "merge_table3", "table3_sets", "AgreementError"]

SETS = ("step", "box", "ramp", "tv", "budget")
BUDGET_COLUMNS = ("zeta_l_pv", "zeta_u_pv", "zeta_l_load", "zeta_u_load")
"""The test's budget bounds [p.u. of the forecast], repeated on each of its ``worstcase.csv`` rows."""
_LP_AGREEMENT = 1e-6


class AgreementError(RuntimeError):
    """The LP and the closed form disagree on a box worst case."""


@dataclass(frozen=True, slots=True)
class Table3Test:
    """One row of Table 3 (budgets [p.u.] and printed steps [p.u.])."""

    test: str
    zeta_l_pv: float
    zeta_u_pv: float
    dP_pv: float
    zeta_l_load: float
    zeta_u_load: float
    dP_load: float


def _load_tests() -> tuple[Table3Test, ...]:
    df = paper_tables()
    t3 = df[df.table == "3"].pivot(index="row", columns="metric", values="value")
    order = sorted(t3.index, key=lambda r: int(r.removeprefix("test")))
    return tuple(Table3Test(r, *(float(t3.loc[r, k]) for k in
                                 ("zeta_l_pv", "zeta_u_pv", "dP_pv", "zeta_l_load", "zeta_u_load", "dP_load")))
                 for r in order)


TABLE3_TESTS = _load_tests()
"""The 16 tests of Table 3, read from the shipped copy of the paper's tables."""


def table3_sets(test: Table3Test, s: PaperSettings = PAPER_SETTINGS) -> dict[str, JointSet]:
    """The four uncertainty sets (box, ramp, tv, budget) of one Table 3 test."""
    grid = PeriodGrid(s.wc_t0, s.wc_horizon, s.wc_tau)
    fp, fl = s.pv_forecast, s.load_forecast

    def pair(**kw_pv) -> tuple[BudgetSet, BudgetSet]:
        return (BudgetSet.paper("dP_pv", grid, fp, test.zeta_l_pv, test.zeta_u_pv, **kw_pv),
                BudgetSet.paper("dP_L", grid, fl, test.zeta_l_load, test.zeta_u_load))

    swing_pv = (test.zeta_u_pv - test.zeta_l_pv) * fp
    swing_l = (test.zeta_u_load - test.zeta_l_load) * fl
    tv = (BudgetSet.paper("dP_pv", grid, fp, test.zeta_l_pv, test.zeta_u_pv, total_variation=s.tv_swings * swing_pv),
          BudgetSet.paper("dP_L", grid, fl, test.zeta_l_load, test.zeta_u_load, total_variation=s.tv_swings * swing_l))
    wide = (BudgetSet.paper("dP_pv", grid, fp, test.zeta_l_pv, test.zeta_u_pv, p_min=0.0, p_max=test.zeta_u_pv * fp),
            BudgetSet.paper("dP_L", grid, fl, test.zeta_l_load, test.zeta_u_load, p_min=test.zeta_l_load * fl,
                            p_max=s.budget_load_max * fl))
    return {"box": JointSet(pair()), "ramp": JointSet(pair(ramp=s.pv_ramp)), "tv": JointSet(tv),
            "budget": JointSet(wide)}


def _step_peaks(loop, tests, s: PaperSettings) -> tuple[np.ndarray, np.ndarray]:
    """Peak |Δf| and its time for every test's step, by superposition of two unit steps."""
    h = s.wc_horizon
    unit = simulate(loop, {"dP_pv": PiecewiseConstant.step(np.array([1.0, 0.0]), s.wc_t0, s.wc_tau, h),
                           "dP_L": PiecewiseConstant.step(np.array([0.0, 1.0]), s.wc_t0, s.wc_tau, h)}, h, ("df",))
    amp = np.array([[-t.dP_pv, t.dP_load] for t in tests])
    df = amp @ unit["df"]
    k = np.argmax(np.abs(df), axis=1)
    return np.abs(df[np.arange(len(tests)), k]), unit.t[k]


def _row(test: str, controller: str, set_name: str, wc: WorstCase | None, **extra) -> dict:
    base = {"test": test, "controller": controller, "set": set_name}
    if wc is None:
        return base | extra
    return base | {"peak_hz": wc.value, "t_peak_s": wc.t_peak, "bound_hz": wc.bound, "method": wc.method,
                   "solve_s": wc.solve_time, "n_solved": wc.n_solved, "status": wc.status,
                   "resimulated_hz": wc.simulated} | extra


def _trace(wc: WorstCase, loop, s: PaperSettings) -> pd.DataFrame:
    r = simulate(loop, wc.inputs, s.wc_horizon, ("df",))
    every = max(1, round(0.01 / s.dt))
    return pd.DataFrame({"t": np.round(r.t[::every], 9), "dP_pv": wc.inputs["dP_pv"].samples(s.dt, r.t.size)[0, ::every],
                         "dP_L": wc.inputs["dP_L"].samples(s.dt, r.t.size)[0, ::every], "df": r["df"][0, ::every]})


def _long_trajectory(test: str, controller: str, set_name: str, wc: WorstCase, grid: PeriodGrid) -> pd.DataFrame:
    return pd.DataFrame({"test": test, "controller": controller, "set": set_name,
                         "channel": np.repeat(["dP_pv", "dP_L"], grid.n_periods),
                         "period_start_s": np.tile(grid.starts, 2), "deviation_pu": np.concatenate(wc.x)})


def table3(settings: PaperSettings = PAPER_SETTINGS, tests: tuple[Table3Test, ...] = TABLE3_TESTS,
           sets: tuple[str, ...] = SETS, progress=None) -> TableOutput:
    """Table 3: step vs exact worst case for every test, loop and set (see module docstring)."""
    return merge_table3([table3_part(settings, test, tests, sets, progress) for test in tests])


def table3_part(settings: PaperSettings, test: Table3Test, tests: tuple[Table3Test, ...] = TABLE3_TESTS,
                sets: tuple[str, ...] = SETS, progress=None) -> TableOutput:
    """The rows of one test of Table 3 (one task of a paper run); :func:`merge_table3` joins them.

    The step peaks are computed for all of ``tests`` at once and this test's row is picked, so
    a part holds exactly the numbers of the whole table.
    """
    out = TableOutput()
    rows, trajectories = [], []
    grid = PeriodGrid(settings.wc_t0, settings.wc_horizon, settings.wc_tau)
    k = tests.index(test)
    for controller, loop in lfc_controllers(settings).items():
        peaks, times = _step_peaks(loop, tests, settings)
        peak, tp = peaks[k], times[k]
        if "step" in sets:
            rows.append(_row(test.test, controller, "step", None, peak_hz=float(peak), t_peak_s=float(tp),
                             bound_hz=math.nan, method="simulation", solve_s=0.0))
        if controller == "DOBC":
            out.comparison.append(compare("3", "robustness_tests", test.test, "df_max", float(peak),
                                          Tolerance(abs=0.005, why="issue target ±0.005 Hz")))
        for set_name, joint in table3_sets(test, settings).items():
            if set_name not in sets:
                continue
            if progress:
                progress(f"{test.test} {controller} {set_name}")
            wc = worst_peak(loop, joint, "df", lp_budget=settings.wc_lp_budget)
            extra = {}
            if set_name == "box":
                lp = worst_peak(loop, joint, "df", method="lp")
                rel = abs(lp.value - wc.value) / abs(wc.value)
                if rel > _LP_AGREEMENT:
                    raise AgreementError(f"{test.test} {controller} box: closed form={wc.value!r} vs "
                                         f"lp={lp.value!r} (rel={rel:.2e} > {_LP_AGREEMENT})")
                extra = {"lp_peak_hz": lp.value, "lp_solve_s": lp.solve_time, "lp_n_solved": lp.n_solved,
                         "lp_rel_diff": rel}
            rows.append(_row(test.test, controller, set_name, wc, **extra))
            trajectories.append(_long_trajectory(test.test, controller, set_name, wc, grid))
            out.traces[f"worstcase_{test.test}_{controller}_{set_name}"] = _trace(wc, loop, settings)
    order = {k: i for i, k in enumerate(SETS)}
    df = pd.DataFrame(rows).assign(**{k: getattr(test, k) for k in BUDGET_COLUMNS})
    df["_s"] = df.set.map(order)
    out.extra["worstcase"] = df.sort_values(["controller", "_s"]).drop(columns=["_s"]).reset_index(drop=True)
    if trajectories:
        out.extra["worstcase_trajectories"] = pd.concat(trajectories, ignore_index=True)
    for r in rows:
        if r["set"] == "step":
            out.results.append({"campaign": "table3", "case": "robustness_tests", "scenario": r["test"],
                                "controller": r["controller"], "df_max": r["peak_hz"], "peak_time": r["t_peak_s"]})
    return out


def merge_table3(parts: list[TableOutput]) -> TableOutput:
    """Table 3 from its per-test parts, in test order: rows in the order of one whole-table run.

    ``results`` and ``worstcase_trajectories`` run loop by loop, then test by test; ``worstcase``
    test by test, then loop and set; ``comparison`` test by test.
    """
    out = TableOutput()
    controllers = list(dict.fromkeys(r["controller"] for p in parts for r in p.results))
    out.results = [r for c in controllers for p in parts for r in p.results if r["controller"] == c]
    for p in parts:
        out.comparison += p.comparison
        out.traces.update(p.traces)
    frames = [p.extra["worstcase"] for p in parts]
    out.extra["worstcase"] = pd.concat(frames, ignore_index=True)
    long = [p.extra["worstcase_trajectories"] for p in parts if "worstcase_trajectories" in p.extra]
    if long:
        order = list(dict.fromkeys(c for f in long for c in f["controller"]))
        out.extra["worstcase_trajectories"] = pd.concat([f[f["controller"] == c] for c in order for f in long],
                                                        ignore_index=True)
    return out


def _run_test(settings: PaperSettings, name: str) -> TableOutput:
    return table3_part(settings, next(t for t in TABLE3_TESTS if t.test == name))


TABLE3_PARTS = TableParts(tuple(t.test for t in TABLE3_TESTS), _run_test, merge_table3)
"""Table 3 as 16 tasks of a paper run, one per test (progress ticks per test)."""
