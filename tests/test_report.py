"""Tests of the HTML report built from synthetic campaign folders."""

from __future__ import annotations

import ast
import html
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest_report import TESTS, XSS, write_paper_campaign, write_stress_campaign, write_user_campaign
from hypothesis import given, settings
from hypothesis import strategies as st

import reports
from reports import ReportInputError, UnsafePathError, figures, render_report, safe_child, safe_name, tables

ESCAPED_XSS = "&lt;script&gt;alert(1)&lt;/script&gt;"
PAPER_SECTIONS = ["headline", "paper-summary", "table1", "table2", "table3", "table4", "hardware",
                  "worstcase-trajectories", "benchmarks", "all-results", "provenance"]
USER_SECTIONS = ["headline", "summary", "margins", "worst-scenarios", "provenance"]
STRESS_SECTIONS = ["headline", "summary", "heatmap", "margins", "provenance"]


class _Outline(HTMLParser):
    """Collect section ids, body rows of each section's tables and all ids."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.sections: list[str] = []
        self.rows: dict[str, list[list[str]]] = {}
        self.row_classes: dict[str, list[str]] = {}
        self.ids: list[str] = []
        self.tables: list[tuple[str, list[list[str]], list[str]]] = []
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
        elif tag == "table":
            self.tables.append((attr.get("class") or "", [], []))
        elif tag == "tbody":
            self._in_tbody = True
        elif tag == "tr" and self._in_tbody:
            self._row = []
            self.row_classes.setdefault(self._section, []).append(attr.get("class") or "")
            self.tables[-1][2].append(attr.get("class") or "")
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
            self.tables[-1][1].append(self._row)

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _outline(page: str) -> _Outline:
    parser = _Outline()
    parser.feed(page)
    return parser


def _tables(page: str, css: str) -> list[tuple[list[list[str]], list[str]]]:
    """Body rows and row classes of every table with class ``css``, in page order."""
    return [(rows, classes) for cls, rows, classes in _outline(page).tables if cls == css]


def _text(page: str) -> str:
    """The page's visible text, tags dropped, entities decoded (SVG text included)."""
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory) -> Path:
    return render_report(write_paper_campaign(tmp_path_factory.mktemp("paper")))


@pytest.fixture(scope="module")
def user_report(tmp_path_factory) -> Path:
    return render_report(write_user_campaign(tmp_path_factory.mktemp("user")))


@pytest.fixture(scope="module")
def stress_report(tmp_path_factory) -> Path:
    return render_report(write_stress_campaign(tmp_path_factory.mktemp("stress")))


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
    assert "Margins" in page


def test_minimal_folder_has_only_sections_with_data(tmp_path):
    page = render_report(_minimal(tmp_path / "c")).read_text(encoding="utf-8")
    assert _outline(page).sections == ["headline", "summary", "provenance"]
    assert "<svg" not in page
    # The headline of a campaign without worst cases names its worst row.
    assert "DOBC: largest peak |Δf| 0.1 Hz, scenario s1 (case B)." in _text(page)


def test_provenance_shows_manifest(paper_report):
    rows = _outline(paper_report.read_text(encoding="utf-8")).rows["provenance"]
    flat = {r[0]: r[1] for r in rows if len(r) >= 2}
    assert flat["spec_hash"] == "0123abcd"
    assert flat["seed"] == "7"
    assert flat["duration"] == "0:02:30"
    assert flat["python-control"] == "0.10.2"
    assert flat["Q.order"] == "3"


def test_table3_has_one_row_per_test_in_order(paper_report):
    page = paper_report.read_text(encoding="utf-8")
    (rows, classes), = _tables(page, "table3")
    assert [r[0] for r in rows] == TESTS
    # test7 is the synthetic mismatch: highlighted, and its reason is shown.
    assert classes[6] == "mismatch"
    assert "off by 0.01 Hz" in rows[6]


def test_table3_worst_cases_one_table_per_loop(paper_report):
    page = paper_report.read_text(encoding="utf-8")
    per_loop = _tables(page, "worstcase")
    assert len(per_loop) == 2
    for rows, _ in per_loop:
        assert [r[0] for r in rows] == TESTS
        # test, step, box, ramp, tv, budget, worst/step: narrow enough for 1280 px.
        assert all(len(r) == 7 for r in rows)
    dobc16 = per_loop[0][0][15]
    # Synthetic: step 0.135 Hz, set k peaks at (1 + 2k)·step; box and budget peak at 19.96 s,
    # within one 0.1 s period of the 20 s horizon end (†); tv has a bound 1 % above its value.
    assert dobc16 == ["test16", "0.135", "0.405 †", "0.675", "0.945 (≤ 0.9545)", "1.215 †", "×9"]
    assert "the peak sits at the end of the set's 20 s horizon" in _text(page)


def test_table3_without_paper_comes_from_worstcase(tmp_path):
    folder = _minimal(tmp_path / "c")
    shutil.copy(write_paper_campaign(tmp_path / "p") / "worstcase.csv", folder / "worstcase.csv")
    page = render_report(folder).read_text(encoding="utf-8")
    assert "table3" in _outline(page).sections
    assert not _tables(page, "table3")
    assert [len(rows) for rows, _ in _tables(page, "worstcase")] == [16, 16]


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
    # plants.registry alone: the registry helper every table of named things uses sits on the
    # ground floor and imports nothing of the project (reports' section table uses it too).
    allowed = {"plants.registry"}
    for path in Path(reports.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names if n not in allowed} & forbidden, path.name


def test_public_api_matches_all():
    from reports import headline, robustness, stress, tidy, units

    for mod in (reports, reports.html, reports.sections, reports.paper, figures, tables, reports.campaign, reports._paths, headline,
                robustness, stress, tidy, units):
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
    xs, ys = figures.thin_trace(t, y, figures.THIN_WIDTH_PX)
    # min and max of each of the 1280 columns, plus the first and last sample
    assert len(xs) <= 2 * figures.THIN_WIDTH_PX + 2 and ys.max() == 5.0 and ys.min() == y.min()


def _column_extremes(x: np.ndarray, y: np.ndarray, columns: int) -> dict[int, tuple[float, float]]:
    """Min and max per pixel column, by a plain loop (the independent reference)."""
    out: dict[int, tuple[float, float]] = {}
    for xi, yi in zip(x, y, strict=True):
        if not np.isfinite(yi):
            continue
        c = min(int((xi - x[0]) * columns / (x[-1] - x[0])), columns - 1)
        lo, hi = out.get(c, (np.inf, -np.inf))
        out[c] = (min(lo, yi), max(hi, yi))
    return out


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 3000), columns=st.integers(1, 400), seed=st.integers(0, 2**32 - 1),
       gaps=st.booleans())
def test_thinned_trace_keeps_every_column_extreme_exactly(n, columns, seed, gaps):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.0, 1.0, n))  # uneven, with ties of near-zero steps
    y = rng.standard_normal(n) * rng.uniform(0.1, 10.0)
    if gaps:
        y[rng.integers(0, n, 5)] = np.nan
    xs, ys = figures.thin_trace(x, y, columns)
    # two per column, the first and last sample, and one NaN per gap
    assert len(xs) == n if n <= 2 * columns else len(xs) <= 2 * columns + 2 + np.isnan(y).sum()
    assert np.all(np.diff(xs) >= 0)
    # every kept sample is a sample of the trace, and every column's extremes are kept exactly
    # (so the plotted peak |y| is the true one, bit for bit)
    assert set(zip(xs[np.isfinite(ys)], ys[np.isfinite(ys)])) <= set(zip(x, y))
    assert _column_extremes(xs, ys, columns) == _column_extremes(x, y, columns)
    ok = np.isfinite(y)
    if ok.any():
        assert np.nanmax(np.abs(ys)) == np.max(np.abs(y[ok]))
    if gaps and n > 2 * columns:
        assert np.isnan(ys).any()  # a gap stays a gap


def test_every_thinned_trace_of_the_paper_folder_keeps_its_peak(tmp_path):
    folder = write_paper_campaign(tmp_path / "p")
    for path in sorted((folder / "traces").glob("*.csv")):
        frame = pd.read_csv(path)
        for col in frame.columns.drop("t"):
            for columns in (figures.THIN_WIDTH_PX // 4, figures.THIN_WIDTH_PX):  # grid panel, full width
                _, ys = figures.thin_trace(frame["t"].to_numpy(), frame[col].to_numpy(), columns)
                assert np.nanmax(np.abs(ys)) == np.nanmax(np.abs(frame[col].to_numpy())), (path.name, col)


@pytest.mark.parametrize("x, y, columns, match", [
    ([0.0, 1.0], [0.0], 10, "shape"),
    ([[0.0, 1.0]], [[0.0, 1.0]], 10, "1-D"),
    ([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 0, "columns=0"),
    ([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 2.5, "columns=2.5"),
    ([0.0, 2.0, 1.0, 3.0, 4.0], [0.0] * 5, 1, "non-decreasing"),
    ([0.0, np.nan, 1.0, 3.0, 4.0], [0.0] * 5, 1, "finite"),
], ids=["length", "2-d", "zero-columns", "fractional-columns", "unsorted-x", "nan-x"])
def test_thin_trace_rejects_bad_input(x, y, columns, match):
    with pytest.raises(ValueError, match=match):
        figures.thin_trace(np.asarray(x), np.asarray(y), columns)


def _absolute_vertices(d: str) -> list[tuple[str, tuple[float, ...]]]:
    """Absolute end points of each command of an SVG path (M/L/H/V/Q/C/Z, either case)."""
    out, x, y, sx, sy = [], 0.0, 0.0, 0.0, 0.0
    arity = {"m": 2, "l": 2, "h": 1, "v": 1, "q": 4, "c": 6, "z": 0}
    for cmd, args in re.findall(r"([MLHVQCZmlhvqcz])([^MLHVQCZmlhvqcz]*)", d):
        nums = [float(v) for v in re.findall(r"-?(?:\d+\.?\d*|\.\d+)", args)]
        n = arity[cmd.lower()]
        assert len(nums) == n, (cmd, args)
        rel = cmd.islower()
        if cmd.lower() == "z":
            x, y = sx, sy
            out.append(("z", ()))
            continue
        if cmd.lower() == "h":
            x = x + nums[0] if rel else nums[0]
        elif cmd.lower() == "v":
            y = y + nums[0] if rel else nums[0]
        else:
            pts = [(nums[i] + (x if rel else 0), nums[i + 1] + (y if rel else 0)) for i in range(0, n, 2)]
            x, y = pts[-1]
            if cmd.lower() == "m":
                sx, sy = x, y
            out.append(({"m": "M", "q": "Q", "c": "C"}.get(cmd.lower(), "L"),
                        tuple(round(c, 6) for p in pts[:-1] for c in p)))
        out.append(("at", (round(x, 6), round(y, 6))))
    return out


@pytest.mark.parametrize("d", [
    "M 461.4 406.5 \nL 469.3 406.5 \nL 469.3 406.8 \nL 470.1 -0.8 \nL 0 0 \nz \nM 5 5 \nL 5.5 5 \n",
    "M 0 0 \nC 1.2 3.4 -5.6 7.8 9 10.1 \nQ 10.1 10.1 12 12 \nL 12.3 12.3 \nz \n",
    "M 10 10 \nL 10.5 10.5 \nL 10 .5 \nL 0.1 0.2 \n",
], ids=["steps", "curves", "dots"])
def test_compact_path_draws_the_same_points(d):
    short = figures.compact_path(d)
    assert len(short) < len(d)
    # a second parser (absolute, per command) reads the same vertices from both
    def norm(v):
        return [(k, p) for k, p in v if k in ("at", "Q", "C")]
    assert norm(_absolute_vertices(short)) == norm(_absolute_vertices(d.replace("\n", " ")))


@pytest.mark.parametrize("d, match", [
    ("M 0 0 A 1 1 0 0 1 2 2", "only M, L, Q, C and z"),
    ("M 0 0 L 1", "needs 2 numbers"),
    ("M 0 0 L 1.25 3", "more than one decimal"),
], ids=["arc", "short", "two-decimals"])
def test_compact_path_rejects_what_it_cannot_keep_exact(d, match):
    with pytest.raises(ValueError, match=match):
        figures.compact_path(d)


def test_held_values_drop_only_repeated_periods():
    starts = np.arange(1.0, 3.0, 0.1)
    values = np.sign(np.sin(3 * starts))
    x, y = figures._held(starts, values, 3.0)
    full_x = np.concatenate([[0.0], starts, [3.0]])
    full_y = np.concatenate([[0.0], values, [values[-1]]])
    assert len(x) < len(full_x)
    probe = np.linspace(0.0, 3.0, 3001)
    # a steps-post line holds each vertex's value until the next vertex: sample both staircases
    held = y[np.searchsorted(x, probe, side="right") - 1]
    full = full_y[np.searchsorted(full_x, probe, side="right") - 1]
    np.testing.assert_array_equal(held, full)
    assert (x[-1], y[-1]) == (3.0, values[-1])


def test_light_axis_lines_sit_at_the_labelled_ticks():
    import matplotlib
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    with matplotlib.rc_context(figures.RC_PARAMS):  # as in every report figure: grid on
        fig = Figure(figsize=(6, 3))
        labelled, light = fig.subplots(1, 2)
        for ax in (labelled, light):
            ax.plot([0.0, 7.3], [-0.4, 2.9])
        figures._light_axis(light, "x")
        figures._light_axis(light, "y")
    lo, hi = labelled.get_xlim()
    ticks = [v for v in labelled.get_xticks() if lo <= v <= hi]
    ylo, yhi = labelled.get_ylim()
    yticks = [v for v in labelled.get_yticks() if ylo <= v <= yhi]
    grids = [c for c in light.collections if isinstance(c, LineCollection)]
    assert [seg[0][0] for seg in grids[0].get_segments()] == ticks
    assert [seg[0][1] for seg in grids[1].get_segments()] == yticks
    assert not light.xaxis.get_visible() and not light.yaxis.get_visible()


def test_progress_counts_every_figure_in_order(tmp_path):
    calls = []
    page = render_report(write_paper_campaign(tmp_path / "p"), progress=lambda d, t: calls.append((d, t)))
    figures_drawn = page.read_text(encoding="utf-8").count("<svg ")
    total = calls[0][1]
    # one call before the first figure, one after each; figures that draw nothing are counted too
    assert calls == [(i, total) for i in range(total + 1)]
    assert total >= figures_drawn > 0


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


# --- headline -------------------------------------------------------------------------------

def _headline(page: str) -> str:
    match = re.search(r'<section id="headline".*?</section>', page, re.S)
    assert match, "no headline section"
    return _text(match.group(0))


@pytest.mark.parametrize("report", ["paper_report", "user_report", "stress_report"])
def test_headline_comes_first(report, request):
    page = request.getfixturevalue(report).read_text(encoding="utf-8")
    outline = _outline(page)
    assert outline.sections[0] == "headline" and outline.sections[-1] == "provenance"
    assert page.index('id="headline"') < page.index("<nav")


def test_paper_headline_step_beside_worst_case(paper_report):
    text = _headline(paper_report.read_text(encoding="utf-8"))
    # Synthetic test16, DOBC: step 0.135 Hz, box 3 × 0.135 = 0.405 Hz (ratio 3); Integral 5.6 × that.
    assert "DOBC: worst case 0.405 Hz inside the paper's own box set of test16, ×3 the 0.135 Hz" in text
    assert "Integral: worst case 2.268 Hz inside the paper's own box set of test16, ×3 the 0.756 Hz" in text
    rows = _tables(paper_report.read_text(encoding="utf-8"), "headline")[0][0]
    assert len(rows) == 8  # 2 loops × 4 sets
    assert rows[0][:6] == ["DOBC", "box", "test16", "0.135", "0.405", "×3"]
    assert rows[0][6].startswith("exact: closed form, LP agrees to 2e-11; peak at t = 19.96 s")
    # tv: attained 7 × 0.135 = 0.945, bound 1.01 × that = 0.95445 after 40 LPs.
    assert rows[2] == ["tv", "test16", "0.135", "0.945", "×7", "≤ 0.9545 Hz certified (gap 1 %, 40 LPs)"]


def test_paper_headline_defines_every_set_with_numbers(paper_report):
    text = _headline(paper_report.read_text(encoding="utf-8"))
    assert "0.1 s periods from 1 s to 20 s" in text
    assert "P_f = 0.165 p.u. PV, 0.333 p.u. load" in text
    # ramp: 0.0165 p.u./s × 0.1 s = 0.00165 p.u. per period.
    assert "at most 0.0165 p.u./s (0.00165 p.u. per period" in text
    assert "[ζˡ·P_f, 2·P_f]" in text
    for name in ("step", "box", "ramp", "tv", "budget"):
        assert re.search(rf"\b{name}\b", text)


def test_headline_set_sentences_quote_the_budget_of_their_test(tmp_path):
    folder = write_paper_campaign(tmp_path / "paper")
    wc = pd.read_csv(folder / "worstcase.csv")
    # Table 3 of the paper: test16 has ζ = 0.6 … 1.4 on both channels (the campaign writes
    # them on every row of the test; here PV and load differ so the order is checked).
    wc = wc.assign(zeta_l_pv=0.6, zeta_u_pv=1.4, zeta_l_load=0.65, zeta_u_load=1.35)
    wc.to_csv(folder / "worstcase.csv", index=False)
    sets = dict(reports.build_headline(reports.load_campaign(folder)).sets)
    for wset in ("box", "ramp", "tv", "budget"):
        assert sets[wset].endswith("Here test16: ζˡ, ζᵘ = 0.6, 1.4 (PV) and 0.65, 1.35 (load)."), wset
    assert "ζˡ, ζᵘ =" not in sets["step"]


def test_stress_headline_counts_and_limit_verdicts(stress_report):
    text = _headline(stress_report.read_text(encoding="utf-8"))
    # 2 H × 2 D × 2 delays × 2 budgets = 16 scenarios, × 2 controllers = 32 rows (the CLI's count).
    # Unstable: H = 0.5 (8 points × 2 loops) + DOBC at H = 2, delay 0.05 (4) = 20.
    assert "32 rows = 16 scenarios × 2 controllers; 20 rows have an unstable loop." in text
    # Integral stable rows: 0.5·(1 + 10·delay)·(1 or 4) Hz → 0.5 (2 rows) pass the 0.5 Hz limit.
    assert "Integral: 2 of 16 rows pass (worst |Δf| ≤ 0.5 Hz), 6 fail, 8 unstable (fail)" in text
    assert "largest stable worst case 3 Hz at H = 2, D = 0.0067, delay = 0.05, budget = test16." in text
    assert "DOBC: 4 of 16 rows pass (worst |Δf| ≤ 0.5 Hz), 0 fail, 12 unstable (fail)" in text
    assert "which these per-period bounds already imply: the same set as Table 3's box" in text


# --- jargon -------------------------------------------------------------------------------

def test_repeated_reason_is_one_note(paper_report):
    page = paper_report.read_text(encoding="utf-8")
    table2 = re.search(r'<section id="table2".*?</section>', page, re.S).group(0)
    # Three unavailable rows share the reason: it is printed once, as note [1].
    assert _text(table2).count("gains not published") == 1
    rows = _tables(table2, "unavailable")[0][0]
    assert [r[0] for r in rows] == ["MOEO", "NSGAII", "FSA"]
    assert all(r[-1] == "[1]" for r in rows)


@pytest.mark.parametrize(("raw", "unit", "expected"), [
    ("rel 10% (issue target for the TLBO row)", "", ("±10 % of paper", "issue target for the TLBO row")),
    ("abs 0.005 (issue target ±0.005 Hz)", "Hz", ("±0.005 Hz", "issue target ±0.005 Hz")),
    ("rel 5% or abs 0.001", "s", ("±5 % of paper or ±0.001 s", "")),
    ("<= paper (paper says 'less than a second')", "s", ("≤ paper", "paper says 'less than a second'")),
    ("", "", ("", "")),
])
def test_tolerance_parts(raw, unit, expected):
    assert tables.tolerance_parts(raw, unit) == expected


def test_paper_units_filled_for_unprinted_indices(paper_report):
    rows = _tables(paper_report.read_text(encoding="utf-8"), "comparison")
    table2a = next(r for r, _ in rows if r and r[0][0] == "TLBO")
    # Table 2 integrates the AVR voltage error [p.u.]: ISE in p.u.²·s.
    assert table2a[0][:3] == ["TLBO", "ISE", "p.u.²·s"]


# --- stress ---------------------------------------------------------------------------------

def test_stress_report_sections_and_no_nan(stress_report):
    page = stress_report.read_text(encoding="utf-8")
    assert _outline(page).sections == STRESS_SECTIONS
    assert not re.search(r"\bnan\b", _text(page), re.I)


def test_stress_unstable_rows_have_their_own_table(stress_report):
    page = stress_report.read_text(encoding="utf-8")
    (rows, classes), = _tables(page, "unstable-rows")
    assert len(rows) == 20 and set(classes) == {"unstable"}
    assert {r[-1] for r in rows} == {"1.0003", "1.0026"}
    # The stable tables hold every other row: 8 Integral + 4 DOBC, worst first.
    summary = [r for cls, r, _ in _outline(page).tables if cls == ""]
    assert [len(r) for r in summary[:2]] == [8, 4]
    assert summary[0][0][4] == "3"  # Integral's worst: 0.5 · 1.5 · 4 Hz


def test_stress_heatmap_marks_unstable_cells(stress_report):
    page = stress_report.read_text(encoding="utf-8")
    heat = re.search(r'<section id="heatmap".*?</section>', page, re.S).group(0)
    text = _text(heat)
    # 4 panels (2 loops × 2 delays) × 2 D values at H = 0.5, plus DOBC's delay-0.05 panel at H = 2.
    assert text.count("unstable") >= 10
    # DOBC, delay 0, H = 2: max over budgets 0.07 · 4 = 0.28 Hz; Integral, delay 0.05: 3 Hz.
    assert "0.28 Hz" in text and "3 Hz" in text


# --- figures: units and trajectories --------------------------------------------------------

_LABEL = re.compile(r'<g id="fig\d+-[xy]label-[\w-]+">\s*<text[^>]*>([^<]*)</text>')


@pytest.mark.parametrize("report", ["paper_report", "user_report", "stress_report"])
def test_every_figure_labels_a_value_axis_with_unit(report, request):
    page = request.getfixturevalue(report).read_text(encoding="utf-8")
    figures_ = re.findall(r"<svg .*?</svg>", page, re.S)
    assert figures_
    for svg in figures_:
        labels = [html.unescape(t) for t in _LABEL.findall(svg)]
        assert labels, svg[:200]
        with_unit = [t for t in labels if re.search(r"\[[^\]]+\]", t)]
        # Categorical axes (Table 3 test) need no unit; every figure has a unit on a value axis.
        assert with_unit, labels
        assert all(t in with_unit or "Table 3 test" in t for t in labels), labels


def test_svg_scales_to_the_column(paper_report):
    page = paper_report.read_text(encoding="utf-8")
    tags = re.findall(r"<svg [^>]*>", page)
    assert tags and all("viewBox=" in t and "width=" not in t for t in tags)


def test_worst_case_small_multiples_for_every_test(paper_report):
    page = paper_report.read_text(encoding="utf-8")
    section = re.search(r'<section id="worstcase-trajectories".*?</section>', page, re.S).group(0)
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", section, re.S)
    grids = [c for c in captions if "of each test" in c]
    assert len(grids) == 8  # 2 loops × 4 sets
    for caption in grids:
        assert all(f"{t} " in caption for t in TESTS)
        assert "Certificates:" in caption
    box = next(html.unescape(c) for c in grids if c.startswith("DOBC, box set"))
    assert "test16 0.405 Hz †" in box
    assert "16 of 16 peaks sit at the end of the 20 s horizon" in box
    assert "the LP agrees to ≤ 2e-11 (16 tests)" in box
    tv = next(html.unescape(c) for c in grids if c.startswith("DOBC, tv set"))
    assert "test16 0.945 Hz ≤ 0.9545" in tv and "after 40 LPs" in tv


def test_spike_is_clipped_and_noted():
    t = np.linspace(0, 10, 1001)
    d = np.where(t >= 1, -0.2, 0.0)
    d_hat = d.copy()
    d_hat[100] = -6.0
    svg = figures.disturbance_estimate_svg(pd.DataFrame({"t": t, "DOBC:d_actual": d, "DOBC:d_hat": d_hat}),
                                           "spike", "k3")
    assert "DOBC estimate d̂ clipped: reaches -6 p.u. at t = 1 s" in html.unescape(svg)


def test_bode_colours_are_distinct():
    omega = np.logspace(-2, 2, 20)
    lambdas = (5.0, 4.0, 3.0, 2.0, 1.0, 0.5, 0.2, 0.15, 0.1, 0.05, 0.01)
    frame = pd.concat([pd.DataFrame({"lambda": lam, "omega": omega, "gain_db": -omega * lam, "phase_deg": -omega})
                       for lam in lambdas])
    svg = figures.qfilter_bode_svg(frame, "k4")
    strokes = re.findall(r"stroke: (#[0-9a-f]{6})", svg)
    # 11 λ, 11 colours (a 10-colour cycle gave λ = 0.01 the colour of λ = 5).
    assert len(set(strokes) - {"#000000", "#ffffff", "#666666", "#b0b0b0"}) >= 11
