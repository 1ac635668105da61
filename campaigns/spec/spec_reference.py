"""The spec format key by key, generated from the spec classes and registries (``docs/spec-reference.md``).

:func:`spec_reference` reads every key, its default and its description from the frozen
spec classes (their numpydoc ``Attributes``), the plant and controller registries and the
kind handlers; ``tests/test_spec_reference.py`` checks that the checked-in
``docs/spec-reference.md`` equals its output, so the document cannot drift from the code.
Regenerate it with::

    python -c "from campaigns.spec.spec_reference import spec_reference; print(spec_reference(), end='')" \\
        > docs/spec-reference.md
"""

from __future__ import annotations

import dataclasses
import inspect
import re

from controllers import CONTROLLER_TYPES, LIMIT_TYPES, PLANT_TYPES

from .campaign_spec import OutputSpec, StressSpec
from .kind_table import KIND_SPECS
from .limits_spec import BAND_TYPES, LIMITS_SUMMARY
from .paper_kind import PAPER_TABLE_NAMES
from .loop_spec import LoopSpec
from .plant_spec import MODEL_KEYS, PlantSpec
from .settings import PaperSettings
from .channels import ChannelCoupling, ChannelSet, ChannelWorstCase
from .sources import SOURCE_TYPES
from .tune_spec import TuneSpec
from .user_models import HARNESS_SIGNALS

__all__ = ["attribute_docs", "spec_reference"]

_HEADER = re.compile(r"^(\w[\w, ]*?)\s*:\s*(.+)$")


def attribute_docs(cls: type) -> dict[str, str]:
    """Attribute name → one-line description, from the ``Attributes`` section of ``cls``'s docstring."""
    doc = inspect.getdoc(cls) or ""
    if "Attributes\n----------" not in doc:
        return {}
    section = doc.split("Attributes\n----------\n", 1)[1]
    out: dict[str, str] = {}
    names: list[str] = []
    for line in section.splitlines():
        if line and not line.startswith(" "):
            m = _HEADER.match(line)
            if not m:
                break
            names = [n.strip() for n in m.group(1).split(",")]
            for n in names:
                out[n] = ""
        elif line.strip() and names:
            for n in names:
                out[n] = (out[n] + " " + line.strip()).strip()
    return out


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        v = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        return "required"
    if dataclasses.is_dataclass(v):
        return f"`{type(v).__name__}()`"
    return "—" if v is None or v == () else f"`{v!r}`"


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _table(rows: list[tuple[str, str, str]]) -> list[str]:
    out = ["| key | default | meaning |", "| --- | --- | --- |"]
    out += [f"| `{k}` | {d} | {_cell(m)} |" for k, d, m in rows]
    return out + [""]


def _class_rows(cls: type, skip: tuple[str, ...] = ()) -> list[tuple[str, str, str]]:
    docs = {k: v for base in reversed(cls.__mro__) for k, v in attribute_docs(base).items()}
    ordered = sorted(dataclasses.fields(cls), key=lambda f: f.kw_only)  # inherited keyword-only keys last
    return [(f.name, _default(f), docs.get(f.name, "")) for f in ordered if f.name not in skip and f.init]


def _limits_section() -> list[str]:
    lines = ["## `[[plant.limits]]` (sweep, tune)", "", _cell(LIMITS_SUMMARY), ""]
    for kind, cls in LIMIT_TYPES.items():
        rows = [("type", "required", f"`\"{kind}\"`.")]
        for key, default, meaning in _class_rows(cls):
            if kind in BAND_TYPES and key in ("lower", "upper"):
                default = f"`{'-inf' if key == 'lower' else 'inf'}` (omitted: unbounded)"
            rows.append((key, default, meaning))
        lines += [f"### `type = \"{kind}\"`", "", _cell(inspect.getdoc(cls).split("\n\n")[0]), ""] + _table(rows)
    return lines


def _replay_paragraph() -> list[str]:
    return ["#### `replay = \"module:function\"`: failures", "",
            "`function(t, trajectories, **plant.parameters)` returns output name → samples at `t`. A replay that fails",
            "*numerically* at a grid point is data: it raises anything but `TypeError`/`ValueError` (a `RuntimeError`,",
            "ANDES's `ReplayError` after a voltage collapse, `numpy.linalg.LinAlgError`) or returns NaN/inf. The run",
            "finishes, the linear prediction is kept, and `replay.csv`, `results.csv` and the report carry",
            "`replay_status = \"failed: <reason>\"` (the samples NaN from the first non-finite one). Bad input is one",
            "line naming the function, exit 2: a signature that does not take `(t, trajectories, **plant.parameters)`,",
            "a `TypeError`/`ValueError`, `sys.exit`, a result that is no mapping, lacks an analysed output or holds",
            "values of another shape (`campaigns.kinds.replay`).", ""]


def spec_reference() -> str:
    """The Markdown reference of every spec key (the text of ``docs/spec-reference.md``)."""
    lines = ["# Campaign spec reference", "",
             "Generated from the spec classes by `campaigns.spec.spec_reference.spec_reference()`; a test keeps this",
             "file equal to its output. Units are in brackets. Grid paths (`[grid]`) address any key below as",
             "`plant.KEY`, `plant.parameters.KEY`, `loop.KEY`, `controllers.NAME.KEY` or `sources.NAME.KEY`",
             "(and, in a channels source, `sources.NAME.channels.CHANNEL.KEY` and `sources.NAME.couplings[I].KEY`).", ""]
    lines += ["## `[campaign]`", ""]
    rows = [("name", "required", "Campaign name (letters, digits, `_ . + -`); the default output folder."),
            ("kind", "required", "One of: " + "; ".join(f"`{k}`: {h.description}" for k, h in KIND_SPECS.items())),
            ("description", "`''`", "One line shown by `wc-campaign list`."),
            ("seed", "`0`", "Campaign seed; noise seeds derive from it (`paper`: it is `settings.noise_seed`)."),
            ("tables", "required (paper)", "Paper tables to run: " + ", ".join(f"`{t}`" for t in PAPER_TABLE_NAMES))]
    lines += _table(rows)
    lines += ["Tables each kind reads:", ""]
    lines += [f"- `{k}`: " + ", ".join(f"`[{t}]`" for t in h.tables) for k, h in KIND_SPECS.items()]
    lines += ["", "## `[plant]` (sweep, stress)", "", "Either a registered preset with overrides of its parameters,",
              "or a user model (`model = ...`).", ""]
    for r in PLANT_TYPES.values():
        presets = ", ".join(f"`{p}`" for p in r.presets)
        lines += [f"### plant type `{r.name}`: preset {presets}", "",
                  f"Loop inputs {', '.join(f'`{i}`' for i in r.inputs)}; analysed output `{r.output}`; "
                  f"default `loop.dt = {r.dt!r}`, `loop.horizon = {r.horizon!r}`; base controllers "
                  f"{', '.join(f'`{b}`' for b in r.base_types)}; metrics {', '.join(f'`{m}`' for m in r.metrics)}.",
                  ""]
        lines += _table(_class_rows(r.parameters))
    docs = attribute_docs(PlantSpec)
    lines += ["### user model", ""]
    lines += _table([(k, "—" if k != "model" else "required", docs.get(k, "")) for k in MODEL_KEYS])
    lines += ["Harness signals of `[plant.signals]`: " + ", ".join(f"`{s}`" for s in HARNESS_SIGNALS) + ".", ""]
    lines += ["**A model module is code that runs.** `show`, `validate` and `run` import the `model` and `nominal`",
              "modules (their top-level statements run) and call their functions, in the main process and in every",
              "worker: name only modules you trust. Whatever they raise or exit with (an exception, `sys.exit`, a",
              "`KeyboardInterrupt` of their own) is one line `FILE: plant.model=...: ...` with exit code 2; `os._exit`",
              "and a module that never returns cannot be caught (the command exits with that code, or waits).",
              "`[plant.files]` records the sha256 of every file the model loads (`campaigns.spec.model_files`): an edited",
              "module or a replaced `.npz`/`.mat` file changes the spec hash, so `--resume` never reuses its results.",
              "A grid point whose loop is unstable is a row with `stable = false`; a spec whose every loop is unstable",
              "is refused.", ""]
    lines += _limits_section()
    lines += ["## `[loop]`", ""] + _table(_class_rows(LoopSpec))
    lines += ["## `[[controllers]]`", "", "Every entry has `name` and `type`; the keys of each type:", ""]
    for r in CONTROLLER_TYPES.values():
        req = ", ".join(f"`{k}`" for k in r.required)
        opt = ", ".join(f"`{k}`" for k in r.keys if k not in r.required) or "none"
        lines += [f"- `type = \"{r.name}\"`: {r.description}. Required {req}; optional {opt}."]
    lines += [""]
    lines += ["## `[[sources]]`", ""]
    inputs = ", ".join(f"`{i}`" for r in PLANT_TYPES.values() for i in r.inputs)
    for t, cls in SOURCE_TYPES.items():
        lines += [f"### `type = \"{t}\"`", "", _cell(inspect.getdoc(cls).split("\n\n")[0]), ""]
        rows = [r for r in _class_rows(cls) if r[0] != "amplitudes"]
        if any(f.name == "amplitudes" for f in dataclasses.fields(cls)):
            rows.append(("INPUT", "`0.0`", f"Step amplitude of a loop input, keyed by its name ({inputs}, or a "
                                           "model's input) [input unit]."))
        lines += _table(rows)
        if cls is ChannelWorstCase:
            lines += ["#### `[sources.channels.NAME]`: one table per channel (a loop input)", ""]
            lines += _table(_class_rows(ChannelSet, skip=("name",)))
            lines += ["#### `[[sources.couplings]]`", ""] + _table(_class_rows(ChannelCoupling))
            lines += _replay_paragraph()
    lines += ["## `[grid]`", "", "`PATH = [values]` axes (cartesian product, last fastest) and `[[grid.zip]]` groups of",
              "equal-length lists varied together.", ""]
    lines += ["Inside a `type = \"channels\"` source a path also reaches one channel's key,",
              "`sources.NAME.channels.CHANNEL.KEY` (any key of `[sources.channels.NAME]`, e.g.",
              "`sources.loads.channels.dP_PQ_0.upper`), and one coupling's limit, `\"sources.NAME.couplings[I].KEY\"`",
              "(quoted for its brackets; `I` counts the `[[sources.couplings]]` from 0 in file order; `lower`, `upper`,",
              "`per_period` of a `sum` coupling, `spread` of a `together` one). `replay` and `replay_files` are not",
              "gridable (the replay is code fingerprinted once per spec). A path that names nothing is one line with the",
              "closest name.", ""]
    lines += ["## `[metrics]`", "", "`names = [...]`: a subset of the plant type's metrics (default: all).", ""]
    lines += ["## `[output]`", ""] + _table(_class_rows(OutputSpec))
    lines += ["## `[stress]` (stress)", ""] + _table(_class_rows(StressSpec))
    lines += ["## `[tune]` (tune)", "", "`[tune.parameters]`: `PATH = [low, high]` for each tuned parameter (grid paths); "
              "`[tune.constraints]`: `METRIC = upper limit` on the nominal step, and `q_lambda_min`.", ""]
    lines += _table(_class_rows(TuneSpec))
    lines += ["## `[settings]` (paper)", "", "Overrides of `PaperSettings`; `[settings.lfc]` and `[settings.avr]` "
              "override plant parameters.", ""]
    lines += _table(_class_rows(PaperSettings))
    return "\n".join(lines).rstrip() + "\n"
