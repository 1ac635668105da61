"""``[grid]``: cartesian axes and zipped groups of parameter paths, and the check of each path.

A path is dotted: ``plant.H``, ``loop.delay``, ``controllers.DOBC.q_lambda``,
``sources.NAME.KEY``; inside a channels source also one channel's key
(``sources.loads.channels.dP_a.upper``) or one coupling's (``"sources.loads.couplings[0].upper"``,
quoted in TOML for its brackets, couplings numbered from 0 in file order).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from controllers import controller_type

from .channels import ChannelWorstCase
from .values import SpecError, hint, table_of
from .loop_spec import LoopSpec

__all__ = ["GridSpec", "check_grid_path", "flatten", "parse_grid"]


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Parameter grid: the cartesian product of ``cartesian`` axes and ``zipped`` groups.

    Attributes
    ----------
    cartesian : tuple of (str, tuple)
        Path → values; each is one axis of the product (in file order, last fastest).
    zipped : tuple of tuple of (str, tuple)
        Groups of paths whose value lists have equal length and vary together; each group is
        one more axis (after the cartesian axes).
    """

    cartesian: tuple[tuple[str, tuple], ...] = ()
    zipped: tuple[tuple[tuple[str, tuple], ...], ...] = ()

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for path, values in self.cartesian + tuple(a for g in self.zipped for a in g):
            if path in seen:
                raise SpecError("appears twice in the grid", key=path, value=list(values))
            seen.add(path)
            if not values:
                raise SpecError("needs at least one value", key=path, value=list(values))
        for group in self.zipped:
            lengths = {p: len(v) for p, v in group}
            if len(set(lengths.values())) > 1:
                p = group[0][0]
                raise SpecError(f"zipped lists must have equal lengths, got {lengths}", key=p,
                                value=list(group[0][1]))

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(p for p, _ in self.cartesian) + tuple(p for g in self.zipped for p, _ in g)

    @property
    def size(self) -> int:
        n = 1
        for _, values in self.cartesian:
            n *= len(values)
        for group in self.zipped:
            n *= len(group[0][1])
        return n

    def points(self) -> Iterator[tuple[tuple[str, object], ...]]:
        """Every grid point as (path, value) pairs, in a fixed order (first axis slowest)."""
        axes: list[list[tuple[tuple[str, object], ...]]] = [[((p, v),) for v in vals] for p, vals in self.cartesian]
        for group in self.zipped:
            axes.append([tuple((p, vals[i]) for p, vals in group) for i in range(len(group[0][1]))])

        def rec(i: int, acc: tuple) -> Iterator[tuple]:
            if i == len(axes):
                yield acc
                return
            for choice in axes[i]:
                yield from rec(i + 1, acc + choice)

        yield from rec(0, ())


def flatten(t: dict, prefix: str = "") -> dict[str, object]:
    """Nested tables as dotted keys: TOML reads a bare ``plant.H = [...]`` as ``{"plant": {"H": [...]}}``."""
    out: dict[str, object] = {}
    for k, v in t.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _grid_axes(t: dict, key: str) -> tuple[tuple[str, tuple], ...]:
    axes = []
    for path, values in flatten(t).items():
        if not isinstance(values, list):
            raise SpecError("must be a list of values", key=f"{key}.{path}", value=values)
        axes.append((path, tuple(values)))
    return tuple(axes)


def parse_grid(raw: dict | None) -> GridSpec:
    t = dict(table_of("grid", raw if raw is not None else {}))
    zips = t.pop("zip", [])
    if not isinstance(zips, list) or not all(isinstance(z, dict) for z in zips):
        raise SpecError("must be an array of tables ([[grid.zip]])", key="grid.zip", value=zips)
    cartesian = _grid_axes(t, "grid")
    zipped = tuple(_grid_axes(z, f"grid.zip[{i}]") for i, z in enumerate(zips))
    try:
        return GridSpec(cartesian, zipped)
    except SpecError as exc:
        raise exc.within("grid") from None



def check_grid_path(spec, path: str, values: list) -> None:
    """Require a grid path to name a key of the spec: ``plant.KEY``, ``plant.parameters.KEY``,
    ``loop.KEY``, ``controllers.NAME.KEY``, ``sources.NAME.KEY`` and, in a channels source,
    ``sources.NAME.channels.CHANNEL.KEY`` and ``sources.NAME.couplings[I].KEY``
    (:meth:`~campaigns.spec.channels.ChannelWorstCase.check_grid_key`).

    Raises
    ------
    SpecError
        (key ``grid.PATH``, value the axis's values) A path that names no key, with the closest name.
    """
    parts = path.split(".")
    head = parts[0]
    key = f"grid.{path}"
    roots = ("plant", "loop", "controllers", "sources")
    if head not in roots:
        raise SpecError(f"grid paths start with {', '.join(roots)}; {hint(head, roots)}", key=key, value=values)
    if head in ("plant", "loop"):
        names = spec.plant.parameter_names() if head == "plant" else LoopSpec.KEYS
        if ".".join(parts[1:]) not in names:
            raise SpecError(f"unknown {head} parameter; {hint(parts[-1], names)}", key=key, value=values)
        return
    items = {c.name: c for c in spec.controllers} if head == "controllers" else {s.name: s for s in spec.sources}
    if len(parts) < 3 or parts[1] not in items:
        raise SpecError(f"use {head}.NAME.KEY with NAME one of {', '.join(items)}; "
                        f"{hint(parts[1] if len(parts) > 1 else '', items)}", key=key, value=values)
    obj = items[parts[1]]
    if isinstance(obj, ChannelWorstCase):
        try:
            obj.check_grid_key(".".join(parts[2:]))
        except SpecError as exc:
            raise SpecError(exc.what, key=key, value=values) from None
        return
    if len(parts) != 3:
        raise SpecError(f"use {head}.NAME.KEY; {head}.{parts[1]} has no tables to grid into", key=key, value=values)
    allowed = (controller_type(obj.type).keys if head == "controllers" else obj.keys(spec.plant.plant_type().inputs))
    allowed = tuple(k for k in allowed if k not in ("name", "type"))
    if parts[2] not in allowed:
        raise SpecError(f"unknown key of {head}.{parts[1]}; {hint(parts[2], allowed)}", key=key, value=values)
