"""reports.sections: each kind's section module registers its sections; html assembles them in position order."""

import pytest

import reports  # noqa: F401  (imports every section module)
from reports.sections import SECTIONS, make_section, register_section, registered_sections, text_block

# The report's order before the sections moved out of html.py (a report reads the same), with the
# replay of channels sources (reports.replay) before the worst scenarios.
ORDER = ["paper-summary", "table1", "table2", "table3", "table4", "hardware", "paper-other", "worstcase-trajectories",
         "summary", "limits", "stress-summary", "heatmap", "margins", "replay", "worst-scenarios", "tune", "benchmarks",
         "other-traces", "all-results", "provenance"]


def test_registered_sections_keep_the_report_order():
    assert [r.name for r in registered_sections()] == ORDER
    assert {r.make.__module__ for r in registered_sections()} == {"reports.html", "reports.limits", "reports.paper",
                                                                "reports.replay", "reports.stress", "reports.tune"}


def test_a_section_name_is_registered_once_with_a_hint_for_a_typo():
    with pytest.raises(ValueError, match="report section='tune' is already registered"):
        register_section("tune", lambda b: None, 1)
    with pytest.raises(ValueError, match="did you mean 'heatmap'"):
        SECTIONS.lookup("heatmpa")


def test_a_section_without_blocks_is_left_out():
    assert make_section("x", "X", [None, None]) is None
    section = make_section("x", "X", [None, text_block("kept")])
    assert [b.value for b in section.blocks] == ["kept"]
