"""The ``wc-campaign`` command line: list, show, validate, run, report, and its options."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

import pandas as pd
import pytest

from campaigns import cli
from campaigns.registry import shipped_campaigns
from campaigns.spec import parse_spec, resolve_spec, spec_to_dict
from _specs import PAPER_CONTROLLERS, STEP_SOURCE

SWEEP = ("""\
[campaign]
name = "cli_sweep"
kind = "sweep"
description = "two steps and a noisy load on two inertias"
seed = 11

[plant]
preset = "APPENDIX_A_LFC"

[loop]
horizon = 10.0

""" + PAPER_CONTROLLERS + """
""" + STEP_SOURCE + """
[[sources]]
name = "noise"
type = "noise"
power = 1e-6
dP_L = 0.05

[grid]
plant.H = [1.0, 2.0]

[metrics]
names = ["df_max", "ISE", "settling_time"]

[output]
chunk_size = 2
traces = true
""")


@pytest.fixture()
def sweep_file(tmp_path) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP, encoding="utf-8")
    return path


def test_list_names_every_shipped_campaign(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in out]
    assert names == sorted(shipped_campaigns()) == ["avr_reference", "ieee39", "kundur_two_area", "lab", "paper",
                                                    "pv_diesel_battery", "stress", "sweep", "table1", "table2",
                                                    "table3", "table3_limits", "table4", "tune", "tune_tv"]
    stress = next(line for line in out if line.startswith("stress"))
    assert "16 Table 3 budgets" in stress


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_show_prints_the_resolved_spec(capsys, fmt):
    assert cli.main(["show", "stress", "--format", fmt, "--seed", "5"]) == 0
    text = capsys.readouterr().out
    doc = tomllib.loads(text) if fmt == "toml" else json.loads(text)
    assert doc["campaign"]["seed"] == 5
    assert doc["loop"] == {"dt": 0.001, "delay": 0.0, "horizon": 30.0, "settling_band": 0.05}
    assert doc["sources"][0]["forecast_pv"] == 0.165 and doc["sources"][0]["scale"] == 1.0
    assert parse_spec(doc) == resolve_spec("stress").with_seed(5)


def test_show_paper_lists_every_setting(capsys):
    assert cli.main(["show", "table4"]) == 0
    doc = tomllib.loads(capsys.readouterr().out)
    assert doc["settings"]["K_i"] == 0.2 and doc["settings"]["q_lambda"] == 0.01
    assert doc["settings"]["lfc"]["D"] == 0.0067
    assert doc == spec_to_dict(resolve_spec("table4"))


def test_validate_counts_the_stress_grid(capsys):
    assert cli.main(["validate", "stress"]) == 0
    assert capsys.readouterr().out.strip() == (
        "stress: ok: kind=stress, 288 scenarios x 2 controllers = 576 rows in 36 chunks")


def test_run_writes_results_traces_and_manifest(tmp_path, sweep_file, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", str(sweep_file), "--out", str(out), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("cli_sweep: 8 rows (4 chunks computed) in ")
    assert f" s -> {out}\ncli_sweep: report -> {out / 'report.html'}\n" in captured.out
    assert (out / "report.html").is_file()  # every run ends in its report (issue #5)
    assert "8/8 rows" in captured.err  # the progress bar is on stderr
    res = pd.read_csv(out / "results.csv", dtype={"scenario": str})
    assert len(res) == 8 and res["seq"].tolist() == list(range(8))
    assert list(res.columns[:4]) == ["campaign", "case", "scenario", "controller"]
    assert set(res["controller"]) == {"Integral", "DOBC"} and res["stable"].all()
    assert {"df_max", "ISE", "settling_time"} <= set(res.columns) and "ITAE" not in res.columns
    # DOBC rejects the disturbance: its peak is several times smaller than the Integral one.
    step = res[res.case == "step"].set_index(["plant.H", "controller"])["df_max"]
    assert step[(1.0, "DOBC")] < step[(1.0, "Integral")] / 5
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["seed"] == 11 and manifest["campaign"] == "cli_sweep"
    assert manifest["spec"]["grid"] == {"plant.H": [1.0, 2.0]}
    assert manifest["started"] <= manifest["finished"] and manifest["versions"]["numpy"]
    # results_long.csv: one row per finite numeric cell of results.csv (seq is bookkeeping), each
    # recorded with its checksum like every output, and the columns' units in the manifest.
    long = pd.read_csv(out / "results_long.csv", dtype={"scenario": str})
    numeric = res.drop(columns=["seq"]).select_dtypes(include=["number", "bool"])
    assert len(long) == int(numeric.notna().sum().sum())
    assert list(long.columns) == ["campaign", "case", "scenario", "controller", "metric", "value", "unit"]
    first = res.iloc[0]
    got = long[(long.scenario == first["scenario"]) & (long.controller == first["controller"])].set_index("metric")
    assert got.loc["df_max", "value"] == pytest.approx(first["df_max"], rel=1e-9) and got.loc["df_max", "unit"] == "Hz"
    entry = manifest["files"]["results_long.csv"]
    assert entry["sha256"] == hashlib.sha256((out / "results_long.csv").read_bytes()).hexdigest()
    assert entry["rows"] == len(long)
    assert manifest["units"]["df_max"] == "Hz" and manifest["units"]["ISE"] == "Hz²·s"
    assert manifest["units"]["settling_time"] == "s" and "controller" not in manifest["units"]
    # One trace file per scenario with a column per controller.
    for sid in res["scenario"].unique():
        trace = pd.read_csv(out / "traces" / f"{sid}.csv")
        assert list(trace.columns) == ["t", "Integral:df", "DOBC:df"]


def test_rerun_resume_and_refusals_keep_chunks(tmp_path, sweep_file, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", str(sweep_file), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    before = (out / "results.csv").read_bytes()
    chunks = sorted(p.name for p in (out / "chunks").glob("*.csv"))
    capsys.readouterr()
    # --resume on a finished folder computes nothing and rewrites the same bytes.
    assert cli.main(["run", str(sweep_file), "--out", str(out), "--workers", "1", "--quiet", "--resume"]) == 0
    assert "0 chunks computed, 4 chunks resumed" in capsys.readouterr().out
    assert (out / "results.csv").read_bytes() == before
    # A plain rerun of a complete run recomputes it (same spec, same rows).
    assert cli.main(["run", str(sweep_file), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert "(4 chunks computed)" in capsys.readouterr().out
    assert (out / "results.csv").read_bytes() == before
    # Another spec is refused, with or without --resume, and nothing is touched.
    other = sweep_file.with_name("other.toml")
    other.write_text(SWEEP.replace("seed = 11", "seed = 12"))
    assert cli.main(["run", str(other), "--out", str(out), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"wc-campaign: error: {out}: chunks=4: the folder holds results of another spec; pass --force to discard "
        "them, or another --out")
    assert cli.main(["run", str(other), "--out", str(out), "--resume", "--quiet"]) == 2
    assert "the folder holds another spec's results" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "chunks").glob("*.csv")) == chunks
    assert (out / "results.csv").read_bytes() == before
    # An unfinished run of this spec needs --resume (or --force): hours of chunks are never dropped.
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps(manifest | {"status": "interrupted"}))
    assert cli.main(["run", str(sweep_file), "--out", str(out), "--quiet"]) == 2
    assert "holds an unfinished run of this spec; pass --resume" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "chunks").glob("*.csv")) == chunks


def test_seed_changes_noise_rows_only(tmp_path, sweep_file):
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli.main(["run", str(sweep_file), "--out", str(a), "--workers", "1", "--quiet"]) == 0
    assert cli.main(["run", str(sweep_file), "--out", str(b), "--workers", "1", "--quiet", "--seed", "12"]) == 0
    ra, rb = pd.read_csv(a / "results.csv"), pd.read_csv(b / "results.csv")
    assert json.loads((b / "manifest.json").read_text())["seed"] == 12
    step = ra.case == "step"
    pd.testing.assert_frame_equal(ra[step].drop(columns="campaign"), rb[step].drop(columns="campaign"))
    assert (ra.loc[~step, "ISE"].to_numpy() != rb.loc[~step, "ISE"].to_numpy()).all()


def test_conflicting_options(tmp_path, sweep_file, capsys):
    assert cli.main(["run", str(sweep_file), "--resume", "--force"]) == 2
    assert capsys.readouterr().err.startswith("wc-campaign: error: --resume and --force")
    assert cli.main(["run", str(sweep_file), "--dask", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler and --dask: choose one" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", str(sweep_file), "--workers", "0"])
    assert exc.value.code == 2


def test_run_paper_table1_and_report(tmp_path, capsys):
    out = tmp_path / "t1"
    assert cli.main(["run", "table1", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    res = pd.read_csv(out / "results.csv")
    assert len(res) == 11 and set(res["campaign"]) == {"table1"}
    comp = pd.read_csv(out / "paper_comparison.csv")
    assert set(comp["verdict"]) <= {"match", "mismatch"} and len(comp) == 33
    assert (out / "qfilter_bode.csv").is_file()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "paper" and manifest["parameters"]["q_lambda"] == 0.01
    capsys.readouterr()
    assert cli.main(["report", str(out)]) == 0
    report = Path(capsys.readouterr().out.strip())
    assert report == out / "report.html" and report.stat().st_size > 1000


@pytest.mark.parametrize(("source", "new"), [
    ('type = "worstcase"\nbudget = "test16"', "box"),
    ('type = "worstcase_input"\ninput = "V_ref"\noutput = "dVt"', "sum_budget"),
])
def test_an_old_set_name_is_refused_with_the_new_one(tmp_path, capsys, source, new):
    # One vocabulary for sets (issue 22): set = "budget" meant the box for PV/load sources and the
    # sum budget for an input's; both are refused, the hint naming the set that was meant.
    plant = "APPENDIX_A_LFC" if "worstcase\"" in source else "APPENDIX_A_AVR"
    controller = ('name = "I"\ntype = "integral"\nK_i = 0.2' if plant == "APPENDIX_A_LFC"
                  else 'name = "PID"\ntype = "pid"\nK_p = 0.5\nK_i = 0.4\nK_d = 0.18')
    spec = tmp_path / "old.toml"
    spec.write_text(f'[campaign]\nname = "old"\nkind = "sweep"\n\n[plant]\npreset = "{plant}"\n\n[[controllers]]\n{controller}\n\n'
                    f'[[sources]]\nname = "w"\n{source}\nset = "budget"\n', encoding="utf-8")
    assert cli.main(["validate", str(spec)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "set='budget'" in err[0] and f"use set = '{new}'" in err[0], err


def test_report_of_a_missing_folder_is_one_line(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wc-campaign: error: ")


def test_report_command_reproduces_the_runs_html(tmp_path, sweep_file, capsys):
    # Issue #5: `wc-campaign report DIR` on a finished folder gives the same bytes as the run.
    out = tmp_path / "out"
    assert cli.main(["run", str(sweep_file), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    first = (out / "report.html").read_bytes()
    (out / "report.html").unlink()
    assert cli.main(["report", str(out)]) == 0
    assert (out / "report.html").read_bytes() == first
