"""Spec value readers: every numeric key of every spec section refuses non-finite and overflowing numbers.

One table over the resolved shipped specs (every default filled in), one per campaign kind and
source type: each numeric field, set to a value whose derived quantities overflow float64, must
give ``validate`` exit 2 and one line naming the file, the key and the value.
"""

from __future__ import annotations

import copy
import math
import re

import pytest

from campaigns import cli
from campaigns.spec.values import MAX_MAGNITUDE, MIN_MAGNITUDE, SpecError, number
from campaigns.spec.spec_files import resolve_spec
from campaigns.spec.toml_io import spec_to_dict, to_toml

SPECS = ("sweep", "avr_reference", "tune", "table3")
"""One shipped spec per kind (sweep, tune, paper) and per source type (steps, noise, worst case)."""
BAD = (1e308, -1e13, 1e-300)


def _numeric_paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _numeric_paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _numeric_paths(v, (*prefix, i))
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield prefix


def _cases():
    for name in SPECS:
        doc = spec_to_dict(resolve_spec(name))
        for path in _numeric_paths(doc):
            yield pytest.param(name, doc, path, id=f"{name}:{'.'.join(map(str, path))}")


@pytest.mark.parametrize(("name", "doc", "path"), list(_cases()))
def test_every_numeric_key_refuses_overflowing_numbers(tmp_path, capsys, name, doc, path):
    key = [p for p in path if isinstance(p, str)][-1]
    for value in BAD:
        bad = copy.deepcopy(doc)
        node = bad
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = value
        spec = tmp_path / f"{name}.toml"
        spec.write_text(to_toml(bad))
        assert cli.main(["validate", str(spec)]) == 2, (path, value)
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"wc-campaign: error: {spec}: "), (path, value, err)
        assert key in err[0] and repr(value) in err[0], (path, value, err)


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 1e308, -1e13, 1e-13, -1e-300, 5e-324],
                         ids=["inf", "-inf", "nan", "1e308", "-1e13", "1e-13", "-1e-300", "denormal"])
def test_number_refuses(value):
    with pytest.raises(SpecError, match=f"^k={re.escape(repr(value))}: must be"):
        number("k", value)


@pytest.mark.parametrize("value", [0, 0.0, MAX_MAGNITUDE, -MAX_MAGNITUDE, MIN_MAGNITUDE, -MIN_MAGNITUDE, 1e-9, 3])
def test_number_admits(value):
    # The bounds themselves and zero are admitted, unchanged.
    assert number("k", value) == value
