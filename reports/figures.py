"""Figures of the campaign report, each returned as an inline SVG string.

One function per plot.  Every function takes plain DataFrames read from the
campaign folder, returns ``None`` when there is nothing to draw, and never
touches pyplot's global figure registry (figures are built with
:class:`matplotlib.figure.Figure` directly, so nothing leaks between calls).

The SVG is made deterministic (fixed hash salt, no date, no metadata block)
so that rendering the same folder twice gives byte-identical HTML, and every
``id`` is prefixed with a per-figure key because all figures share one HTML
document, where ids must be unique.
"""

from __future__ import annotations

import functools
import html
import io
import math
import re
import warnings
from collections.abc import Callable, Iterable

import matplotlib

# Headless, file-only rendering: never pick an interactive backend, whatever
# the user's environment says (reports are built on CI and servers).
matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from cycler import cycler  # noqa: E402
from matplotlib import colormaps  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .campaign import natural_key  # noqa: E402
from .robustness import ordered_sets  # noqa: E402
from .tables import is_unstable  # noqa: E402
from .units import axis_label  # noqa: E402

__all__ = [
    "FIGURE_WIDTH",
    "THIN_WIDTH_PX",
    "PALETTE",
    "SET_COLORS",
    "figure_to_svg",
    "compact_path",
    "thin_trace",
    "controller_colors",
    "signal_columns",
    "frequency_response_svg",
    "disturbance_estimate_svg",
    "avr_step_svg",
    "qfilter_bode_svg",
    "worstcase_bars_svg",
    "worstcase_trajectory_svg",
    "worstcase_grid_svg",
    "worstcase_heatmap_svg",
    "margin_points_svg",
    "traces_svg",
    "category_ticks",
    "CHAR_WIDTH_EM",
    "label_axes",
]

#: Matplotlib settings used for every report figure (applied in a context,
#: never globally).  ``svg.fonttype='none'`` keeps text as text, which is
#: small and searchable and needs no embedded font files.
#: Colour-blind-safe qualitative palette (Okabe & Ito), the colour cycle of every figure.
PALETTE: tuple[str, ...] = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442",
                            "#000000")

#: One colour per disturbance set, the same in every figure (the step is black: it is the reference).
SET_COLORS: dict[str, str] = {"step": "#000000", "box": "#D55E00", "ramp": "#E69F00", "tv": "#009E73",
                              "sum_budget": "#0072B2"}

# Controllers that appear in the paper keep one colour across all figures.
_KNOWN_CONTROLLERS = {"Integral": PALETTE[0], "DOBC": PALETTE[1]}
# Disturbance channels, apart from the controller colours.
_CHANNEL_COLORS = {"dP_pv": "#009E73", "dP_L": "#7B3294"}

#: Width [in] of a full-width figure: at 72 pt/in the SVG is 828 pt = 1104 CSS px wide, the
#: report's text column, so text is drawn at its nominal size and no canvas is left empty.
FIGURE_WIDTH = 11.5

RC_PARAMS: dict[str, object] = {
    "svg.hashsalt": "wc-dobc-report",
    "svg.fonttype": "none",
    "font.size": 10.0,
    "axes.titlesize": 10.5,
    "axes.grid": True,
    "axes.prop_cycle": cycler(color=list(PALETTE)),
    "grid.alpha": 0.3,
    "legend.fontsize": 9.0,
    "legend.frameon": False,
    "lines.linewidth": 1.4,
}

#: Width [px] of the figure whose pixel columns a plotted trace is thinned to (min and max per
#: column, :func:`thin_trace`): wider than the report's 1104 px text column, so a browser zoomed
#: by 15 % still shows every extreme, while a 20 001-sample trace does not make a multi-megabyte page.
THIN_WIDTH_PX = 1280

_PROLOGUE = re.compile(r"\A.*?(?=<svg\b)", re.S)
_METADATA = re.compile(r"\s*<metadata>.*?</metadata>", re.S)
_ID = re.compile(r'\bid="([^"]+)"')
_HREF = re.compile(r'\b((?:xlink:)?href)="#([^"]+)"')
_URL = re.compile(r"url\(#([^)]+)\)")
# Inline SVG in HTML needs no namespace declarations (the HTML parser puts
# <svg> and xlink:href in their namespaces), and dropping them leaves the
# page without a single URL.
_XMLNS = re.compile(r'\s+xmlns(?::xlink)?="[^"]*"')
_SIZE = re.compile(r'(?<=<svg) width="[^"]*" height="[^"]*"')
# Path coordinates are in pt: one decimal (0.1 pt = 0.13 CSS px) is below a screen pixel, and the
# six that matplotlib writes add ~15 % to a page of small multiples.
_PATH = re.compile(r'(?<= d=")[^"]*')
_DIGITS = re.compile(r"(\d\.\d)\d+")
_PATH_TOKEN = re.compile(r"[MLQCZz]|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
# Coordinates per segment of each path command matplotlib writes.
_PATH_ARITY = {"M": 1, "L": 1, "Q": 2, "C": 3}


def _label(text: object) -> str:
    """Make a data-derived string safe as a matplotlib label.

    ``$`` would start mathtext (and can raise on bad TeX); a leading ``_``
    hides a legend entry.  Both come from user-chosen names, so neutralise.
    """
    text = str(text).replace("$", r"\$")
    return " " + text if text.startswith("_") else text


def figure_to_svg(fig: Figure, key: str, title: str = "") -> str:
    """Serialise a figure to an SVG fragment for inlining in HTML.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to render.
    key : str
        Prefix made unique per figure by the caller; every ``id`` and internal
        reference in the SVG is prefixed with it.  Must match ``[A-Za-z0-9_-]+``.
    title : str, optional
        Accessible name (``aria-label``) of the image.

    Returns
    -------
    str
        ``<svg ...>...</svg>`` with no XML prologue and no metadata.
    """
    if not re.fullmatch(r"[A-Za-z0-9_-]+", key):
        raise ValueError(f"key={key!r} must match [A-Za-z0-9_-]+")
    buf = io.StringIO()
    with matplotlib.rc_context(RC_PARAMS):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    svg = _METADATA.sub("", _PROLOGUE.sub("", buf.getvalue(), count=1), count=1)
    svg = _XMLNS.sub("", svg, count=2)
    svg = _ID.sub(lambda m: f'id="{key}-{m.group(1)}"', svg)
    svg = _HREF.sub(lambda m: f'{m.group(1)}="#{key}-{m.group(2)}"', svg)
    svg = _URL.sub(lambda m: f"url(#{key}-{m.group(1)})", svg)
    svg = _PATH.sub(lambda m: _compact_or_keep(_DIGITS.sub(r"\1", m.group(0))), svg)
    # Scale to the text column: width from CSS, height from the viewBox's aspect ratio.
    svg = _SIZE.sub("", svg, count=1)
    aria = html.escape(title, quote=True)
    return svg.replace("<svg ", f'<svg role="img" aria-label="{aria}" ', 1).strip() + "\n"


def _tenths(value: int) -> str:
    """An integer count of 0.1 pt as the shortest SVG number: 12 -> "1.2", -3 -> "-.3", 40 -> "4"."""
    sign, (whole, tenth) = "-" if value < 0 else "", divmod(abs(value), 10)
    if not tenth:
        return f"{sign}{whole}"
    return f"{sign}{whole or ''}.{tenth}"


def _join(numbers: list[str]) -> str:
    """SVG numbers in a row: a separator only where the next one does not start with "-" or "."
    after a number that already has a ".", as the path grammar allows."""
    out = numbers[0]
    for prev, num in zip(numbers, numbers[1:]):
        out += num if num[0] == "-" or (num[0] == "." and "." in prev) else " " + num
    return out


def compact_path(d: str) -> str:
    """The same path in relative commands with horizontal and vertical segments as ``h``/``v``.

    Matplotlib writes every vertex as ``L 469.3 406.5`` on its own line; a held (step) trace of
    200 periods is then mostly repeated coordinates. Relative offsets of the 0.1 pt grid the
    coordinates are rounded to are exact integers of tenths, so the drawn path is the same point
    for point; a held trace shrinks to about a quarter, a smooth one to about half.

    Parameters
    ----------
    d : str
        Path data of commands ``M``, ``L``, ``Q``, ``C`` (absolute) and ``z``, whose numbers
        have at most one decimal.

    Returns
    -------
    str
        Equivalent path data.

    Raises
    ------
    ValueError
        For another command, a number with more than one decimal or a missing coordinate.
    """
    tokens = _PATH_TOKEN.findall(d)
    if "".join(tokens) != re.sub(r"\s+", "", d):
        raise ValueError(f"d={d[:60]!r}: only M, L, Q, C and z commands are compacted")
    out: list[str] = []
    x = y = start_x = start_y = 0
    i = 0
    while i < len(tokens):
        cmd = tokens[i]
        i += 1
        if cmd in "Zz":
            out.append("z")
            x, y = start_x, start_y
            continue
        if cmd not in _PATH_ARITY:
            raise ValueError(f"d={d[:60]!r}: command={cmd!r} must be one of M, L, Q, C, z")
        pts = []
        for _ in range(_PATH_ARITY[cmd]):
            try:
                px, py = (round(float(tokens[i + k]) * 10) for k in (0, 1))
            except (IndexError, ValueError):
                raise ValueError(f"d={d[:60]!r}: {cmd} needs {2 * _PATH_ARITY[cmd]} numbers") from None
            if any(abs(float(tokens[i + k]) * 10 - round(float(tokens[i + k]) * 10)) > 1e-6 for k in (0, 1)):
                raise ValueError(f"d={d[:60]!r}: number={tokens[i]!r} has more than one decimal")
            pts.append((px, py))
            i += 2
        ex, ey = pts[-1]
        if cmd == "M":
            out.append("m" + _join([_tenths(ex - x), _tenths(ey - y)]))
            start_x, start_y = ex, ey
        elif cmd == "L" and ey == y:
            out.append("h" + _tenths(ex - x))
        elif cmd == "L" and ex == x:
            out.append("v" + _tenths(ey - y))
        else:
            out.append(cmd.lower() + _join([_tenths(c - o) for px, py in pts for c, o in ((px, x), (py, y))]))
        x, y = ex, ey
    return "".join(out)


def _compact_or_keep(d: str) -> str:
    # A path :func:`compact_path` does not cover (a command or number matplotlib has not been
    # seen to write) is kept as written: it is valid SVG, only larger.
    try:
        return compact_path(d)
    except ValueError:
        return d


def _report_style(func: Callable[..., str | None]) -> Callable[..., str | None]:
    """Run a plot function inside the report's rc settings.

    Most rc values are read when artists are created, not when saved, so
    the whole function runs in the context.  Text is kept as SVG text
    (``svg.fonttype='none'``) and drawn by the browser, so a glyph missing
    from matplotlib's layout font (a name in another script) is harmless.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(RC_PARAMS), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from font", category=UserWarning)
            return func(*args, **kwargs)

    return wrapper


def _figure(height: float = 3.4, nrows: int = 1, ncols: int = 1, width: float = FIGURE_WIDTH,
            layout: str | None = "constrained", **kwargs) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(width, height), layout=layout)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kwargs)
    return fig, axes


def label_axes(ax, xlabel: str | None, ylabel: str | None, index: int | str = 0) -> None:
    """Set axis labels and tag them (``gid``) so a test can find every value-axis label.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes (a colour bar's too).
    xlabel, ylabel : str or None
        Labels ``name [unit]``; None leaves that axis unlabelled.
    index : int or str, optional
        Suffix of the ``gid`` (``xlabel-<index>``), unique within the figure.
    """
    if xlabel is not None:
        ax.set_xlabel(xlabel, gid=f"xlabel-{index}")
    if ylabel is not None:
        ax.set_ylabel(ylabel, gid=f"ylabel-{index}")


def controller_colors(names: Iterable[str]) -> dict[str, str]:
    """Colour per controller: Integral and DOBC fixed, others from :data:`PALETTE` in order.

    Parameters
    ----------
    names : iterable of str
        Controller names of one figure.

    Returns
    -------
    dict of str to str
    """
    names = list(dict.fromkeys(map(str, names)))
    free = [c for c in PALETTE if c not in {_KNOWN_CONTROLLERS[n] for n in names if n in _KNOWN_CONTROLLERS}]
    out, i = {}, 0
    for name in names:
        if name in _KNOWN_CONTROLLERS:
            out[name] = _KNOWN_CONTROLLERS[name]
        else:
            out[name] = free[i % len(free)]
            i += 1
    return out


def _plain_log_y(ax) -> None:
    """Log y axis labelled 0.2, 0.5, 1, 2, 5 rather than 2×10⁻¹ (mathtext is hard to read small)."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    ax.set_yscale("log")
    plain = FuncFormatter(lambda v, _pos: f"{v:g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    ax.yaxis.set_minor_formatter(plain)


def thin_trace(x: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples a plot ``columns`` pixels wide can show: min and max of each pixel column.

    A plain stride would drop a peak between two kept samples; keeping each column's extremes
    (and the first and last sample) draws the same ink at that width, and the largest and
    smallest plotted values are exactly those of the trace.

    Parameters
    ----------
    x : numpy.ndarray
        Abscissae, non-decreasing and finite (time [s]).
    y : numpy.ndarray
        Values, same length; NaN marks a gap, and one NaN per column keeps it a gap.
    columns : int
        Pixel columns across ``[x[0], x[-1]]``, at least 1.

    Returns
    -------
    tuple of numpy.ndarray
        The kept ``(x, y)``, in their original order; the input itself when it has no more
        than two samples per column.

    Raises
    ------
    ValueError
        If the lengths differ, ``x`` is not finite and non-decreasing, or ``columns < 1``.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x.shape={x.shape}, y.shape={y.shape}: must be equal and 1-D")
    if not (isinstance(columns, (int, np.integer)) and columns >= 1):
        raise ValueError(f"columns={columns!r}: must be an integer >= 1")
    if len(x) <= 2 * columns:
        return x, y
    if not np.isfinite(x).all() or (np.diff(x) < 0).any():
        raise ValueError("x: must be finite and non-decreasing")
    span = x[-1] - x[0]
    col = np.minimum((x - x[0]) * (columns / span), columns - 1).astype(np.int64) if span > 0 else np.zeros(len(x), np.int64)
    first = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
    finite = np.isfinite(y)
    keep = [np.array([0, len(x) - 1]), np.flatnonzero(~finite & np.r_[True, finite[:-1]])]
    for fill, pick in ((np.inf, np.minimum), (-np.inf, np.maximum)):
        masked = np.where(finite, y, fill)
        extreme = pick.reduceat(masked, first)
        hit = (masked == np.repeat(extreme, np.diff(np.r_[first, len(x)]))) & finite
        idx = np.flatnonzero(hit)
        keep.append(idx[np.r_[True, col[idx[1:]] != col[idx[:-1]]]] if idx.size else idx)
    idx = np.unique(np.concatenate(keep))
    return x[idx], y[idx]


def _columns(ax) -> int:
    """Pixel columns of an axes in a :data:`THIN_WIDTH_PX` figure: its share of the figure width
    (an upper bound on its drawn width, known before any layout runs)."""
    spec = ax.get_subplotspec()
    ratios = spec.get_gridspec().get_width_ratios() or [1.0] * spec.get_gridspec().ncols
    share = sum(ratios[c] for c in spec.colspan) / sum(ratios)
    return max(1, math.ceil(THIN_WIDTH_PX * share))


def _plot(ax, x: Iterable, y: Iterable, **kwargs) -> None:
    ax.plot(*thin_trace(np.asarray(x, dtype=float), np.asarray(y, dtype=float), _columns(ax)), **kwargs)


def _legend_outside(fig: Figure, axes: Iterable, ncols: int | None = None,
                    loc: str = "outside upper center") -> None:
    """One legend for the figure, above the axes: it never covers data.

    Entries are collected from all axes, duplicates (same label) dropped.
    """
    handles, labels = [], []
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    # Calling legend() with no labelled artists warns, and warnings are errors.
    if not handles:
        return
    ncols = ncols or min(len(labels), 6)
    if fig.get_layout_engine() is None:
        # Fixed layouts reserve the bottom or top margin for the legend themselves.
        inside = loc.removeprefix("outside ")
        fig.legend(handles, labels, loc=inside, ncols=ncols, bbox_to_anchor=(0.5, 0.0 if "lower" in inside else 1.0))
    else:
        fig.legend(handles, labels, loc=loc, ncols=ncols)


def _clip_spikes(ax, reference: np.ndarray, series: dict[str, tuple[np.ndarray, np.ndarray]], unit: str,
                 margin: float = 0.5) -> None:
    """Limit the y axis to the reference signal's range and say which series leave it.

    A short spike (the DOBC estimate at the step, −6 p.u. against a 0.2 p.u. disturbance) would
    otherwise set the scale and flatten everything else.  The limits are the reference's range
    widened by ``margin`` of its span; each clipped series is named in a note inside the axes
    with its extreme value and time.
    """
    ref = reference[np.isfinite(reference)]
    if ref.size == 0:
        return
    lo, hi = float(ref.min()), float(ref.max())
    span = max(hi - lo, 1e-9 * max(abs(lo), abs(hi), 1.0))
    lo, hi = lo - margin * span, hi + margin * span
    notes = []
    for name, (t, y) in series.items():
        ok = np.isfinite(y)
        if not ok.any():
            continue
        i = int(np.argmax(np.where(ok, np.abs(y - (lo + hi) / 2), -np.inf)))
        if y[i] < lo or y[i] > hi:
            notes.append(f"{name} clipped: reaches {y[i]:.3g} {unit} at t = {t[i]:.3g} s")
    if notes:
        ax.set_ylim(lo, hi)
        ax.text(0.99, 0.03, "\n".join(notes), transform=ax.transAxes, ha="right", va="bottom", fontsize=8.5,
                bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "0.6", "alpha": 0.9})


def signal_columns(frame: pd.DataFrame, signal: str) -> dict[str, str]:
    """Map controller name to column for ``<controller>:<signal>`` columns.

    Parameters
    ----------
    frame : pandas.DataFrame
        A trace with columns such as ``DOBC:df``.
    signal : str
        Signal name after the last colon, e.g. ``"df"``.

    Returns
    -------
    dict of str to str
        Controller -> column name, in column order.
    """
    out: dict[str, str] = {}
    for col in frame.columns:
        controller, sep, sig = str(col).rpartition(":")
        if sep and sig == signal:
            out[controller] = col
    return out


def _signal_plot(frame: pd.DataFrame, signal: str, title: str, key: str) -> str | None:
    cols = signal_columns(frame, signal)
    if not cols:
        return None
    fig, axes = _figure()
    ax = axes[0, 0]
    colors = controller_colors(cols)
    for controller, col in cols.items():
        _plot(ax, frame["t"], frame[col], label=_label(controller), color=colors[controller])
    label_axes(ax, "t [s]", axis_label(signal))
    ax.set_title(_label(title))
    _legend_outside(fig, [ax])
    return figure_to_svg(fig, key, title)


@_report_style
def frequency_response_svg(frame: pd.DataFrame, title: str, key: str) -> str | None:
    """Frequency deviation of every controller in one trace (Table 4 figures).

    Parameters
    ----------
    frame : pandas.DataFrame
        Trace with ``t`` [s] and ``<controller>:df`` [Hz] columns.
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or ``None`` if the trace has no ``:df`` column.
    """
    return _signal_plot(frame, "df", title, key)


@_report_style
def avr_step_svg(frame: pd.DataFrame, title: str, key: str) -> str | None:
    """Terminal-voltage step responses of every controller (Table 2 figures).

    Parameters
    ----------
    frame : pandas.DataFrame
        Trace with ``t`` [s] and ``<controller>:Vt`` [p.u.] columns.
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or ``None`` if the trace has no ``:Vt`` column.
    """
    return _signal_plot(frame, "Vt", title, key)


@_report_style
def disturbance_estimate_svg(frame: pd.DataFrame, title: str, key: str) -> str | None:
    """Actual vs. estimated disturbance of each observer-based controller.

    Parameters
    ----------
    frame : pandas.DataFrame
        Trace with ``t`` [s], ``<controller>:d_actual`` and
        ``<controller>:d_hat`` [p.u.] columns.
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or ``None`` if no controller has both columns.  The y axis
        follows the actual disturbance; an estimate spiking beyond it is
        clipped and the clipping is written in the figure.
    """
    actual = signal_columns(frame, "d_actual")
    estimate = signal_columns(frame, "d_hat")
    both = [c for c in actual if c in estimate]
    if not both:
        return None
    fig, axes = _figure()
    ax = axes[0, 0]
    t = frame["t"].to_numpy(dtype=float)
    colors = controller_colors(both)
    clipped = {}
    for controller in both:
        name = _label(controller)
        _plot(ax, t, frame[actual[controller]], label=f"{name}: actual d", color="black", linewidth=1.0)
        _plot(ax, t, frame[estimate[controller]], label=f"{name}: estimate d̂", linestyle="--",
              color=colors[controller])
        clipped[f"{name} estimate d̂"] = (t, frame[estimate[controller]].to_numpy(dtype=float))
    reference = np.concatenate([frame[actual[c]].to_numpy(dtype=float) for c in both])
    _clip_spikes(ax, reference, clipped, "p.u.")
    label_axes(ax, "t [s]", axis_label("d_actual"))
    ax.set_title(_label(title))
    _legend_outside(fig, [ax])
    return figure_to_svg(fig, key, title)


@_report_style
def qfilter_bode_svg(bode: pd.DataFrame, key: str, omega_mark: float = 0.1) -> str | None:
    """Bode diagram of the Q-filter for each λ of Table 1.

    Parameters
    ----------
    bode : pandas.DataFrame
        Columns ``lambda`` [s], ``omega`` [rad/s], ``gain_db`` [dB],
        ``phase_deg`` [deg].
    key : str
        Unique id prefix, see :func:`figure_to_svg`.
    omega_mark : float, optional
        Frequency [rad/s] marked with a dotted line; Table 1 reads gain and
        phase at 0.1 rad/s.

    Returns
    -------
    str or None
        SVG, or ``None`` if there is no positive frequency to plot.  Each λ
        has its own colour from a sequential map (11 λ would repeat a
        10-colour cycle: λ = 0.01 and λ = 5 looked the same).
    """
    data = bode[np.isfinite(bode["omega"]) & (bode["omega"] > 0)]
    if data.empty:
        return None
    fig, axes = _figure(height=5.4, nrows=2, sharex=True)
    ax_gain, ax_phase = axes[:, 0]
    lambdas = sorted(data["lambda"].unique(), key=float)
    cmap = colormaps["viridis"]
    for i, lam in enumerate(lambdas):
        color = cmap(0.92 * i / max(len(lambdas) - 1, 1))
        part = data[data["lambda"] == lam].sort_values("omega")
        ax_gain.plot(part["omega"], part["gain_db"], label=f"λ = {lam:g} s", color=color)
        ax_phase.plot(part["omega"], part["phase_deg"], color=color)
    for ax in (ax_gain, ax_phase):
        ax.set_xscale("log")
        ax.axvline(omega_mark, color="0.4", linestyle=":", linewidth=1.0)
    label_axes(ax_gain, None, "|Q| [dB]", 0)
    label_axes(ax_phase, "ω [rad/s]", "∠Q [deg]", 1)
    ax_gain.set_title("Q-filter Bode diagram")
    _legend_outside(fig, [ax_gain], ncols=min(len(lambdas), 6))
    return figure_to_svg(fig, key, "Q-filter Bode diagram")


@_report_style
def worstcase_bars_svg(worstcase: pd.DataFrame, controller: str, key: str) -> str | None:
    """Grouped bars per test: step peak beside the worst case of each set, linear scale.

    Parameters
    ----------
    worstcase : pandas.DataFrame
        ``worstcase.csv``: ``test``, ``controller``, ``set``, ``peak_hz``,
        ``bound_hz`` [Hz].
    controller : str
        Which controller's rows to draw.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or ``None`` if the controller has no finite positive peak.  The y axis is
        linear, so bar lengths compare (a worst case ten times the step is ten times as
        tall); every certified bound is a black line across its bar, on the bar's top when
        the value is exact and above it when the search stopped with a gap.
    """
    rows = worstcase[worstcase["controller"] == controller]
    peaks = rows.pivot_table(index="test", columns="set", values="peak_hz", aggfunc="max")
    bounds = rows.pivot_table(index="test", columns="set", values="bound_hz", aggfunc="max")
    values = peaks.to_numpy(dtype=float)
    if not (np.isfinite(values) & (values > 0)).any():
        return None
    tests = sorted(peaks.index, key=natural_key)
    sets = ordered_sets(peaks.columns)
    width = 0.8 / len(sets)
    fig, axes = _figure(height=3.8)
    ax = axes[0, 0]
    x = np.arange(len(tests))
    bound_labelled = False
    for i, name in enumerate(sets):
        heights = peaks.reindex(tests)[name].to_numpy(dtype=float)
        xs = x - 0.4 + (i + 0.5) * width
        ok = np.isfinite(heights) & (heights > 0)
        ax.bar(xs[ok], heights[ok], width=width, label=_label(name), color=SET_COLORS.get(name))
        if name in bounds.columns:
            bnd = bounds.reindex(tests)[name].to_numpy(dtype=float)
            drawn = ok & np.isfinite(bnd)
            if drawn.any():
                ax.hlines(bnd[drawn], xs[drawn] - width / 2, xs[drawn] + width / 2, color="black", linewidth=1.6,
                          label=None if bound_labelled else "certified bound")
                bound_labelled = True
    xlabel = category_ticks(ax, tests, "Table 3 test")
    ax.set_xlim(-0.6, len(tests) - 0.4)
    ax.set_ylim(bottom=0.0)
    label_axes(ax, xlabel, "peak |Δf| [Hz]")
    title = f"Peak |Δf| per test, {controller}: the paper's step vs. the worst case in each set"
    ax.set_title(_label(title))
    _legend_outside(fig, [ax])
    return figure_to_svg(fig, key, title)


@_report_style
def worstcase_trajectory_svg(frame: pd.DataFrame, title: str, key: str) -> str | None:
    """Worst-case disturbance dP_pv(t), dP_L(t) above the resulting Δf(t).

    Parameters
    ----------
    frame : pandas.DataFrame
        Columns ``t`` [s], ``dP_pv``, ``dP_L`` [p.u.], ``df`` [Hz].
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or ``None`` if none of the three signals is present.
    """
    inputs = [c for c in ("dP_pv", "dP_L") if c in frame.columns]
    if not inputs and "df" not in frame.columns:
        return None
    fig, axes = _figure(height=4.8, nrows=2, sharex=True)
    ax_in, ax_df = axes[:, 0]
    for col in inputs:
        # Worst cases are piecewise constant: draw them as held steps.
        _plot(ax_in, frame["t"], frame[col], label=axis_label(col), drawstyle="steps-post",
              color=_CHANNEL_COLORS.get(col))
    if "df" in frame.columns:
        _plot(ax_df, frame["t"], frame["df"], color="black", label="Δf")
        _mark_peak(ax_df, frame["t"].to_numpy(dtype=float), frame["df"].to_numpy(dtype=float))
    label_axes(ax_in, None, "ΔP − P_f [p.u.]", 0)
    label_axes(ax_df, "t [s]", "Δf [Hz]", 1)
    ax_in.set_title(_label(title))
    _legend_outside(fig, [ax_in, ax_df])
    return figure_to_svg(fig, key, title)


def _mark_peak(ax, t: np.ndarray, y: np.ndarray, label: bool = True) -> None:
    magnitude = np.abs(y)
    if np.isfinite(magnitude).any():
        # Mark the peak: the number the worst-case analysis certifies.
        i = int(np.nanargmax(magnitude))
        ax.plot(t[i], y[i], "o", color="#D55E00", markersize=4,
                label=f"peak |Δf| = {magnitude[i]:.4g} Hz" if label else None)


def _held(starts: np.ndarray, values: np.ndarray, end: float) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-constant samples as step-plot vertices from 0 s to ``end``.

    A period holding the value of the one before adds no vertex to a ``steps-post`` line, so it
    is left out: a bang-bang worst case of 190 periods has a few dozen switches.
    """
    x = np.concatenate([[0.0], starts, [end]])
    y = np.concatenate([[0.0], values, [values[-1] if len(values) else 0.0]])
    inner = np.r_[False, (y[1:-1] == y[:-2]) | (np.isnan(y[1:-1]) & np.isnan(y[:-2])), False]
    return x[~inner], y[~inner]


def _light_axis(ax, which: str) -> None:
    """Draw an unlabelled axis's grid lines and tick marks as two artists, and hide the axis.

    Each matplotlib tick is five artists (grid line, two marks, two labels) that are created,
    positioned and drawn one by one: in a grid of 32 small panels they are most of the drawing
    time. A panel whose tick labels are hidden needs only the lines, at the positions of its
    axis's own locator at the final limits, so they are those of the labelled panels of the
    same scale. Call it once the limits are final.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.markers import TICKDOWN, TICKLEFT

    axis = ax.xaxis if which == "x" else ax.yaxis
    lo, hi = sorted(ax.get_xlim() if which == "x" else ax.get_ylim())
    slack = 1e-10 * max(hi - lo, 1e-300)
    locs = [v for v in axis.get_majorticklocs() if lo - slack <= v <= hi + slack]
    rc = matplotlib.rcParams
    if which == "x":
        transform, segments = ax.get_xaxis_transform(), [[(v, 0.0), (v, 1.0)] for v in locs]
        marks = Line2D(locs, [0.0] * len(locs), marker=TICKDOWN)
    else:
        transform, segments = ax.get_yaxis_transform(), [[(0.0, v), (1.0, v)] for v in locs]
        marks = Line2D([0.0] * len(locs), locs, marker=TICKLEFT)
    zorder = axis.get_zorder()
    if rc["axes.grid"] and rc["axes.grid.axis"] in ("both", which):
        ax.add_collection(LineCollection(segments, transform=transform, colors=rc["grid.color"],
                                         alpha=rc["grid.alpha"], linewidths=rc["grid.linewidth"],
                                         linestyles=rc["grid.linestyle"], zorder=zorder), autolim=False)
    marks.set(transform=transform, linestyle="none", color=rc[f"{which}tick.color"],
              markersize=rc[f"{which}tick.major.size"], markeredgewidth=rc[f"{which}tick.major.width"],
              clip_on=False, zorder=zorder)
    ax.add_artist(marks)
    axis.set_visible(False)


@_report_style
def worstcase_grid_svg(panels: list[dict], title: str, key: str, ncols: int = 4) -> str | None:
    """Small multiples: one worst case per panel, disturbance above Δf.

    Parameters
    ----------
    panels : list of dict
        One dict per test with ``title`` (str), ``starts`` [s] and
        ``channels`` (name -> deviation per period [p.u.]) from
        ``worstcase_trajectories.csv``, ``end`` [s] (set horizon end), and
        optionally ``trace`` (a frame with ``t`` [s] and ``df`` [Hz]) and
        ``at_end`` (bool: the peak sits at the horizon end).
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.
    ncols : int, optional
        Panels per row.

    Returns
    -------
    str or None
        SVG, or ``None`` without panels.  Every panel shares the y scale
        of its row kind (disturbance or Δf) so tests compare at a glance.
    """
    if not panels:
        return None
    nrows = -(-len(panels) // ncols)
    has_df = any(p.get("trace") is not None for p in panels)
    kinds = 2 if has_df else 1
    ratios = [1.0, 1.25] * nrows if has_df else [1.0] * nrows
    height = (2.3 if has_df else 1.45) * nrows + 1.3
    # A fixed layout: the constrained solver costs seconds per figure of 16-32 small axes.
    fig, axes = _figure(height=height, nrows=kinds * nrows, ncols=ncols, sharex=True, layout=None,
                        gridspec_kw={"height_ratios": ratios})
    fig.subplots_adjust(left=0.075, right=0.995, top=1 - 0.55 / height, bottom=0.85 / height,
                        hspace=0.55 if not has_df else 0.45, wspace=0.12)
    for i in range(len(panels), nrows * ncols):
        for k in range(kinds):
            axes[kinds * (i // ncols) + k, i % ncols].set_visible(False)
    in_axes, df_axes = [], []
    for i, panel in enumerate(panels):
        row, col = kinds * (i // ncols), i % ncols
        ax = axes[row, col]
        in_axes.append(ax)
        for name, values in panel["channels"].items():
            x, y = _held(np.asarray(panel["starts"], dtype=float), np.asarray(values, dtype=float), panel["end"])
            ax.plot(x, y, drawstyle="steps-post", color=_CHANNEL_COLORS.get(name), linewidth=1.0,
                    label=axis_label(name))
        ax.set_title(_label(panel["title"]), fontsize=9.5, y=1.0)
        if col == 0:
            label_axes(ax, None, "ΔP − P_f [p.u.]", i)
        if not has_df:
            continue
        ax_df = axes[row + 1, col]
        df_axes.append(ax_df)
        trace = panel.get("trace")
        if trace is None:
            ax_df.text(0.5, 0.5, "Δf not recorded", transform=ax_df.transAxes, ha="center", va="center",
                       color="0.4")
        else:
            t = trace["t"].to_numpy(dtype=float)
            y = trace["df"].to_numpy(dtype=float)
            _plot(ax_df, t, y, color="black", linewidth=1.0, label="Δf")
            _mark_peak(ax_df, t, y, label=False)
        if col == 0:
            label_axes(ax_df, None, "Δf [Hz]", 100 + i)
    _share_y(in_axes)
    _share_y(df_axes)
    bottom = [axes[kinds * ((i // ncols) + 1) - 1, i % ncols] for i in range(len(panels))
              if i + ncols >= len(panels)]
    for j, ax in enumerate(bottom):
        label_axes(ax, "t [s]", None, 200 + j)
    for ax in in_axes + df_axes:
        # One y scale per row kind: the first column is labelled; only the bottom panel of a
        # column labels the shared x axis.
        if ax.get_subplotspec().colspan.start > 0:
            _light_axis(ax, "y")
        if ax not in bottom:
            _light_axis(ax, "x")
    fig.suptitle(_label(title), y=1 - 0.12 / height)
    _legend_outside(fig, in_axes[:1] + df_axes[:1], ncols=4, loc="outside lower center")
    return figure_to_svg(fig, key, title)


def _share_y(axes: list) -> None:
    """Give axes one common y range (the union of their data limits)."""
    lims = [ax.get_ylim() for ax in axes if ax.has_data()]
    if not lims:
        return
    lo, hi = min(a for a, _ in lims), max(b for _, b in lims)
    for ax in axes:
        ax.set_ylim(lo, hi)


@_report_style
def traces_svg(frame: pd.DataFrame, title: str, key: str, max_signals: int = 4) -> str | None:
    """Generic plot of a trace: one panel per signal, one line per controller.

    Parameters
    ----------
    frame : pandas.DataFrame
        ``t`` [s] and ``<controller>:<signal>`` (or plain signal) columns.
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.
    max_signals : int, optional
        Panels drawn at most, in column order.

    Returns
    -------
    str or None
        SVG, or ``None`` if the trace has no numeric column besides ``t``.
        Axis labels carry the signal's unit from :mod:`reports.units`.
    """
    panels: dict[str, list[tuple[str, str]]] = {}
    for col in frame.columns:
        if col == "t" or not pd.api.types.is_numeric_dtype(frame[col]):
            continue
        controller, sep, signal = str(col).rpartition(":")
        panels.setdefault(signal, []).append((controller if sep else signal, col))
    if not panels:
        return None
    chosen = list(panels.items())[:max_signals]
    fig, axes = _figure(height=1.2 + 2.2 * len(chosen), nrows=len(chosen), sharex=True)
    names = [name for _, lines in chosen for name, _ in lines]
    colors = controller_colors(names)
    for i, (ax, (signal, lines)) in enumerate(zip(axes[:, 0], chosen, strict=True)):
        for name, col in lines:
            _plot(ax, frame["t"], frame[col], label=_label(name), color=colors[name])
        label_axes(ax, None, _label(axis_label(signal)), i)
    label_axes(axes[-1, 0], "t [s]", None, len(chosen))
    axes[0, 0].set_title(_label(title))
    _legend_outside(fig, axes[:, 0])
    return figure_to_svg(fig, key, title)


def _categories(values: pd.Series) -> list:
    """Distinct values in numeric or natural order."""
    distinct = list(dict.fromkeys(values.dropna()))
    try:
        return sorted(distinct, key=float)
    except (TypeError, ValueError):
        return sorted(distinct, key=lambda v: natural_key(str(v)))


def _tick(value: object) -> str:
    return f"{value:g}" if isinstance(value, (int, float, np.integer, np.floating)) else _label(value)


def category_ticks(ax, cats: list, axis_label: str) -> str:
    """Put one tick per category on the x axis so that no two labels overlap.

    Labels sharing a word prefix (``test1`` … ``test16``) are shortened to what differs and
    the prefix moves to the axis label; labels that would not fit side by side in the panel's
    width (:data:`CHAR_WIDTH_EM` per character) stand upright.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The panel.
    cats : list
        Category values in axis order (positions 0, 1, ...).
    axis_label : str
        The axis label before shortening.

    Returns
    -------
    str
        The axis label to use (with the removed prefix named, e.g. ``"budget (Table 3 test) [no.]"``).
    """
    texts = [_tick(v) for v in cats]
    prefix = re.match(r"[^\d]*", texts[0]).group(0) if texts else ""
    if prefix and len(texts) > 1 and all(t.startswith(prefix) and t[len(prefix):].isdigit() for t in texts):
        texts = [t[len(prefix):] for t in texts]
        if prefix.strip() not in axis_label:
            axis_label = f"{axis_label} ({prefix.strip()} number)"
    ax.set_xticks(range(len(cats)), texts, rotation=90 if _crowded(ax, texts) else 0)
    return axis_label


#: Width of one tick-label character as a fraction of the font size (DejaVu Sans digits: 0.64).
CHAR_WIDTH_EM = 0.64


def _crowded(ax, texts: list[str]) -> bool:
    """Whether horizontal labels (and a space each) would need more than the panel's width."""
    fig_width_pt = ax.figure.get_figwidth() * 72.0
    width_pt = ax.get_position().width * fig_width_pt
    size = float(matplotlib.rcParams["xtick.labelsize"] if isinstance(matplotlib.rcParams["xtick.labelsize"], float | int)
                 else matplotlib.rcParams["font.size"])
    return sum(len(t) + 1.5 for t in texts) * CHAR_WIDTH_EM * size > width_pt


@_report_style
def worstcase_heatmap_svg(rows: pd.DataFrame, x: str, y: str, panel: str | None, labels: dict[str, str],
                          key: str, limit: float | None = None) -> str | None:
    """Worst peak |Δf| over a two-parameter grid, one panel per controller and ``panel`` value.

    Parameters
    ----------
    rows : pandas.DataFrame
        ``results.csv`` rows with ``controller``, the grid columns, ``df_max``
        [Hz] and ``stable``.
    x, y : str
        Grid columns on the axes (e.g. ``plant.H``, ``plant.D``).
    panel : str or None
        Grid column with one panel per value (e.g. ``loop.delay``).
    labels : dict of str to str
        Axis label (with unit) per grid column.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.
    limit : float, optional
        |Δf| limit [Hz]; cells above it are framed in vermillion.

    Returns
    -------
    str or None
        SVG, or ``None`` without a finite stable worst case.  A cell holds
        the largest worst case over every other grid column (e.g. the
        budgets); a cell whose loop is unstable is grey and says so, it has
        no finite worst case to colour.
    """
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Rectangle

    peak = pd.to_numeric(rows["df_max"], errors="coerce")
    unstable = rows["stable"].map(is_unstable) if "stable" in rows else pd.Series(False, index=rows.index)
    finite = peak[~unstable & np.isfinite(peak) & (peak > 0)]
    if finite.empty:
        return None
    controllers = list(dict.fromkeys(rows["controller"]))
    pvalues = _categories(rows[panel]) if panel else [None]
    xs, ys = _categories(rows[x]), _categories(rows[y])
    norm = LogNorm(vmin=float(finite.min()), vmax=float(finite.max()) * (1 + 1e-9))
    cmap = colormaps["viridis"]
    fig, axes = _figure(height=0.9 + (0.55 * len(ys) + 0.9) * len(controllers), nrows=len(controllers),
                        ncols=len(pvalues), sharex=True, sharey=True)
    for r, controller in enumerate(controllers):
        for c, pv in enumerate(pvalues):
            ax = axes[r, c]
            ax.grid(False)
            sel = (rows["controller"] == controller) & (rows[panel] == pv if panel else True)
            for i, xv in enumerate(xs):
                for j, yv in enumerate(ys):
                    cell = sel & (rows[x] == xv) & (rows[y] == yv)
                    if not cell.any():
                        continue
                    if unstable[cell].any():
                        ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, facecolor="0.85", hatch="//",
                                               edgecolor="0.6"))
                        ax.text(i, j, "unstable", ha="center", va="center", fontsize=8.5, color="0.25")
                        continue
                    value = float(peak[cell].max())
                    bad = limit is not None and value > limit
                    ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, facecolor=cmap(norm(value)),
                                           edgecolor="#D55E00" if bad else "white", linewidth=2.5 if bad else 1))
                    light = norm(value) > 0.6
                    ax.text(i, j, f"{value:.3g} Hz", ha="center", va="center", fontsize=9,
                            color="black" if light else "white")
            ax.set_xlim(-0.5, len(xs) - 0.5)
            ax.set_ylim(-0.5, len(ys) - 0.5)
            ax.set_xticks(range(len(xs)), [_tick(v) for v in xs])
            ax.set_yticks(range(len(ys)), [_tick(v) for v in ys])
            title = _label(controller)
            if panel:
                name, _, unit = labels.get(panel, panel).partition(" [")
                title += f", {name} = {_tick(pv)} {unit.rstrip(']')}".rstrip()
            ax.set_title(title, fontsize=9.5)
            n = r * len(pvalues) + c
            label_axes(ax, labels.get(x, x) if r == len(controllers) - 1 else None,
                        labels.get(y, y) if c == 0 else None, n)
    bar = fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes, shrink=0.9)
    bar.set_label("worst peak |Δf| [Hz] (log scale)", gid="ylabel-bar")
    title = "Worst case over the grid" + (f" (framed: above the {limit:g} Hz limit)" if limit else "")
    fig.suptitle(title)
    return figure_to_svg(fig, key, title)


@_report_style
def margin_points_svg(rows: pd.DataFrame, grid: list[str], labels: dict[str, str], key: str) -> str | None:
    """Robustness margin of every stable grid point, one panel per grid parameter.

    Parameters
    ----------
    rows : pandas.DataFrame
        ``results.csv`` rows with ``controller``, the grid columns,
        ``margin`` [-] (largest deviation scale k keeping |Δf| within the
        limit) and optionally ``stable``.
    grid : list of str
        Grid columns; each is the x axis of one panel (values in order).
    labels : dict of str to str
        Axis label (with unit) per grid column.
    key : str
        Unique id prefix, see :func:`figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or ``None`` without a finite positive margin.  Points of one
        controller are offset side by side; the dashed line k = 1 is the set
        as specified (below it the limit is already exceeded).  A grid value
        whose loops are all unstable has no point and says "unstable".
    """
    margin = pd.to_numeric(rows["margin"], errors="coerce")
    unstable = rows["stable"].map(is_unstable) if "stable" in rows else pd.Series(False, index=rows.index)
    ok = np.isfinite(margin) & (margin > 0) & ~unstable
    if not ok.any() or not grid:
        return None
    data = rows[ok].assign(_m=margin[ok])
    controllers = list(dict.fromkeys(data["controller"]))
    colors = controller_colors(controllers)
    ncols = min(len(grid), 4)
    nrows = -(-len(grid) // ncols)
    fig, axes = _figure(height=0.9 + 2.9 * nrows, nrows=nrows, ncols=ncols, sharey=True)
    for i, ax in enumerate(axes.flat):
        if i >= len(grid):
            ax.set_visible(False)
            continue
        col = grid[i]
        cats = _categories(rows[col])
        pos = {v: k for k, v in enumerate(cats)}
        for j, controller in enumerate(controllers):
            mine = data[data["controller"] == controller]
            offset = (j - (len(controllers) - 1) / 2) * 0.6 / max(len(controllers), 1)
            xs = mine[col].map(pos).to_numpy(dtype=float) + offset
            ax.plot(xs, mine["_m"].to_numpy(dtype=float), "o", markersize=4, alpha=0.75,
                    color=colors[controller], label=_label(controller))
        for value in cats:
            if not (data[col] == value).any():
                ax.text(pos[value], 0.92, "unstable", transform=ax.get_xaxis_transform(), ha="center",
                        va="center", color="0.35", fontsize=9)
        ax.axhline(1.0, color="0.3", linestyle="--", linewidth=1.0)
        _plain_log_y(ax)
        xlabel = category_ticks(ax, cats, labels.get(col, col))
        ax.set_xlim(-0.6, len(cats) - 0.4)
        label_axes(ax, xlabel, "margin k* [-] (log scale)" if i % ncols == 0 else None, i)
    fig.suptitle("Robustness margin k* of every stable grid point (dashed: k = 1, the set as given)")
    _legend_outside(fig, axes.flat[:1], loc="outside lower center")
    return figure_to_svg(fig, key, "Robustness margin over the grid")
