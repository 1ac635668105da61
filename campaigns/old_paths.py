"""The module paths of the flat ``campaigns/`` (before the spec, kinds and store wings), kept one release.

``import campaigns.sources`` still works: it warns (:class:`DeprecationWarning`) and binds
the module at its new path, the same object, so classes and ``isinstance`` stay one.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["OLD_PATHS", "install"]

OLD_PATHS = {
    "campaigns.values": "campaigns.spec.values",
    "campaigns.campaign_spec": "campaigns.spec.campaign_spec",
    "campaigns.controller_spec": "campaigns.spec.controller_spec",
    "campaigns.grid": "campaigns.spec.grid",
    "campaigns.loop_spec": "campaigns.spec.loop_spec",
    "campaigns.model_files": "campaigns.spec.model_files",
    "campaigns.plant_spec": "campaigns.spec.plant_spec",
    "campaigns.settings": "campaigns.spec.settings",
    "campaigns.sources": "campaigns.spec.sources",
    "campaigns.spec_files": "campaigns.spec.spec_files",
    "campaigns.spec_reference": "campaigns.spec.spec_reference",
    "campaigns.spec_strategies": "campaigns.spec.spec_strategies",
    "campaigns.toml_io": "campaigns.spec.toml_io",
    "campaigns.tune_spec": "campaigns.spec.tune_spec",
    "campaigns.user_models": "campaigns.spec.user_models",
    "campaigns.paper": "campaigns.kinds.paper",
    "campaigns.paper_tables": "campaigns.kinds.paper_tables",
    "campaigns.reference": "campaigns.kinds.reference",
    "campaigns.scenarios": "campaigns.kinds.scenarios",
    "campaigns.stress": "campaigns.kinds.margins",
    "campaigns.table3": "campaigns.kinds.table3",
    "campaigns.tune": "campaigns.kinds.tune",
    "campaigns.worst_results": "campaigns.kinds.worst_results",
    "campaigns._fs": "campaigns.store._fs",
    "campaigns._lock": "campaigns.store._lock",
    "campaigns.outputs": "campaigns.store.outputs",
    "campaigns.interrupts": "campaigns.store.interrupts",
}
"""Old module path → the module it now is (removed in the release after next)."""


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in OLD_PATHS:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        warnings.warn(f"{spec.name} is deprecated: import {OLD_PATHS[spec.name]}", DeprecationWarning, stacklevel=2)
        return importlib.import_module(OLD_PATHS[spec.name])

    def exec_module(self, module):
        """The module ran at its new path already."""


def install() -> None:
    """Let the old paths resolve (once per process; :mod:`campaigns` calls it)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.append(_Alias())
