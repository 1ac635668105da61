"""User models in specs: module functions and .npz/.mat files, mapped signals, every bad reference in one line."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from campaigns import cli
from campaigns.kinds.scenarios import plan, run_chunk
from campaigns.spec import SpecError, load_spec, parse_spec, spec_to_dict
from campaigns.spec.user_models import load_plant_model
from controllers import lfc_dobc, lfc_loop

ROOT = Path(__file__).resolve().parents[1]

MODULE = '''
import control as ct
from controllers import Integral, lfc_dobc, lfc_loop
from plants import APPENDIX_A_LFC

def closed(H=1.0):
    """The built-in LFC DOBC loop under the user's own signal names."""
    p = APPENDIX_A_LFC.with_(H=H)
    c = lfc_loop(p, Integral(0.2), lfc_dobc(p)).continuous
    names = {"dP_pv": "P_solar", "dP_L": "P_load", "df": "freq"}
    return ct.ss(c.A, c.B, c.C, c.D, inputs=[names.get(n, n) for n in c.input_labels],
                 outputs=[names.get(n, n) for n in c.output_labels], name="mine")

def unstable():
    return ct.ss([[1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], inputs=["dP_pv", "dP_L"], outputs=["df"])

def discrete():
    return ct.c2d(closed(), 0.01)

def not_a_system():
    return 42
'''

SIGNALS = '[plant.signals]\ndP_pv = "P_solar"\ndP_L = "P_load"\ndf = "freq"\n'
SOURCE = '[[sources]]\nname = "worst"\ntype = "worstcase"\nbudget = "test1"\n'


def _spec(folder: Path, plant: str, rest: str = SOURCE) -> Path:
    (folder / "usermodels.py").write_text(MODULE)
    path = folder / "spec.toml"
    path.write_text(f'[campaign]\nname = "um"\nkind = "sweep"\n\n[plant]\n{plant}\n{rest}')
    return path


def _rows(spec) -> list[dict]:
    return [r for c in plan(spec).chunks for r in run_chunk(c).rows]


def _builtin_worst(controllers: str) -> dict[str, float]:
    doc = {"campaign": {"name": "b", "kind": "sweep"}, "plant": {"preset": "APPENDIX_A_LFC"},
           "controllers": [{"name": "Integral", "type": "integral", "K_i": 0.2},
                           {"name": "DOBC", "type": "dobc", "base": "Integral", "q_order": 3, "q_lambda": 0.01}],
           "sources": [{"name": "worst", "type": "worstcase", "budget": "test1"}]}
    return {r["controller"]: r["df_max"] for r in _rows(parse_spec(doc)) if r["controller"] in controllers}


def test_closed_loop_model_with_user_names_matches_the_builtin_loop_exactly(tmp_path):
    # Same matrices, same ZOH, same solver: the worst case must agree to the last bit.
    spec = load_spec(_spec(tmp_path, 'model = "usermodels:closed"\n' + SIGNALS))
    (row,) = _rows(spec)
    assert row["controller"] == "model" and row["df_max"] == _builtin_worst("DOBC")["DOBC"]


def test_model_parameters_are_gridable(tmp_path):
    path = _spec(tmp_path, 'model = "usermodels:closed"\n' + SIGNALS + "[plant.parameters]\nH = 1.0\n",
                 SOURCE + '\n[grid]\n"plant.parameters.H" = [1.0, 2.0]\n')
    rows = _rows(load_spec(path))
    assert [r["plant.parameters.H"] for r in rows] == [1.0, 2.0] and rows[1]["df_max"] < rows[0]["df_max"]


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_model_files_give_the_builtin_worst_case(tmp_path, suffix):
    c = lfc_loop(dobc=lfc_dobc()).continuous
    data = {"A": c.A, "B": c.B, "C": c.C, "D": c.D, "inputs": np.array(["P_solar", "P_load"]),
            "outputs": np.array(["freq"] + list(c.output_labels[1:]))}
    if suffix == ".npz":
        np.savez(tmp_path / "loop.npz", **data)
    else:
        from scipy.io import savemat

        savemat(tmp_path / "loop.mat", data)
    spec = load_spec(_spec(tmp_path, f'model = "loop{suffix}"\n' + SIGNALS))
    (row,) = _rows(spec)
    assert row["df_max"] == pytest.approx(_builtin_worst("DOBC")["DOBC"], rel=1e-12)


def _example(k_vi: float) -> dict[str, float]:
    doc = _example_doc()
    doc["plant"]["parameters"]["K_vi"] = k_vi
    return {r["controller"]: r["df_max"] for r in _rows(parse_spec(doc, base_dir=str(ROOT / "examples")))}


def test_open_plant_closed_by_the_spec_controllers_matches_the_paper_loop():
    # Example (b) with K_vi = 0 is the paper's microgrid; its droop sits inside the plant: the same
    # loop as lfc_loop at zero delay in another state realisation (1e-6 relative).
    assert _example(0.0) == pytest.approx(_builtin_worst("Integral DOBC"), rel=1e-6)
    battery, none = _example(0.04), _example(0.0)
    assert battery["DOBC"] < none["DOBC"] and battery["Integral"] < none["Integral"]


def _example_doc() -> dict:
    import tomllib

    doc = tomllib.loads((ROOT / "examples" / "pv_diesel_battery.toml").read_text())
    doc.pop("grid")
    return doc


BAD = [
    ('model = "nosuchmodule:closed"', "plant.model='nosuchmodule:closed': cannot import 'nosuchmodule'"),
    ('model = "usermodels:nosuch"', "plant.model='usermodels:nosuch': module 'usermodels' has no function 'nosuch'"),
    ('model = "usermodels:not_a_system"', "plant.model='usermodels:not_a_system': returned int"),
    ('model = "usermodels"', "plant.model='usermodels': must be 'package.module:function'"),
    ('model = "usermodels:closed"\n[plant.signals]\ndf = "frequency"', "plant.signals.df='frequency'"),
    ('model = "usermodels:closed"\n[plant.signals]\nfreq = "freq"', "plant.signals.freq='freq': not a harness signal"),
    ('model = "usermodels:closed"\n' + SIGNALS + "[plant.parameters]\nM = 2.0", "plant.parameters={'M': 2.0}"),
    ('model = "usermodels:unstable"', "plant.model='usermodels:unstable': every loop is unstable (1 of 1"),
    ('model = "usermodels:discrete"\n' + SIGNALS, "plant.model='usermodels:discrete': is a discrete model with dt=0.01"),
    ('model = "missing.npz"', "plant.model='missing.npz': no such file"),
    ('model = "bad.npz"', "plant.model='bad.npz': inconsistent matrices"),
    ('model = "usermodels:closed"\npreset = "APPENDIX_A_LFC"', "plant.preset"),
    ('model = "array.npz"', "plant.model='array.npz': is one .npy array (shape (2, 2)), not a .npz archive"),
    ('model = "empty.npz"', "plant.model='empty.npz': cannot be read as .npz (EOFError: "),
    ('model = "text.npz"', "plant.model='text.npz': cannot be read as .npz (ValueError: "),
    ('model = "cut.npz"', "plant.model='cut.npz': cannot be read as .npz (BadZipFile: "),
    ('model = "forged.npz"', "plant.model='forged.npz': cannot be read as .npz (MemoryError: "),
    ('model = "junk.npz"', "plant.model='junk.npz': A, B, C, D must be numeric matrices"),
    ('model = "notes.npz"', "plant.model='notes.npz': has no A, B, C, D"),
    ('model = "dt.npz"', "plant.model='dt.npz': dt (shape (2,)) must be one number"),
    ('model = "empty.mat"', "plant.model='empty.mat': cannot be read as .mat (MatReadError: "),
    ('model = "text.mat"', "plant.model='text.mat': cannot be read as .mat (MatReadError: "),
    ('model = "garbled.mat"', "plant.model='garbled.mat': cannot be read as .mat (TypeError: "),
    ('model = "v73.mat"', "plant.model='v73.mat': cannot be read as .mat (NotImplementedError: "),
]


def _zip(members: dict[str, bytes]) -> bytes:
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def _npy(value: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, value)
    return buffer.getvalue()


def _garbage_model_files() -> dict[str, bytes]:
    """Files named .npz/.mat that no reader takes as A, B, C, D: each one a user could hand over."""
    from scipy.io import savemat

    mat = io.BytesIO()
    savemat(mat, {"A": np.eye(2)})
    eye = _npy(np.eye(2))
    # A .npy header claiming 8 PB of float64: the reader's allocation fails before any byte is read.
    forged = b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (10" + b"0" * 14 + b",), }"
    # MATLAB's 128-byte header of a v7.3 file, whose body is HDF5 (loadmat reads up to v7).
    v73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(124) + b"\x00\x02IM\x89HDF\r\n\x1a\n"
    return {"array.npz": eye, "empty.npz": b"", "text.npz": b"A = [1 2; 3 4]\n", "cut.npz": _zip({"A.npy": eye})[:40],
            "forged.npz": _zip({"A.npy": forged.ljust(127) + b"\n"}), "junk.npz": _zip({k: b"junk" for k in "ABCD"}),
            "notes.npz": _zip({"notes.txt": b"A = eye(2)"}),
            "dt.npz": _zip({**{f"{k}.npy": eye for k in "ABCD"}, "dt.npy": _npy(np.ones(2))}),
            "empty.mat": b"", "text.mat": b"A = [1 2; 3 4]\n", "garbled.mat": mat.getvalue()[:128] + b"\xff" * 300,
            "v73.mat": v73}


@pytest.mark.parametrize(("plant", "text"), BAD, ids=[b[1].split(":")[0] + str(i) for i, b in enumerate(BAD)])
def test_bad_model_references_are_one_line_errors(tmp_path, capsys, plant, text):
    np.savez(tmp_path / "bad.npz", A=np.eye(2), B=np.ones((3, 1)), C=np.ones((1, 2)), D=np.zeros((1, 1)))
    for name, data in _garbage_model_files().items():
        (tmp_path / name).write_bytes(data)
    path = _spec(tmp_path, plant)
    # `show` reads the model but solves no grid point, so only validate and run can find every loop unstable.
    for command in ("validate", "run") if "every loop is unstable" in text else ("show", "validate", "run"):
        capsys.readouterr()
        code = cli.main([command, str(path), "--out", str(tmp_path / "out")] if command == "run" else [command, str(path)])
        err = capsys.readouterr().err
        assert code == cli.EXIT_BAD_INPUT, err
        assert err.count("\n") == 1 and str(path) in err and text in err, err


_REFS = st.one_of(
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=30),
    st.builds(lambda m, f: f"{m}:{f}", st.from_regex(r"[A-Za-z_][A-Za-z0-9_.]{0,12}", fullmatch=True),
              st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True)),
    st.from_regex(r"[a-z]{1,8}\.(npz|mat)", fullmatch=True),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ref=_REFS)
@example(ref="\x7f")  # found by hypothesis: a raw DEL made the spec itself invalid TOML
def test_fuzzed_model_references_are_rejected_in_one_line(tmp_path, capsys, ref):
    import json

    # JSON string escapes are TOML escapes, except that JSON leaves DEL (U+007F) raw, which a TOML
    # basic string refuses: escape it too, so every drawn reference reaches the model loader.
    literal = json.dumps(ref, ensure_ascii=False).replace("\x7f", "\\u007f")
    path = _spec(tmp_path, f"model = {literal}\n" + SIGNALS)
    capsys.readouterr()
    code = cli.main(["validate", str(path)])
    out, err = capsys.readouterr()
    if ref == "usermodels:closed":
        assert code == 0
        return
    assert code == cli.EXIT_BAD_INPUT and err.count("\n") == 1 and "plant." in err and "Traceback" not in err, err


# --------------------------------------------------------------------------- a changed model is another spec

HELPED = '''
from controllers import Integral, lfc_dobc, lfc_loop
from plants import APPENDIX_A_LFC
from inertia import H


def closed_loop():
    p = APPENDIX_A_LFC.with_(H=H)
    return lfc_loop(p, Integral(0.2), lfc_dobc(p)).continuous
'''

STEP = '[[sources]]\nname = "step"\ntype = "steps"\ndP_L = 0.1\n'


def _peak(folder: Path) -> float:
    import pandas as pd

    return float(pd.read_csv(folder / "results.csv")["df_max"].iloc[0])


def _changed_model_case(tmp_path: Path, kind: str):
    """A spec and a function that changes a file its model loads (a helper module, or the .mat itself)."""
    if kind == "module":
        (tmp_path / "mine.py").write_text(HELPED)
        (tmp_path / "inertia.py").write_text("H = 1.0\n")
        plant = 'model = "mine:closed_loop"'
        # Another size too: a change of content alone within one clock tick would leave the file's stat as it was.
        return plant, lambda: (tmp_path / "inertia.py").write_text("H = 2.000\n")
    from scipy.io import savemat

    def save(h: float) -> None:
        from plants import APPENDIX_A_LFC

        p = APPENDIX_A_LFC.with_(H=h)
        c = lfc_loop(p, dobc=lfc_dobc(p)).continuous
        savemat(tmp_path / "loop.mat", {"A": c.A, "B": c.B, "C": c.C, "D": c.D,
                                        "inputs": np.array(list(c.input_labels)),
                                        "outputs": np.array(list(c.output_labels))})

    save(1.0)
    return 'model = "loop.mat"', lambda: save(2.0)


def _builtin_step_peak(h: float) -> float:
    """The DOBC row of the built-in LFC loop at inertia ``h`` under the STEP source (the independent value)."""
    doc = {"campaign": {"name": "b", "kind": "sweep"}, "plant": {"preset": "APPENDIX_A_LFC", "H": h},
           "controllers": [{"name": "Integral", "type": "integral", "K_i": 0.2},
                           {"name": "DOBC", "type": "dobc", "base": "Integral", "q_order": 3, "q_lambda": 0.01}],
           "sources": [{"name": "step", "type": "steps", "dP_L": 0.1}]}
    return {r["controller"]: r["df_max"] for r in _rows(parse_spec(doc))}["DOBC"]


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("kind", ["module", "mat"])
def test_a_changed_model_file_is_recomputed_on_resume(tmp_path, capsys, monkeypatch, kind):
    plant, change = _changed_model_case(tmp_path, kind)
    (tmp_path / "spec.toml").write_text(f'[campaign]\nname = "um"\nkind = "sweep"\n\n[plant]\n{plant}\n{STEP}')
    monkeypatch.chdir(tmp_path)
    run = ("run", "spec.toml", "--workers", "1", "--quiet", "--out")
    assert _cli(capsys, *run, "out")[0] == 0
    before = _peak(tmp_path / "out")
    # results.csv keeps float64 round-trip digits; the two loops are built by different code paths: 1e-9 relative.
    assert before == pytest.approx(_builtin_step_peak(1.0), rel=1e-9)
    code, out, _ = _cli(capsys, *run, "out", "--resume")
    assert code == 0 and "0 chunks computed, 1 chunks resumed" in out, out
    change()
    # The edit changes the spec hash but not the study: --resume recomputes every chunk.
    code, out, _ = _cli(capsys, *run, "out", "--resume")
    assert code == 0 and "1 chunks computed" in out and "resumed" not in out, out
    # Twice the inertia: the recomputed row is the edited model's, as the built-in plant with H = 2 gives it.
    assert _peak(tmp_path / "out") == pytest.approx(_builtin_step_peak(2.0), rel=1e-9)
    assert _peak(tmp_path / "out") < 0.9 * before
    # Unchanged since that run: --resume resumes again.
    again = _cli(capsys, *run, "out", "--resume")
    assert again[0] == 0 and "0 chunks computed, 1 chunks resumed" in again[1], again
    import json

    files = json.loads((tmp_path / "out" / "manifest.json").read_text())["spec"]["plant"]["files"]
    assert sorted(files) == (["inertia.py", "mine.py"] if kind == "module" else ["loop.mat"])


def test_a_spec_pinning_files_refuses_other_content(tmp_path, capsys, monkeypatch):
    plant, change = _changed_model_case(tmp_path, "module")
    (tmp_path / "spec.toml").write_text(f'[campaign]\nname = "um"\nkind = "sweep"\n\n[plant]\n{plant}\n{STEP}')
    monkeypatch.chdir(tmp_path)
    code, shown, _ = _cli(capsys, "show", "spec.toml")
    assert code == 0 and '"inertia.py" = "' in shown
    (tmp_path / "pinned.toml").write_text(shown)
    assert _cli(capsys, "validate", "pinned.toml")[0] == 0
    change()
    code, _, err = _cli(capsys, "validate", "pinned.toml")
    assert code == cli.EXIT_BAD_INPUT and err.count("\n") == 1, err
    assert "pinned.toml: plant.files.inertia.py=" in err and "the file has changed" in err


# --------------------------------------------------------------------------- unstable points are rows

SCALAR = '''
import control as ct


def scalar(a=-1.0):
    """d(df)/dt = a df + dP_pv + dP_L: stable for a < 0, spectral radius exp(a dt) at dt."""
    return ct.ss([[a]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], inputs=["dP_pv", "dP_L"], outputs=["df"])
'''


def _scalar_spec(tmp_path: Path, values: list[float]) -> Path:
    (tmp_path / "scalar.py").write_text(SCALAR)
    path = tmp_path / "scalar.toml"
    path.write_text('[campaign]\nname = "sc"\nkind = "sweep"\n\n[plant]\nmodel = "scalar:scalar"\n'
                    f'[plant.parameters]\na = -1.0\n\n[loop]\ndt = 0.001\nhorizon = 30.0\n\n{STEP}\n'
                    f'[grid]\n"plant.parameters.a" = {values!r}\n')
    return path


def test_unstable_grid_points_of_a_user_model_are_rows(tmp_path, capsys):
    path = _scalar_spec(tmp_path, [-1.0, 0.5])
    assert cli.main(["run", str(path), "--workers", "1", "--quiet", "--out", str(tmp_path / "out")]) == 0, \
        capsys.readouterr().err
    import pandas as pd

    stable, unstable = pd.read_csv(tmp_path / "out" / "results.csv").to_dict("records")
    # 1/(s+1) under a 0.1 step at t = 1 s: peak 0.1 (1 - e^-29) at t = 30 s, exact at the ZOH samples.
    assert stable["stable"] and stable["df_max"] == pytest.approx(0.1, rel=1e-9)
    # ZOH maps the pole a to exp(a dt); 1e-9 relative covers the 10 digits of the CSV.
    assert not unstable["stable"] and unstable["spectral_radius"] == pytest.approx(np.exp(0.5e-3), rel=1e-9)
    assert np.isnan(unstable["df_max"])


def test_a_user_model_with_every_point_unstable_is_refused(tmp_path, capsys):
    path = _scalar_spec(tmp_path, [0.5, 2.0])
    assert cli.main(["validate", str(path)]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}: plant.model='scalar:scalar': every loop is unstable (2 of 2" in err
    assert f"spectral radius={np.exp(0.5e-3):.6g}" in err, err


# --------------------------------------------------------------------------- a model module is code that runs

TOP_LEVEL = [
    ("import sys\nsys.exit(0)\n", "importing 'boom' called sys.exit(0)"),
    ("raise KeyboardInterrupt\n", "importing 'boom' raised KeyboardInterrupt"),
    ("raise RuntimeError('no licence server')\n", "importing 'boom' raised RuntimeError: no licence server"),
    ("def model():\n    raise SystemExit(3)\n", "calling boom:model called sys.exit(3)"),
    ("def model():\n    raise ZeroDivisionError('x')\n", "calling boom:model raised ZeroDivisionError: x"),
]


@pytest.mark.parametrize(("code", "text"), TOP_LEVEL, ids=[t[1].split(" ")[-1] for t in TOP_LEVEL])
@pytest.mark.parametrize("command", ["show", "validate", "run"])
def test_whatever_a_model_module_raises_or_exits_with_is_one_line(tmp_path, capsys, code, text, command):
    import re

    # A module name of its own: this process keeps every module it imported (Python's import cache).
    name = "boom_" + re.sub(r"\W", "_", tmp_path.name)
    text = text.replace("boom", name)
    (tmp_path / f"{name}.py").write_text(code)
    path = tmp_path / "boom.toml"
    path.write_text(f'[campaign]\nname = "b"\nkind = "sweep"\n\n[plant]\nmodel = "{name}:model"\n\n{STEP}')
    args = [command, str(path)] + (["--out", str(tmp_path / "out")] if command == "run" else [])
    capsys.readouterr()
    assert cli.main(args) == cli.EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and f"{path}: plant.model='{name}:model': {text}" in err, err
    assert not (tmp_path / "out").exists() and "resume" not in err


def test_a_worker_refuses_a_model_file_changed_since_the_spec_was_read(tmp_path):
    import pickle
    import subprocess
    import sys

    plant, change = _changed_model_case(tmp_path, "module")
    (tmp_path / "spec.toml").write_text(f'[campaign]\nname = "um"\nkind = "sweep"\n\n[plant]\n{plant}\n{STEP}')
    spec = load_spec(tmp_path / "spec.toml")
    change()
    # What a worker process does with the pickled spec: import the model anew and compare its files.
    worker = "import pickle, sys\nfrom campaigns.spec.user_models import load_plant_model\n" \
             "load_plant_model(pickle.loads(sys.stdin.buffer.read()))\n"
    done = subprocess.run([sys.executable, "-c", worker], input=pickle.dumps(spec.plant), capture_output=True,
                          timeout=120)
    assert done.returncode == 1 and b"SpecError: files.inertia.py=" in done.stderr
    assert b"the file has changed" in done.stderr


@pytest.mark.parametrize("kind", ["module", "mat"])
def test_one_process_loads_an_edited_model_again(tmp_path, kind):
    plant, change = _changed_model_case(tmp_path, kind)
    path = tmp_path / "spec.toml"
    path.write_text(f'[campaign]\nname = "um"\nkind = "sweep"\n\n[plant]\n{plant}\n{STEP}')
    before = load_spec(path)
    (row_before,) = _rows(before)
    change()
    after = load_spec(path)
    (row_after,) = _rows(after)
    assert after.plant.files != before.plant.files and spec_to_dict(after) != spec_to_dict(before)
    # Same process, edited file: the H = 2 loop, exactly as the built-in plant with H = 2 gives it.
    builtin = _builtin_step_peak(2.0)
    # The module case is the built-in loop's own matrices (exact); the .mat holds them in float64 (exact too).
    assert row_after["df_max"] == pytest.approx(builtin, rel=1e-12) and row_after["df_max"] < 0.9 * row_before["df_max"]
    with pytest.raises(SpecError, match=r"^files\..*: the file has changed"):
        load_plant_model(before.plant)  # the old spec object names content that is gone


def test_a_nominal_module_is_fingerprinted_with_the_plant(tmp_path):
    import hashlib

    (tmp_path / "first_order.py").write_text(
        "import control as ct\n\n\ndef plant():\n"
        "    return ct.ss([[-1.0]], [[1.0, 1.0, 1.0]], [[1.0]], [[0.0, 0.0, 0.0]], inputs=['dP_pv', 'dP_L', 'u'],"
        " outputs=['df'])\n")
    (tmp_path / "nominal_model.py").write_text("import control as ct\n\n\ndef g():\n    return ct.tf([1.0], [1.0, 1.0])\n")
    path = tmp_path / "open.toml"
    path.write_text('[campaign]\nname = "o"\nkind = "sweep"\n\n[plant]\nmodel = "first_order:plant"\n'
                    'nominal = "nominal_model:g"\n\n[[controllers]]\nname = "Integral"\ntype = "integral"\nK_i = 0.2\n\n'
                    '[[controllers]]\nname = "DOBC"\ntype = "dobc"\nbase = "Integral"\nq_order = 1\nq_lambda = 0.05\n\n'
                    + STEP)
    files = dict(load_spec(path).plant.files)
    assert files == {name: hashlib.sha256((tmp_path / name).read_bytes()).hexdigest()
                     for name in ("first_order.py", "nominal_model.py")}
