"""The report's replay section: the worst case replayed in the model's own simulator beside the linear prediction.

Reads ``replay.csv`` (written by a ``type = "channels"`` source with ``replay``; columns
``scenario, controller, item, case, output, unit, t, linear, replay, replay_status``) and
states, per worst case and output, the peak |y| of the linear prediction and of the replay,
their times and the differences; one figure per worst case overlays both for the output that
attains the worst case. A difference at the set's full amplitude is the nonlinearity the linear
certificate does not cover: it is shown, not hidden. So is a replay that failed (a voltage
collapse, a simulation that stopped: ``replay_status = "failed: ..."``): its row states the
reason, its peak is taken over the samples the replay gave (NaN without any), and the
sentence counts the failures. The section is left out without ``replay.csv``.
"""

from __future__ import annotations

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from . import tables
from ._paths import safe_child
from .figures import RC_PARAMS, figure_to_svg
from .sections import Block, Section, SectionBuilder, make_section, register_section, text_block

__all__ = ["REPLAY_FILE", "REPLAY_OK", "peak_comparison", "replay_section", "replay_sentence", "replay_svg"]

REPLAY_FILE = "replay.csv"
"""The long table of replays beside their linear predictions (campaigns.kinds.channel_results)."""

REPLAY_OK = "ok"
"""``replay_status`` of a replay that reached the end (campaigns.kinds.replay; a file without the column is all ok)."""

_TEXT = {c: "string" for c in ("scenario", "controller", "item", "case", "output", "unit", "replay_status")}


def _peak(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Signed value and time [s] of the largest finite |y| (the first sample attaining it); NaN without one."""
    a = np.where(np.isfinite(y), np.abs(y), -1.0)
    k = int(np.argmax(a))
    return (float(y[k]), float(t[k])) if a[k] >= 0 else (float("nan"), float("nan"))


def peak_comparison(frame: pd.DataFrame) -> pd.DataFrame:
    """Per worst case and output: linear and replayed peaks, their times and differences.

    Parameters
    ----------
    frame : pandas.DataFrame
        ``replay.csv``.

    Returns
    -------
    pandas.DataFrame
        ``case, controller, output, unit, linear_peak, linear_t_s, replay_peak, replay_t_s,
        peak_diff_pct`` (100·(|replay| − |linear|)/|linear|; NaN for a zero linear peak),
        ``t_diff_s`` (replay − linear) [s] and ``replay_status`` (:data:`REPLAY_OK` or
        ``"failed: <reason>"``; the peak of a failed replay is over the samples it gave), in
        the file's order.
    """
    if "replay_status" not in frame.columns:
        frame = frame.assign(replay_status=REPLAY_OK)
    rows = []
    for (item, output), g in frame.groupby(["item", "output"], sort=False):
        t = g["t"].to_numpy(float)
        lin, t_lin = _peak(t, g["linear"].to_numpy(float))
        rep, t_rep = _peak(t, g["replay"].to_numpy(float))
        diff = 100.0 * (abs(rep) - abs(lin)) / abs(lin) if lin != 0 else float("nan")
        first = g.iloc[0]
        rows.append({"case": first["case"], "controller": first["controller"], "output": output,
                     "unit": first["unit"], "linear_peak": lin, "linear_t_s": t_lin, "replay_peak": rep,
                     "replay_t_s": t_rep, "peak_diff_pct": diff, "t_diff_s": t_rep - t_lin,
                     "replay_status": str(first["replay_status"])})
    return pd.DataFrame(rows)


def replay_svg(g: pd.DataFrame, title: str, key: str) -> str | None:
    """The linear prediction and the replay of one output over time (None for an empty frame)."""
    if g.empty:
        return None
    unit = str(g["unit"].iloc[0])
    with matplotlib.rc_context(RC_PARAMS):
        fig = Figure(figsize=(7.0, 2.8), layout="constrained")
        ax = fig.subplots()
        ax.plot(g["t"], g["linear"], label="linear prediction", color="#1f77b4", linewidth=1.2)
        ax.plot(g["t"], g["replay"], label="replay", color="#d62728", linewidth=1.0, linestyle="--")
        ax.set(xlabel="t [s]", ylabel=f"{g['output'].iloc[0]} [{unit}]", title=title)
        ax.legend(loc="best", fontsize=7)
        return figure_to_svg(fig, key, title)


def replay_sentence(cmp: pd.DataFrame) -> str:
    """The section's statement of :func:`peak_comparison`: the largest difference in peak, and the failures."""
    ok = cmp[cmp["replay_status"] == REPLAY_OK]
    text = "The worst disturbance of each source was replayed in the model's own simulator."
    if ok["peak_diff_pct"].notna().any():
        worst = ok.loc[ok["peak_diff_pct"].abs().idxmax()]
        text += (f" The largest difference in peak is {worst['peak_diff_pct']:+.3g} % ({worst['output']}, "
                 f"{worst['case']}: {worst['replay_peak']:.5g} {worst['unit']} at {worst['replay_t_s']:.4g} s "
                 f"replayed, {worst['linear_peak']:.5g} at {worst['linear_t_s']:.4g} s predicted).")
    failed = cmp[cmp["replay_status"] != REPLAY_OK]
    if not failed.empty:
        first = failed.iloc[0]
        text += (f" {len(failed)} of {len(cmp)} replayed outputs failed (first: {first['output']}, {first['case']} / "
                 f"{first['controller']}: {first['replay_status']}); their rows keep the linear prediction.")
    return text + (" The linear certificate holds for the linearisation; the difference is the nonlinearity it does "
                   "not cover.")


def replay_section(b: SectionBuilder) -> Section | None:
    """The replay section: one sentence, the peak comparison table, one figure per worst case."""
    path = safe_child(b.data.folder, REPLAY_FILE)
    if not path.is_file():
        return None
    frame = pd.read_csv(path, dtype=_TEXT)
    if frame.empty:
        return None
    cmp = peak_comparison(frame)
    blocks: list[Block | None] = [text_block(replay_sentence(cmp)), Block("table", tables.frame_table(
        cmp, "Peak |y| predicted by the linear model and replayed (difference in % of the linear peak; time of "
             "peak replay − linear)", max_rows=b.max_rows))]
    results = b.data.results
    # The output that attains each worst case (results.csv); ids compared as text (an id may be all digits).
    worst = (dict(zip(results["item"].astype(str), results["output"].astype(str)))
             if {"item", "output"} <= set(results.columns) else {})
    for item, g in frame.groupby("item", sort=False):
        output = worst.get(str(item), g["output"].iloc[0])
        one = g[g["output"] == output]
        title = f"{one['case'].iloc[0]} / {one['controller'].iloc[0]}: {output}"
        status = str(one["replay_status"].iloc[0]) if "replay_status" in one.columns else REPLAY_OK
        replay = "its replay" if status == REPLAY_OK else f"its replay, which {status} (drawn up to where it stopped)"
        blocks.append(b.figure(replay_svg, one, title,
                               caption=f"{title}: the worst disturbance's linear prediction and {replay}."))
    return make_section("replay", "Replay in the source simulator", blocks)


register_section("replay", replay_section, 125)  # beside the worst scenarios (130)
