"""`validate` runs every check `run` runs: paper [settings] and names (issue #11)."""

from __future__ import annotations

import pytest

from campaigns import cli

PAPER = """\
[campaign]
name = {name}
kind = "paper"
tables = ["table1", "table2", "table4", "lab"]

[settings]
{setting}
"""

BAD_SETTINGS = [
    ("q_order = 0", "settings.q_order=0: PaperSettings: q_order=0 must be an integer >= 1"),
    ("lab_q_order = 0", "settings.lab_q_order=0: PaperSettings: lab_q_order=0 must be an integer >= 1"),
    ("avr_q_order = 1", "settings.avr_q_order=1: PaperSettings: avr_q_order=1: DOBC: Q-filter order=1 is below the "
                        "relative degree=4"),
    ('avr_dobc_structure = "foo"', "settings.avr_dobc_structure='foo': PaperSettings: avr_dobc_structure='foo' must "
                                   "be one of 'feedforward', 'observer'"),
    # A delay τ is interpolated (any τ >= dt); only 0 < τ < dt is refused (it needs the next sample).
    ("delay = 0.0005", "settings.delay=0.0005: PaperSettings: delay=0.0005 must be 0 or >= dt=0.001"),
    ("avr_delay = 0.0005", "settings.avr_delay=0.0005: PaperSettings: avr_delay=0.0005 must be 0 or >= dt=0.001"),
    ("wc_lp_budget = 0", "settings.wc_lp_budget=0: PaperSettings: wc_lp_budget=0 must be an integer >= 1"),
    ("t_step = 40.0", "settings.t_step=40.0: PaperSettings: t_step=40.0 must be < lfc_horizon=30.0"),
    ("t_step = 1.05", "settings.t_step=1.05: PaperSettings: t_step=1.05 must be an integer multiple of the 0.1 s step"),
    ("wc_tau = 0.3", "settings.wc_tau=0.3: PaperSettings: wc_tau=0.3 must divide wc_horizon - wc_t0"),
    ("settling_band = 1.5", "settings.settling_band=1.5: PaperSettings: settling_band=1.5 must be < 1"),
    # Magnitudes whose derived quantities overflow float64: refused by the spec reader, naming the setting.
    ("q_lambda = 1e-300", "settings.q_lambda=1e-300: must be 0 or of magnitude in [1e-12, 1e+12]"),
    ("K_i = 1e30", "settings.K_i=1e+30: must be 0 or of magnitude in [1e-12, 1e+12]"),
    ("lab_K_i = 1e30", "settings.lab_K_i=1e+30: must be 0 or of magnitude in [1e-12, 1e+12]"),
    ("noise_sample_time = 0.0105", "settings.noise_sample_time=0.0105: PaperSettings: noise_sample_time=0.0105 must "
                                   "be an integer multiple of dt=0.001"),
]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wc-campaign: error: "), err
    return err[0]


@pytest.mark.parametrize(("setting", "message"), BAD_SETTINGS, ids=[s for s, _ in BAD_SETTINGS])
def test_validate_and_run_reject_the_same_paper_settings(tmp_path, capsys, setting, message):
    path = tmp_path / "p.toml"
    path.write_text(PAPER.format(name='"p"', setting=setting))
    assert cli.main(["validate", str(path)]) == 2
    assert _one_error_line(capsys).startswith(f"wc-campaign: error: {path}: {message}")
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    assert _one_error_line(capsys).startswith(f"wc-campaign: error: {path}: {message}")
    assert not out.exists()


@pytest.mark.parametrize("setting", ["delay = 0.0205", "avr_delay = 0.0155"])
def test_a_fractional_delay_is_accepted(tmp_path, capsys, setting):
    # Off the dt grid but >= dt: the loops interpolate the delayed samples (controllers._delay).
    path = tmp_path / "p.toml"
    path.write_text(PAPER.format(name='"p"', setting=setting))
    assert cli.main(["validate", str(path)]) == 0
    assert f"{path}: ok: kind=paper" in capsys.readouterr().out


def test_a_key_is_matched_whole_in_the_message(tmp_path, capsys):
    # avr_q_order=1 is wrong and q_order=3 is fine: the error names avr_q_order, not q_order.
    path = tmp_path / "p.toml"
    path.write_text(PAPER.format(name='"p"', setting="q_order = 3\navr_q_order = 1"))
    assert cli.main(["validate", str(path)]) == 2
    assert f"{path}: settings.avr_q_order=1: " in _one_error_line(capsys)


def test_a_name_ending_in_a_newline_is_refused(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text(PAPER.format(name='"p\\n"', setting=""))
    assert cli.main(["validate", str(path)]) == 2
    assert f"{path}: campaign.name='p\\n': must be a non-empty name" in _one_error_line(capsys)


SWEEP = """\
[campaign]
name = "big_gain"
kind = "sweep"
[plant]
preset = "APPENDIX_A_LFC"
[loop]
dt = 0.01
horizon = 5.0
[[controllers]]
name = "Integral"
type = "integral"
K_i = 1e30
[[sources]]
name = "s"
type = "steps"
dP_L = 0.1
"""


def test_validate_and_run_reject_a_sweep_loop_that_cannot_be_built(tmp_path, capsys):
    # K_i = 1e30 overflows the matrix exponential; it used to pass validate and fail on a worker
    # with "Array must not contain infs or NaNs", naming no key. The spec reader refuses its magnitude.
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    message = f"wc-campaign: error: {path}: controllers.Integral.K_i=1e+30: must be 0 or of magnitude in"
    assert cli.main(["validate", str(path)]) == 2
    assert _one_error_line(capsys).startswith(message)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    assert _one_error_line(capsys).startswith(message)
    assert not out.exists()


UNSTABLE_NPZ = """\
[campaign]
name = "um"
kind = "sweep"

[plant]
model = "loop.npz"

[plant.signals]
dP_pv = "P_solar"
dP_L = "P_load"
df = "freq"

[[sources]]
name = "worst"
type = "worstcase"
budget = "test1"
"""


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 not a zip archive", b"\x93NUMPY truncated"])
def test_a_damaged_npz_is_one_line_naming_the_file(tmp_path, capsys, content):
    (tmp_path / "loop.npz").write_bytes(content)
    spec = tmp_path / "um.toml"
    spec.write_text(UNSTABLE_NPZ)
    assert cli.main(["validate", str(spec)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"wc-campaign: error: {spec}: plant.model='loop.npz': cannot be "
                                               "read as .npz"), err


def test_validate_never_gives_the_resume_hint(tmp_path, capsys, monkeypatch):
    from campaigns import kinds

    def broken(spec):
        raise RuntimeError("a bug in planning")

    monkeypatch.setattr(kinds.kind_handler("paper"), "plan", broken)
    spec = tmp_path / "p.toml"
    spec.write_text(PAPER.format(name='"p"', setting=""))
    assert cli.main(["validate", str(spec)]) == 1  # a failure of the code, not of the input
    err = capsys.readouterr().err.splitlines()
    assert err == ["wc-campaign: error: RuntimeError: a bug in planning (WC_CAMPAIGN_DEBUG=1 shows the traceback)"]
