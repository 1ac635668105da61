"""Tests of the HTML report built from synthetic campaign folders."""

from __future__ import annotations

import ast
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest_report import TESTS, XSS, write_paper_campaign, write_user_campaign

import reports
from reports import ReportInputError, UnsafePathError, figures, render_report, safe_child, safe_name, tables

ESCAPED_XSS = "&lt;script&gt;alert(1)&lt;/script&gt;"
PAPER_SECTIONS = ["provenance", "paper-summary", "table1", "table2", "table3", "table4", "hardware",
                  "worstcase-trajectories", "benchmarks", "all-results"]
USER_SECTIONS = ["provenance", "summary", "worst-scenarios", "margins"]


class _Outline(HTMLParser):
    """Collect section ids, body rows of each section's tables and all ids."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.sections: list[str] = []
        self.rows: dict[str, list[list[str]]] = {}
        self.row_classes: dict[str, list[str]] = {}
        self.ids: list[str] = []
        self._section = ""
        self._in_tbody = False
        self._cell: list[str] | None = None
        self._row: list[str] = []

    def handle_starttag(self, tag, attrs):
        attr = dict(attrs)
        if "id" in attr:
            self.ids.append(attr["id"])
        if tag == "section":
            self._section = attr.get("id", "")
            self.sections.append(self._section)
        elif tag == "tbody":
            self._in_tbody = True
        elif tag == "tr" and self._in_tbody:
            self._row = []
            self.row_classes.setdefault(self._section, []).append(attr.get("class") or "")
        elif tag == "td" and self._in_tbody:
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "tbody":
            self._in_tbody = False
        elif tag == "td" and self._cell is not None:
            self._row.append("".join(self._cell))
            self._cell = None
        elif tag == "tr" and self._in_tbody:
            self.rows.setdefault(self._section, []).append(self._row)

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _outline(page: str) -> _Outline:
    parser = _Outline()
    parser.feed(page)
    return parser


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory) -> Path:
    return render_report(write_paper_campaign(tmp_path_factory.mktemp("paper")))


@pytest.fixture(scope="module")
def user_report(tmp_path_factory) -> Path:
    return render_report(write_user_campaign(tmp_path_factory.mktemp("user")))


def _minimal(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "manifest.json").write_text(json.dumps({"campaign": "tiny", "seed": 1}), encoding="utf-8")
    pd.DataFrame({"campaign": ["tiny"], "case": ["B"], "scenario": ["s1"], "controller": ["DOBC"],
                  "df_max": [0.1]}).to_csv(folder / "results.csv", index=False)
    return folder


# --- content --------------------------------------------------------------------------------

def test_paper_report_is_written_with_every_section(paper_report):
    assert paper_report.name == "report.html"
    assert _outline(paper_report.read_text(encoding="utf-8")).sections == PAPER_SECTIONS


def test_user_report_has_summary_traces_and_margins(user_report):
    page = user_report.read_text(encoding="utf-8")
    assert _outline(page).sections == USER_SECTIONS
    assert "Budget margin over the stress grid" in page


def test_minimal_folder_has_only_sections_with_data(tmp_path):
    page = render_report(_minimal(tmp_path / "c")).read_text(encoding="utf-8")
    assert _outline(page).sections == ["provenance", "summary"]
    assert "<svg" not in page


def test_provenance_shows_manifest(paper_report):
    rows = _outline(paper_report.read_text(encoding="utf-8")).rows["provenance"]
    flat = {r[0]: r[1] for r in rows if len(r) >= 2}
    assert flat["spec_hash"] == "0123abcd"
    assert flat["seed"] == "7"
    assert flat["duration"] == "0:02:30"
    assert flat["python-control"] == "0.10.2"
    assert flat["Q.order"] == "3"


def test_table3_has_one_row_per_test_in_order(paper_report):
    outline = _outline(paper_report.read_text(encoding="utf-8"))
    rows = outline.rows["table3"]
    assert [r[0] for r in rows] == TESTS
    assert len(rows) == 16
    # test7 is the synthetic mismatch: highlighted, and its reason is shown.
    assert outline.row_classes["table3"][6] == "mismatch"
    assert "off by 0.01 Hz" in rows[6]


def test_table3_without_paper_comes_from_worstcase(tmp_path):
    folder = _minimal(tmp_path / "c")
    shutil.copy(write_paper_campaign(tmp_path / "p") / "worstcase.csv", folder / "worstcase.csv")
    outline = _outline(render_report(folder).read_text(encoding="utf-8"))
    assert "table3" in outline.sections
    assert len(outline.rows["table3"]) == 16


def test_mismatches_are_highlighted_with_reason(paper_report):
    outline = _outline(paper_report.read_text(encoding="utf-8"))
    table4 = dict(zip(map(tuple, outline.rows["table4"]), outline.row_classes["table4"], strict=True))
    (row, cls), = [(r, c) for r, c in table4.items() if "settling_time" in r]
    assert cls == "mismatch"
    assert "ringing droop mode; ±5 % band" in row
    assert "unavailable" in outline.row_classes["table2"]


def test_benchmarks_table_present(paper_report):
    rows = _outline(paper_report.read_text(encoding="utf-8")).rows["benchmarks"]
    assert rows == [["step_batch", "B", "0.01", "0.7", "70", "vs. control.forced_response"]]


def test_user_summary_worst_first_per_controller(user_report):
    outline = _outline(user_report.read_text(encoding="utf-8"))
    rows = outline.rows["summary"]
    dobc = rows[:4]
    # Unstable "severe" first, then df_max descending.
    assert [r[0] for r in dobc] == ["severe", XSS, "gust a", "mild"]
    assert outline.row_classes["summary"][0] == "unstable"


# --- safety ---------------------------------------------------------------------------------

@pytest.mark.parametrize("report", ["paper_report", "user_report"])
def test_report_is_self_contained(report, request):
    page = request.getfixturevalue(report).read_text(encoding="utf-8")
    assert "<script" not in page.lower()
    assert "<link" not in page.lower()
    assert "@import" not in page
    assert not re.search(r"""\b(?:src|href)\s*=\s*["']?\s*(?:[a-z][a-z0-9+.-]*:|//)""", page, re.I)
    assert "http://" not in page and "https://" not in page
    assert all(href.startswith("#") for href in re.findall(r'href="([^"]*)"', page))


@pytest.mark.parametrize("report", ["paper_report", "user_report"])
def test_hostile_names_are_escaped(report, request):
    page = request.getfixturevalue(report).read_text(encoding="utf-8")
    assert XSS not in page
    assert ESCAPED_XSS in page


@pytest.mark.parametrize("report", ["paper_report", "user_report"])
def test_element_ids_are_unique(report, request):
    ids = _outline(request.getfixturevalue(report).read_text(encoding="utf-8")).ids
    assert len(ids) == len(set(ids))


def test_autoescape_is_on():
    from reports.html import _environment

    env = _environment()
    assert env.from_string("{{ x }}").render(x=XSS) == ESCAPED_XSS


def test_reports_imports_no_computing_package():
    forbidden = {"campaigns", "worstcase", "controllers", "plants"}
    for path in Path(reports.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & forbidden, path.name


def test_public_api_matches_all():
    for mod in (reports, reports.html, figures, tables, reports.campaign, reports._paths):
        assert all(hasattr(mod, name) for name in mod.__all__), mod.__name__
    assert "render_report" in reports.__all__


# --- determinism ----------------------------------------------------------------------------

def test_second_render_is_byte_identical(paper_report, tmp_path):
    # One second render covers both ways it could differ: the copy holds the
    # first report.html (which must not feed back) and sits at another path
    # (no absolute path, no clock, no random id may reach the page).
    copy = shutil.copytree(paper_report.parent, tmp_path / "elsewhere")
    assert render_report(copy).read_bytes() == paper_report.read_bytes()


# --- paths ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["../x", "/etc/passwd", "..", ".", "", "a/b", "a\\b", "C:x", "a\x00b"],
                         ids=["dotdot", "absolute", "parent", "current", "empty", "slash", "backslash",
                              "drive", "nul"])
def test_safe_child_rejects_escaping_names(tmp_path, name):
    with pytest.raises(UnsafePathError, match="name="):
        safe_child(tmp_path, name)


def test_safe_child_accepts_and_sanitises(tmp_path):
    assert safe_child(tmp_path, "a b") == tmp_path / "a_b"
    assert safe_child(tmp_path, "report.html") == tmp_path / "report.html"


def test_safe_child_rejects_symlink_out(tmp_path):
    (tmp_path / "inside").mkdir()
    (tmp_path / "inside" / "link").symlink_to(tmp_path)
    with pytest.raises(UnsafePathError, match="outside"):
        safe_child(tmp_path / "inside", "link")


@pytest.mark.parametrize(("name", "expected"), [
    ("a b", "a_b"), ("../x", "___x"), (".hidden", "_hidden"), (XSS, "_script_alert_1___script_"),
    ("test16_DOBC_box", "test16_DOBC_box"),
])
def test_safe_name_neutralises(name, expected):
    assert safe_name(name) == expected


def test_safe_name_keeps_long_names_distinct():
    a, b = safe_name("x" * 300 + "a"), safe_name("x" * 300 + "b")
    assert a != b and len(a) < 255


# --- bad input ------------------------------------------------------------------------------

def test_missing_manifest_is_an_error(tmp_path):
    folder = _minimal(tmp_path / "c")
    (folder / "manifest.json").unlink()
    with pytest.raises(ReportInputError, match="manifest.json"):
        render_report(folder)


def test_missing_results_is_an_error(tmp_path):
    folder = _minimal(tmp_path / "c")
    (folder / "results.csv").unlink()
    with pytest.raises(ReportInputError, match="results.csv"):
        render_report(folder)


def test_missing_contract_column_is_named(tmp_path):
    folder = _minimal(tmp_path / "c")
    pd.DataFrame({"test": ["test1"], "controller": ["DOBC"]}).to_csv(folder / "worstcase.csv", index=False)
    with pytest.raises(ReportInputError, match="peak_hz"):
        render_report(folder)


# --- figures --------------------------------------------------------------------------------

def test_long_trace_is_thinned_but_keeps_its_peak():
    t = np.linspace(0, 20, 20001)
    y = np.sin(7 * t)
    y[12345] = 5.0
    svg = figures.frequency_response_svg(pd.DataFrame({"t": t, "DOBC:df": y}), "long", "k1")
    assert len(svg) < 200_000
    xs, ys = figures._decimate(t, y)
    assert len(xs) <= 2002 and ys.max() == 5.0 and ys.min() == y.min()


def test_dollar_and_underscore_names_render_as_text():
    frame = pd.DataFrame({"t": [0.0, 1.0], "cost $x$:df": [0.0, 1.0], "_hidden:df": [1.0, 0.0]})
    svg = figures.frequency_response_svg(frame, "a $b$ title", "k2")
    assert "cost $x$" in svg and "_hidden" in svg


def test_figure_key_must_be_safe():
    with pytest.raises(ValueError, match="key="):
        figures.figure_to_svg(None, 'x" onload="y', "")


def test_format_value_table():
    cases = [(None, "—"), (np.nan, "—"), ("", "—"), (True, "yes"), (3, "3"), (0.123456, "0.1235"),
             (float("inf"), "∞"), ("text", "text")]
    assert [tables.format_value(v) for v, _ in cases] == [e for _, e in cases]


# --- odd but valid folders ------------------------------------------------------------------

def _edge_empty(folder: Path) -> None:
    pd.DataFrame(columns=["campaign", "case", "scenario", "controller"]).to_csv(folder / "results.csv", index=False)


def _edge_unstable(folder: Path) -> None:
    pd.DataFrame({"campaign": "c", "case": "B", "scenario": ["s1", "s2", "s3"], "controller": "X",
                  "df_max": [np.inf, np.nan, 1.0], "stable": [False, None, True]}).to_csv(
        folder / "results.csv", index=False)


def _edge_margins_no_grid(folder: Path) -> None:
    pd.DataFrame({"controller": ["A", "B"], "margin": [1.0, 2.0]}).to_csv(folder / "margins.csv", index=False)


def _edge_worstcase_nan(folder: Path) -> None:
    pd.DataFrame({"test": ["test1"], "controller": ["D"], "set": ["box"], "peak_hz": [np.nan],
                  "t_peak_s": [1.0], "bound_hz": [np.nan], "method": ["lp"], "solve_s": [0.1]}).to_csv(
        folder / "worstcase.csv", index=False)


@pytest.mark.parametrize("edit", [_edge_empty, _edge_unstable, _edge_margins_no_grid, _edge_worstcase_nan],
                         ids=["empty-results", "unstable-inf", "margins-no-grid", "worstcase-nan"])
def test_odd_folders_render(tmp_path, edit):
    folder = _minimal(tmp_path / "c")
    edit(folder)
    page = render_report(folder).read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
