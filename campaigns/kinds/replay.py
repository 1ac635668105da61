"""The worst case replayed in the model's source simulator (``replay = "module:function"`` of a channels source).

The function is called as ``function(t, trajectories, **plant.parameters)``: ``t`` the loop's
sample times [s] from 0 to the horizon, ``trajectories`` channel name → the worst deviation
at each t (held until the next sample, as the linear loop sees it). It returns output name →
the simulated deviation at each t, for every analysed output (other outputs are ignored).
``examples.andes_grid.replay`` is one: ANDES's nonlinear time-domain simulation.

Whatever the function raises, and a result that is no mapping, lacks an analysed output, or
holds an array of another shape or a non-finite value, is one :class:`SpecError` naming
the function (exit 2).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..spec.values import SpecError
from ..spec.user_models import import_function, run_user_code

__all__ = ["REPLAY_COLUMNS", "replay_frame", "run_replay"]

REPLAY_COLUMNS = ("output", "t", "linear", "replay")
"""Long format of a replay beside the linear prediction: output, t [s], both values [the output's unit]."""


def run_replay(ref: str, key: str, base_dir: str, parameters: dict, t: np.ndarray,
               trajectories: dict[str, np.ndarray], outputs: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Call the replay function ``ref`` and check its result: analysed output → array of ``t``'s shape.

    Raises
    ------
    SpecError
        (key ``key``, value ``ref``) The function cannot be imported, raises or exits, or
        returns something else than every analysed output sampled at ``t``, all finite.
    """
    fn = import_function(ref, key, base_dir)
    try:
        with run_user_code(f"replaying with {ref}", key, ref):
            got = fn(t, trajectories, **parameters)
    except SpecError:
        raise
    except (TypeError, ValueError) as exc:
        raise SpecError(f"replaying with {ref} raised {type(exc).__name__}: {exc}", key=key, value=ref) from None
    if not isinstance(got, Mapping):
        raise SpecError(f"{ref} returned {type(got).__name__}, not a mapping output name -> samples", key=key,
                        value=ref)
    out = {}
    for name in outputs:
        if name not in got:
            raise SpecError(f"{ref} returned no output {name!r} (it returned {sorted(map(str, got))})", key=key,
                            value=ref)
        y = np.asarray(got[name], dtype=float) if _numeric(got[name]) else None
        if y is None or y.shape != t.shape:
            shape = None if y is None else y.shape
            raise SpecError(f"{ref} returned {name!r} of shape {shape}, not {t.shape} (one value per sample time)",
                            key=key, value=ref)
        if not np.all(np.isfinite(y)):
            raise SpecError(f"{ref} returned non-finite values of {name!r}", key=key, value=ref)
        out[name] = y
    return out


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def replay_frame(t: np.ndarray, linear: dict[str, np.ndarray], replayed: dict[str, np.ndarray]) -> pd.DataFrame:
    """The replay beside the linear prediction, long format (:data:`REPLAY_COLUMNS`)."""
    parts = [pd.DataFrame({"output": name, "t": np.round(t, 9), "linear": linear[name], "replay": replayed[name]})
             for name in linear]
    return pd.concat(parts, ignore_index=True)
