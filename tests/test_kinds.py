"""Campaign kinds are handlers; runner and CLI dispatch through them, never on kind strings."""

import ast
from pathlib import Path

import pytest

from campaigns.kinds import CAMPAIGN_KINDS, CampaignKind, kind_handler, register_kind
from campaigns.spec import SpecError, resolve_spec, shipped_specs

ROOT = Path(__file__).resolve().parents[1]
# One shipped campaign of every kind (planning a paper spec touches no table function).
EXAMPLES = {"sweep": "avr_reference", "stress": "stress", "paper": "table4", "tune": "tune"}


@pytest.mark.parametrize("kind", list(CAMPAIGN_KINDS))
def test_every_kind_plans_a_shipped_spec(kind):
    spec = resolve_spec(EXAMPLES[kind])
    assert spec.kind == kind
    handler = kind_handler(kind)
    plan = handler.plan(spec)
    if plan.tasks:
        assert plan.total == sum(plan.weights.values()) and len(plan.tasks) == len(plan.weights)
        # Every task has an expected cost for the ETA (sizing's per-row or per-table seconds).
        assert set(plan.seconds) == set(plan.weights) and all(v >= 0 for v in plan.seconds.values())
    else:  # adaptive (tune): tasks are decided as results arrive; total is the most it may compute
        assert plan.total > 0 and not plan.weights
    assert callable(handler.task) and handler.unit in ("rows", "tasks", "evaluations")
    assert handler.summary(spec, plan).startswith(f"kind={kind}")


def test_every_shipped_spec_names_a_registered_kind():
    for name in shipped_specs():
        assert resolve_spec(name).kind in CAMPAIGN_KINDS


@pytest.mark.parametrize("module", ["campaigns/runner.py", "campaigns/cli.py", "campaigns/sizing.py"])
def test_runner_and_cli_never_compare_kind_strings(module):
    tree = ast.parse((ROOT / module).read_text())
    hits = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Compare)
            and any(isinstance(x, ast.Attribute) and x.attr == "kind" for x in [n.left, *n.comparators])]
    assert hits == []


def test_unknown_kind_and_double_registration_are_refused():
    with pytest.raises(SpecError, match="campaign.kind='batch'"):
        kind_handler("batch")
    with pytest.raises(ValueError, match="already registered"):
        register_kind(CAMPAIGN_KINDS["sweep"])
    assert all(isinstance(h, CampaignKind) for h in CAMPAIGN_KINDS.values())


def test_table3_is_planned_as_one_task_per_test():
    from campaigns.kinds.table3 import TABLE3_TESTS

    plan = kind_handler("paper").plan(resolve_spec("table3"))
    assert [t.id for t in plan.tasks] == [f"table3-{t.test}" for t in TABLE3_TESTS]
    # The table's expected time is shared equally by its 16 tests.
    assert len(set(plan.seconds.values())) == 1 and sum(plan.seconds.values()) > 16 * 0.5


def test_a_resumed_paper_run_merges_the_stored_table3_parts_byte_for_byte(tmp_path):
    from test_store_cli import TINY_PAPER

    from campaigns.runner import run_campaign

    spec_file = tmp_path / "tiny3.toml"
    spec_file.write_text(TINY_PAPER)
    spec, out = resolve_spec(str(spec_file)), tmp_path / "out"
    first = run_campaign(spec, out, workers=1)
    files = {n: (out / n).read_bytes() for n in ("results.csv", "worstcase.csv", "worstcase_trajectories.csv",
                                                 "paper_comparison.csv", "results_long.csv")}
    again = run_campaign(spec, out, workers=1, resume=True)
    # Every one of the 16 per-test chunks is reused; the merged tables (solve times included,
    # they are stored in the chunks) are the same bytes.
    assert (first.computed, again.computed, again.skipped) == (16, 0, 16)
    assert {n: (out / n).read_bytes() for n in files} == files


def test_every_kind_has_a_spec_half_and_a_handler_and_the_paper_tables_match():
    from campaigns.kinds import PAPER_TABLES
    from campaigns.spec import KIND_SPECS, PAPER_TABLE_NAMES

    # The spec validates kinds and campaign.tables from its own tables; the kinds compute them.
    assert list(KIND_SPECS) == list(CAMPAIGN_KINDS) == ["sweep", "stress", "paper", "tune"]
    assert tuple(PAPER_TABLES) == PAPER_TABLE_NAMES
