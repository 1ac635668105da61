"""``[plant]``: a registered plant preset with parameter overrides, or a user model.

Preset form: ``preset = "APPENDIX_A_LFC"`` plus overrides of its parameters (``H = 2.0``);
the presets are those of :data:`controllers.PLANT_TYPES`.

Model form (see :mod:`campaigns.spec.user_models`): ``model = "package.module:function"`` (the
spec's folder is on the import path) or ``model = "file.npz"`` / ``"file.mat"`` (relative
to the spec), with ``[plant.signals]`` mapping the harness's names to the model's and
``[plant.parameters]`` the keyword arguments of the function (gridable as
``plant.parameters.NAME``). ``nominal = "module:function"`` gives DOBC its nominal model.
``[plant.files]`` (path → sha256) records the content of every file the model loads
(:mod:`campaigns.spec.model_files`); the resolved spec always has it, a spec may state it to pin
that content.

A model module is code: reading the spec imports it and calls its function.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields, replace

from controllers import PLANT_TYPES, ControllerError, LimitElement, PlantType, preset_plant_type

from .limits_spec import parse_limits
from .values import SpecError, check_keys, choice, hint, number, string, table_of
from .user_models import HARNESS_SIGNALS, load_plant_model

__all__ = ["PLANT_PRESETS", "MODEL_KIND", "PlantSpec", "parse_plant"]

MODEL_KIND = "model"
"""The plant kind of a user model."""

MODEL_KEYS = ("model", "signals", "parameters", "nominal", "files", "limits")
"""Keys of the model form of ``[plant]``."""

_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def _presets() -> tuple[str, ...]:
    return tuple(p for r in PLANT_TYPES.values() for p in r.presets)


PLANT_PRESETS = _presets()
"""Every registered preset name (APPENDIX_A_LFC, APPENDIX_A_AVR, PAPER_LAB, ...)."""


@dataclass(frozen=True, slots=True)
class PlantSpec:
    """A plant preset with parameter overrides, or a user model.

    Attributes
    ----------
    preset : str or None
        One of :data:`PLANT_PRESETS` (None for a user model).
    overrides : tuple of (str, float)
        Preset parameter name → value [the parameter's unit], sorted by name.
    model : str or None
        ``"module:function"``, ``"file.npz"`` or ``"file.mat"`` (None for a preset).
    signals : tuple of (str, str)
        Harness name (``dP_pv``, ``dP_L``, ``df``, ``u``) → the model's name, sorted.
    parameters : tuple of (str, object)
        Keyword arguments of the model function (and of ``nominal``), sorted.
    nominal : str or None
        ``"module:function"`` of the DOBC nominal model (default: the model function's
        ``nominal`` attribute or, for an open plant, the plant itself from u to df).
    files : tuple of (str, str)
        Every file the model loads (a model file as named, relative to the spec's folder; a
        module's source relative to its import root) → the sha256 of its bytes, sorted; filled in when the spec is read. Given in a spec, the files must
        still have this content. Part of the spec hash: an edited model module or a replaced
        ``.npz``/``.mat`` file is another spec, so ``--resume`` never reuses its results.
    limits : tuple of LimitElement
        ``[[plant.limits]]``: limit elements on signals of the loop (:mod:`campaigns.spec.limits_spec`),
        in the order given; part of the identity (and so of the spec hash).
    base_dir : str
        Folder the model reference is relative to (the spec's folder); not part of the identity.
    """

    preset: str | None = "APPENDIX_A_LFC"
    overrides: tuple[tuple[str, float], ...] = ()
    model: str | None = None
    signals: tuple[tuple[str, str], ...] = ()
    parameters: tuple[tuple[str, object], ...] = ()
    nominal: str | None = None
    files: tuple[tuple[str, str], ...] = ()
    limits: tuple[LimitElement, ...] = ()
    base_dir: str = field(default=".", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "limits", tuple(self.limits))
        if not all(isinstance(el, LimitElement) for el in self.limits):
            raise SpecError("must be limit elements ([[plant.limits]])", key="limits", value=self.limits)
        if self.model is not None:
            self._check_model()
            return
        choice("preset", self.preset, PLANT_PRESETS)
        for key in ("signals", "parameters", "nominal", "files"):
            if getattr(self, key):
                raise SpecError("is only used with model = ...", key=key, value=getattr(self, key))
        names = self.parameter_names()
        clean = {}
        for name, value in dict(self.overrides).items():
            if name not in names:
                raise SpecError(f"unknown parameter of {self.preset}; {hint(name, names)}", key=name, value=value)
            clean[name] = number(name, value)
        object.__setattr__(self, "overrides", tuple(sorted(clean.items())))
        try:
            self.params()
        except ValueError as exc:  # the plant's own check (ParameterError), e.g. H <= 0
            name = next((n for n, _ in self.overrides if f"{n}=" in str(exc)), self.overrides[0][0])
            raise SpecError(str(exc), key=name, value=dict(self.overrides)[name]) from None

    def _check_model(self) -> None:
        string("model", self.model)
        if self.preset is not None or self.overrides:
            key = "preset" if self.preset is not None else self.overrides[0][0]
            value = self.preset if self.preset is not None else self.overrides[0][1]
            raise SpecError("model = ... and a preset exclude each other", key=key, value=value)
        for harness, user in self.signals:
            if harness not in HARNESS_SIGNALS:
                raise SpecError(f"not a harness signal; {hint(harness, HARNESS_SIGNALS)}", key=f"signals.{harness}",
                                value=user)
            string(f"signals.{harness}", user)
        object.__setattr__(self, "signals", tuple(sorted(self.signals)))
        # Lists (TOML arrays) become tuples: the spec is hashable (loops are cached by it).
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in self.parameters}
        object.__setattr__(self, "parameters", tuple(sorted(params.items())))
        if self.nominal is not None:
            string("nominal", self.nominal)
        for path, digest in self.files:
            if not _SHA256.match(str(digest)):
                raise SpecError("must be the 64 hex digits of a sha256", key=f"files.{path}", value=digest)
        object.__setattr__(self, "files", tuple(sorted(self.files)))
        loaded = load_plant_model(self)  # every bad reference fails here, at validation
        object.__setattr__(self, "files", loaded.files)

    @property
    def kind(self) -> str:
        """The plant type name (``"lfc"``, ``"avr"``, ``"lab"``, ...) or ``"model"``."""
        return MODEL_KIND if self.model is not None else self.plant_type().name

    def plant_type(self) -> PlantType:
        """The registered record of the preset (or the user model's record)."""
        if self.model is not None:
            return load_plant_model(self).plant_type
        try:
            return preset_plant_type(self.preset)
        except ControllerError as exc:
            raise SpecError(str(exc), key="preset", value=self.preset) from None

    def params(self):
        """The plant parameter object (preset with overrides), or the model's keyword arguments."""
        if self.model is not None:
            return dict(self.parameters)
        return replace(self.plant_type().presets[self.preset], **dict(self.overrides))

    def with_value(self, name: str, value: object) -> PlantSpec:
        """A copy with one parameter replaced (validated); ``parameters.NAME`` for a model."""
        if self.model is not None:
            key = name.removeprefix("parameters.")
            return replace(self, parameters=tuple({**dict(self.parameters), key: value}.items()))
        return replace(self, overrides=tuple({**dict(self.overrides), name: value}.items()))

    def parameter_names(self) -> tuple[str, ...]:
        """Names a grid may vary: preset parameters, or ``parameters.NAME`` of a model."""
        if self.model is not None:
            return tuple(f"parameters.{k}" for k, _ in self.parameters)
        return tuple(f.name for f in fields(self.plant_type().parameters))


def parse_plant(raw: dict, base_dir: str = ".") -> PlantSpec:
    """``[plant]`` → :class:`PlantSpec` (keys prefixed ``plant.`` in errors)."""
    t = table_of("plant", raw)
    try:
        limits = parse_limits(t)
        if "model" in t:
            check_keys(t, MODEL_KEYS)
            signals = table_of("signals", t.get("signals", {}))
            params = table_of("parameters", t.get("parameters", {}))
            files = table_of("files", t.get("files", {}))
            return PlantSpec(None, (), t["model"], tuple(signals.items()), tuple(params.items()), t.get("nominal"),
                             tuple(files.items()), limits, base_dir)
        preset = t.get("preset", "APPENDIX_A_LFC")
        return PlantSpec(preset, tuple((k, v) for k, v in t.items() if k not in ("preset", "limits")), limits=limits)
    except SpecError as exc:
        raise exc.within("plant") from None
