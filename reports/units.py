"""Units of every quantity the report shows, in the project's bracket convention.

One table for metrics (``results.csv`` columns), one for signals (trace
columns), and the rules that combine them: an integral index of a signal in
Hz has unit Hz²·s, the same index of a voltage error in p.u. has p.u.²·s.
Everything that labels an axis or a column asks this module, so a unit is
written in one place only.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = [
    "SIGNAL_UNITS",
    "SIGNAL_NAMES",
    "METRIC_UNITS",
    "COLUMN_UNITS",
    "CAMPAIGN_SIGNAL_UNITS",
    "UNKNOWN_UNIT",
    "signal_unit",
    "axis_label",
    "metric_unit",
    "campaign_signal_unit",
    "PARAMETER_UNITS",
    "PARAMETER_NAMES",
    "parameter_unit",
    "parameter_label",
    "manifest_unit",
    "UNIT_NOT_GIVEN",
]

#: Text used inside brackets when a quantity's unit is not recorded anywhere.
UNKNOWN_UNIT = "unit not recorded"

#: Unit of each trace signal (column suffix after ``<controller>:``).
SIGNAL_UNITS: dict[str, str] = {
    "df": "Hz",
    "Vt": "p.u.",
    "dVt": "p.u.",
    "Vs": "p.u.",
    "d_hat": "p.u.",
    "d_actual": "p.u.",
    "dP_pv": "p.u.",
    "dP_L": "p.u.",
    "y_out": "Hz",
    "t": "s",
}

#: Display name of each trace signal.
SIGNAL_NAMES: dict[str, str] = {
    "df": "Δf",
    "Vt": "V_t",
    "Vs": "V_s",
    "dVt": "V_t − V_ref",
    "d_hat": "d̂",
    "d_actual": "d",
    "dP_pv": "ΔP_PV",
    "dP_L": "ΔP_L",
    "y_out": "Δf",
    "t": "t",
}

#: Unit of each metric as a template in the signal's unit ``{u}``.
METRIC_UNITS: dict[str, str] = {
    "df_max": "{u}",
    "peak": "{u}",
    "bound": "{u}",
    "nadir": "{u}",
    "ISE": "{u}²·s",
    "ITSE": "{u}²·s²",
    "IAE": "{u}·s",
    "ITAE": "{u}·s²",
    "rocof": "{u}/s",
    "df_nadir": "{u}",
    "rocof_max": "{u}/s",
    "MO": "p.u.",
    "settling_time": "s",
    "peak_time": "s",
    "recovery_time": "s",
    "margin": "-",
    "worst_df": "Hz",
    "gain_at_0.1rad_s": "dB",
    "phase_at_0.1rad_s": "deg",
    "cutoff": "rad/s",
    "spectral_radius": "-",
    # Worst cases of channels sources (campaigns.kinds.channel_results), in the unit of the row's output.
    "worst": "{u}",
    "worst_nadir": "{u}",
    "worst_rocof": "{u}/s",
    # Worst-case rows of a loop with limits (campaigns.kinds.limits): bounds of the peak, relative gap.
    "df_max_lower": "{u}",
    "df_max_upper": "{u}",
    "df_max_linear": "{u}",
    "gap": "-",
}

#: Unit of non-metric ``results.csv`` columns that carry numbers.
COLUMN_UNITS: dict[str, str] = {
    "delay": "s",
    "loop.delay": "s",
    "H": "s",
    "plant.H": "s",
    "D": "p.u./Hz",
    "plant.D": "p.u./Hz",
    "disturbance": "-",
    "scale": "-",
    "dP_pv": "p.u.",
    "dP_L": "p.u.",
    "dP_load": "p.u.",
    "t_peak_s": "s",
    "peak_hz": "Hz",
    "bound_hz": "Hz",
    "solve_s": "s",
    "bound_linear": "Hz",
    "falsify_s": "s",
    "milp_s": "s",
    "falsify_simulations": "-",
    "milp_binaries": "-",
    # PID gains of the AVR loops (Table 2), on the per-unit voltage error.
    "K_p": "-",
    "K_i": "1/s",
    "K_d": "s",
}

#: Signal unit of the paper's campaigns whose indices are not of Δf [Hz]:
#: Table 2 integrates the AVR voltage error V_ref − V_s.
CAMPAIGN_SIGNAL_UNITS: dict[str, str] = {"table2": "p.u."}


def signal_unit(signal: str) -> str:
    """Unit of a trace signal, or :data:`UNKNOWN_UNIT`.

    Parameters
    ----------
    signal : str
        Signal name, e.g. ``"df"`` or ``"Vt"``.

    Returns
    -------
    str
        E.g. ``"Hz"``.
    """
    return SIGNAL_UNITS.get(str(signal), UNKNOWN_UNIT)


def axis_label(signal: str) -> str:
    """Axis label ``name [unit]`` of a trace signal.

    Parameters
    ----------
    signal : str
        Signal name, e.g. ``"df"``.

    Returns
    -------
    str
        E.g. ``"Δf [Hz]"``; unknown signals keep their name and say that
        no unit was recorded.
    """
    name = SIGNAL_NAMES.get(str(signal), str(signal))
    return f"{name} [{signal_unit(signal)}]"


def campaign_signal_unit(campaign: str) -> str:
    """Unit of the signal a campaign's indices integrate (Δf [Hz] unless listed).

    Parameters
    ----------
    campaign : str
        ``campaign`` column of ``results.csv``.

    Returns
    -------
    str
    """
    return CAMPAIGN_SIGNAL_UNITS.get(str(campaign), "Hz")


def metric_unit(metric: str, signal_unit_: str = "Hz", overrides: Mapping[str, str] | None = None) -> str:
    """Unit of a metric or numeric column.

    Parameters
    ----------
    metric : str
        Column name, e.g. ``"ISE"``.
    signal_unit_ : str, optional
        Unit of the signal the index is computed on.
    overrides : Mapping of str to str, optional
        Units that take precedence (e.g. read from the campaign folder).

    Returns
    -------
    str
        The unit, ``"-"`` for dimensionless, ``""`` when not known.
    """
    if overrides and metric in overrides:
        return str(overrides[metric])
    if metric in METRIC_UNITS:
        return METRIC_UNITS[metric].format(u=signal_unit_)
    for suffix in ("_bound", "_lower", "_upper", "_linear"):
        if metric.endswith(suffix) and metric != suffix.lstrip("_"):
            # A worst case's certificate and a limited row's bounds carry its objective's unit
            # (rocof_max_bound, rocof_max_lower, rocof_max_bound_linear: Hz/s).
            if unit := metric_unit(metric.removesuffix(suffix), signal_unit_, overrides):
                return unit
    return COLUMN_UNITS.get(metric, "")


#: Display name of a tuned parameter by its last path part.
PARAMETER_NAMES: dict[str, str] = {"q_lambda": "λ"}


#: Unit of a tuned or swept parameter by its last path part, for a loop on Δf [Hz]
#: (the integral gain acts on ∫Δf and gives a power in p.u.).
PARAMETER_UNITS: dict[str, str] = {
    "q_lambda": "s",
    "K_i": "p.u./(Hz·s)",
    "K_p": "p.u./Hz",
    "K_d": "p.u.·s/Hz",
    "H": "s",
    "D": "p.u./Hz",
    "delay": "s",
    "T_vi": "s",
}

def parameter_unit(path: str) -> str:
    """Unit of a dotted spec path by its last part (``controllers.DOBC.q_lambda`` → ``"s"``),
    ``""`` when :data:`PARAMETER_UNITS` does not list it."""
    return PARAMETER_UNITS.get(str(path).rsplit(".", 1)[-1], "")


def parameter_label(path: str) -> str:
    """Short display name of a parameter path: ``controllers.DOBC.q_lambda`` → ``λ``."""
    last = str(path).rsplit(".", 1)[-1]
    return PARAMETER_NAMES.get(last, last)


def manifest_unit(manifest: Mapping[str, object], column: str, default: str | None = None) -> str:
    """Unit of a ``results.csv`` column as the campaign recorded it (``manifest.json`` ``units``).

    The campaign writes the unit of every column from the plant or model record (V for an
    AVR's terminal voltage, Hz for Δf, whatever a user model declares), so this is the first
    place to ask.

    Parameters
    ----------
    manifest : Mapping
        Parsed ``manifest.json``.
    column : str
        Column name.
    default : str, optional
        Returned when the manifest has no unit for the column. If None: a folder whose
        manifest records no units at all (written before units were recorded) gets the
        unit of :func:`metric_unit` for the column's name (``df_max`` is Δf [Hz]); otherwise
        :data:`UNIT_NOT_GIVEN`.

    Returns
    -------
    str
    """
    units = manifest.get("units")
    if isinstance(units, Mapping) and str(units.get(column, "")).strip():
        return str(units[column])
    if default is not None:
        return default
    if not isinstance(units, Mapping):
        return metric_unit(column) or UNIT_NOT_GIVEN
    return UNIT_NOT_GIVEN


#: Text used when a campaign's record gives no unit for a column (a user model that states none).
UNIT_NOT_GIVEN = "unit not given"
