"""Fuzzed campaign specs: every invalid spec is rejected with one line, never a traceback.

``wc-campaign validate FILE`` is the target (``campaigns.cli.main``, in-process for speed;
one check through the installed command). The contract (campaigns/cli.py): bad input exits
with status 2 and prints exactly one line ``wc-campaign: error: FILE: key=value: what`` on
stderr.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from campaigns import cli
from campaigns.spec import parse_spec
from campaigns.spec.spec_strategies import broken_campaign_specs, campaign_specs, spec_toml

SLOW = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
PREFIX = "wc-campaign: error: "


def _validate(path: Path, capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    code = cli.main(["validate", str(path)])
    out, err = capsys.readouterr()
    return code, out, err


def _assert_one_line_rejection(code: int, err: str, what: str) -> None:
    assert code == cli.EXIT_BAD_INPUT, f"{what}: exit {code}, stderr {err!r}"
    assert err.startswith(PREFIX), f"{what}: {err!r}"
    assert err.endswith("\n") and err.count("\n") == 1, f"{what}: not one line: {err!r}"
    assert "Traceback" not in err, what


@SLOW
@given(doc=campaign_specs())
def test_valid_specs_validate(doc, tmp_path, capsys):
    """Every spec drawn by campaign_specs() validates (exit 0, one ``FILE: ok: ...`` line)."""
    path = tmp_path / "spec.toml"
    path.write_text(spec_toml(doc), encoding="utf-8")
    code, out, err = _validate(path, capsys)
    assert code == 0, err
    assert out.count("\n") == 1 and ": ok: " in out and err == ""


@SLOW
@given(spec=broken_campaign_specs())
def test_every_invalid_spec_is_rejected_in_one_line(spec, tmp_path, capsys):
    """Each deliberately broken spec exits 2 with one line ``wc-campaign: error: ...`` naming
    the offending key (when the defect is about one key), and no traceback."""
    path = tmp_path / "spec.toml"
    path.write_bytes(spec.text)
    code, _, err = _validate(path, capsys)
    what = f"{spec.defect} ({spec.detail})"
    _assert_one_line_rejection(code, err, what)
    if spec.key is not None:
        assert spec.key in err, f"{what}: message does not name {spec.key!r}: {err!r}"


_SCALARS = st.one_of(
    st.booleans(), st.integers(-10**6, 10**6), st.floats(), st.text(st.characters(blacklist_categories=("Cs",)),
                                                                    max_size=8),
    st.sampled_from(["test1", "Integral", "DOBC", "dP_L", "V_ref", "box", "tv", "sweep", "paper", "pid", "dobc",
                     "noise", "worstcase", "steps", "APPENDIX_A_AVR", "PAPER_LAB", "APPENDIX_A_LFC", "observer"]))
_VALUES = st.recursive(_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.sampled_from(["H", "K_i", "dt", "name", "type", "zip"]), inner,
                                                 max_size=2)), max_leaves=5)
_KEYS = ["preset", "type", "base", "K_p", "K_d", "N", "structure", "budget", "input", "V_ref", "d", "set", "zip",
         "q_order", "replicates", "tables", "names", "seed", "lfc", "avr"]


def _nodes(doc, path=()):
    """Paths of every table and value in the document (list indices included)."""
    yield path
    children = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in children:
        yield from _nodes(v, path + (k,))


@st.composite
def _mutated(draw) -> str:
    """A valid spec with 1-3 random edits: a value replaced, a key deleted, a key added."""
    doc = draw(campaign_specs())
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _nodes(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for p in path[:-1]:
            parent = parent[p]
        op = draw(st.sampled_from(("replace", "delete", "add")))
        if op == "replace":
            parent[path[-1]] = draw(_VALUES)
        elif op == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(_KEYS))] = draw(_VALUES)
        if not doc:
            doc["campaign"] = {}
    return spec_toml(doc)


def _small(text: str) -> bool:
    """No replicate count above 1000: larger ones are valid but expand for minutes (see the
    documented finding below)."""

    def big(v):
        if isinstance(v, bool):
            return False
        if isinstance(v, int):
            return abs(v) > 1000
        if isinstance(v, dict):
            return any(big(x) for x in v.values())
        if isinstance(v, list):
            return len(v) > 20 or any(big(x) for x in v)
        return False

    doc = tomllib.loads(text)
    return not any(big(s.get("replicates")) for s in doc.get("sources", []) if isinstance(s, dict))


@SLOW
@given(text=_mutated())
def test_randomly_edited_specs_never_crash(text, tmp_path, capsys):
    """Any edit of a valid spec either still validates (exit 0) or is rejected in one line
    (exit 2): never a traceback, never the 'computation failed' status 1."""
    assume(_small(text))
    path = tmp_path / "spec.toml"
    path.write_text(text, encoding="utf-8")
    code, out, err = _validate(path, capsys)
    if code == 0:
        assert ": ok: " in out and err == ""
    else:
        _assert_one_line_rejection(code, err, text)


def test_installed_command_rejects_a_broken_spec_in_one_line(tmp_path):
    """Through the real entry point (a new interpreter): exit 2, one line, no traceback."""
    path = tmp_path / "broken.toml"
    path.write_text('[campaign]\nname = "x"\nkind = "sweep"\n[plant]\npreset = "APPENDIX_A_LFC"\n'
                    "[loop]\ndt = -0.01\n", encoding="utf-8")
    run = subprocess.run([sys.executable, "-c", "import sys; from campaigns.cli import main; sys.exit(main())",
                          "validate", str(path)], capture_output=True, text=True, timeout=120, check=False)
    _assert_one_line_rejection(run.returncode, run.stderr, "dt=-0.01")
    assert "dt=-0.01" in run.stderr


def test_documented_validate_has_no_size_limit():
    """Finding (issue 6): a spec's size is not bounded, and ``validate`` expands it item by item.

    ``replicates = 10**8`` on a noise source is accepted by the schema, and
    ``wc-campaign validate`` then builds every scenario (measured: 10**5 replicates take 6 s of
    CPU, so 10**8 takes hours and gigabytes; a 60 s timeout killed it). The same holds for a
    large grid. Only the schema step is run here; when a size limit is added (a SpecError
    naming ``sources.NAME.replicates``), turn this into a rejection test.
    """
    doc = {"campaign": {"name": "big", "kind": "sweep"}, "plant": {"preset": "APPENDIX_A_LFC"},
           "loop": {"dt": 0.01, "horizon": 5.0},
           "controllers": [{"name": "Integral", "type": "integral", "K_i": 0.2}],
           "sources": [{"name": "noise", "type": "noise", "input": "dP_L", "replicates": 10**8}]}
    spec = parse_spec(doc, "big.toml")
    assert spec.sources[0].replicates == 10**8


@pytest.mark.parametrize("text", [b"", b"\xef\xbb\xbf[campaign]\n", b"[campaign]\nname = 1e400\n", b"\x00"])
def test_degenerate_files(text, tmp_path, capsys):
    """Empty file, BOM, overflowing float, NUL byte: rejected in one line."""
    path = tmp_path / "odd.toml"
    path.write_bytes(text)
    code, _, err = _validate(path, capsys)
    _assert_one_line_rejection(code, err, repr(text))
