"""``wc-campaign``: run, list, show and validate campaigns; render a campaign's report.

Examples
--------
::

    wc-campaign list
    wc-campaign run paper --out wc-out/paper
    wc-campaign run stress --workers 2
    wc-campaign run my_sweep.toml --dask --workers 8
    wc-campaign run my_sweep.toml --scheduler tcp://10.0.0.5:8786 --resume
    wc-campaign show stress > my_stress.toml
    wc-campaign validate my_sweep.toml
    wc-campaign report wc-out/stress
    wc-campaign show-results wc-out/stress --format json

Bad input (an unknown key, a wrong type, an impossible value, a missing file) prints one line
``wc-campaign: error: FILE: key=value: what is wrong`` and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from importlib import metadata
from pathlib import Path

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "build_parser", "main"]

EXIT_BAD_INPUT = 2
"""Exit status for invalid specs, options, folders (argparse uses 2 as well)."""
EXIT_FAILED = 1
"""Exit status when a computation fails (finished chunks are kept)."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (finished chunks are kept)."""


def _interrupted_while_starting(signum, frame) -> None:
    # Nothing is open before main() runs: leave at once, in one line, without a traceback.
    os.write(2, b"wc-campaign: interrupted\n")
    os._exit(EXIT_INTERRUPTED)


def _started_as_command() -> bool:
    # `wc-campaign`, `python -m campaigns.cli` or `python -m campaigns` (whose __main__ imports this module)
    main_spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    return (__name__ == "__main__" or Path(sys.argv[0]).name == "wc-campaign"
            or getattr(main_spec, "name", None) == "campaigns.__main__")


if _started_as_command():
    signal.signal(signal.SIGINT, _interrupted_while_starting)  # the imports below take seconds

from .executors import ExecutorError  # noqa: E402
from .kinds import kind_handler  # noqa: E402
from .registry import shipped_campaigns  # noqa: E402
from .sizing import check_size, parse_memory  # noqa: E402
from .spec import SpecError, resolve_spec, spec_to_dict, to_toml  # noqa: E402
from .store import Store, StoreError  # noqa: E402

_DEBUG_ENV = "WC_CAMPAIGN_DEBUG"


def _non_negative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


def _positive_int(text: str) -> int:
    v = _non_negative_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return v


def _memory(text: str) -> int:
    try:
        return parse_memory(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_MAX_MEMORY_HELP = "refuse a spec estimated to need more memory, e.g. 8G (default: half of this machine's)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wc-campaign``."""
    p = argparse.ArgumentParser(prog="wc-campaign", description="Run the paper's and your own campaigns.",
                                epilog="Shipped campaigns: " + ", ".join(shipped_campaigns()))
    p.add_argument("--version", action="version", version=f"%(prog)s {metadata.version('wc-dobc')}")
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a shipped campaign or a TOML file")
    run.add_argument("campaign", help="shipped campaign name (see `list`) or path to a .toml file")
    run.add_argument("--out", type=Path, default=None, help="output folder (default wc-out/NAME)")
    run.add_argument("--workers", type=_positive_int, default=None,
                     help="parallel workers (default: CPU count; 1 runs in this process)")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask distributed scheduler, e.g. tcp://host:8786")
    run.add_argument("--dask", action="store_true", help="start a Dask LocalCluster of --workers processes")
    run.add_argument("--resume", action="store_true", help="keep finished chunks in --out and compute the rest")
    run.add_argument("--force", action="store_true", help="discard an earlier run's chunks in --out")
    run.add_argument("--seed", type=_non_negative_int, default=None, help="override the campaign seed")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--max-memory", type=_memory, default=None, metavar="SIZE", help=_MAX_MEMORY_HELP)

    sub.add_parser("list", help="list the shipped campaigns")

    show = sub.add_parser("show", help="print the resolved spec (every default filled in)")
    show.add_argument("campaign", help="shipped campaign name or path to a .toml file")
    show.add_argument("--format", choices=("toml", "json"), default="toml")
    show.add_argument("--seed", type=_non_negative_int, default=None, help="override the campaign seed")

    val = sub.add_parser("validate", help="check a spec (and expand its grid) without running it")
    val.add_argument("campaign", help="path to a .toml file or shipped campaign name")
    val.add_argument("--max-memory", type=_memory, default=None, metavar="SIZE", help=_MAX_MEMORY_HELP)

    rep = sub.add_parser("report", help="render DIR/report.html from a finished campaign folder")
    rep.add_argument("folder", type=Path, help="campaign output folder")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")

    res = sub.add_parser("show-results", help="print the worst cases of a finished campaign folder (verified)")
    res.add_argument("folder", type=Path, help="campaign output folder")
    res.add_argument("--format", choices=("json", "csv"), default="json",
                     help="json: every worst case with its trajectories as arrays (reports.worstcase_document); "
                          "csv: the rows")
    return p


def _run(args: argparse.Namespace) -> int:
    from .runner import run_campaign

    if args.resume and args.force:
        raise StoreError("--resume and --force: choose one (continue the earlier run, or discard it)")
    if args.scheduler and args.dask:
        raise ExecutorError(f"scheduler={args.scheduler!r}: --scheduler and --dask: choose one")
    spec = resolve_spec(args.campaign)
    if args.seed is not None:
        spec = spec.with_seed(args.seed)
    check_size(spec, args.max_memory, args.workers or os.cpu_count() or 1)  # before anything is allocated
    out = args.out or Path("wc-out") / spec.name
    unit = kind_handler(spec.kind).unit
    from .progress import RichProgress

    progress = None if args.quiet else RichProgress(spec.name, unit)

    def finalize(folder: Path) -> Path:
        if progress is not None:
            progress.close()  # one live display at a time: the run's bar ends before the report's
        return _render_report(folder, spec.name, args.quiet)

    try:
        # The report is rendered beside the new results and swapped in with them.
        summary = run_campaign(spec, out, workers=args.workers, scheduler=args.scheduler, dask=args.dask,
                               resume=args.resume, force=args.force, progress=progress, finalize=finalize)
    finally:
        if progress is not None:
            progress.close()
    resumed = f", {summary.skipped} chunks resumed" if summary.skipped else ""
    print(f"{spec.name}: {summary.total} {unit} ({summary.computed} chunks computed{resumed}) "
          f"in {summary.wall_s:.1f} s -> {out}")
    print(f"{spec.name}: report -> {out / 'report.html'}")
    return 0


def _list() -> int:
    campaigns = shipped_campaigns()
    width = max(map(len, campaigns), default=0)
    for name, desc in campaigns.items():
        print(f"{name:<{width}}  {desc}")
    return 0


def _show(args: argparse.Namespace) -> int:
    spec = resolve_spec(args.campaign)
    if args.seed is not None:
        spec = spec.with_seed(args.seed)
    doc = spec_to_dict(spec)
    if args.format == "json":
        print(json.dumps(doc, indent=2))
    else:
        print(f"# resolved spec of {spec.origin or spec.name}: every default filled in\n")
        print(to_toml(doc), end="")
    return 0


def _validate(args: argparse.Namespace) -> int:
    spec = resolve_spec(args.campaign)
    origin = spec.origin or args.campaign
    check_size(spec, args.max_memory, os.cpu_count() or 1)  # the guard of `run`, before the grid is expanded
    handler = kind_handler(spec.kind)
    try:
        p = handler.plan(spec)
    except SpecError as exc:
        raise exc.in_file(origin) from None
    print(f"{origin}: ok: {handler.summary(spec, p)}")
    return 0


def _render_report(folder: Path, name: str, quiet: bool) -> Path:
    """``reports.render_report`` with a progress bar of the figures drawn on stderr (none if ``quiet``)."""
    from reports import render_report

    from .progress import RichProgress

    if quiet:
        return render_report(folder)
    bar = RichProgress(f"{name} report", "figures")

    def step(done: int, total: int) -> None:
        bar.work(done, total)
        bar(done, total)

    try:
        return render_report(folder, progress=step)
    finally:
        bar.close()


def _report(args: argparse.Namespace) -> int:
    Store(args.folder).verify()  # checksums and row counts against the manifest
    path = _render_report(args.folder, args.folder.name, args.quiet)
    print(path)
    return 0


def _show_results(args: argparse.Namespace) -> int:
    from .kinds.worst_results import stored_worst_cases, worst_cases_document

    if args.format == "json":
        print(json.dumps(worst_cases_document(args.folder), indent=2, allow_nan=False))
    else:
        print(stored_worst_cases(args.folder).to_csv(index=False, float_format="%.10g"), end="")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``wc-campaign``; returns the exit status."""
    if signal.getsignal(signal.SIGINT) is _interrupted_while_starting:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # from here on: KeyboardInterrupt below
    args = build_parser().parse_args(argv)
    commands = {"run": _run, "list": lambda a: _list(), "show": _show, "validate": _validate, "report": _report,
                "show-results": _show_results}
    try:
        return commands[args.command](args)
    except KeyboardInterrupt:
        print("wc-campaign: interrupted; finished chunks are kept (rerun with --resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError) as exc:
        # SpecError, StoreError, ExecutorError, CampaignError and the packages' typed errors all
        # subclass ValueError: bad input, one line, no traceback.
        if os.environ.get(_DEBUG_ENV):
            raise
        print(f"wc-campaign: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        if os.environ.get(_DEBUG_ENV):
            raise
        print(f"wc-campaign: error: {type(exc).__name__}: {_one_line(exc)} (finished chunks are kept; "
              f"rerun with --resume; {_DEBUG_ENV}=1 shows the traceback)", file=sys.stderr)
        return EXIT_FAILED


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
