"""Campaigns: the paper's tables, parameter sweeps, stress tests and the ``wc-campaign`` runner.

Wings, with imports one way (run → kinds → spec and store):

* :mod:`~campaigns.spec`: TOML → validated frozen spec, one module per concept, and each
  kind's spec half (its tables, parse, check, write-back);
* :mod:`~campaigns.kinds`: each kind's handler (plan, compute, write) and what they share
  (scenarios and chunks, worst-case rows, the cost model, the paper's tables);
* :mod:`~campaigns.store`: the campaign folder (chunk files, manifest, checksums, lock, resume);
* the run, here: :mod:`~campaigns.runner` (all of it for one folder), :mod:`~campaigns.executors`
  (where chunks run), :mod:`~campaigns.progress` (the smoothed ETA), :mod:`~campaigns.sizing`
  (the size guard), :mod:`~campaigns.cli` (``wc-campaign``).
"""

from importlib import import_module

from .old_paths import install

install()

_EXPORTS = {
    "DaskExecutor": "executors",
    "Executor": "executors",
    "ExecutorError": "executors",
    "InProcessExecutor": "executors",
    "ProcessExecutor": "executors",
    "make_executor": "executors",
    "CAMPAIGN_KINDS": "kinds",
    "CampaignKind": "kinds",
    "kind_handler": "kinds",
    "register_kind": "kinds",
    "PAPER_SETTINGS": "spec.settings",
    "PaperSettings": "spec.settings",
    "TableOutput": "kinds.paper",
    "Tolerance": "kinds.reference",
    "compare": "kinds.reference",
    "paper_tables": "kinds.reference",
    "paper_value": "kinds.reference",
    "CampaignError": "registry",
    "PAPER_TABLES": "registry",
    "paper_table": "registry",
    "run_paper_campaign": "registry",
    "shipped_campaigns": "registry",
    "EtaSmoother": "progress",
    "RunProgress": "progress",
    "RunSummary": "runner",
    "run_campaign": "runner",
    "Chunk": "kinds.scenarios",
    "Item": "kinds.scenarios",
    "Plan": "kinds.scenarios",
    "Scenario": "kinds.scenarios",
    "plan": "kinds.scenarios",
    "run_chunk": "kinds.scenarios",
    "InputWorstCase": "spec.sources",
    "CampaignSpec": "spec",
    "ControllerSpec": "spec",
    "GridSpec": "spec",
    "LoopSpec": "spec",
    "NoiseSource": "spec",
    "OutputSpec": "spec",
    "PlantSpec": "spec",
    "SpecError": "spec",
    "StepSource": "spec",
    "StressSpec": "spec",
    "WorstCaseSource": "spec",
    "load_spec": "spec",
    "parse_spec": "spec",
    "resolve_spec": "spec",
    "spec_to_dict": "spec",
    "to_toml": "spec",
    "Store": "store",
    "StoreError": "store",
    "margin": "kinds.margins",
    "margins_table": "kinds.margins",
    "TuneKind": "kinds.tune",
}
"""Exported name → submodule (spec names through :mod:`~campaigns.spec`, kind handlers through
:mod:`~campaigns.kinds`, which registers them all). Imported on first use (PEP 562): ``wc-campaign`` starts in milliseconds, so a Ctrl-C
during start-up meets its handler, not a traceback."""

__all__ = [
                   "CAMPAIGN_KINDS",
                   "CampaignKind",
                   "InputWorstCase",
                   "kind_handler",
                   "register_kind",
                   "PAPER_SETTINGS",
                   "PAPER_TABLES",
                   "CampaignError",
                   "CampaignSpec",
                   "Chunk",
                   "ControllerSpec",
                   "DaskExecutor",
                   "Executor",
                   "EtaSmoother",
                   "ExecutorError",
                   "GridSpec",
                   "InProcessExecutor",
                   "Item",
                   "LoopSpec",
                   "NoiseSource",
                   "OutputSpec",
                   "PaperSettings",
                   "Plan",
                   "PlantSpec",
                   "ProcessExecutor",
                   "RunProgress",
                   "RunSummary",
                   "Scenario",
                   "SpecError",
                   "StepSource",
                   "Store",
                   "StoreError",
                   "StressSpec",
                   "TableOutput",
                   "Tolerance",
                   "TuneKind",
                   "WorstCaseSource",
                   "compare",
                   "load_spec",
                   "make_executor",
                   "margin",
                   "margins_table",
                   "paper_table",
                   "paper_tables",
                   "paper_value",
                   "parse_spec",
                   "plan",
                   "resolve_spec",
                   "run_campaign",
                   "run_chunk",
                   "run_paper_campaign",
                   "shipped_campaigns",
                   "spec_to_dict",
                   "to_toml",
]


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'campaigns' has no attribute {name!r}")
    value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
