"""The worst case replayed in the model's source simulator (``replay = "module:function"`` of a channels source).

The function is called as ``function(t, trajectories, **plant.parameters)``: ``t`` the loop's
sample times [s] from 0 to the horizon, ``trajectories`` channel name → the worst deviation
at each t (held until the next sample, as the linear loop sees it). It returns output name →
the simulated deviation at each t, for every analysed output (other outputs are ignored).
``examples.andes_grid.replay`` is one: ANDES's nonlinear time-domain simulation.

Which failures are data and which are bad input
-----------------------------------------------
A replay that fails *numerically* at one grid point is a result: the nonlinear model left
the region where the linear certificate speaks (a voltage collapse, a simulation that
stops, a diverging Newton step). The run goes on, the linear prediction is kept, and the
replay row says so (:attr:`ReplayResult.status`, ``replay_status`` in ``replay.csv`` and
``results.csv``: ``"failed: <one-line reason>"``, the replayed samples NaN where missing):

* the function raises an exception other than ``TypeError`` and ``ValueError`` (for
  instance ``RuntimeError``, ANDES's ``ReplayError``, ``ArithmeticError``), or
  ``numpy.linalg.LinAlgError`` (a singular Jacobian: a ``ValueError`` by inheritance, but
  numerical);
* it returns non-finite values of an output (NaN or ±inf: the simulation diverged); the
  finite samples before the first non-finite one are kept.

Everything else says the function or the spec is wrong, whatever the grid point, and is one
:class:`SpecError` line naming the function (exit 2):

* the function cannot be imported, or its signature does not take
  ``(t, trajectories, **plant.parameters)``;
* it raises ``TypeError`` or ``ValueError`` (Python's convention for a bad argument, e.g. an
  unknown channel), or exits (``sys.exit``, a ``KeyboardInterrupt`` it raises itself);
* its result is no mapping, lacks an analysed output, or holds a value that is not numeric
  or not of ``t``'s shape (wrong shape or wrong names).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..spec.values import SpecError
from ..spec.user_models import import_function, run_user_code

__all__ = ["REPLAY_COLUMNS", "REPLAY_OK", "ReplayResult", "replay_frame", "replay_status", "run_replay"]

REPLAY_COLUMNS = ("output", "t", "linear", "replay", "replay_status")
"""Long format of a replay beside the linear prediction: output, t [s], both values [the output's unit], status."""

REPLAY_OK = "ok"
"""``replay_status`` of an output replayed to the end; a failure is ``"failed: <reason>"``."""


@dataclass(frozen=True, slots=True, eq=False)
class ReplayResult:
    """The replay of one worst case: every analysed output's samples and status.

    Attributes
    ----------
    outputs : dict of str to numpy.ndarray
        Output name → the replayed deviation at each t [the output's unit]; NaN where the
        replay produced no finite value.
    status : dict of str to str
        Output name → :data:`REPLAY_OK` or ``"failed: <one-line reason>"``.
    """

    outputs: dict[str, np.ndarray]
    status: dict[str, str]

    @property
    def ok(self) -> bool:
        """Whether every output was replayed to the end."""
        return all(s == REPLAY_OK for s in self.status.values())


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _is_bad_input(exc: Exception) -> bool:
    return isinstance(exc, (TypeError, ValueError)) and not isinstance(exc, np.linalg.LinAlgError)


def _check_signature(fn, ref: str, key: str, t, trajectories, parameters: dict) -> None:
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):  # a callable without an introspectable signature: the call will tell
        return
    try:
        signature.bind(t, trajectories, **parameters)
    except TypeError as exc:
        raise SpecError(f"{ref} does not take (t, trajectories, **[plant.parameters]) ({exc})", key=key,
                        value=ref) from None


def run_replay(ref: str, key: str, base_dir: str, parameters: dict, t: np.ndarray,
               trajectories: dict[str, np.ndarray], outputs: tuple[str, ...]) -> ReplayResult:
    """Call the replay function ``ref``: every analysed output sampled at ``t``, or why the replay failed.

    Returns
    -------
    ReplayResult
        A numerical failure (module docstring) is a result with status ``"failed: ..."``.

    Raises
    ------
    SpecError
        (key ``key``, value ``ref``) Bad input as the module docstring lists it: an import,
        a signature or a result of the wrong shape or names, ``TypeError``/``ValueError``.
    """
    fn = import_function(ref, key, base_dir)
    _check_signature(fn, ref, key, t, trajectories, parameters)
    with run_user_code(f"replaying with {ref}", key, ref):
        try:
            got = fn(t, trajectories, **parameters)
        except Exception as exc:  # noqa: BLE001 - user code; sorted into bad input and data below
            if _is_bad_input(exc):
                raise SpecError(f"replaying with {ref} raised {_one_line(exc)}", key=key, value=ref) from None
            why = f"failed: {_one_line(exc)}"
            return ReplayResult({o: np.full(t.shape, np.nan) for o in outputs}, {o: why for o in outputs})
    return _checked(got, ref, key, t, outputs)


def _checked(got, ref: str, key: str, t: np.ndarray, outputs: tuple[str, ...]) -> ReplayResult:
    if not isinstance(got, Mapping):
        raise SpecError(f"{ref} returned {type(got).__name__}, not a mapping output name -> samples", key=key,
                        value=ref)
    values, status = {}, {}
    for name in outputs:
        if name not in got:
            raise SpecError(f"{ref} returned no output {name!r} (it returned {sorted(map(str, got))})", key=key,
                            value=ref)
        y = _numeric(got[name])
        if y is None or y.shape != t.shape:
            shape = None if y is None else y.shape
            raise SpecError(f"{ref} returned {name!r} of shape {shape}, not {t.shape} (one value per sample time)",
                            key=key, value=ref)
        bad = ~np.isfinite(y)
        status[name] = REPLAY_OK
        if bad.any():
            first = int(np.argmax(bad))
            status[name] = f"failed: non-finite values of {name!r} from t={t[first]:.6g} s"
            y = np.where(np.arange(y.size) < first, y, np.nan)
        values[name] = y
    return ReplayResult(values, status)


def _numeric(value) -> np.ndarray | None:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def replay_status(result: ReplayResult) -> str:
    """One status for a worst case's row: :data:`REPLAY_OK`, or the first failed output's (a non-finite
    output is named in it; a raised exception failed every output alike)."""
    return next((s for s in result.status.values() if s != REPLAY_OK), REPLAY_OK)


def replay_frame(t: np.ndarray, linear: dict[str, np.ndarray], replayed: ReplayResult) -> pd.DataFrame:
    """The replay beside the linear prediction, long format (:data:`REPLAY_COLUMNS`)."""
    parts = [pd.DataFrame({"output": name, "t": np.round(t, 9), "linear": linear[name],
                           "replay": replayed.outputs[name], "replay_status": replayed.status[name]})
             for name in linear]
    return pd.concat(parts, ignore_index=True)
