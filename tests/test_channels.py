"""Channels sources (campaigns.spec.channels, kinds.channel_results, kinds.replay): named channels and outputs.

Independent values: the paper's set rebuilt as it was built before channels existed (the
BudgetSet calls of the old ``worst_case_set``); the worst peak over a deviation box as the
closed form a·Σ|pulse response| at the peak sample; the replay of a linear model by
python-control's own ``forced_response`` (a second simulator).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import control as ct
import numpy as np
import pandas as pd
import pytest

from andes_examples import ANDES_EXAMPLES, ANDES_MISSING
from campaigns import cli
from campaigns.kinds.scenarios import worst_case_set
from campaigns.spec.sources import WorstCaseSource
from campaigns.spec import SpecError, load_spec, spec_to_dict, to_toml
from worstcase import BudgetSet, JointSet, PeriodGrid

ROOT = Path(__file__).resolve().parents[1]

MODEL = '''
import control as ct
import numpy as np


def grid(damping=0.3):
    A = np.array([[0.0, 1.0], [-4.0, -4.0 * damping]])
    B = np.array([[0.0, 0.0, 0.0], [-1.0, -0.5, -0.8]])
    C = np.array([[0.0, 1.0], [1.0, 0.0]])
    return ct.ss(A, B, C, np.zeros((2, 3)), inputs=["dP_a", "dP_b", "dP_c"], outputs=["df_1", "dP_line"])


grid.units = {"df_1": "Hz", "dP_line": "p.u.", "dP_a": "p.u."}


def replay(t, trajectories, damping=0.3):
    sys_ = ct.c2d(grid(damping), t[1] - t[0])
    u = np.vstack([trajectories.get(n, np.zeros_like(t)) for n in ("dP_a", "dP_b", "dP_c")])
    y = ct.forced_response(sys_, t, u).outputs
    return {"df_1": y[0], "dP_line": y[1]}


def replay_fails(t, trajectories, damping=0.3):
    raise RuntimeError("TDS stopped at t=3.2 s")


def replay_collapses(t, trajectories, damping=0.3):
    if damping < 0.25:
        raise RuntimeError("TDS stopped at t=3.2 s:\\nvoltage collapse")
    return replay(t, trajectories, damping)


def replay_diverges(t, trajectories, damping=0.3):
    y = replay(t, trajectories, damping)
    if damping < 0.25:
        y["df_1"] = np.where(t >= 3.0, np.inf, y["df_1"])
    return y


def replay_bad_argument(t, trajectories, damping=0.3):
    raise ValueError("unknown channel 'dP_a'")


def replay_no_parameters(t, trajectories):
    return replay(t, trajectories)


def replay_short(t, trajectories, damping=0.3):
    return {"df_1": np.zeros(t.size - 1), "dP_line": np.zeros(t.size)}


def replay_missing(t, trajectories, damping=0.3):
    return {"dP_line": np.zeros(t.size)}
'''

SPEC = '''
[campaign]
name = "grid3"
kind = "sweep"

[plant]
model = "grid3:grid"

[loop]
dt = 0.01
horizon = 6.0

[[sources]]
name = "loads"
type = "channels"
outputs = {outputs}
tau = 0.5
t0 = 1.0
set_horizon = 5.0
{replay}

[sources.channels.dP_a]
set = "box"
lower = -0.05
upper = 0.05

[sources.channels.dP_b]
set = "{b_set}"
forecast = 0.3
zeta_l = 0.8
zeta_u = 1.2
{extra}
'''


_NO_BUDGET = object()
"""``extra`` value that makes dP_b a box (ratio form) instead of box + budget."""


def _spec(folder: Path, outputs='["df_1"]', replay="", extra="", b_set="sum_budget") -> Path:
    (folder / "grid3.py").write_text(MODEL, encoding="utf-8")
    path = folder / "spec.toml"
    b_set, extra = ("box", "") if extra is _NO_BUDGET else (b_set, extra)
    path.write_text(SPEC.format(outputs=outputs, replay=replay, extra=extra, b_set=b_set), encoding="utf-8")
    return path


def _old_paper_set(src: WorstCaseSource, k: float) -> JointSet:
    """The paper's set exactly as campaigns.kinds.scenarios built it before channels sources."""
    grid = PeriodGrid(t0=src.t0, horizon=src.set_horizon, tau=src.tau)
    z = src.zetas(k)
    out = []
    for ch, name, f in (("pv", "dP_pv", src.forecast_pv), ("load", "dP_L", src.forecast_load)):
        lo, hi = z[f"zeta_l_{ch}"], z[f"zeta_u_{ch}"]
        if src.set == "box":
            out.append(BudgetSet(name, grid, forecast=f, p_min=lo * f, p_max=hi * f))
            continue
        if src.set == "sum_budget":
            top = 1.0 + k * (src.load_max - 1.0) if ch == "load" else hi
            out.append(BudgetSet.paper(name, grid, forecast=f, zeta_l=lo, zeta_u=hi,
                                       p_min=(lo if ch == "load" else 1.0 - k) * f, p_max=top * f))
            continue
        ramp, tv = getattr(src, f"ramp_{ch}"), getattr(src, f"tv_{ch}")
        out.append(BudgetSet.paper(name, grid, forecast=f, zeta_l=lo, zeta_u=hi,
                                   ramp=None if ramp is None else k * ramp,
                                   total_variation=None if tv is None else k * tv))
    return JointSet(tuple(out))


@pytest.mark.parametrize("kw", [
    {"set": "box", "budget": "test16"},
    {"set": "sum_budget", "budget": "test3"},
    {"set": "ramp", "budget": "test16", "ramp_pv": 0.0165},
    {"set": "tv", "budget": "test16", "tv_pv": 0.05, "tv_load": 0.1},
    {"set": "sum_budget", "budget": "test7", "scale": 0.37},
])
def test_the_paper_set_is_a_channels_instance_equal_to_the_old_construction(kw):
    # Equal BudgetSets (every bound, per period) give the same LPs and closed forms, so the
    # paper's worst cases are unchanged bit for bit.
    src = WorstCaseSource(**kw)
    new, old = worst_case_set(src), _old_paper_set(src, src.scale)
    assert new.names == ("dP_pv", "dP_L") and new.A is None
    assert new.channels == old.channels


def _run(folder: Path, **kw) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / "out"
    assert cli.main(["run", str(_spec(folder, **kw)), "--out", str(out), "--quiet"]) == 0
    return out


def _box_closed_form(output: int, a_a: float = 0.05) -> float:
    """Worst |y| over the boxes dP_a ∈ ±a_a and dP_b − 0.3 ∈ ±0.06, from simulated period pulses."""
    g = ct.c2d(ct.ss(np.array([[0.0, 1.0], [-4.0, -1.2]]), np.array([[0.0, 0.0], [-1.0, -0.5]]),
                     np.array([[0.0, 1.0], [1.0, 0.0]]), np.zeros((2, 2))), 0.01)
    t = np.arange(0, 6.0 + 1e-9, 0.01)
    total = np.zeros(t.size)
    for c, a in ((0, a_a), (1, 0.3 * 0.2)):
        for p in range(8):  # 8 periods of 0.5 s from t0 = 1 s; the last one holds to the horizon
            u = np.zeros((2, t.size))
            u[c, (t >= 1.0 + 0.5 * p - 1e-9) & ((t < 1.5 + 0.5 * p - 1e-9) | (p == 7))] = 1.0
            total += a * np.abs(ct.forced_response(g, t, u).outputs[output])
    return float(total[t > 1.0].max())


@pytest.mark.parametrize("output, index, unit", [("df_1", 0, "Hz"), ("dP_line", 1, "p.u.")])
def test_a_box_worst_case_over_named_channels_is_the_closed_form(tmp_path, output, index, unit):
    out = _run(tmp_path, outputs=f'["{output}"]', extra=_NO_BUDGET)
    rows = pd.read_csv(out / "worst_outputs.csv")
    assert list(rows.output) == [output] and list(rows.unit) == [unit]
    # Σ_c a_c·Σ_p |pulse response of c, p at t*| over symmetric boxes; 1e-9: two simulators' round-off.
    expected = _box_closed_form(index)
    assert rows.value[0] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert rows.bound[0] >= rows.value[0] * (1 - 1e-12)
    results = pd.read_csv(out / "results.csv")
    assert results.output[0] == output and results.unit[0] == unit
    assert results.worst[0] == pytest.approx(expected, rel=1e-9) and results.worst_bound[0] >= results.worst[0]
    channels = pd.read_csv(out / "worst_channels.csv")
    assert sorted(set(channels.channel)) == ["dP_a", "dP_b"]
    assert dict(zip(channels.channel, channels.unit)) == {"dP_a": "p.u.", "dP_b": "unit not given"}
    assert len(channels) == 2 * 8 and channels.deviation.abs().max() == pytest.approx(0.06, rel=1e-12)


def test_a_coupling_limits_the_summed_deviation_at_every_period(tmp_path):
    extra = '[[sources.couplings]]\ntype = "sum"\nchannels = ["dP_a", "dP_b"]\nlower = -0.02\nupper = 0.02\n'
    out = _run(tmp_path / "coupled", extra=extra)
    total = pd.read_csv(out / "worst_channels.csv").groupby("period").deviation.sum()
    assert total.abs().max() <= 0.02 * (1 + 1e-7)  # LP feasibility tolerance
    coupled = pd.read_csv(out / "worst_outputs.csv").value[0]
    uncoupled = pd.read_csv(_run(tmp_path / "free") / "worst_outputs.csv").value[0]
    # The per-period sum 0.05 + 0.06 = 0.11 of the uncoupled corner exceeds 0.02: the coupling binds.
    assert coupled < 0.9 * uncoupled


def test_the_replay_is_stored_beside_the_linear_prediction(tmp_path):
    out = _run(tmp_path, outputs='["df_1"]', replay='replay = "grid3:replay"')
    r = pd.read_csv(out / "replay.csv")
    assert set(r.output) == {"df_1"} and set(r.unit) == {"Hz"}
    assert r.t.iloc[-1] == pytest.approx(6.0)
    # forced_response of the same ZOH model: equal to round-off (1e-9 of the peak).
    assert np.max(np.abs(r.replay - r.linear)) <= 1e-9 * np.max(np.abs(r.linear))
    assert np.max(np.abs(r.linear)) == pytest.approx(pd.read_csv(out / "worst_outputs.csv").value[0], rel=1e-9)


BAD = [
    ({"outputs": '["df_9"]'}, "sources.loads.outputs='df_9': is not an output of the model loop; did you mean 'df_1'?"),
    ({"extra": '[sources.channels.dP_z]\nset = "box"\nlower = -1.0\nupper = 1.0\n'},
     "sources.loads.channels.dP_z="),
    ({"extra": "[sources.channels.dP_c]\nlower = -1.0\nupper = 1.0\n"},
     "sources.loads.channels.dP_c.set=None: the channel has no set"),
    ({"extra": '[[sources.couplings]]\ntype = "sum"\nchannels = ["dP_a", "dP_q"]\nupper = 0.1\n'},
     "sources.loads.couplings[0].channels='dP_q': is not a channel of this source"),
    ({"replay": 'replay = "grid3:nope"'}, "sources.loads.replay='grid3:nope': module 'grid3' has no function 'nope'"),
    ({"outputs": '["df_1", "dP_line"]'}, "df_1 [Hz], dP_line [p.u.]: give each unit its own source"),
]


@pytest.mark.parametrize("kw, message", BAD)
def test_bad_channels_input_is_one_line_and_exit_2(tmp_path, capsys, kw, message):
    assert cli.main(["validate", str(_spec(tmp_path, **kw))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


@pytest.mark.parametrize("fn, message", [
    ("replay_bad_argument", "replaying with grid3:replay_bad_argument raised ValueError: unknown channel 'dP_a'"),
    ("replay_short", "grid3:replay_short returned 'df_1' of shape (600,), not (601,)"),
    ("replay_missing", "grid3:replay_missing returned no output 'df_1'"),
])
def test_a_replay_given_bad_input_is_one_line_naming_the_function(tmp_path, capsys, fn, message):
    path = _spec(tmp_path, replay=f'replay = "grid3:{fn}"')
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and f"replay='grid3:{fn}'" in err, err


def test_a_replay_that_does_not_take_the_plant_parameters_is_one_line(tmp_path, capsys):
    path = _spec(tmp_path, replay='replay = "grid3:replay_no_parameters"',
                 extra="[plant.parameters]\ndamping = 0.3\n")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "grid3:replay_no_parameters does not take (t, trajectories, **[plant.parameters])" in err
    assert "damping" in err, err


_ONE_POINT_FAILS = "[plant.parameters]\ndamping = 0.3\n\n[grid]\n\"plant.parameters.damping\" = [0.2, 0.3]\n"
"""Two grid points; the replay functions below fail only at damping = 0.2."""


@pytest.mark.parametrize("fn, status", [
    ("replay_collapses", "failed: RuntimeError: TDS stopped at t=3.2 s: voltage collapse"),
    ("replay_fails", "failed: RuntimeError: TDS stopped at t=3.2 s"),
    ("replay_diverges", "failed: non-finite values of 'df_1' from t=3 s"),
])
def test_a_replay_that_fails_at_one_grid_point_is_a_row_and_the_run_finishes(tmp_path, capsys, fn, status):
    out = _run(tmp_path, replay=f'replay = "grid3:{fn}"', extra=_ONE_POINT_FAILS)
    results = pd.read_csv(out / "results.csv").sort_values("plant.parameters.damping")
    assert list(results.replay_status) == [status, "ok" if fn != "replay_fails" else status]
    r = pd.read_csv(out / "replay.csv")
    worst = pd.read_csv(out / "worst_outputs.csv").set_index("item").value
    for item, g in r.groupby("item"):
        # The linear prediction is kept whatever the replay did: its peak is the worst case (1e-9: round-off).
        assert np.max(np.abs(g.linear)) == pytest.approx(worst[item], rel=1e-9)
    failed = r[r.item == results.item.iloc[0]]
    assert set(failed.replay_status) == {status}
    if fn == "replay_diverges":  # the samples before the divergence are kept, the rest are NaN
        assert failed.replay[failed.t < 3.0].notna().all() and failed.replay[failed.t >= 3.0].isna().all()
    else:
        assert failed.replay.isna().all()
    capsys.readouterr()
    assert cli.main(["show-results", str(out), "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)  # strict JSON: a failed sample is null, not NaN
    case = next(c for c in doc["worst_cases"] if c["item"] == results.item.iloc[0])
    assert case["replay"]["df_1"]["status"] == status and case["replay_status"] == status
    assert case["replay"]["df_1"]["replay"][-1] is None
    html = (out / "report.html").read_text(encoding="utf-8")
    n_failed = 1 if fn != "replay_fails" else 2
    assert f"{n_failed} of 2 replayed outputs failed" in html and "and its replay, which failed: " in html
    assert ("non-finite values of" if fn == "replay_diverges" else "TDS stopped at t=3.2 s") in html


def test_the_andes_examples_are_listed():
    assert set(ANDES_EXAMPLES) == {"kundur_two_area", "ieee39"}


@pytest.mark.parametrize("name", ["kundur_two_area", "ieee39"])
def test_without_andes_an_andes_example_exits_2_with_the_install_hint(tmp_path, name):
    # A package named andes that fails to import stands for a machine without ANDES.
    (tmp_path / "andes").mkdir()
    (tmp_path / "andes" / "__init__.py").write_text("raise ImportError('no andes here')\n", encoding="utf-8")
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    run = subprocess.run([sys.executable, "-m", "campaigns", "validate", name], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'wc-dobc[andes]'" in lines[0], run.stderr


@pytest.mark.filterwarnings("ignore:::andes")
@pytest.mark.skipif(ANDES_MISSING, reason="ANDES is not installed (pip install 'wc-dobc[andes]')")
def test_an_andes_case_whose_power_flow_fails_is_one_line(monkeypatch):
    import andes

    from campaigns.spec.plant_spec import PlantSpec

    load = andes.load

    def heavy(*args, **kw):  # loads ten times the case's: Kundur's Newton power flow diverges
        ss = load(*args, **kw)
        for param in (ss.PQ.p0, ss.PQ.q0):
            for i, v in enumerate(list(param.v)):
                param.v[i] = 10.0 * v
        return ss

    monkeypatch.setattr(andes, "load", heavy)
    # loads named, not "all": another model key than the shipped example's (loaded models are cached).
    params = (("case", "kundur/kundur_full.xlsx"), ("loads", ["PQ_0", "PQ_1"]))
    with pytest.raises(SpecError, match="the power flow does not converge") as err:
        PlantSpec(None, (), "examples.andes_grid:linearised", (), params, None, base_dir=str(ROOT))
    assert "\n" not in str(err.value) and "parameters=" in str(err.value)


def test_show_writes_a_channels_spec_that_reads_back_equal(tmp_path):
    extra = '[[sources.couplings]]\ntype = "together"\nchannels = ["dP_a", "dP_b"]\nspread = 0.01\n'
    spec = load_spec(_spec(tmp_path, replay='replay = "grid3:replay"', extra=extra))
    again_path = tmp_path / "again.toml"
    again_path.write_text(to_toml(spec_to_dict(spec)), encoding="utf-8")
    again = load_spec(again_path)
    assert again.sources == spec.sources
    src = again.sources[0]
    assert [c.name for c in src.channels] == ["dP_a", "dP_b"] and src.couplings[0].spread == 0.01
    assert src.set == "box/sum_budget+coupled" and src.replay == "grid3:replay"


def test_a_grid_varies_the_scale_of_every_channel_and_coupling(tmp_path):
    extra = '[[sources.couplings]]\ntype = "sum"\nchannels = ["dP_a", "dP_b"]\nupper = 0.02\n\n[grid]\n' \
            '"sources.loads.scale" = [0.5, 1.0]\n'
    out = _run(tmp_path, extra=extra)
    values = pd.read_csv(out / "worst_outputs.csv").value.to_numpy()
    # Every limit × k scales the set to k·S: the worst peak of a linear loop scales by k (1e-6: LP tolerance).
    assert values[0] == pytest.approx(0.5 * values[1], rel=1e-6)


def test_the_default_lp_budget_is_the_engines_automatic_choice():
    from campaigns.spec.channels import DEFAULT_LP_BUDGET, ChannelCoupling, ChannelSet, joint_set
    from worstcase import LP_BUDGET
    from worstcase.peak import lp_budget_for

    chans = (ChannelSet("a", "box", lower=-0.1, upper=0.1), ChannelSet("b", "box", lower=-0.1, upper=0.1))
    box = joint_set(chans, tau=0.1, t0=1.0, set_horizon=3.0)
    coupled = joint_set(chans, (ChannelCoupling(type="sum", channels=("a", "b"), lower=-0.1, upper=0.1),),
                        tau=0.1, t0=1.0, set_horizon=3.0)
    # Uncoupled boxes keep the engine's cap; a budget across channels closes only uncapped.
    assert DEFAULT_LP_BUDGET == "auto"
    assert lp_budget_for(box, DEFAULT_LP_BUDGET) == LP_BUDGET
    assert lp_budget_for(coupled, DEFAULT_LP_BUDGET) is None


def test_show_results_carries_channel_and_output_names(tmp_path, capsys):
    out = _run(tmp_path, replay='replay = "grid3:replay"')
    capsys.readouterr()
    assert cli.main(["show-results", str(out), "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (case,) = [c for c in doc["worst_cases"] if c["source"] == "channels"]
    outputs = pd.read_csv(out / "worst_outputs.csv")
    assert case["outputs"] == [{"output": "df_1", "unit": "Hz", "value": outputs.value[0], "bound": outputs.bound[0]}]
    channels = pd.read_csv(out / "worst_channels.csv")
    assert case["disturbance"]["dP_b"] == channels[channels.channel == "dP_b"].deviation.tolist()
    assert case["disturbance"]["period_start_s"] == [1.0 + 0.5 * p for p in range(8)]
    assert set(case["replay"]) == {"df_1"} and len(case["replay"]["df_1"]["t"]) == 601


def test_the_report_states_the_replay_difference(tmp_path):
    out = _run(tmp_path, replay='replay = "grid3:replay"')
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "Replay in the source simulator" in html and "The largest difference in peak is" in html
    assert "linear_peak" in html and "t_diff_s" in html


PAPER_AS_CHANNELS = '''
[campaign]
name = "paper_as_channels"
kind = "sweep"

[plant]
preset = "APPENDIX_A_LFC"

[loop]
dt = 0.001
horizon = 30.0

[[controllers]]
name = "Integral"
type = "integral"
K_i = 0.2

[[sources]]
name = "paper"
type = "worstcase"
set = "ramp"
budget = "test3"
ramp_pv = 0.0165

[[sources]]
name = "named"
type = "channels"
outputs = ["df"]

[sources.channels.dP_pv]
set = "ramp"
forecast = 0.165
zeta_l = 0.7
zeta_u = 1.3
ramp = 0.0165

[sources.channels.dP_L]
set = "sum_budget"
forecast = 0.333
zeta_l = 0.9
zeta_u = 1.1
'''


def test_the_paper_worst_case_written_as_named_channels_is_the_same_number(tmp_path):
    # Table 3 test 3 with the PV ramp limit, once as the paper's source and once as channels on
    # the preset LFC loop: the same set, so the same LP search and the same bits.
    path = tmp_path / "spec.toml"
    path.write_text(PAPER_AS_CHANNELS, encoding="utf-8")
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    rows = pd.read_csv(out / "results.csv").set_index("case")
    assert rows.loc["named", "worst"] == rows.loc["paper", "df_max"]
    assert rows.loc["named", "worst_bound"] == rows.loc["paper", "bound"]
    assert rows.loc["named", "output"] == "df" and rows.loc["named", "unit"] == "Hz"


REPLAYS = '''
from gain import K
from grid3 import replay as linear_replay


def replay(t, trajectories):
    return {name: K * y for name, y in linear_replay(t, trajectories).items()}
'''


def _replay_module_case(folder: Path) -> tuple[Path, callable]:
    """A spec whose replay lives in its own module (replays.py, importing gain.py), and an edit of gain.py."""
    (folder / "replays.py").write_text(REPLAYS, encoding="utf-8")
    (folder / "gain.py").write_text("K = 1.0\n", encoding="utf-8")
    # Another size too: a change of content alone within one clock tick would leave the file's stat as it was.
    return _spec(folder, replay='replay = "replays:replay"'), lambda: (folder / "gain.py").write_text("K = 2.000\n")


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_an_edited_replay_module_is_recomputed_on_resume(tmp_path, capsys):
    path, edit = _replay_module_case(tmp_path)
    run = ("run", str(path), "--workers", "1", "--quiet", "--out", str(tmp_path / "out"))
    assert _cli(capsys, *run)[0] == 0
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    # The replay's module and what it imports from the spec's folder, whether or not the model's module.
    assert sorted(manifest["spec"]["sources"][0]["replay_files"]) == ["gain.py", "grid3.py", "replays.py"]
    code, out, _ = _cli(capsys, *run, "--resume")
    assert code == 0 and "0 chunks computed, 1 chunks resumed" in out, out
    edit()
    code, out, _ = _cli(capsys, *run, "--resume")
    assert code == 0 and "1 chunks computed" in out and "resumed" not in out, out
    r = pd.read_csv(tmp_path / "out" / "replay.csv")
    # The recomputed replay is the edited module's: K = 2 times the same linear simulation (round-off 1e-9).
    assert np.max(np.abs(r.replay - 2.0 * r.linear)) <= 1e-9 * np.max(np.abs(r.linear))
    again = _cli(capsys, *run, "--resume")
    assert again[0] == 0 and "0 chunks computed, 1 chunks resumed" in again[1], again


def test_a_spec_pinning_replay_files_refuses_other_content(tmp_path, capsys):
    path, edit = _replay_module_case(tmp_path)
    code, shown, _ = _cli(capsys, "show", str(path))
    assert code == 0 and '"gain.py" = "' in shown
    pinned = tmp_path / "pinned.toml"
    pinned.write_text(shown, encoding="utf-8")
    assert _cli(capsys, "validate", str(pinned))[0] == 0
    edit()
    code, _, err = _cli(capsys, "validate", str(pinned))
    assert code == 2 and err.count("\n") == 1, err
    assert "pinned.toml: sources.loads.replay_files.gain.py=" in err and "the file has changed" in err, err


_BOX_GRID = ('[[grid.zip]]\n"sources.loads.channels.dP_a.lower" = [-0.05, -0.1]\n'
             '"sources.loads.channels.dP_a.upper" = [0.05, 0.1]\n')
_COUPLING = '[[sources.couplings]]\ntype = "sum"\nchannels = ["dP_a", "dP_b"]\nlower = {lo}\nupper = {hi}\n'


def test_a_grid_varies_one_channels_box(tmp_path):
    out = _run(tmp_path, extra=_BOX_GRID, b_set="box")
    results = pd.read_csv(out / "results.csv").sort_values("sources.loads.channels.dP_a.upper")
    assert list(results["sources.loads.channels.dP_a.upper"]) == [0.05, 0.1]
    # Each point is the closed form of its own box (1e-9: two simulators' round-off).
    for worst, a in zip(results.worst, (0.05, 0.1), strict=True):
        assert worst == pytest.approx(_box_closed_form(0, a), rel=1e-9, abs=1e-12)
    channels = pd.read_csv(out / "worst_channels.csv")
    wide = channels[(channels.item == results.item.iloc[1]) & (channels.channel == "dP_a")]
    assert wide.deviation.abs().max() == pytest.approx(0.1, rel=1e-12)


def test_a_grid_varies_a_couplings_limit_as_the_spec_would_state_it(tmp_path):
    grid = '[[grid.zip]]\n"sources.loads.couplings[0].lower" = [-0.02, -0.04]\n' \
           '"sources.loads.couplings[0].upper" = [0.02, 0.04]\n'
    out = _run(tmp_path / "grid", extra=_COUPLING.format(lo=-0.01, hi=0.01) + grid)
    gridded = pd.read_csv(out / "results.csv").sort_values("sources.loads.couplings[0].upper")
    for worst, limit in zip(gridded.worst, (0.02, 0.04), strict=True):
        direct = pd.read_csv(_run(tmp_path / f"direct{limit}", extra=_COUPLING.format(lo=-limit, hi=limit))
                             / "results.csv").worst[0]
        # The same set stated in the spec: the same LP search, the same bits.
        assert worst == direct
    assert gridded.worst.iloc[1] > gridded.worst.iloc[0]  # a looser coupling lets the worst case grow


GRID_BAD = [
    ("sources.loads.channels.dP_aa.upper", "is not a channel of the source 'loads'; did you mean 'dP_a'?"),
    ("sources.loads.channels.dP_a.uper", "unknown key of channel 'dP_a'; did you mean 'upper'?"),
    ("sources.loads.channels.dP_a", "unknown key of channel 'dP_a'; valid: set, lower, upper"),
    ("sources.loads.channels.dP_a.upper.x", "grid one channel's key as channels.CHANNEL.KEY"),
    ("sources.loads.channels", "grid one channel's key as channels.CHANNEL.KEY (e.g. channels.dP_a.upper)"),
    ('"sources.loads.couplings[3].upper"', "the source 'loads' has 1 coupling (couplings[0] to couplings[0])"),
    ("sources.loads.couplings.0.upper", "grid a coupling's key as couplings[I].KEY, I from 0 to 0"),
    ('"sources.loads.couplings[0].spread"', "unknown key of a 'sum' coupling; valid: lower, per_period, upper"),
    ('"sources.loads.couplings[0].uper"', "unknown key of a 'sum' coupling; did you mean 'upper'?"),
    ("sources.loads.scal", "unknown key of the channels source 'loads'; did you mean 'scale'?"),
    ("sources.loads.replay", "unknown key of the channels source 'loads'"),
    ("sources.loads.scale.k", "unknown key of the channels source 'loads'; did you mean 'scale'?"),
    ("sources.lods.scale", "use sources.NAME.KEY with NAME one of loads; did you mean 'loads'?"),
]


@pytest.mark.parametrize("path, message", GRID_BAD, ids=[p for p, _ in GRID_BAD])
def test_a_grid_path_into_a_channels_source_that_does_not_exist_is_one_line(tmp_path, capsys, path, message):
    extra = _COUPLING.format(lo=-0.02, hi=0.02) + f"\n[grid]\n{path} = [0.1]\n"
    assert cli.main(["validate", str(_spec(tmp_path, extra=extra))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"grid.{path.strip(chr(34))}=[0.1]: {message}" in err, err


def test_a_bad_value_at_a_grid_point_inside_a_channel_is_one_line(tmp_path, capsys):
    extra = '[grid]\n"sources.loads.channels.dP_a.upper" = [0.1, -0.1]\n'
    assert cli.main(["validate", str(_spec(tmp_path, extra=extra))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "grid.sources.loads.channels.dP_a.upper=-0.1: must satisfy lower <= 0 <= upper=-0.1" in err, err


def test_long_results_carry_each_rows_output_unit(tmp_path):
    tie = ('[[sources]]\nname = "tie"\ntype = "channels"\noutputs = ["dP_line"]\ntau = 0.5\nt0 = 1.0\n'
           'set_horizon = 5.0\n\n[sources.channels.dP_c]\nset = "box"\nlower = -0.1\nupper = 0.1\n')
    out = _run(tmp_path, extra=tie)
    long = pd.read_csv(out / "results_long.csv")
    worst = long[long.metric.isin(["worst", "worst_bound"])]
    # df_1 is a frequency [Hz], dP_line a power [p.u.] (the model's units): each row in its own.
    assert set(zip(worst.case, worst.unit)) == {("loads", "Hz"), ("tie", "p.u.")}
    units = json.loads((out / "manifest.json").read_text())["units"]
    assert units["worst"] == "Hz (loads) | p.u. (tie)" and units["worst_bound"] == units["worst"]
