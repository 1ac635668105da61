"""Synthetic campaign folders for the report tests (shared by two modules).

Not a pytest conftest: a plain helper module imported by
``test_report.py`` and ``test_report_browser.py``.  The folders follow the
campaign contract with small, made-up data, so the tests need nothing but
pandas and numpy and run in well under a second per folder.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["XSS", "TESTS", "STRESS_GRID", "write_paper_campaign", "write_user_campaign", "write_stress_campaign"]

#: A hostile name used as scenario and controller: must appear escaped.
XSS = "<script>alert(1)</script>"
#: The 16 robustness tests of Table 3.
TESTS = [f"test{i}" for i in range(1, 17)]

_SETS = ["step", "box", "ramp", "tv", "sum_budget"]
_T = np.linspace(0.0, 20.0, 401)


def _manifest(folder: Path, name: str, **extra) -> None:
    manifest = {
        "campaign": name,
        "description": f"synthetic {name} campaign & <b>friends</b>",
        "spec_hash": "0123abcd",
        "seed": 7,
        "started": "2025-01-01T10:00:00+00:00",
        "finished": "2025-01-01T10:02:30+00:00",
        "versions": {"numpy": "2.0", "python-control": "0.10.2"},
        "parameters": {"K_i": 0.2, "lambda": 0.01, "Q": {"order": 3}, "sets": ["box", "tv"],
                       "wc_t0": 1.0, "wc_horizon": 20.0, "wc_tau": 0.1, "pv_forecast": 0.165,
                       "load_forecast": 0.333, "pv_ramp": 0.0165, "tv_swings": 1.0, "budget_load_max": 2.0},
    } | extra
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2), encoding="utf-8")


def _response(peak: float, rate: float = 0.4, freq: float = 0.9) -> np.ndarray:
    """Damped oscillation starting at t = 1 s, a stand-in for Δf(t) [Hz]."""
    tau = np.clip(_T - 1.0, 0.0, None)
    return -peak * np.exp(-rate * tau) * np.sin(2 * np.pi * freq * tau) * (_T >= 1.0)


def _paper_comparison() -> pd.DataFrame:
    rows = []
    for lam, paper, gain, verdict, reason in ((5, -4.37, -3.88, "mismatch", "paper value not reproducible"),
                                              (0.2, -0.006, -0.0069, "match", "")):
        rows.append(("1", "filter_q4", f"lambda={lam}", "gain_at_0.1rad_s", paper, gain, "dB", verdict, reason))
    rows.append(("2", "A", "TLBO", "ISE", 0.183, 0.175, "", "match", ""))
    for name, value in (("MOEO", 0.127), ("NSGAII", 0.171), ("FSA", 0.161)):
        rows.append(("2", "A", name, "ISE", value, np.nan, "", "unavailable", "gains not published"))
    for i, test in enumerate(TESTS, start=1):
        paper = 0.033 + 0.0068 * (i - 1)
        repro = paper + (0.01 if i == 7 else 0.001)
        verdict = "mismatch" if i == 7 else "match"
        rows.append(("3", "robustness_tests", test, "df_max", paper, repro, "Hz", verdict,
                     "off by 0.01 Hz" if i == 7 else ""))
        rows.append(("3", "robustness_tests", test, "dP_pv", 0.016, 0.016, "p.u.", "match", ""))
        rows.append(("3", "robustness_tests", test, "dP_load", 0.033, 0.033, "p.u.", "match", ""))
    rows.append(("4", "B", "Integral", "df_max", 1.108, 1.111, "Hz", "match", ""))
    rows.append(("4", "B", "DOBC", "settling_time", 3.97, 8.1, "s", "mismatch", "ringing droop mode; ±5 % band"))
    rows.append(("hw", "hardware", "DOBC", "df_max", 0.4, 0.8, "Hz", "mismatch", "physical rig"))
    frame = pd.DataFrame(rows, columns=["table", "case", "row", "metric", "paper", "reproduced", "unit",
                                        "verdict", "reason"])
    frame["abs_err"] = (frame["reproduced"] - frame["paper"]).abs()
    frame["rel_err"] = frame["abs_err"] / frame["paper"].abs()
    frame["tolerance"] = "abs 0.003 (synthetic target)"
    cols = ["table", "case", "row", "metric", "paper", "reproduced", "unit", "abs_err", "rel_err",
            "tolerance", "verdict", "reason"]
    return frame[cols]


def _worstcase() -> pd.DataFrame:
    """Step peak s per test; set k of (step, box, ramp, tv, sum_budget) peaks at (1 + 2k)·s.

    The box and sum_budget peaks sit at t = 19.96 s (within one 0.1 s period of the 20 s horizon
    end), the others at 3.2 s; tv is gap-limited with a bound 1 % above its value.
    """
    rows = []
    for i, test in enumerate(TESTS, start=1):
        for controller, scale in (("DOBC", 1.0), ("Integral", 5.6)):
            step = scale * (0.033 + 0.0068 * (i - 1))
            for k, wset in enumerate(_SETS):
                peak = step * (1 + 2 * k)
                method = {"step": "simulation", "box": "closed_form", "sum_budget": "closed_form"}.get(wset, "lp")
                rows.append((test, controller, wset, peak, 19.96 if wset in ("box", "sum_budget") else 3.2,
                             np.nan if wset == "step" else peak * (1.01 if wset == "tv" else 1.0), method, 0.05,
                             40 if wset == "tv" else 1, "gap_limited" if wset == "tv" else "optimal",
                             2e-11 if wset == "box" else np.nan))
    wc = pd.DataFrame(rows, columns=["test", "controller", "set", "peak_hz", "t_peak_s", "bound_hz",
                                     "method", "solve_s", "n_solved", "status", "lp_rel_diff"])
    # The horizon caveat of the rows peaking in the last period: over the doubled 40 s horizon
    # the box grows by 0.2 % (within 1 %), the sum_budget set by 3 % (not within).
    at_end = wc["t_peak_s"] > 19.9
    growth = wc["set"].map({"box": 1.002, "sum_budget": 1.03})
    return wc.assign(peak_long_hz=np.where(at_end, wc["peak_hz"] * growth, np.nan),
                     long_horizon_s=np.where(at_end, 40.0, np.nan),
                     l1_bound_hz=np.where(wc["set"] == "box", wc["peak_hz"] * 1.012, np.nan))


def _trajectories(worstcase: pd.DataFrame) -> pd.DataFrame:
    """Bang-bang deviations on the 190 periods from 1 s to 20 s, amplitude growing with the test."""
    starts = np.round(np.arange(1.0, 20.0 - 1e-9, 0.1), 9)
    parts = []
    for rec in worstcase[worstcase["set"] != "step"].to_dict("records"):
        amp = 0.01 * int(rec["test"].removeprefix("test"))
        sign = np.sign(np.sin(2 * np.pi * 0.9 * starts + 0.1))
        for channel, a in (("dP_pv", -0.5 * amp), ("dP_L", amp)):
            parts.append(pd.DataFrame({"test": rec["test"], "controller": rec["controller"], "set": rec["set"],
                                       "channel": channel, "period_start_s": starts, "deviation_pu": a * sign}))
    return pd.concat(parts, ignore_index=True)


def _traces(folder: Path) -> None:
    tdir = folder / "traces"
    tdir.mkdir()
    for case, integral_peak in (("B", 1.1), ("C", 1.19), ("D", 1.1)):
        d = np.where(_T >= 1.0, 0.199, 0.0)
        pd.DataFrame({
            "t": _T,
            "Integral:df": _response(integral_peak, 0.2),
            "DOBC:df": _response(0.135),
            "DOBC:d_hat": d * (1 - np.exp(-5 * np.clip(_T - 1, 0, None))),
            "DOBC:d_actual": d,
        }).to_csv(tdir / f"table4_{case}.csv", index=False)
    vt = {f"{name}:Vt": 1 - np.exp(-k * _T) * np.cos(3 * _T) for name, k in (("TLBO", 2.0), ("DOBC", 4.0))}
    pd.DataFrame({"t": _T, **vt}).to_csv(tdir / "table2_A.csv", index=False)
    for controller in ("DOBC", "Integral"):
        for wset in ("box", "tv"):
            sign = np.sign(np.sin(2 * np.pi * 0.9 * _T)) * (_T >= 1.0)
            pd.DataFrame({"t": _T, "dP_pv": -0.066 * sign, "dP_L": 0.133 * sign,
                          "df": _response(1.37)}).to_csv(
                tdir / f"worstcase_test16_{controller}_{wset}.csv", index=False)
    pd.DataFrame({"t": _T, "Integral:df": _response(2.19), "DOBC:df": _response(0.8)}).to_csv(
        tdir / "lab.csv", index=False)


def _bode() -> pd.DataFrame:
    omega = np.logspace(-2, 2, 60)
    parts = []
    for lam in (0.2, 0.5, 5.0):
        resp = 1.0 / (1j * omega * lam + 1.0) ** 4
        parts.append(pd.DataFrame({"lambda": lam, "omega": omega, "gain_db": 20 * np.log10(np.abs(resp)),
                                   "phase_deg": np.degrees(np.unwrap(np.angle(resp)))}))
    return pd.concat(parts, ignore_index=True)


def _results(campaign: str, scenarios: list[str], controllers: list[str]) -> pd.DataFrame:
    rows = []
    for i, scenario in enumerate(scenarios):
        for j, controller in enumerate(controllers):
            df_max = 0.1 * (i + 1) * (j + 1)
            rows.append({"campaign": campaign, "case": "B", "scenario": scenario, "controller": controller,
                         "ISE": df_max ** 2, "IAE": df_max, "ITAE": np.nan, "df_max": df_max,
                         "stable": True, "H": 1.0 + 0.1 * i})
    return pd.DataFrame(rows)


def write_paper_campaign(folder: Path) -> Path:
    """Write a paper-reproduction campaign folder with every optional file.

    Parameters
    ----------
    folder : Path
        Empty folder to fill.

    Returns
    -------
    Path
        ``folder``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    _manifest(folder, "paper")
    _results("paper", [*TESTS, XSS], ["DOBC", "Integral"]).to_csv(folder / "results.csv", index=False)
    _paper_comparison().to_csv(folder / "paper_comparison.csv", index=False)
    _worstcase().to_csv(folder / "worstcase.csv", index=False)
    _trajectories(_worstcase()).to_csv(folder / "worstcase_trajectories.csv", index=False)
    _bode().to_csv(folder / "qfilter_bode.csv", index=False)
    pd.DataFrame({"benchmark": ["step_batch"], "case": ["B"], "ours_s": [0.01], "baseline_s": [0.7],
                  "ratio": [70.0], "note": ["vs. control.forced_response"]}).to_csv(
        folder / "benchmarks.csv", index=False)
    _traces(folder)
    return folder


def write_user_campaign(folder: Path) -> Path:
    """Write a user (stress) campaign: no paper comparison, margins, traces.

    Parameters
    ----------
    folder : Path
        Empty folder to fill.

    Returns
    -------
    Path
        ``folder``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    _manifest(folder, "stress")
    scenarios = ["mild", "gust a", XSS, "severe"]
    results = _results("stress", scenarios, ["DOBC", XSS])
    results.loc[results["scenario"] == "severe", "stable"] = False
    results.to_csv(folder / "results.csv", index=False)
    rows = [{"controller": c, "H": h, "D": d, "margin": m * h * (1 + d)}
            for c, m in (("DOBC", 2.0), ("Integral", 0.5)) for h in (1.0, 2.0, 3.0) for d in (0.0, 0.01)]
    pd.DataFrame(rows).to_csv(folder / "margins.csv", index=False)
    tdir = folder / "traces"
    tdir.mkdir()
    # Trace files are named by the sanitised scenario name (reports.safe_name).
    pd.DataFrame({"t": _T, "DOBC:df": _response(0.4), f"{XSS}:df": _response(0.8)}).to_csv(
        tdir / "_script_alert_1___script_.csv", index=False)
    pd.DataFrame({"t": _T, "DOBC:df": _response(0.3)}).to_csv(tdir / "gust_a.csv", index=False)
    return folder


#: Grid of the synthetic stress campaign: H [s] × D [p.u./Hz] × delay [s] × budget.
STRESS_GRID = {"plant.H": [0.5, 2.0], "plant.D": [0.0067, 0.0134], "loop.delay": [0.0, 0.05],
               "sources.worst.budget": ["test1", "test16"]}


def write_stress_campaign(folder: Path) -> Path:
    """Write a stress campaign folder as ``wc-campaign run`` writes it (manifest, results.csv).

    Rows: 16 grid points × 2 controllers = 32.  H = 0.5 s is unstable for both loops
    (spectral radius 1.0003), delay 0.05 s also for DOBC (1.0026); stable rows have
    df_max = base · (1 + 10·delay) · (4 if test16 else 1), base 0.07 Hz (DOBC) / 0.5 Hz
    (Integral), and margin = 0.5 / df_max.

    Parameters
    ----------
    folder : Path
        Empty folder to fill.

    Returns
    -------
    Path
        ``folder``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    params = {f"grid.{k}": v for k, v in STRESS_GRID.items()}
    params |= {"sources.worst.type": "worstcase", "sources.worst.set": "budget", "sources.worst.budget": "test16",
               "sources.worst.tau": 0.1, "sources.worst.t0": 1.0, "sources.worst.set_horizon": 20.0,
               "sources.worst.forecast_pv": 0.165, "sources.worst.forecast_load": 0.333,
               "sources.worst.scale": 1.0, "stress.limit": 0.5}
    _manifest(folder, "stress")
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    manifest["parameters"] = params
    manifest["spec"] = {"stress": {"limit": 0.5}}
    manifest["description"] = f"synthetic stress grid {XSS}"
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2), encoding="utf-8")
    rows, n = [], 0
    for h in STRESS_GRID["plant.H"]:
        for d in STRESS_GRID["plant.D"]:
            for delay in STRESS_GRID["loop.delay"]:
                for budget in STRESS_GRID["sources.worst.budget"]:
                    n += 1
                    for controller, base in (("Integral", 0.5), ("DOBC", 0.07)):
                        unstable = h == 0.5 or (controller == "DOBC" and delay == 0.05)
                        radius = 1.0003 if h == 0.5 else (1.0026 if unstable else 0.9995)
                        peak = np.nan if unstable else base * (1 + 10 * delay) * (4 if budget == "test16" else 1)
                        rows.append({"campaign": "stress", "case": "worst", "scenario": f"s{n:02d}",
                                     "controller": controller, "source": "worstcase", "set": "box",
                                     "delay": delay, "plant.H": h, "plant.D": d, "loop.delay": delay,
                                     "sources.worst.budget": budget, "budget": budget, "stable": not unstable,
                                     "spectral_radius": radius, "df_max": peak, "bound": peak,
                                     "method": "" if unstable else "closed_form",
                                     "status": "unstable" if unstable else "optimal", "margin": 0.5 / peak})
    pd.DataFrame(rows).to_csv(folder / "results.csv", index=False)
    return folder


#: Search box of the synthetic tune campaign: path -> [lower, upper].
TUNE_BOX = {"controllers.Integral.K_i": [0.02, 0.5], "controllers.DOBC.q_lambda": [0.003, 0.05]}


def _tune_worst(k_i: float, lam: float) -> float:
    """Synthetic certified worst |Δf| [Hz]: increasing in both parameters, least at the lower corner."""
    return 0.3 + k_i + 10.0 * lam


def write_tune_campaign(folder: Path) -> Path:
    """Write a tune campaign folder (tune.csv, tune.json, tune_comparison.csv, results.csv).

    The worst case is :func:`_tune_worst`: the optimum is the box's lower corner (0.02, 0.003),
    0.35 Hz, evaluated first by the search (so its landscape cell comes from a search row);
    the polish step evaluates it again 1e-9 away. The reference (0.2, 0.01) has 0.6 Hz, over
    the 0.5 Hz limit; outside the tuned set the optimum has 0.52 Hz on test16's sum_budget set.
    """
    folder.mkdir(parents=True, exist_ok=True)
    (k_lo, k_hi), (l_lo, l_hi) = TUNE_BOX.values()
    spec = {"tune": {"parameters": TUNE_BOX, "limit": 0.5, "objective": "peak"}}
    _manifest(folder, "tune", kind="tune", spec=spec, units={"df_max": "Hz", "bound": "Hz"}, description=XSS,
              parameters={"sources.box16.set": "box", "sources.box16.budget": "test16"})
    points = [("search", 0.2, 0.01), ("search", k_lo, l_lo), ("search", k_lo, l_lo + 1e-9)]
    points += [("landscape", k, lam) for k in np.linspace(k_lo, k_hi, 4) for lam in np.linspace(l_lo, l_hi, 4)
               if not (k == k_lo and lam == l_lo)]
    rows = []
    for n, (origin, k, lam) in enumerate(points):
        worst = _tune_worst(k, lam)
        rows.append({"eval": n, "origin": origin, "point": f"pt-{n:04d}", "controllers.Integral.K_i": k,
                     "controllers.DOBC.q_lambda": lam, "objective": "peak", "worst": worst, "bound": worst,
                     "margin": 0.5 - worst, "feasible": True, "stable": True, "spectral_radius": 0.9995,
                     "fitness": worst, "best": n == 1, "where": "source=box16"})
    pd.DataFrame(rows).to_csv(folder / "tune.csv", index=False)
    record = {"controllers.Integral.K_i": k_lo, "controllers.DOBC.q_lambda": l_lo, "worst": _tune_worst(k_lo, l_lo),
              "bound": _tune_worst(k_lo, l_lo), "stable": True, "feasible": True, "where": "source=box16"}
    reference = {"controllers.Integral.K_i": 0.2, "controllers.DOBC.q_lambda": 0.01, "worst": 0.6, "bound": 0.6,
                 "stable": True, "feasible": True, "point": "pt-0000"}
    summary = {"objective": "peak", "limit": 0.5, "parameters": list(TUNE_BOX), "evaluations": len(points),
               "search": {"nit": 15, "nfev": 3, "success": False,
                          "message": "Maximum number of iterations has been exceeded."},
               "best": {"point": "pt-0001", **record}, "reference": reference}
    (folder / "tune.json").write_text(json.dumps(summary), encoding="utf-8")
    pd.DataFrame([{"quantity": "Table 3 box set", "case": "test16", "unit": "Hz", "reference": 0.6, "best": 0.35},
                  {"quantity": "Table 3 sum_budget set", "case": "test16", "unit": "Hz", "reference": 0.9,
                   "best": 0.52}]).to_csv(folder / "tune_comparison.csv", index=False)
    results = _results("tune", ["best", "reference"], ["DOBC"]).assign(case="box16")
    results.to_csv(folder / "results.csv", index=False)
    return folder


def write_avr_campaign(folder: Path) -> Path:
    """Write a sweep over the AVR's reference sets: worst |V_t − V_ref| [p.u.] per set (no grid).

    The PID's worst row is the box set (0.1006 p.u.), DOBC's too (0.1116 p.u.): the units are
    the plant record's, recorded in the manifest (p.u., never the LFC's Hz).
    """
    folder.mkdir(parents=True, exist_ok=True)
    _manifest(folder, "avr_reference", kind="sweep", description=XSS,
              units={"peak": "p.u.", "bound": "p.u.", "ISE": "p.u.²·s", "spectral_radius": "-"},
              signal_units={"Vt": "p.u.", "dVt": "p.u.", "V_ref": "p.u.", "output": "Vt"})
    rows = []
    for case, wset, peaks in (("ref_box", "box", (0.1006, 0.1116)), ("ref_ramp", "ramp", (0.0927, 0.0604))):
        for controller, peak in zip(("PID", "DOBC"), peaks, strict=True):
            rows.append({"campaign": "avr_reference", "case": case, "scenario": f"{case[:4]}0123abcd",
                         "controller": controller, "source": "worstcase_input", "set": wset, "stable": True,
                         "spectral_radius": 0.9987, "output": "dVt", "peak": peak, "bound": peak, "ISE": np.nan})
    rows += [{"campaign": "avr_reference", "case": "table2_step", "scenario": "225bd09d2896", "controller": c,
              "source": "steps", "set": "step", "stable": True, "spectral_radius": 0.9987, "output": "",
              "peak": np.nan, "bound": np.nan, "ISE": ise} for c, ise in (("PID", 1.175), ("DOBC", 1.032))]
    pd.DataFrame(rows).to_csv(folder / "results.csv", index=False)
    return folder
