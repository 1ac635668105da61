"""The campaign-spec strategies: valid documents round-trip, broken ones say what they broke."""

from __future__ import annotations

import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import InvalidArgument

from campaigns.spec import spec_strategies
from campaigns.kinds import CAMPAIGN_KINDS
from campaigns.spec.spec_strategies import SPEC_DEFECTS, _typo, _valid_keys, broken_campaign_specs, campaign_specs, spec_toml


def test_exports_resolve():
    """Every name in ``__all__`` exists, once."""
    assert len(set(spec_strategies.__all__)) == len(spec_strategies.__all__)
    assert [n for n in spec_strategies.__all__ if not hasattr(spec_strategies, n)] == []


def test_kinds_are_the_registered_handlers():
    """The default kinds are the handlers of campaigns.kinds (built from the real registry, not a copy)."""
    seen = set()

    @settings(max_examples=30, database=None, deadline=None)
    @given(campaign_specs())
    def draw(doc):
        seen.add(doc["campaign"]["kind"])

    draw()
    assert seen <= set(CAMPAIGN_KINDS) and len(seen) >= 2


@pytest.mark.parametrize("key", ["campaign", "dt", "q_lambda", "limit", "tables", "K_i", "H"])
def test_typos_are_never_valid_keys(key):
    """A drawn misspelling is close to the key (same length ± 1) and is no key of the spec."""
    typo = _typo(key, _valid_keys())
    assert typo not in _valid_keys() and abs(len(typo) - len(key)) <= 1 and typo != key


@given(campaign_specs())
def test_spec_toml_round_trips(doc):
    """spec_toml writes TOML that tomllib reads back to the same document."""
    assert tomllib.loads(spec_toml(doc)) == doc


@settings(deadline=None)
@given(broken_campaign_specs())
def test_broken_specs_say_what_they_broke(spec):
    """Each broken spec names its defect; the text is bytes (UTF-8 except non_utf8)."""
    assert spec.defect in SPEC_DEFECTS and spec.detail
    if spec.defect != "non_utf8":
        spec.text.decode("utf-8")


@pytest.mark.parametrize("defect", SPEC_DEFECTS)
def test_every_defect_can_be_drawn(defect):
    """No defect in SPEC_DEFECTS is dead code: each one is drawn for some document."""
    seen = []

    @settings(max_examples=5, database=None, deadline=None,
              suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
    @given(broken_campaign_specs(defects=(defect,)))
    def draw(spec):
        seen.append(spec.defect)

    draw()
    assert seen and set(seen) == {defect}


@pytest.mark.parametrize(("make", "text"), [
    pytest.param(lambda: campaign_specs(kinds=("batch",)), "kinds='batch'", id="kind-unknown"),
    pytest.param(lambda: broken_campaign_specs(defects=("typo",)), "defects='typo'", id="defect-unknown"),
])
def test_bad_arguments_fail_early_naming_the_value(make, text):
    """Strategy arguments are checked when the strategy is built, with ``name=value`` in the message."""
    with pytest.raises(InvalidArgument) as info:
        make()
    assert text in str(info.value)
