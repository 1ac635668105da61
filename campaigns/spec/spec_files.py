"""Reading campaign files: TOML → validated :class:`~campaigns.spec.campaign_spec.CampaignSpec`, and the shipped ones.

Every key is checked: an unknown key names the closest valid one, a wrong type or an
impossible value names the key and the value; :class:`~campaigns.spec.SpecError` prints as
one line ``FILE: key=value: what is wrong``.
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from importlib.resources import files
from pathlib import Path

from .values import SpecError, check_keys, hint, table_of
from .campaign_spec import CampaignSpec
from .kind_table import KIND_SPECS, kind_spec

__all__ = ["load_spec", "parse_spec", "resolve_spec", "shipped_spec_path", "shipped_specs"]



def top_keys() -> tuple[str, ...]:
    """The top-level tables a spec may hold: those of every registered kind (read at call time,
    so a kind registered after this module was imported counts too)."""
    return ("campaign",) + tuple(dict.fromkeys(t for h in KIND_SPECS.values() for t in h.tables))


def campaign_keys() -> tuple[str, ...]:
    """The keys of ``[campaign]`` over every registered kind."""
    return tuple(dict.fromkeys(k for h in KIND_SPECS.values() for k in h.campaign_keys))


def parse_spec(raw: dict, origin: str = "<spec>", base_dir: str = ".") -> CampaignSpec:
    """Validate a parsed TOML document into a :class:`CampaignSpec`.

    Parameters
    ----------
    raw : dict
        The document (as from :func:`tomllib.load`).
    origin : str
        File name used in error messages.
    base_dir : str
        Folder that model references are relative to (the spec's folder).

    Raises
    ------
    SpecError
        On any unknown key, wrong type or impossible value (message ``origin: key=value: what``).
    """
    try:
        return _parse(raw, origin, base_dir)
    except SpecError as exc:
        raise exc.in_file(origin) from None


def _parse(raw: dict, origin: str, base_dir: str) -> CampaignSpec:
    check_keys(raw, top_keys())
    camp = table_of("campaign", raw.get("campaign", {}))
    check_keys(camp, campaign_keys(), "campaign.")
    for key in ("name", "kind"):
        if key not in camp:
            raise SpecError("is required", key=f"campaign.{key}", value=None)
    handler = kind_spec(camp["kind"])
    common = {"name": camp["name"], "kind": handler.name, "description": camp.get("description", ""),
              "origin": origin}
    return handler.parse(raw, common, camp, base_dir)


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a TOML campaign file.

    Raises
    ------
    SpecError
        If the file is missing, is not valid TOML, or does not validate.
    """
    path = Path(path)
    origin = str(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise SpecError("no such file", key="path", value=origin, file=origin) from None
    except OSError as exc:
        raise SpecError(f"cannot be read: {exc.strerror}", key="path", value=origin, file=origin) from None
    try:
        raw = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise SpecError(f"is not UTF-8 text ({exc.reason})", key="path", value=origin, file=origin) from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"invalid TOML: {exc}", file=origin) from None
    return parse_spec(raw, origin, str(path.resolve().parent))


def _specs_dir() -> Path:
    return Path(str(files("campaigns") / "specs"))


def _examples_dir() -> Path:
    # examples/ sits beside the packages in a source checkout; an installed wheel has none.
    return _specs_dir().parent.parent / "examples"


def shipped_specs() -> dict[str, Path]:
    """Shipped campaign name → TOML path, sorted by name: ``campaigns/specs`` and, in a checkout, ``examples``."""
    paths = sorted(_specs_dir().glob("*.toml")) + sorted(_examples_dir().glob("*.toml"))
    out: dict[str, Path] = {}
    for p in paths:
        if p.stem in out:
            raise SpecError(f"is shipped twice ({out[p.stem]} and {p})", key="campaign", value=p.stem, file=str(p))
        out[p.stem] = p
    return dict(sorted(out.items()))


def shipped_spec_path(name: str) -> Path | None:
    return shipped_specs().get(name)


def resolve_spec(name_or_path: str) -> CampaignSpec:
    """A shipped campaign by name, or a TOML file by path.

    An argument that names an existing file (or ends in ``.toml``) is read as a file; otherwise
    it must be a shipped campaign name.
    """
    p = Path(name_or_path)
    # is_file, not exists: an output folder named like a campaign must not shadow it.
    if p.suffix == ".toml" or p.is_file() or "/" in name_or_path:
        return load_spec(p)
    shipped = shipped_specs()
    if name_or_path not in shipped:
        raise SpecError(f"is neither a file nor a shipped campaign; {hint(name_or_path, shipped)}",
                        key="campaign", value=name_or_path, file=name_or_path)
    spec = load_spec(shipped[name_or_path])
    return replace(spec, origin=name_or_path)
