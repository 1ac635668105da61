"""User models in specs: ``[plant] model = "module:function"`` or ``"file.npz"`` / ``"file.mat"``.

A model is any python-control LTI system, continuous (discretised by ZOH at ``loop.dt``) or
discrete (its dt must equal ``loop.dt``). ``[plant.signals]`` maps the harness's names
(:data:`HARNESS_SIGNALS`) to the model's own; ``[plant.parameters]`` are the keyword arguments
of the function (and of ``nominal``), gridable as ``plant.parameters.NAME``.

* A model **without** a control input ``u`` is the whole closed loop, analysed as it is
  (no ``[[controllers]]``). Its inputs are the disturbances, ``df`` its analysed output.
* A model **with** ``u`` is an open plant: the spec's ``[[controllers]]`` close it on the
  (delayed) ``df`` (:func:`controllers.plant_loop`). DOBC takes its nominal model u → df from
  ``nominal = "module:function"``, else from the model function's ``nominal`` attribute,
  else from the plant itself.

References: ``"package.module:function"`` is imported with the spec's folder on the import
path (for a spec inside a package folder, e.g. ``examples/x.toml`` naming
``examples.module:function``, the folder holding that package). Files are relative to the
spec; ``.npz`` (numpy) and ``.mat`` (MATLAB, read by :func:`scipy.io.loadmat`) hold ``A``,
``B``, ``C``, ``D`` and optionally ``dt`` [s], ``inputs`` and ``outputs`` (signal names).

Every bad reference is a :class:`~campaigns.spec.SpecError` naming the key and the value:
a module or function that cannot be imported, a missing or misspelt signal, inconsistent
A/B/C/D, a discrete model with another dt, an unstable loop.
"""

from __future__ import annotations

import importlib
import math
import re
import sys
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import control as ct
import numpy as np

from controllers import (DOBC, ClosedLoop, ControllerError, PlantType, QFilter, plant_loop, relative_degree,
                         rename_signals)

from ._values import SpecError

__all__ = ["HARNESS_SIGNALS", "MODEL_SUFFIXES", "LoadedModel", "load_plant_model"]

HARNESS_SIGNALS = ("dP_pv", "dP_L", "df", "u")
"""Harness names a model's signals map to: PV and load disturbances [p.u.], Δf [Hz], control input u."""

MODEL_SUFFIXES = (".npz", ".mat")
"""Model files read as A, B, C, D (+ dt, inputs, outputs)."""

_REFERENCE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


@dataclass(frozen=True, slots=True, eq=False)
class LoadedModel:
    """A user model resolved: its system (harness names), DOBC nominal model and plant record."""

    system: ct.StateSpace
    nominal: ct.TransferFunction | None
    plant_type: PlantType

    @property
    def closed(self) -> bool:
        return "u" not in self.system.input_labels


def _import(ref: str, key: str, base_dir: str):
    if not _REFERENCE.match(ref):
        raise SpecError("must be 'package.module:function' or a .npz/.mat file", key=key, value=ref)
    module, func = ref.split(":")
    folder = Path(base_dir)
    # A spec inside a package folder (examples/x.toml naming examples.m:f) imports from its parent.
    root = folder.parent if folder.name == module.split(".")[0] else folder
    added = str(root) not in sys.path
    if added:
        sys.path.insert(0, str(root))
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise SpecError(f"cannot import {module!r} ({exc})", key=key, value=ref) from None
    except Exception as exc:  # a user module that fails while importing: still one line
        raise SpecError(f"importing {module!r} failed: {type(exc).__name__}: {exc}", key=key, value=ref) from None
    finally:
        if added:
            sys.path.remove(str(root))
    fn = getattr(mod, func, None)
    if not callable(fn):
        raise SpecError(f"module {module!r} has no function {func!r}", key=key, value=ref)
    return fn


def _call(fn, ref: str, key: str, params: dict) -> ct.StateSpace:
    try:
        sys_ = fn(**params)
    except TypeError as exc:
        raise SpecError(f"{ref} does not take these [plant.parameters] ({exc})", key="parameters",
                        value=params) from None
    except ValueError as exc:  # the model's own parameter check
        raise SpecError(f"{ref}: {exc}", key="parameters", value=params) from None
    if isinstance(sys_, ct.TransferFunction):
        sys_ = ct.ss(sys_)
    if not isinstance(sys_, ct.StateSpace):
        raise SpecError(f"returned {type(sys_).__name__}, not a python-control system", key=key, value=ref)
    return sys_


def _names(data, key: str, n: int, prefix: str, path: str) -> list[str]:
    if key not in data:
        return [f"{prefix}[{i}]" for i in range(n)]
    raw = np.asarray(data[key]).ravel()
    names = [str(np.asarray(x).ravel()[0]) if np.asarray(x).size == 1 else str(x) for x in raw]
    names = [x.strip() for x in names]
    if len(names) != n:
        raise SpecError(f"{path}: {key} lists {len(names)} names for {n} signals", key="model", value=path)
    return names


def _read_file(ref: str, base_dir: str) -> ct.StateSpace:
    path = Path(base_dir) / ref
    try:
        if path.suffix == ".npz":
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as f:  # closed even when damaged
                data = {k: f[k] for k in f.files}
        else:
            from scipy.io import loadmat

            data = loadmat(path)
    except FileNotFoundError:
        raise SpecError(f"no such file {str(path)!r}", key="model", value=ref) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # a damaged .npz is not a zip
        raise SpecError(f"cannot be read as {path.suffix} ({exc})", key="model", value=ref) from None
    missing = [k for k in "ABCD" if k not in data]
    if missing:
        raise SpecError(f"has no {', '.join(missing)} (needs A, B, C, D)", key="model", value=ref)
    try:
        a, b, c, d = (np.atleast_2d(np.asarray(data[k], dtype=float)) for k in "ABCD")
    except (TypeError, ValueError) as exc:
        raise SpecError(f"A, B, C, D must be numeric matrices ({exc})", key="model", value=ref) from None
    n = a.shape[0]
    shapes = f"A {a.shape}, B {b.shape}, C {c.shape}, D {d.shape}"
    if a.shape != (n, n) or b.shape[0] != n or c.shape[1] != n or d.shape != (c.shape[0], b.shape[1]):
        raise SpecError(f"inconsistent matrices: {shapes}", key="model", value=ref)
    if not all(np.all(np.isfinite(x)) for x in (a, b, c, d)):
        raise SpecError("A, B, C, D must be finite", key="model", value=ref)
    dt = float(np.asarray(data.get("dt", 0.0)).ravel()[0]) if "dt" in data else 0.0
    if not (math.isfinite(dt) and dt >= 0):
        raise SpecError(f"dt={dt!r} must be 0 (continuous) or a sample time > 0", key="model", value=ref)
    inputs = _names(data, "inputs", b.shape[1], "u", ref)
    outputs = _names(data, "outputs", c.shape[0], "y", ref)
    return ct.ss(a, b, c, d, dt, inputs=inputs, outputs=outputs, name=path.stem)


def _clean_tf(g: ct.TransferFunction) -> ct.TransferFunction:
    # ss → tf leaves round-off numerator terms (1e-16) that would fake a relative degree of 0.
    num, den = np.atleast_1d(np.squeeze(g.num[0][0])), np.atleast_1d(np.squeeze(g.den[0][0]))
    num = np.trim_zeros(np.where(np.abs(num) > 1e-9 * np.max(np.abs(num)), num, 0.0), "f")
    return ct.tf(num, den)


def _nominal(model: str, nominal: str | None, params: dict, base_dir: str, fn,
             system: ct.StateSpace) -> ct.TransferFunction | None:
    if "u" not in system.input_labels:
        return None
    if nominal is not None:
        g = _call(_import(nominal, "nominal", base_dir), nominal, "nominal", params)
    elif fn is not None and callable(getattr(fn, "nominal", None)):
        g = _call(fn.nominal, model, "model", params)
    else:
        g = system[system.output_labels.index("df"), system.input_labels.index("u")]
    if g.ninputs != 1 or g.noutputs != 1:
        raise SpecError(f"the DOBC nominal model must be SISO u -> df, not {g.ninputs} x {g.noutputs}",
                        key="nominal", value=nominal or model)
    return _clean_tf(ct.tf(g))


def _model_type(system: ct.StateSpace, nominal) -> PlantType:
    closed = "u" not in system.input_labels
    inputs = tuple(i for i in system.input_labels if i != "u")

    def loop(params, base, dobc, *, delay, dt, structure=None):
        if closed:
            return ClosedLoop.from_system(system, dt, delay=delay, name=system.name or "model")
        return plant_loop(system, base, dobc, delay=delay, dt=dt, name=system.name or "model")

    def make_dobc(params, order, lam):
        if nominal is None:
            raise ControllerError("a closed-loop model takes no DOBC")
        return DOBC(QFilter(order, lam), nominal)

    outputs = tuple(o for o in system.output_labels if o != "y") + (() if closed else ("u",))
    return PlantType("model", dict, {}, inputs, "df", 1e-3, 30.0, loop, make_dobc, outputs=outputs, closed=closed)


@lru_cache(maxsize=32)
def _load(model: str, signals: tuple, parameters: tuple, nominal: str | None, base_dir: str) -> LoadedModel:
    fn = None
    if Path(model).suffix in MODEL_SUFFIXES:
        if parameters:
            raise SpecError("a model file takes no [plant.parameters]", key="parameters", value=dict(parameters))
        raw = _read_file(model, base_dir)
    else:
        fn = _import(model, "model", base_dir)
        raw = _call(fn, model, "model", dict(parameters))
    try:
        system = rename_signals(raw, dict(signals))
    except ControllerError as exc:
        harness = next((h for h, _ in signals if f"signals.{h}=" in str(exc)), None)
        key = f"signals.{harness}" if harness else "signals"
        raise SpecError(str(exc).split(": ", 1)[-1], key=key, value=dict(signals).get(harness, dict(signals))) from None
    if "df" not in system.output_labels:
        raise SpecError(f"the model has no output 'df'; map one of {list(system.output_labels)} in [plant.signals]",
                        key="signals.df", value=None)
    if len(system.input_labels) - ("u" in system.input_labels) < 1:
        raise SpecError("the model has no disturbance input besides 'u'", key="model", value=model)
    nom = _nominal(model, nominal, dict(parameters), base_dir, fn, system)
    if nom is not None and relative_degree(nom) < 0:
        raise SpecError("the DOBC nominal model is improper", key="nominal", value=nominal or model)
    return LoadedModel(system, nom, _model_type(system, nom))


def load_plant_model(plant) -> LoadedModel:
    """The resolved model of a :class:`~campaigns.plant_spec.PlantSpec` in model form (cached per process)."""
    params = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in plant.parameters)
    return _load(plant.model, plant.signals, params, plant.nominal, plant.base_dir)
