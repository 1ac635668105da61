"""Worst-case rows of a plant with ``[[plant.limits]]``: the campaign's bounds are the engine's, a
limit that never binds gives the linear worst case as both bounds, and the stored trajectory marks
where each limit binds."""

from __future__ import annotations

import numpy as np
import pytest

from campaigns.kinds.limits import CERTIFIED, LOWER_ONLY, active_masks
from campaigns.kinds.scenarios import input_worst_case_set, plan, run_chunk, worst_case_set
from campaigns.spec import parse_spec
from controllers import (Deadband, PiecewiseConstant, Saturation, lfc_dobc, lfc_limited_loop, lfc_loop,
                         simulate_limited)
from worstcase import certify, falsify, objective, worst_case, worst_peak

# Three 0.5 s periods per channel at dt = 0.1 s: a MILP that HiGHS closes in about a second.
SOURCE = {"name": "worst", "type": "worstcase", "set": "box", "budget": "test16", "t0": 0.5, "tau": 0.5,
          "set_horizon": 2.0, "milp_time_limit": 60.0}


def _doc(limits: list[dict], traces: bool = False) -> dict:
    return {"campaign": {"name": "lk", "kind": "sweep"},
            "plant": {"preset": "APPENDIX_A_LFC", "limits": limits},
            "loop": {"dt": 0.1, "horizon": 2.0},
            "controllers": [{"name": "Integral", "type": "integral", "K_i": 0.2},
                            {"name": "DOBC", "type": "dobc", "base": "Integral", "q_order": 3, "q_lambda": 0.01}],
            "sources": [SOURCE], "output": {"traces": traces, "trace_every": 0.1}}


def _rows(doc: dict) -> tuple[dict[str, dict], dict]:
    spec = parse_spec(doc)
    rows, traces = {}, {}
    for chunk in plan(spec).chunks:
        result = run_chunk(chunk)
        rows |= {r["controller"]: r for r in result.rows}
        traces |= result.traces
    return rows, traces


LIMITS = [{"type": "deadband", "signal": "df_gov", "width": 0.3}, {"type": "saturation", "signal": "dP_DG",
                                                                      "lower": -0.05, "upper": 0.06}]


@pytest.fixture(scope="module")
def limited():
    return _rows(_doc(LIMITS, traces=True))


@pytest.mark.parametrize("name, dobc", [("Integral", None), ("DOBC", lfc_dobc())])
def test_a_row_is_the_engines_falsification_and_certificate(limited, name, dobc):
    rows, _ = limited
    row = rows[name]
    loop = lfc_limited_loop(limits=(Deadband("df_gov", 0.3), Saturation("dP_DG", -0.05, 0.06)), dobc=dobc, dt=0.1)
    joint = worst_case_set(parse_spec(_doc(LIMITS)).sources[0])
    fal = falsify(loop, joint, seed=0)
    cert = certify(loop, joint, incumbent=fal, time_limit=60.0, seed=0)
    # The campaign calls the same engine with the same seeds: the same floats.
    assert (row["df_max_lower"], row["df_max_upper"], row["gap"]) == (cert.lower, cert.upper, cert.gap)
    assert row["status"] == CERTIFIED and cert.gap <= 0.01
    assert row["falsify_simulations"] == fal.simulations and row["milp_binaries"] == cert.n_binaries > 0
    linear = worst_peak(lfc_loop(dobc=dobc, dt=0.1), joint, "df")
    assert (row["df_max_linear"], row["bound_linear"]) == (linear.value, linear.bound)
    # The limits move the worst case (here the linear bound lies outside the certified bracket).
    assert not row["df_max_lower"] <= row["df_max_linear"] <= row["df_max_upper"]
    assert "df_max" not in row  # a lower bound is never written where a worst case would be read


def test_a_limit_that_never_binds_gives_the_linear_worst_case_as_both_bounds():
    # ±50 p.u. on the diesel output is never reached by 0.1 p.u. disturbances: falsification starts from
    # the linear worst case, and the MILP proves that no piece but the linear one is reachable: both bounds
    # are the linear engine's (1e-9, HiGHS's feasibility tolerance on a few-Hz peak).
    rows, _ = _rows(_doc([{"type": "saturation", "signal": "dP_DG", "lower": -50.0, "upper": 50.0},
                          {"type": "rate_limit", "signal": "dP_DG", "rate": 1000.0}]))
    for row in rows.values():
        assert row["df_max_lower"] == pytest.approx(row["df_max_linear"], rel=1e-9)
        assert row["df_max_upper"] == pytest.approx(row["df_max_linear"], rel=1e-9)
        assert row["status"] == CERTIFIED


def test_status_follows_the_gap_and_the_source_tolerance():
    # A 1e-3 s time limit stops HiGHS before it proves anything on this problem: the row keeps the falsified
    # value as a lower bound, with the gap reached, and never the word "worst case".
    src = SOURCE | {"milp_time_limit": 1e-3}
    doc = _doc(LIMITS) | {"sources": [src]}
    rows, _ = _rows(doc)
    for row in rows.values():
        assert (row["status"] == CERTIFIED) is (row["gap"] <= 0.01)
        assert row["status"] in (CERTIFIED, LOWER_ONLY)
        assert row["df_max_lower"] <= row["df_max_upper"]
    assert any(row["status"] == LOWER_ONLY for row in rows.values())


def test_the_trace_marks_where_each_limit_binds(limited):
    rows, traces = limited
    row = rows["Integral"]
    frame = next(f for f in traces.values() if "Integral:df" in f.columns)
    assert set(frame.columns) >= {"t", "Integral:df", "Integral:df_linear", "Integral:dP_pv", "Integral:dP_L",
                                  "Integral:active:deadband(df_gov)", "Integral:active:saturation(dP_DG)"}
    # The stored response is the lower bound's: its peak is the row's lower bound.
    assert np.max(np.abs(frame["Integral:df"])) == pytest.approx(row["df_max_lower"], rel=1e-12)
    # Independently of the modes: the saturation binds exactly where the raw diesel output leaves its band.
    loop = lfc_limited_loop(limits=(Deadband("df_gov", 0.3), Saturation("dP_DG", -0.05, 0.06)), dt=0.1)
    # The trace holds the disturbance per 0.1 s sample (= dt): held, it is the row's point of the set.
    held = {n: PiecewiseConstant(0.1, frame[f"Integral:{n}"].to_numpy()[None, :-1]) for n in ("dP_pv", "dP_L")}
    r = simulate_limited(loop, held, 2.0, ("df",))
    # 1e-12: 0.1 s holds here, 0.5 s periods in the campaign; the same loop, other float operations
    np.testing.assert_allclose(r["df"][0], frame["Integral:df"].to_numpy(), rtol=1e-12, atol=1e-12)
    raw = r.raw["dP_DG"][0]
    saturated = (raw < -0.05) | (raw > 0.06)
    assert np.array_equal(frame["Integral:active:saturation(dP_DG)"].to_numpy() > 0.5, saturated)
    assert saturated.any() and not saturated.all()
    band = r.raw["df_gov"][0]
    assert np.array_equal(active_masks(loop, r)["deadband(df_gov)"], (np.abs(band) <= 0.15) & (band != 0))


def test_an_input_set_row_is_bounded_like_a_pv_load_row():
    # A one-channel set on the load (worstcase_input): the columns are named after its value column peak_*,
    # and the bounds are the engine's on the same set.
    src = {"name": "load", "type": "worstcase_input", "input": "dP_L", "output": "df", "set": "box", "level": 0.333,
           "zeta_l": 0.6, "zeta_u": 1.4, "t0": 0.5, "tau": 0.5, "set_horizon": 2.0}
    doc = _doc(LIMITS) | {"sources": [src]}
    doc["controllers"] = doc["controllers"][:1]
    rows, _ = _rows(doc)
    row = rows["Integral"]
    spec = parse_spec(doc)
    joint = input_worst_case_set(spec.sources[0])
    loop = lfc_limited_loop(limits=(Deadband("df_gov", 0.3), Saturation("dP_DG", -0.05, 0.06)), dt=0.1)
    cert = certify(loop, joint, "df", incumbent=falsify(loop, joint, "df", seed=0), time_limit=60.0, seed=0)
    assert (row["peak_lower"], row["peak_upper"]) == (cert.lower, cert.upper)
    assert row["peak_linear"] == worst_peak(lfc_loop(dt=0.1), joint, "df").value
    assert row["status"] == (CERTIFIED if cert.gap <= 0.01 else LOWER_ONLY)


@pytest.fixture(scope="module", params=["nadir", "rocof"])
def by_objective(request):
    doc = _doc(LIMITS) | {"sources": [SOURCE | {"objective": request.param}]}
    return request.param, doc, _rows(doc)[0]


def test_an_objective_row_is_named_after_the_registry_and_maximised(by_objective):
    # The bounds carry the registry's column (df_nadir, rocof_max) in the maximised sense; the linear worst case
    # beside them is the engine's with the registry's sign undone (the nadir is reported as a minimum).
    obj, doc, rows = by_objective
    col = {"nadir": "df_nadir", "rocof": "rocof_max"}[obj]
    joint = worst_case_set(parse_spec(doc).sources[0])
    for name, dobc in (("Integral", None), ("DOBC", lfc_dobc())):
        row = rows[name]
        assert {f"{col}_lower", f"{col}_upper", f"{col}_linear", f"{col}_bound_linear"} <= set(row)
        assert "df_max_lower" not in row and "bound_linear" not in row
        linear = worst_case(lfc_loop(dobc=dobc, dt=0.1), joint, obj, "df")
        sign = objective(obj).sign
        assert (row[f"{col}_linear"], row[f"{col}_bound_linear"]) == (sign * linear.value, sign * linear.bound)
        loop = lfc_limited_loop(limits=(Deadband("df_gov", 0.3), Saturation("dP_DG", -0.05, 0.06)), dobc=dobc, dt=0.1)
        fal = falsify(loop, joint, objective=obj, seed=0)
        assert row["falsify_simulations"] == fal.simulations and row[f"{col}_lower"] >= fal.value > 0


def test_an_objective_row_is_the_engines_certificate(by_objective):
    # The campaign passes its objective to certify (worstcase.milp): the same floats as a direct call.
    obj, doc, rows = by_objective
    col = {"nadir": "df_nadir", "rocof": "rocof_max"}[obj]
    joint = worst_case_set(parse_spec(doc).sources[0])
    loop = lfc_limited_loop(limits=(Deadband("df_gov", 0.3), Saturation("dP_DG", -0.05, 0.06)), dt=0.1)
    cert = certify(loop, joint, objective=obj, incumbent=falsify(loop, joint, objective=obj, seed=0),
                   time_limit=60.0, seed=0)
    row = rows["Integral"]
    assert (row[f"{col}_lower"], row[f"{col}_upper"], row["gap"]) == (cert.lower, cert.upper, cert.gap)
    assert row["status"] == (CERTIFIED if cert.gap <= 0.01 else LOWER_ONLY)
    assert row[f"{col}_lower"] <= row[f"{col}_upper"]
