"""``wc-campaign``: run the paper's campaigns and write their outputs."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .outputs import now_iso, package_versions, spec_hash, write_json_atomic, write_table_outputs
from .paper import PAPER_SETTINGS
from .registry import PAPER_CAMPAIGNS, CampaignError, run_paper_campaign

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wc-campaign", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a campaign")
    run.add_argument("name", help=f"one of {', '.join(PAPER_CAMPAIGNS)}")
    run.add_argument("--out", type=Path, default=None, help="output folder (default wc-out/NAME)")
    sub.add_parser("list", help="list the shipped campaigns")
    return p


def _run(name: str, out: Path | None) -> int:
    folder = out or Path("wc-out") / name
    started = now_iso()
    t0 = time.perf_counter()
    result = run_paper_campaign(name, PAPER_SETTINGS, progress=lambda s: print(f"[{name}] {s} ...", flush=True))
    write_table_outputs(folder, result.results, result.comparison, result.traces, result.extra)
    settings = PAPER_SETTINGS.as_dict()
    write_json_atomic({"campaign": name, "description": PAPER_CAMPAIGNS[name][0], "spec_hash": spec_hash(settings),
                       "seed": PAPER_SETTINGS.noise_seed, "started": started, "finished": now_iso(),
                       "versions": package_versions(), "parameters": settings}, folder / "manifest.json")
    print(f"[{name}] wrote {folder} in {time.perf_counter() - t0:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            for name, (desc, _) in PAPER_CAMPAIGNS.items():
                print(f"{name:10s} {desc}")
            return 0
        return _run(args.name, args.out)
    except (CampaignError, ValueError, OSError) as exc:
        print(f"wc-campaign: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
