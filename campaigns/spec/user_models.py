"""User models in specs: ``[plant] model = "module:function"`` or ``"file.npz"`` / ``"file.mat"``.

A model is any python-control LTI system, continuous (discretised by ZOH at ``loop.dt``) or
discrete (its dt must equal ``loop.dt``). ``[plant.signals]`` maps the harness's names
(:data:`HARNESS_SIGNALS`) to the model's own; ``[plant.parameters]`` are the keyword arguments
of the function (and of ``nominal``), gridable as ``plant.parameters.NAME``.

* A model **without** a control input ``u`` is the whole closed loop, analysed as it is
  (no ``[[controllers]]``). Its inputs are the disturbances, ``df`` the output its steps,
  noise and paper worst cases analyse; a ``type = "channels"`` source
  (:mod:`campaigns.spec.channels`) names any of its inputs and outputs instead, and such a model
  needs no ``df``.
* A model **with** ``u`` is an open plant: the spec's ``[[controllers]]`` close it on the
  (delayed) ``df`` (:func:`controllers.plant_loop`). DOBC takes its nominal model u → df from
  ``nominal = "module:function"``, else from the model function's ``nominal`` attribute,
  else from the plant itself.

Units: the model function's ``units`` attribute, a mapping or a function of the signal name
(``examples.andes_grid.linearised.units``), gives each input's and output's unit; the
harness's signals have theirs (:data:`HARNESS_UNITS`); any other is :data:`UNIT_NOT_GIVEN`.

References: ``"package.module:function"`` is imported with the spec's folder on the import
path (for a spec inside a package folder, e.g. ``examples/x.toml`` naming
``examples.module:function``, the folder holding that package). Files are relative to the
spec; ``.npz`` (numpy) and ``.mat`` (MATLAB, read by :func:`scipy.io.loadmat`) hold ``A``,
``B``, ``C``, ``D`` and optionally ``dt`` [s], ``inputs`` and ``outputs`` (signal names).

A model module is code that runs: ``show``, ``validate`` and ``run`` import it (its top-level
statements run) and call its function, in the main process and in every worker. Whatever
that code raises or exits with (any exception, ``sys.exit``, a ``KeyboardInterrupt`` it
raises itself) is one :class:`~campaigns.spec.SpecError` line naming the key; a real Ctrl-C
meanwhile stays an interrupt. Nothing can catch ``os._exit`` or a module that never
returns (a sleep, an endless loop): the command exits with that code, or waits.

The files a model loads are fingerprinted (:mod:`campaigns.spec.model_files`) and recorded as
``[plant.files]``: an edited module or a replaced ``.npz``/``.mat`` file is another spec
(another spec hash, other chunk names), so ``--resume`` never reuses its results. A
process loads a model again when its files changed on disk (a module named like one it
imported from another folder, or with other content, is imported anew); a worker that finds
a file changed since the spec was read refuses it (``[plant.files]`` travels with the spec).

Every bad reference is a :class:`~campaigns.spec.SpecError` naming the key and the value:
a module or function that cannot be imported, a file no reader takes (a lone ``.npy`` array,
a damaged archive, a v7.3 HDF5 ``.mat``), a missing or misspelt signal, inconsistent
A/B/C/D, a discrete model with another dt. A grid point whose loop is unstable is a row with
``stable = False`` and its spectral radius; a spec whose every loop is unstable is refused.
"""

from __future__ import annotations

import importlib
import io
import math
import re
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import control as ct
import numpy as np

from controllers import (DOBC, ClosedLoop, ControllerError, PlantType, QFilter, plant_loop, relative_degree,
                         rename_signals)

from .values import SpecError
from .model_files import file_signature, import_root, model_file_hashes, module_sources

__all__ = ["HARNESS_SIGNALS", "HARNESS_UNITS", "MODEL_SUFFIXES", "UNIT_NOT_GIVEN", "LoadedModel", "import_function",
           "load_plant_model", "run_user_code"]

HARNESS_SIGNALS = ("dP_pv", "dP_L", "df", "u")
"""Harness names a model's signals map to: PV and load disturbances [p.u.], Δf [Hz], control input u."""

HARNESS_UNITS = {"dP_pv": "p.u.", "dP_L": "p.u.", "df": "Hz", "u": "p.u."}
"""Units of the harness's signals."""

UNIT_NOT_GIVEN = "unit not given"
"""The unit of a signal the model does not give one for."""

MODEL_SUFFIXES = (".npz", ".mat")
"""Model files read as A, B, C, D (+ dt, inputs, outputs)."""

_REFERENCE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


@dataclass(frozen=True, slots=True, eq=False)
class LoadedModel:
    """A user model resolved: its system (harness names), DOBC nominal model and plant record.

    ``files`` are the files the model loaded, as ``(path, sha256)`` sorted by path
    (:func:`campaigns.spec.model_files.model_file_hashes`); ``paths`` the same files on disk and
    ``signature`` what ``os.stat`` said of them when they were read. ``units`` maps every
    input and output name to its unit: the model function's ``units`` attribute (a mapping
    or a function of the name, e.g. ``examples.andes_grid.signal_units``), the harness's
    units (:data:`HARNESS_UNITS`), else :data:`UNIT_NOT_GIVEN`.
    """

    system: ct.StateSpace
    nominal: ct.TransferFunction | None
    plant_type: PlantType
    files: tuple[tuple[str, str], ...] = ()
    paths: tuple[Path, ...] = ()
    signature: tuple = ()
    units: tuple[tuple[str, str], ...] = ()

    def unit(self, name: str) -> str:
        """The unit of signal ``name`` (:data:`UNIT_NOT_GIVEN` when the model gives none)."""
        return dict(self.units).get(name, UNIT_NOT_GIVEN)

    @property
    def closed(self) -> bool:
        return "u" not in self.system.input_labels


@contextmanager
def _user_code(what: str, key: str, ref: str):
    """Run a model's code: whatever it raises or exits with becomes one :class:`SpecError` line.

    A ``KeyboardInterrupt`` the code raises itself is such an error; a real Ctrl-C meanwhile
    (seen by a SIGINT handler held for the duration) stays an interrupt.
    """
    pressed: list[int] = []

    def on_sigint(signum, frame):
        pressed.append(signum)
        raise KeyboardInterrupt

    hold = threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) not in (
        signal.SIG_IGN, None)
    previous = signal.signal(signal.SIGINT, on_sigint) if hold else None
    try:
        yield
    except (SpecError, ImportError, TypeError, ValueError):
        raise  # the callers say what these mean
    except BaseException as exc:  # noqa: BLE001 - user code: sys.exit, KeyboardInterrupt, any error
        if pressed:
            raise
        why = f"called sys.exit({exc.code!r})" if isinstance(exc, SystemExit) else (
            f"raised {type(exc).__name__}" + (f": {exc}" if str(exc) else ""))
        raise SpecError(f"{what} {why}", key=key, value=ref) from None
    finally:
        if hold:
            signal.signal(signal.SIGINT, previous)


_IMPORTED: dict[str, tuple[Path, tuple[tuple[str, str], ...]]] = {}
"""Top-level module name → (import root, fingerprints of its sources) when :func:`_import` imported it."""

_OWNED: set[str] = set()
"""Top-level module names that first entered ``sys.modules`` during a model import (the ones it may drop)."""


def _forget_stale(module: str, root: Path, sources: dict[str, bytes]) -> None:
    """Drop from ``sys.modules`` a model package imported from another folder or with other content.

    Python's import cache would otherwise hand back the first module of that name this
    process imported: another spec's ``mine.py``, or ``mine.py`` before an edit.
    """
    top = module.split(".")[0]
    digest = (root, model_file_hashes(sources))
    if not sources or _IMPORTED.get(top) == digest:
        return
    # Only modules a model import brought in: never one this project or its caller imported itself.
    tops = ({rel.split("/")[0].removesuffix(".py") for rel in sources} | {top}) & _OWNED
    for name in [n for n in sys.modules if n.split(".")[0] in tops]:
        del sys.modules[name]
    importlib.invalidate_caches()
    _IMPORTED[top] = digest


def _import(ref: str, key: str, base_dir: str) -> tuple[object, dict[str, bytes], Path]:
    """The function a reference names, the sources of its module (:mod:`campaigns.spec.model_files`) and its import root."""
    if not _REFERENCE.match(ref):
        raise SpecError("must be 'package.module:function' or a .npz/.mat file", key=key, value=ref)
    module, func = ref.split(":")
    root = import_root(module, base_dir)
    try:
        sources = module_sources(module, root)
    except OSError as exc:
        raise SpecError(f"cannot read the sources of {module!r} ({exc})", key=key, value=ref) from None
    _forget_stale(module, root, sources)
    added = str(root) not in sys.path
    if added:
        sys.path.insert(0, str(root))
    # No __pycache__ in the user's folder: a bytecode file is trusted on the source's mtime in whole
    # seconds and its size, so an edit within the second of an import would run the old code.
    writes_bytecode, sys.dont_write_bytecode = sys.dont_write_bytecode, True
    loaded = {n.split(".")[0] for n in sys.modules}
    try:
        with _user_code(f"importing {module!r}", key, ref):
            mod = importlib.import_module(module)
    except SpecError:
        raise
    except ImportError as exc:
        raise SpecError(f"cannot import {module!r} ({exc})", key=key, value=ref) from None
    except (TypeError, ValueError) as exc:
        raise SpecError(f"importing {module!r} raised {type(exc).__name__}: {exc}", key=key, value=ref) from None
    finally:
        _OWNED.update({n.split(".")[0] for n in sys.modules} - loaded)
        sys.dont_write_bytecode = writes_bytecode
        if added:
            sys.path.remove(str(root))
    fn = getattr(mod, func, None)
    if not callable(fn):
        raise SpecError(f"module {module!r} has no function {func!r}", key=key, value=ref)
    return fn, sources, root


def import_function(ref: str, key: str, base_dir: str):
    """The function ``"package.module:function"`` names, imported as a model is (the spec's folder on the path).

    Raises
    ------
    SpecError
        A malformed reference, a module that cannot be imported, or no such function (naming ``key``).
    """
    return _import(ref, key, base_dir)[0]


def run_user_code(what: str, key: str, ref: str):
    """Context in which user code runs: whatever it raises or exits with becomes one :class:`SpecError` line
    (except ``TypeError``/``ValueError``, which the caller words itself)."""
    return _user_code(what, key, ref)


def _declared_unit(given, name: str) -> str | None:
    if callable(given):
        try:
            return given(name)
        except (KeyError, ValueError):
            return None
    return given.get(name) if isinstance(given, dict) else None


def _units(fn, system: ct.StateSpace, signals: dict[str, str]) -> tuple[tuple[str, str], ...]:
    """Every signal's unit: the model function's ``units`` (a mapping or a function of the name, in the
    harness's or the model's own names: ``signals`` maps harness → own), else the harness's."""
    given = getattr(fn, "units", None)
    out = {}
    for name in (*system.input_labels, *system.output_labels):
        unit = _declared_unit(given, name) or _declared_unit(given, signals.get(name, name))
        out[name] = str(unit) if unit else HARNESS_UNITS.get(name, UNIT_NOT_GIVEN)
    return tuple(sorted(out.items()))


def _call(fn, ref: str, key: str, params: dict) -> ct.StateSpace:
    try:
        with _user_code(f"calling {ref}", key, ref):
            sys_ = fn(**params)
    except SpecError:
        raise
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


def _arrays(raw: bytes, suffix: str, ref: str) -> dict:
    """The named arrays in a model file's bytes (``suffix`` ``.npz`` or ``.mat``)."""
    try:
        if suffix == ".mat":
            from scipy.io import loadmat

            return loadmat(io.BytesIO(raw))
        loaded = np.load(io.BytesIO(raw), allow_pickle=False)
        if isinstance(loaded, np.lib.npyio.NpzFile):
            with loaded as f:
                return {k: f[k] for k in f.files}
    except Exception as exc:
        # The readers raise whatever damaged bytes trigger: BadZipFile, EOFError, scipy's
        # MatReadError, a TypeError on a garbled .mat element, NotImplementedError for a v7.3
        # (HDF5) .mat, MemoryError for a forged array shape. Each means: not a model file.
        reason = (str(exc).splitlines() or [""])[0]
        raise SpecError(f"cannot be read as {suffix} ({type(exc).__name__}: {reason})", key="model",
                        value=ref) from None
    raise SpecError(f"is one .npy array (shape {loaded.shape}), not a .npz archive of A, B, C, D", key="model",
                    value=ref)


def _sample_time(data: dict, ref: str) -> float:
    """A model file's ``dt`` [s]: 0 (continuous) when absent."""
    if "dt" not in data:
        return 0.0
    try:
        dt = float(np.asarray(data["dt"], dtype=float).item())
    except (TypeError, ValueError):
        raise SpecError(f"dt (shape {np.shape(data['dt'])}) must be one number", key="model", value=ref) from None
    if not (math.isfinite(dt) and dt >= 0):
        raise SpecError(f"dt={dt!r} must be 0 (continuous) or a sample time > 0", key="model", value=ref)
    return dt


def _read_file(ref: str, base_dir: str) -> tuple[ct.StateSpace, bytes]:
    """The system of a model file, and the bytes it was read from (their hash is the file's fingerprint)."""
    path = Path(base_dir) / ref
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SpecError(f"no such file {str(path)!r}", key="model", value=ref) from None
    except OSError as exc:
        raise SpecError(f"cannot be read ({exc.strerror or exc})", key="model", value=ref) from None
    data = _arrays(raw, path.suffix, ref)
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
    dt = _sample_time(data, ref)
    inputs = _names(data, "inputs", b.shape[1], "u", ref)
    outputs = _names(data, "outputs", c.shape[0], "y", ref)
    return ct.ss(a, b, c, d, dt, inputs=inputs, outputs=outputs, name=path.stem), raw


def _clean_tf(g: ct.TransferFunction) -> ct.TransferFunction:
    # ss → tf leaves round-off numerator terms (1e-16) that would fake a relative degree of 0.
    num, den = np.atleast_1d(np.squeeze(g.num[0][0])), np.atleast_1d(np.squeeze(g.den[0][0]))
    num = np.trim_zeros(np.where(np.abs(num) > 1e-9 * np.max(np.abs(num)), num, 0.0), "f")
    return ct.tf(num, den)


def _nominal(model: str, nominal: str | None, params: dict, base_dir: str, fn, system: ct.StateSpace,
             files: dict[str, bytes], paths: list[Path]) -> ct.TransferFunction | None:
    """DOBC's nominal model u → df (None for a closed loop); the files a ``nominal`` module loads join ``files``."""
    if "u" not in system.input_labels:
        return None
    if nominal is not None:
        nominal_fn, sources, root = _import(nominal, "nominal", base_dir)
        files.update(sources)
        paths += [root / rel for rel in sources]
        g = _call(nominal_fn, nominal, "nominal", params)
    elif fn is not None and callable(getattr(fn, "nominal", None)):
        g = _call(fn.nominal, model, "model", params)
    else:
        g = system[system.output_labels.index("df"), system.input_labels.index("u")]
    if g.ninputs != 1 or g.noutputs != 1:
        raise SpecError(f"the DOBC nominal model must be SISO u -> df, not {g.ninputs} x {g.noutputs}",
                        key="nominal", value=nominal or model)
    return _clean_tf(ct.tf(g))


def _model_type(system: ct.StateSpace, nominal, units: dict[str, str]) -> PlantType:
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
    # Steps and noise analyse df; a closed loop without it is analysed by channels sources only.
    output = "df" if "df" in system.output_labels else system.output_labels[0]
    return PlantType("model", dict, {}, inputs, output, 1e-3, 30.0, loop, make_dobc, outputs=outputs, closed=closed,
                     units=units)


@lru_cache(maxsize=32)
def _load(model: str, signals: tuple, parameters: tuple, nominal: str | None, base_dir: str,
          generation: int) -> LoadedModel:
    # generation: how often this model's files were seen to change in this process (a cache key only).
    fn = None
    if Path(model).suffix in MODEL_SUFFIXES:
        if parameters:
            raise SpecError("a model file takes no [plant.parameters]", key="parameters", value=dict(parameters))
        paths = [Path(base_dir) / model]
        signature = file_signature(tuple(paths))
        raw, data = _read_file(model, base_dir)
        files = {Path(model).as_posix(): data}
    else:
        fn, files, root = _import(model, "model", base_dir)
        paths = [root / rel for rel in files]
        signature = file_signature(tuple(paths))
        raw = _call(fn, model, "model", dict(parameters))
    try:
        system = rename_signals(raw, dict(signals))
    except ControllerError as exc:
        harness = next((h for h, _ in signals if f"signals.{h}=" in str(exc)), None)
        key = f"signals.{harness}" if harness else "signals"
        raise SpecError(str(exc).split(": ", 1)[-1], key=key, value=dict(signals).get(harness, dict(signals))) from None
    if "df" not in system.output_labels and "u" in system.input_labels:
        # An open plant is closed on df; a closed loop names its outputs itself (channels sources).
        raise SpecError(f"the model has no output 'df'; map one of {list(system.output_labels)} in [plant.signals]",
                        key="signals.df", value=None)
    if len(system.input_labels) - ("u" in system.input_labels) < 1:
        raise SpecError("the model has no disturbance input besides 'u'", key="model", value=model)
    n_model = len(paths)
    nom = _nominal(model, nominal, dict(parameters), base_dir, fn, system, files, paths)
    signature += file_signature(tuple(paths[n_model:]))
    if nom is not None and relative_degree(nom) < 0:
        raise SpecError("the DOBC nominal model is improper", key="nominal", value=nominal or model)
    units = _units(fn, system, dict(signals))
    return LoadedModel(system, nom, _model_type(system, nom, dict(units)), model_file_hashes(files), tuple(paths),
                       signature, units)


_GENERATION: dict[tuple, int] = {}
"""(model, nominal, folder) → how often its files were seen to change in this process."""


def load_plant_model(plant) -> LoadedModel:
    """The resolved model of a :class:`~campaigns.spec.plant_spec.PlantSpec` in model form.

    Cached per process while its files stay as they were read (:func:`~campaigns.spec.model_files.file_signature`);
    an edited module or a replaced file is imported or read again.

    Raises
    ------
    SpecError
        If the plant lists ``files`` (``[plant.files]``) that differ from those the model
        loads now: a file edited since the spec was resolved, or during a run (a worker
        process imports the model again).
    """
    params = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in plant.parameters)
    args = (plant.model, plant.signals, params, plant.nominal, plant.base_dir)
    key = (plant.model, plant.nominal, plant.base_dir)
    loaded = _load(*args, _GENERATION.get(key, 0))
    if file_signature(loaded.paths) != loaded.signature:  # edited since it was loaded: load it again
        _GENERATION[key] = _GENERATION.get(key, 0) + 1
        loaded = _load(*args, _GENERATION[key])
    if plant.files and plant.files != loaded.files:
        _refuse_changed(dict(plant.files), dict(loaded.files))
    return loaded


def _refuse_changed(listed: dict[str, str], now: dict[str, str]) -> None:
    redo = "remove [plant.files] to record the files as they are now"
    for path in sorted(listed.keys() | now.keys()):
        if path not in now:
            raise SpecError(f"is not a file the model loads (it loads {', '.join(now)}); {redo}",
                            key=f"files.{path}", value=listed[path])
        if path not in listed:
            raise SpecError(f"the model loads this file, which [plant.files] does not list; {redo}",
                            key=f"files.{path}", value=None)
        if listed[path] != now[path]:
            raise SpecError(f"the file has changed (its sha256 is now {now[path]!r}); {redo}",
                            key=f"files.{path}", value=listed[path])
