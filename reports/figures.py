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
import re
import warnings
from collections.abc import Callable, Iterable

import matplotlib

# Headless, file-only rendering: never pick an interactive backend, whatever
# the user's environment says (reports are built on CI and servers).
matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .campaign import WORSTCASE_SETS, natural_key  # noqa: E402

__all__ = [
    "figure_to_svg",
    "signal_columns",
    "frequency_response_svg",
    "disturbance_estimate_svg",
    "avr_step_svg",
    "qfilter_bode_svg",
    "worstcase_bars_svg",
    "worstcase_trajectory_svg",
    "margin_curves_svg",
    "traces_svg",
]

#: Matplotlib settings used for every report figure (applied in a context,
#: never globally).  ``svg.fonttype='none'`` keeps text as text, which is
#: small and searchable and needs no embedded font files.
RC_PARAMS: dict[str, object] = {
    "svg.hashsalt": "wc-dobc-report",
    "svg.fonttype": "none",
    "font.size": 9.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.fontsize": 8.0,
    "lines.linewidth": 1.2,
}

# Points kept per plotted series: enough to look exact at report width while a
# 20 001-sample trace does not make a multi-megabyte page.
_MAX_POINTS = 2000
_SET_COLORS = {"step": "#7f7f7f", "box": "#d62728", "ramp": "#ff7f0e", "tv": "#2ca02c", "budget": "#1f77b4"}

_PROLOGUE = re.compile(r"\A.*?(?=<svg\b)", re.S)
_METADATA = re.compile(r"\s*<metadata>.*?</metadata>", re.S)
_ID = re.compile(r'\bid="([^"]+)"')
_HREF = re.compile(r'\b((?:xlink:)?href)="#([^"]+)"')
_URL = re.compile(r"url\(#([^)]+)\)")
# Inline SVG in HTML needs no namespace declarations (the HTML parser puts
# <svg> and xlink:href in their namespaces), and dropping them leaves the
# page without a single URL.
_XMLNS = re.compile(r'\s+xmlns(?::xlink)?="[^"]*"')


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
    aria = html.escape(title, quote=True)
    return svg.replace("<svg ", f'<svg role="img" aria-label="{aria}" ', 1).strip() + "\n"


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


def _figure(width: float = 7.0, height: float = 3.2, nrows: int = 1) -> tuple[Figure, list]:
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _decimate(x: np.ndarray, y: np.ndarray, max_points: int = _MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Keep each bucket's min and max so peaks survive the thinning."""
    n = len(x)
    if n <= max_points:
        return x, y
    edges = np.linspace(0, n, max_points // 2 + 1).astype(int)
    finite = np.isfinite(y)
    keep = [0, n - 1]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        ok = finite[a:b]
        if not ok.any():
            keep.append(a)
            continue
        seg = y[a:b]
        keep.append(a + int(np.argmin(np.where(ok, seg, np.inf))))
        keep.append(a + int(np.argmax(np.where(ok, seg, -np.inf))))
    idx = np.unique(keep)
    return x[idx], y[idx]


def _plot(ax, x: Iterable, y: Iterable, **kwargs) -> None:
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    ax.plot(*_decimate(xs, ys), **kwargs)


def _legend(ax) -> None:
    # Calling legend() with no labelled artists warns, and warnings are errors.
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", ncols=2 if len(ax.get_lines()) > 6 else 1)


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


def _signal_plot(frame: pd.DataFrame, signal: str, ylabel: str, title: str, key: str) -> str | None:
    cols = signal_columns(frame, signal)
    if not cols:
        return None
    fig, (ax,) = _figure()
    for controller, col in cols.items():
        _plot(ax, frame["t"], frame[col], label=_label(controller))
    ax.set(xlabel="t [s]", ylabel=ylabel, title=_label(title))
    _legend(ax)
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
    return _signal_plot(frame, "df", "Δf [Hz]", title, key)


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
    return _signal_plot(frame, "Vt", "V_t [p.u.]", title, key)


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
        SVG, or ``None`` if no controller has both columns.
    """
    actual = signal_columns(frame, "d_actual")
    estimate = signal_columns(frame, "d_hat")
    both = [c for c in actual if c in estimate]
    if not both:
        return None
    fig, (ax,) = _figure()
    for controller in both:
        name = _label(controller)
        _plot(ax, frame["t"], frame[actual[controller]], label=f"{name}: actual d")
        _plot(ax, frame["t"], frame[estimate[controller]], label=f"{name}: estimate d̂", linestyle="--")
    ax.set(xlabel="t [s]", ylabel="d [p.u.]", title=_label(title))
    _legend(ax)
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
        Frequency [rad/s] marked with a dashed line; Table 1 reads gain and
        phase at 0.1 rad/s.

    Returns
    -------
    str or None
        SVG, or ``None`` if there is no positive frequency to plot.
    """
    data = bode[np.isfinite(bode["omega"]) & (bode["omega"] > 0)]
    if data.empty:
        return None
    fig, (ax_gain, ax_phase) = _figure(height=4.6, nrows=2)
    for lam in sorted(data["lambda"].unique(), key=float):
        part = data[data["lambda"] == lam].sort_values("omega")
        ax_gain.plot(part["omega"], part["gain_db"], label=f"λ = {lam:g} s")
        ax_phase.plot(part["omega"], part["phase_deg"])
    for ax in (ax_gain, ax_phase):
        ax.set_xscale("log")
        ax.axvline(omega_mark, color="0.4", linestyle=":", linewidth=1.0)
    ax_gain.set(ylabel="|Q| [dB]", title="Q-filter Bode diagram")
    ax_phase.set(xlabel="ω [rad/s]", ylabel="∠Q [deg]")
    _legend(ax_gain)
    return figure_to_svg(fig, key, "Q-filter Bode diagram")


def _ordered_sets(sets: Iterable[str]) -> list[str]:
    present = set(sets)
    known = [s for s in WORSTCASE_SETS if s in present]
    return known + sorted(present.difference(WORSTCASE_SETS))


@_report_style
def worstcase_bars_svg(worstcase: pd.DataFrame, controller: str, key: str) -> str | None:
    """Grouped bars per test: step peak beside the worst case of each set.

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
        SVG, or ``None`` if the controller has no finite peak.  A black tick
        marks the certified bound where it lies above the attained peak.
    """
    rows = worstcase[worstcase["controller"] == controller]
    peaks = rows.pivot_table(index="test", columns="set", values="peak_hz", aggfunc="max")
    bounds = rows.pivot_table(index="test", columns="set", values="bound_hz", aggfunc="max")
    if not np.isfinite(peaks.to_numpy(dtype=float)).any():
        return None
    tests = sorted(peaks.index, key=natural_key)
    sets = _ordered_sets(peaks.columns)
    width = 0.8 / len(sets)
    fig, (ax,) = _figure(width=9.0, height=3.6)
    x = np.arange(len(tests))
    bound_labelled = False
    for i, name in enumerate(sets):
        heights = peaks.reindex(tests)[name].to_numpy(dtype=float)
        xs = x - 0.4 + (i + 0.5) * width
        ok = np.isfinite(heights)
        ax.bar(xs[ok], heights[ok], width=width, label=_label(name), color=_SET_COLORS.get(name))
        if name in bounds.columns:
            bnd = bounds.reindex(tests)[name].to_numpy(dtype=float)
            above = ok & np.isfinite(bnd) & (bnd > heights * (1 + 1e-6))
            if above.any():
                ax.plot(xs[above], bnd[above], linestyle="none", marker="_", color="black",
                        markersize=6, label=None if bound_labelled else "certified bound")
                bound_labelled = True
    ax.set_xticks(x, [_label(t) for t in tests], rotation=45, ha="right")
    title = f"Peak |Δf| per test, {controller}: step vs. worst case per set"
    ax.set(ylabel="peak |Δf| [Hz]", title=_label(title))
    _legend(ax)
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
    fig, (ax_in, ax_df) = _figure(height=4.6, nrows=2)
    for col in inputs:
        # Worst cases are piecewise constant: draw them as held steps.
        _plot(ax_in, frame["t"], frame[col], label=col, drawstyle="steps-post")
    if "df" in frame.columns:
        _plot(ax_df, frame["t"], frame["df"], color="black", label="Δf")
        magnitude = np.abs(frame["df"].to_numpy(dtype=float))
        if np.isfinite(magnitude).any():
            # Mark the peak: the number the worst-case analysis certifies.
            i = int(np.nanargmax(magnitude))
            ax_df.plot(frame["t"].iloc[i], frame["df"].iloc[i], "o", color="#d62728",
                       label=f"peak |Δf| = {magnitude[i]:.4g} Hz")
            _legend(ax_df)
    ax_in.set(ylabel="ΔP [p.u.]", title=_label(title))
    ax_df.set(xlabel="t [s]", ylabel="Δf [Hz]")
    _legend(ax_in)
    return figure_to_svg(fig, key, title)


@_report_style
def margin_curves_svg(margins: pd.DataFrame, key: str, max_lines: int = 24) -> str | None:
    """Budget margin of each controller over the stress grid.

    Parameters
    ----------
    margins : pandas.DataFrame
        ``margins.csv``: ``controller``, grid parameter columns, ``margin``
        (largest budget scale keeping |Δf| within the limit).
    key : str
        Unique id prefix, see :func:`figure_to_svg`.
    max_lines : int, optional
        Curves drawn at most; the first grid parameter is the x axis and each
        combination of the others is one curve.

    Returns
    -------
    str or None
        SVG, or ``None`` if there is no margin to draw.
    """
    if margins.empty:
        return None
    params = [c for c in margins.columns if c not in ("controller", "margin")]
    fig, (ax,) = _figure()
    if not params:
        names = [_label(c) for c in margins["controller"]]
        ax.bar(names, margins["margin"].to_numpy(dtype=float))
        ax.set(ylabel="margin [budget scale]", title="Budget margin per controller")
        return figure_to_svg(fig, key, "Budget margin per controller")
    xname, others = params[0], params[1:]
    numeric = pd.api.types.is_numeric_dtype(margins[xname])
    groups = margins.groupby(["controller", *others], sort=False, dropna=False)
    for n, (labels, part) in enumerate(groups):
        if n >= max_lines:
            break
        labels = labels if isinstance(labels, tuple) else (labels,)
        extra = ", ".join(f"{p}={v}" for p, v in zip(others, labels[1:], strict=True))
        name = _label(labels[0]) + (f" ({_label(extra)})" if extra else "")
        part = part.sort_values(xname) if numeric else part
        xs = part[xname].to_numpy(dtype=float) if numeric else part[xname].astype(str).to_numpy()
        ax.plot(xs, part["margin"].to_numpy(dtype=float), marker="o", markersize=3, label=name)
    ax.set(xlabel=_label(xname), ylabel="margin [budget scale]", title="Budget margin over the stress grid")
    _legend(ax)
    return figure_to_svg(fig, key, "Budget margin over the stress grid")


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
    fig, axes = _figure(height=1.2 + 1.9 * len(chosen), nrows=len(chosen))
    for ax, (signal, lines) in zip(axes, chosen, strict=True):
        for name, col in lines:
            _plot(ax, frame["t"], frame[col], label=_label(name))
        ax.set(ylabel=_label(signal))
        _legend(ax)
    axes[0].set_title(_label(title))
    axes[-1].set_xlabel("t [s]")
    return figure_to_svg(fig, key, title)
