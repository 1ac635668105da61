"""``[[plant.limits]]``: every bad limit is one line and exit 2 from ``validate`` and ``run``; limits
are part of the resolved spec and its hash; a user model's loop takes limits like the built-in one."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from campaigns import cli
from campaigns.store.outputs import spec_hash
from campaigns.kinds.scenarios import plan, run_chunk
from campaigns.spec import SpecError, load_spec, parse_spec, spec_to_dict, to_toml
import numpy as np

from controllers import (DIESEL_LIMITS, Deadband, PiecewiseConstant, RateLimit, Saturation, lfc_dobc, lfc_limited_loop,
                         simulate_limited)

ROOT = Path(__file__).resolve().parents[1]

SPEC = """\
[campaign]
name = "lim"
kind = "{kind}"

[plant]
preset = "{preset}"
{limits}
[loop]
dt = 0.1
horizon = 5.0

[[controllers]]
name = "Integral"
type = "{base}"
K_i = 0.2
K_p = 0.5
K_d = 0.1

[[controllers]]
name = "DOBC"
type = "dobc"
base = "Integral"
q_order = {q_order}
q_lambda = 0.01

[[sources]]
name = "worst"
type = "{source}"
{source_keys}
"""

WORST = 'set = "box"\nbudget = "test16"\nt0 = 1.0\ntau = 0.5\nset_horizon = 5.0\nmilp_time_limit = 20.0'
GRC = '[[plant.limits]]\ntype = "rate_limit"\nsignal = "dP_DG"\nrate = 1.0\n'


def _write(tmp_path: Path, limits: str = GRC, **kw) -> Path:
    fields = {"kind": "sweep", "preset": "APPENDIX_A_LFC", "limits": limits, "base": "integral", "q_order": 3,
              "source": "worstcase", "source_keys": WORST} | kw
    text = SPEC.format(**fields)
    if fields["base"] == "integral":
        text = text.replace("K_p = 0.5\nK_d = 0.1\n", "")
    path = tmp_path / "lim.toml"
    path.write_text(text)
    return path


def _limit(**keys) -> str:
    return "[[plant.limits]]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in keys.items())


BAD = [
    ("negative rate", dict(limits=_limit(type="rate_limit", signal="dP_DG", rate=-0.1)),
     "plant.limits[0].rate=-0.1: must be > 0"),
    ("zero rate", dict(limits=_limit(type="rate_limit", signal="dP_DG", rate=0.0)),
     "plant.limits[0].rate=0.0: must be > 0"),
    ("negative width", dict(limits=_limit(type="deadband", signal="df_gov", width=-0.01)),
     "plant.limits[0].width=-0.01: must be >= 0"),
    ("negative backlash", dict(limits=GRC + _limit(type="backlash", signal="x_gov", width=-1.0)),
     "plant.limits[1].width=-1.0: must be >= 0"),
    ("lower > upper", dict(limits=_limit(type="saturation", signal="dP_DG", lower=0.5, upper=-0.5)),
     "plant.limits[0].lower=0.5: must be <= upper=-0.5"),
    ("band above 0", dict(limits=_limit(type="saturation", signal="u", lower=0.1, upper=0.5)),
     "plant.limits[0].lower=0.1: the band [0.1, 0.5] excludes the operating point 0"),
    ("band below 0", dict(limits=_limit(type="energy_limit", signal="dP_DG", upper=-1.0)),
     "plant.limits[0].upper=-1.0: the band [-inf, -1.0] excludes the operating point 0"),
    ("no band", dict(limits=_limit(type="saturation", signal="u")),
     "plant.limits[0].type='saturation': needs lower, upper or both"),
    ("unknown type", dict(limits=_limit(type="rate_limt", signal="dP_DG", rate=1.0)),
     "plant.limits[0].type='rate_limt': must be one of saturation, rate_limit, deadband, backlash, energy_limit; "
     "did you mean 'rate_limit'?"),
    ("unknown key", dict(limits=_limit(type="rate_limit", signal="dP_DG", rat=1.0)),
     "plant.limits[0].rat=1.0: unknown key; did you mean 'rate'?"),
    ("missing value", dict(limits=_limit(type="rate_limit", signal="dP_DG")),
     "plant.limits[0].rate=None: is required"),
    ("missing signal", dict(limits=_limit(type="deadband", width=0.1)),
     "plant.limits[0].signal=None: is required"),
    ("infinite rate", dict(limits="[[plant.limits]]\ntype = \"rate_limit\"\nsignal = \"dP_DG\"\nrate = inf\n"),
     "plant.limits[0].rate=inf: must be finite"),
    ("unknown signal", dict(limits=_limit(type="rate_limit", signal="dP_GD", rate=1.0)),
     "plant.limits[0].signal='dP_GD': is not a signal of the lfc loop; did you mean 'dP_DG'?"),
    ("d_hat", dict(limits=_limit(type="saturation", signal="d_hat", lower=-1.0, upper=1.0)),
     "plant.limits[0].signal='d_hat': the loop of controller 'Integral' does not compute it as a signal a limit can "
     "act on; it has df_gov, u, u_gov, x_gov, dP_DG, u_b"),
    ("an output", dict(limits=_limit(type="saturation", signal="df", lower=-1.0, upper=1.0)),
     "plant.limits[0].signal='df': the loop of controller 'Integral' does not compute it as a signal a limit can "
     "act on"),
    ("AVR loop", dict(preset="APPENDIX_A_AVR", base="pid", q_order=4, source="worstcase_input",
                      source_keys='input = "V_ref"\noutput = "dVt"\nset_horizon = 5.0\nmilp_time_limit = 20.0'),
     "plant.limits[0].signal='dP_DG': the loop of controller 'Integral' has no signal a limit can act on "
     "(limits act on the lfc loop and on open user models)"),
    ("short set", dict(source_keys=WORST.replace("set_horizon = 5.0", "set_horizon = 4.0")),
     "sources.worst.set_horizon=4.0: must equal loop.horizon=5.0 with [[plant.limits]]"),
    ("search key without limits", dict(limits=""),
     "sources.worst.milp_time_limit=20.0: is only used with [[plant.limits]]"),
    ("bad time limit", dict(source_keys=WORST.replace("milp_time_limit = 20.0", "milp_time_limit = -1.0")),
     "sources.worst.milp_time_limit=-1.0: must be > 0"),
    ("bad gap", dict(source_keys=WORST + "\ncertified_gap = 1.0"),
     "sources.worst.certified_gap=1.0: must be < 1 (a relative gap)"),
    ("small budget", dict(source_keys=WORST + "\nmax_simulations = 2"),
     "sources.worst.max_simulations=2: must be >= 3"),
    ("stress", dict(kind="stress"),
     "plant.limits=['rate_limit(dP_DG)']: kind='stress' takes no limits (its margin scales the set linearly"),
]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wc-campaign: error: "), err
    return err[0]


@pytest.mark.parametrize(("what", "fields", "message"), BAD, ids=[b[0] for b in BAD])
def test_validate_and_run_refuse_a_bad_limit_in_one_line(tmp_path, capsys, what, fields, message):
    path, out = _write(tmp_path, **fields), tmp_path / "out"
    for command in (["validate"], ["run", "--out", str(out), "--quiet", "--workers", "1"]):
        assert cli.main([command[0], str(path), *command[1:]]) == 2, command
        assert _one_error_line(capsys).startswith(f"wc-campaign: error: {path}: {message}"), command
    assert not out.exists()


@pytest.mark.parametrize("objective", ["nadir", "rocof"])
def test_a_peak_type_objective_other_than_the_peak_is_bounded_with_limits(tmp_path, capsys, objective):
    # falsify and certify bound every peak-type objective of the registry: validate accepts it (exit 0).
    path = _write(tmp_path, source_keys=WORST + f'\nobjective = "{objective}"')
    assert cli.main(["validate", str(path)]) == 0, capsys.readouterr().err
    assert load_spec(path).sources[0].objective == objective


def test_limits_are_resolved_and_read_back_as_the_same_spec(tmp_path):
    limits = "".join(_limit(type=el.kind, signal=el.signal, **{k: getattr(el, k) for k in keys})
                     for el, keys in zip(DIESEL_LIMITS, (("width",), ("rate",), ("lower", "upper"))))
    limits += _limit(type="saturation", signal="u", upper=2.0)  # one-sided: the lower side is unbounded
    spec = load_spec(_write(tmp_path, limits=limits))
    assert spec.plant.limits == DIESEL_LIMITS + (Saturation("u", float("-inf"), 2.0),)
    doc = spec_to_dict(spec)
    assert doc["plant"]["limits"][-1] == {"type": "saturation", "signal": "u", "upper": 2.0}
    assert "[[plant.limits]]" in to_toml(doc)
    assert parse_spec(doc) == spec


def test_limits_change_the_spec_hash_and_every_scenario_id(tmp_path):
    # --resume compares spec hashes and chunk names: a limit or another rate must be another spec.
    docs = [spec_to_dict(load_spec(_write(tmp_path, limits=lim, source_keys=keys)))
            for lim, keys in ((GRC, WORST), (GRC.replace("1.0", "0.5"), WORST),
                              ("", WORST.replace("\nmilp_time_limit = 20.0", "")))]
    assert len({spec_hash(d) for d in docs}) == 3
    ids = [{it.scenario.id for it in plan(parse_spec(d)).items} for d in docs]
    assert not (ids[0] & ids[1]) and not (ids[0] & ids[2])


def test_a_step_row_is_simulated_with_the_limits(tmp_path):
    # A rate limit of 0.01 p.u./s on the diesel output slows the answer to a 0.1 p.u. load step: the row is
    # the engine's limited simulation of the same loop, twice the linear loop's peak and more.
    def peaks(limits: str) -> dict[str, float]:
        spec = load_spec(_write(tmp_path, limits=limits, source="steps", source_keys="dP_L = 0.1"))
        return {r["controller"]: r["df_max"] for c in plan(spec).chunks for r in run_chunk(c).rows}

    slow, wide, none = (peaks(lim) for lim in (GRC.replace("1.0", "0.01"), GRC.replace("1.0", "1000.0"), ""))
    step = {"dP_L": PiecewiseConstant.step(np.array([0.1]), 1.0, 0.1, 5.0)}
    for name, dobc in (("Integral", None), ("DOBC", lfc_dobc())):
        loop = lfc_limited_loop(dobc=dobc, limits=(RateLimit("dP_DG", 0.01),), dt=0.1)
        # 1e-12: the same recursion, on numpy rows here and on floats in the engine's one-scenario path
        assert slow[name] == pytest.approx(np.max(np.abs(simulate_limited(loop, step, 5.0, ("df",))["df"])),
                                           rel=1e-12)
        assert slow[name] > 2 * none[name]
    # A rate of 1000 p.u./s is 100 p.u. per sample: never reached, so the same floats.
    assert wide == none


MODEL = """\
[campaign]
name = "model_limits"
kind = "sweep"

[plant]
model = "examples.pv_diesel_battery:microgrid"

[plant.signals]
dP_pv = "P_solar"
dP_L = "P_load"
df = "freq"

[plant.parameters]
K_vi = 0.0
T_vi = 0.04

[[plant.limits]]
type = "saturation"
signal = "{signal}"
lower = -0.05
upper = 0.05

[loop]
dt = 0.01
horizon = 10.0

[[sources]]
name = "step"
type = "steps"
dP_L = 0.1
"""


def _model_spec(signal: str):
    doc = tomllib.loads(MODEL.format(signal=signal))
    doc["controllers"] = [{"name": "DOBC", "type": "dobc", "base": "Integral", "q_order": 3, "q_lambda": 0.01},
                          {"name": "Integral", "type": "integral", "K_i": 0.2}]
    return parse_spec(doc, base_dir=str(ROOT / "examples"))


def _step_peaks(spec) -> dict[str, tuple[float, float]]:
    return {r["controller"]: (r["df_max"], r["ISE"]) for c in plan(spec).chunks for r in run_chunk(c).rows}


@pytest.mark.parametrize("signal", ["u", "u_b"])
def test_an_open_user_model_takes_limits_like_the_builtin_loop(tmp_path, signal):
    # Example (b) with K_vi = 0 is the paper's microgrid with its droop inside the plant: a saturation on
    # the control input u (or on the base controller's output) must act as on the built-in LFC loop (the
    # same loop in another state realisation: 1e-6 relative, as tests/test_user_models.py).
    rows = _step_peaks(_model_spec(signal))
    builtin = load_spec(_write(tmp_path, limits=_limit(type="saturation", signal=signal, lower=-0.05, upper=0.05),
                               source="steps", source_keys="dP_L = 0.1"))
    ref = _step_peaks(parse_spec({**spec_to_dict(builtin), "loop": {"dt": 0.01, "horizon": 10.0}}))
    linear = _step_peaks(parse_spec({**spec_to_dict(builtin), "loop": {"dt": 0.01, "horizon": 10.0},
                                     "plant": {"preset": "APPENDIX_A_LFC"}}))
    for name in ("Integral", "DOBC"):
        assert rows[name] == pytest.approx(ref[name], rel=1e-6)
    # The saturation binds (cancelling a 0.1 p.u. step needs 0.1 p.u. of u, twice the band): after the peak,
    # which comes first, Δf stays away from 0 longer than in the linear loop. With DOBC, d̂ carries the
    # cancellation and the base output u_b stays small: only u binds there.
    assert rows["Integral"][1] > 1.1 * linear["Integral"][1]
    assert (rows["DOBC"][1] > 1.1 * linear["DOBC"][1]) is (signal == "u")


def test_a_model_output_is_not_a_limitable_signal():
    with pytest.raises(SpecError, match="plant.limits\\[0\\].signal='P_battery': the loop of controller 'DOBC' "
                                        "does not compute it as a signal a limit can act on; it has u, u_b"):
        _model_spec("P_battery")  # an output of the model: the loop does not feed it back through a limit
    with pytest.raises(SpecError, match="plant.limits\\[0\\].signal='P_batery': is not a signal of the model loop; "
                                        "did you mean 'P_battery'"):
        _model_spec("P_batery")


def test_the_engine_elements_are_what_the_spec_builds():
    # The spec's values are the element's own fields: the documented presets round-trip exactly.
    doc = {"campaign": {"name": "x", "kind": "sweep"},
           "plant": {"preset": "APPENDIX_A_LFC", "limits": [{"type": "deadband", "signal": "df_gov", "width": 0.072},
                                                            {"type": "rate_limit", "signal": "dP_DG", "rate": 1.0}]},
           "controllers": [{"name": "I", "type": "integral", "K_i": 0.2}],
           "sources": [{"name": "s", "type": "steps", "dP_L": 0.1}]}
    assert parse_spec(doc).plant.limits == (Deadband("df_gov", 0.072), RateLimit("dP_DG", 1.0))


def test_the_search_defaults_are_the_engines():
    # Documented defaults equal the engine's own (STYLE: a documented default is the signature's default).
    import inspect

    from campaigns.spec.limits_spec import CERTIFIED_GAP, MAX_SIMULATIONS, MILP_TIME_LIMIT, SEARCH_SEEDS
    from worstcase import CERTIFIED_GAP as ENGINE_GAP
    from worstcase import certify, falsify

    f, c = inspect.signature(falsify).parameters, inspect.signature(certify).parameters
    assert (MAX_SIMULATIONS, SEARCH_SEEDS) == (f["max_simulations"].default, f["n_random_seeds"].default)
    assert (MILP_TIME_LIMIT, CERTIFIED_GAP) == (c["time_limit"].default, ENGINE_GAP)
