"""Campaign specs: shipped files, round trips, grid expansion and the table of bad specs."""

from __future__ import annotations

import pickle
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from andes_examples import ANDES_EXAMPLES, shipped_params
from campaigns import cli
from campaigns.kinds.scenarios import plan
from _specs import PAPER_CONTROLLERS
from campaigns.spec import (
    PAPER_TABLE_NAMES,
    CampaignSpec,
    SpecError,
    WorstCaseSource,
    load_spec,
    parse_spec,
    resolve_spec,
    shipped_specs,
    spec_to_dict,
    table3_budgets,
    to_toml,
)

BASE = ("""\
[campaign]
name = "bad"
kind = "sweep"

[plant]
preset = "APPENDIX_A_LFC"

""" + PAPER_CONTROLLERS + """
[[sources]]
name = "step"
type = "steps"
dP_L = 0.133

[grid]
plant.H = [1.0, 2.0]
""")

PAPER = """\
[campaign]
name = "p"
kind = "paper"
tables = ["table1"]

[settings]
"""

# (id, base text, old, new, expected message after "FILE: ")
BAD_SPECS = [
    ("unknown-top-key", BASE, "[grid]", "[grids]", "grids={'plant': {'H': [1.0, 2.0]}}: unknown key; did you mean 'grid'?"),
    ("unknown-controller-key", BASE, "q_lambda = 0.01", "q_lamda = 0.01",
     "controllers.DOBC.q_lamda=0.01: unknown key; did you mean 'q_lambda'?"),
    ("wrong-type", BASE, "K_i = 0.2", 'K_i = "0.2"', "controllers.Integral.K_i='0.2': must be a number, not str"),
    ("impossible-value", BASE, "q_lambda = 0.01", "q_lambda = -0.01", "controllers.DOBC.q_lambda=-0.01: must be > 0"),
    ("unknown-preset", BASE, "APPENDIX_A_LFC", "APPENDIX_A_LFX",
     ("plant.preset='APPENDIX_A_LFX': must be one of APPENDIX_A_LFC, APPENDIX_A_AVR, PAPER_LAB; "
      "did you mean 'APPENDIX_A_LFC'?")),
    ("unknown-controller-type", BASE, 'type = "dobc"', 'type = "dobcc"',
     "controllers.DOBC.type='dobcc': must be one of integral, pid, dobc; did you mean 'dobc'?"),
    ("unknown-base", BASE, 'base = "Integral"', 'base = "Integrl"',
     "controllers.DOBC.base='Integrl': must name another controller; did you mean 'Integral'?"),
    ("unknown-plant-parameter", BASE, 'preset = "APPENDIX_A_LFC"', 'preset = "APPENDIX_A_LFC"\nHh = 1.0',
     "plant.Hh=1.0: unknown parameter of APPENDIX_A_LFC; did you mean 'H'?"),
    ("impossible-plant-value", BASE, 'preset = "APPENDIX_A_LFC"', 'preset = "APPENDIX_A_LFC"\nH = -1.0',
     "plant.H=-1.0: LFCParameters: H=-1.0 must be > 0"),
    ("unknown-grid-path", BASE, "plant.H = [1.0, 2.0]", "plant.HH = [1.0, 2.0]",
     "grid.plant.HH=[1.0, 2.0]: unknown plant parameter; did you mean 'H'?"),
    ("unknown-grid-controller", BASE, "plant.H = [1.0, 2.0]", "controllers.DOBCC.q_lambda = [0.01]",
     ("grid.controllers.DOBCC.q_lambda=[0.01]: use controllers.NAME.KEY with NAME one of Integral, DOBC; "
      "did you mean 'DOBC'?")),
    ("bad-grid-value", BASE, "plant.H = [1.0, 2.0]", "plant.H = [1.0, -2.0]",
     "grid.plant.H=-2.0: LFCParameters: H=-2.0 must be > 0"),
    ("grid-not-a-list", BASE, "plant.H = [1.0, 2.0]", "plant.H = 1.0", "grid.plant.H=1.0: must be a list of values"),
    ("delay-below-dt", BASE, "[grid]", "[loop]\ndelay = 0.0005\n\n[grid]",
     "loop.delay=0.0005: must be 0 or >= dt=0.001 (a shorter delay needs the next sample)"),
    ("filter-order", BASE, "q_order = 3", "q_order = 2",
     "controllers.DOBC.q_order=2: DOBC: Q-filter order=2 is below the relative degree=3 of the nominal model"),
    ("unknown-kind", BASE, 'kind = "sweep"', 'kind = "swep"',
     "campaign.kind='swep': must be one of sweep, stress, paper, tune; did you mean 'sweep'?"),
    ("unknown-budget", BASE, 'type = "steps"\ndP_L = 0.133', 'type = "worstcase"\nbudget = "test17"',
     "sources.step.budget='test17': must be one of test1, test2"),
    ("budget-and-zeta", BASE, 'type = "steps"\ndP_L = 0.133', 'type = "worstcase"\nbudget = "test1"\nzeta_l_pv = 0.5',
     "sources.step.zeta_l_pv=0.5: conflicts with budget='test1' (which sets zeta_l_pv=0.9)"),
    ("zip-lengths", BASE + '[[grid.zip]]\nsources.step.dP_L = [0.1, 0.2]\nsources.step.t_step = [1.0]\n', "", "",
     "grid.sources.step.dP_L=[0.1, 0.2]: zipped lists must have equal lengths"),
    ("stress-without-worstcase", BASE + "[stress]\nlimit = 0.5\n", 'kind = "sweep"', 'kind = "stress"',
     "sources=['step']: kind='stress' needs a worstcase source"),
    ("noise-input", BASE, 'type = "steps"', 'type = "noise"\ninput = "dP_X"',
     "sources.step.input='dP_X': is not an input of the lfc loop; did you mean 'dP_L'?"),
    ("step-input", BASE, "dP_L = 0.133", "dP_l = 0.133", "sources.step.dP_l=0.133: unknown key; did you mean 'dP_L'?"),
    ("invalid-toml", BASE, "K_i = 0.2", "K_i == 0.2", "invalid TOML: Invalid value (at line 11, column 6)"),
    ("settings-unknown", PAPER + "K_ii = 0.3\n", "", "", "settings.K_ii=0.3: unknown key; did you mean 'K_i'?"),
    ("settings-type", PAPER + "noise_seed = 1.5\n", "", "", "settings.noise_seed=1.5: must be an integer, not float"),
    ("settings-plant", PAPER + "[settings.lfc]\nH = 0\n", "", "", "settings.lfc.H=0: LFCParameters: H=0.0 must be > 0"),
    ("unknown-table", PAPER, '"table1"', '"table5"',
     "campaign.tables='table5': must be one of table1, table2, table3, table4, lab"),
    ("paper-with-plant", PAPER + '[plant]\npreset = "APPENDIX_A_LFC"\n', "", "",
     "plant='...': is not used by kind='paper'"),
]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize(("base", "old", "new", "expected"), [c[1:] for c in BAD_SPECS], ids=[c[0] for c in BAD_SPECS])
def test_bad_spec_one_line_exit_2(tmp_path, capsys, command, base, old, new, expected):
    assert old in base
    path = _write(tmp_path, base.replace(old, new, 1))
    out = tmp_path / "out"
    rc = cli.main([command, str(path)] + (["--out", str(out), "--workers", "1", "--quiet"] if command == "run" else []))
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"wc-campaign: error: {path}: {expected}"), lines[0]
    assert not out.exists()  # rejected before anything was created


def test_missing_file_and_unknown_name(tmp_path, capsys, monkeypatch):
    # A short relative path: the one-line error shortens long values, and tmp_path is long
    # under pytest-xdist (.../popen-gw0/...).
    monkeypatch.chdir(tmp_path)
    missing = Path("nope.toml")
    assert cli.main(["validate", str(missing)]) == 2
    assert capsys.readouterr().err.strip() == f"wc-campaign: error: {missing}: path='{missing}': no such file"
    assert cli.main(["run", "strss"]) == 2
    assert capsys.readouterr().err.strip() == ("wc-campaign: error: strss: campaign='strss': is neither a file nor a "
                                               "shipped campaign; did you mean 'stress'?")


def test_installed_command_prints_no_traceback(tmp_path):
    path = _write(tmp_path, BASE.replace("q_lambda = 0.01", "q_lamda = 0.01"))
    exe = Path(sys.executable).parent / "wc-campaign"
    r = subprocess.run([str(exe), "run", str(path), "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       timeout=60, check=False)
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr == (f"wc-campaign: error: {path}: controllers.DOBC.q_lamda=0.01: unknown key; "
                        "did you mean 'q_lambda'?\n")


@pytest.mark.parametrize("name", shipped_params(sorted(shipped_specs())))
def test_shipped_spec_round_trips_through_toml(name):
    spec = resolve_spec(name)
    text = to_toml(spec_to_dict(spec))
    again = parse_spec(tomllib.loads(text), "shown")
    assert again == spec
    assert spec_to_dict(again) == spec_to_dict(spec)


def test_shipped_campaigns_are_the_expected_set():
    # The ANDES examples resolve only with ANDES installed (tests/test_channels.py checks them).
    specs = {n: resolve_spec(n) for n in shipped_specs() if n not in ANDES_EXAMPLES}
    assert set(specs) | set(ANDES_EXAMPLES) == {"table1", "table2", "table3", "table4", "lab", "paper", "stress",
                                                "sweep", "avr_reference", "pv_diesel_battery", "tune", "tune_tv", "table3_limits",
                                                *ANDES_EXAMPLES}
    assert set(ANDES_EXAMPLES) == {"kundur_two_area", "ieee39"}
    assert specs["sweep"].kind == "sweep"
    assert specs["paper"].tables == PAPER_TABLE_NAMES
    for name in ("table1", "table2", "table3", "table4", "lab"):
        assert specs[name].kind == "paper" and specs[name].tables == (name,)
    stress = specs["stress"]
    assert stress.kind == "stress" and stress.stress.limit == 0.5
    assert dict(stress.grid.cartesian) == {
        "plant.H": (0.5, 1.0, 2.0), "plant.D": (0.0067, 0.0134), "loop.delay": (0.0, 0.02, 0.05),
        "sources.worst.budget": tuple(f"test{i}" for i in range(1, 17))}


def test_paper_settings_override_and_seed():
    spec = parse_spec(tomllib.loads(PAPER + "K_i = 0.25\n[settings.lfc]\nH = 2\n"), "p.toml")
    assert spec.settings.K_i == 0.25 and spec.settings.lfc.H == 2.0 and spec.settings.lfc.D == 0.0067
    assert spec.seed == spec.settings.noise_seed == 2023
    seeded = spec.with_seed(7)
    assert seeded.seed == seeded.settings.noise_seed == 7
    with pytest.raises(SpecError, match=r"campaign.seed=5: conflicts with settings.noise_seed=6"):
        parse_spec(tomllib.loads(PAPER.replace('kind = "paper"', 'kind = "paper"\nseed = 5') + "noise_seed = 6\n"))


def test_grid_cartesian_then_zip_order_and_dedupe():
    text = BASE.replace("plant.H = [1.0, 2.0]", "plant.H = [1.0, 2.0]\ncontrollers.DOBC.q_lambda = [0.01, 0.02]")
    text += "[[grid.zip]]\nsources.step.dP_L = [0.1, 0.2, 0.3]\nsources.step.t_step = [1.0, 2.0, 3.0]\n"
    spec = parse_spec(tomllib.loads(text))
    assert spec.grid.size == 2 * 2 * 3
    points = list(spec.grid.points())
    assert points[0] == (("plant.H", 1.0), ("controllers.DOBC.q_lambda", 0.01), ("sources.step.dP_L", 0.1),
                         ("sources.step.t_step", 1.0))
    assert points[1][2:] == (("sources.step.dP_L", 0.2), ("sources.step.t_step", 2.0))  # zip varies fastest
    assert points[3][1] == ("controllers.DOBC.q_lambda", 0.02)
    p = plan(spec)
    # The Integral row does not depend on the DOBC's λ: 2 H × 3 steps × (1 Integral + 2 DOBC).
    assert p.n_rows == 2 * 3 * 3 and p.n_scenarios == 6
    integral = [it for it in p.items if it.design.name == "Integral"]
    assert dict(integral[0].labels)["controllers.DOBC.q_lambda"] is None
    assert [it.seq for it in p.items] == list(range(p.n_rows))


def test_scenario_ids_hash_resolved_values():
    a = parse_spec(tomllib.loads(BASE))
    b = parse_spec(tomllib.loads(BASE.replace("[1.0, 2.0]", "[1, 2]").replace("dP_L = 0.133", "dP_L = 0.1330")))
    assert [it.id for it in plan(a).items] == [it.id for it in plan(b).items]
    c = parse_spec(tomllib.loads(BASE.replace("K_i = 0.2", "K_i = 0.21")))
    assert {it.scenario.id for it in plan(a).items} == {it.scenario.id for it in plan(c).items}
    assert not {it.id for it in plan(a).items} & {it.id for it in plan(c).items}


def test_table3_budgets_match_table3_module():
    from campaigns.kinds.table3 import TABLE3_TESTS

    budgets = table3_budgets()
    assert list(budgets) == [t.test for t in TABLE3_TESTS] == [f"test{i}" for i in range(1, 17)]
    for t in TABLE3_TESTS:
        assert budgets[t.test] == {k: getattr(t, k) for k in ("zeta_l_pv", "zeta_u_pv", "zeta_l_load", "zeta_u_load")}
    assert budgets["test16"] == {"zeta_l_pv": 0.6, "zeta_u_pv": 1.4, "zeta_l_load": 0.6, "zeta_u_load": 1.4}


def test_worstcase_scale_maps_zetas_linearly():
    src = WorstCaseSource(budget="test4")  # ζ_PV = 0.6/1.4, ζ_L = 0.9/1.1
    z = src.zetas(2.0)
    assert z["zeta_l_pv"] == pytest.approx(0.2, abs=1e-15) and z["zeta_u_pv"] == pytest.approx(1.8, abs=1e-15)
    assert z["zeta_l_load"] == pytest.approx(0.8, abs=1e-15) and z["zeta_u_load"] == pytest.approx(1.2, abs=1e-15)
    assert replace(src, budget=None, zeta_l_pv=0.5).budget is None  # explicit zetas without a budget


def test_spec_error_pickles_and_prints_one_line():
    err = SpecError("must be > 0", key="loop.dt", value=-1.0, file="a.toml")
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) == "a.toml: loop.dt=-1.0: must be > 0"
    assert isinstance(again, ValueError)


def test_specs_are_frozen():
    spec = load_spec(shipped_specs()["stress"])
    assert isinstance(spec, CampaignSpec)
    with pytest.raises(AttributeError):
        spec.name = "x"
    assert not hasattr(spec, "__dict__")  # slotted


@pytest.mark.parametrize("module", ["campaigns", "campaigns.spec", "campaigns.kinds.scenarios", "campaigns.runner",
                                    "campaigns.store", "campaigns.executors", "campaigns.kinds.stress",
                                    "campaigns.registry", "campaigns.cli", "campaigns.store.outputs"])
def test_public_names_exist(module):
    import importlib

    mod = importlib.import_module(module)
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing and len(set(mod.__all__)) == len(mod.__all__)


def test_docstring_example_is_a_valid_spec():
    import campaigns.spec as spec_module

    block = spec_module.__doc__.split("(32 rows)::\n\n")[1].split("\n\n``wc-campaign")[0]
    spec = parse_spec(tomllib.loads("\n".join(line[4:] for line in block.splitlines())), "docstring")
    p = plan(spec)
    assert (p.n_scenarios, p.n_rows) == (16, 32)  # 4 grid points x (1 step + 3 noise replicates) x 2
    assert spec.plant.params().D == 0.0134
