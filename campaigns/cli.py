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

Ctrl-C at any moment (start-up, worker start-up, the swap of new results, interpreter
shutdown) prints one line that says whether a run's new results were swapped in or the
previous ones kept, and exits with status 130; no lock is left behind. A closed stdout
(``wc-campaign show-results DIR | head -1``) ends the command quietly with status 0.
"""

from __future__ import annotations

import argparse
import atexit
import errno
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


_AS_COMMAND = _started_as_command()
if _AS_COMMAND:
    signal.signal(signal.SIGINT, _interrupted_while_starting)  # the imports below take seconds

from .executors import ExecutorError  # noqa: E402
from .kinds import kind_handler  # noqa: E402
from .registry import shipped_campaigns  # noqa: E402
from .sizing import check_size, parse_memory  # noqa: E402
from .spec import SpecError, resolve_spec, spec_to_dict, to_toml  # noqa: E402
from .store import MANIFEST, REPORT, Store, StoreError, held_locks, interrupts, release_held  # noqa: E402
from .store.outputs import WriteError, sha256_bytes  # noqa: E402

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


class _RunOutcome:
    """What a run has done to its output folder, read from the disk when the run stops early."""

    def __init__(self) -> None:
        self.out: Path | None = None
        self.new_manifest: str | None = None

    def staged(self, staging: Path) -> None:
        """Remember the new run's manifest (staged, about to be swapped in)."""
        self.new_manifest = sha256_bytes((staging / MANIFEST).read_bytes())

    def swapped_in(self) -> bool:
        try:
            return self.new_manifest == sha256_bytes((self.out / MANIFEST).read_bytes())
        except (OSError, TypeError):
            return False

    def describe(self) -> str:
        """``the new results are in place in DIR`` or ``the previous results in DIR are kept ...``."""
        if self.out is None:
            return ""
        if self.swapped_in():
            return f"the new results are in place in {self.out}"
        kept = (f"the previous results in {self.out} are kept" if (self.out / MANIFEST).is_file()
                else f"nothing was written to {self.out}")
        chunks = Store(self.out).unfinished_chunks()
        return f"{kept}; {chunks} finished chunks are kept (rerun with --resume)" if chunks else kept


def _render(folder: Path, name: str, quiet: bool) -> Path:
    """:func:`_render_report`, whose write errors name ``folder/report.html``."""
    try:
        return _render_report(folder, name, quiet)
    except OSError as exc:
        if isinstance(exc, WriteError) or exc.filename is not None:
            raise
        raise WriteError(exc.errno, exc.strerror, str(folder / REPORT)) from None


def _check_scheduler_scheme(address: str) -> None:
    scheme, sep, _ = address.partition("://")
    if sep and scheme != "tcp":
        raise ExecutorError(f"scheduler={address!r}: the {scheme}:// transport is not supported (it needs "
                            "credentials wc-campaign does not take); give a tcp://HOST:PORT address")


def _run(args: argparse.Namespace) -> int:
    from .runner import run_campaign

    if args.resume and args.force:
        raise StoreError("--resume and --force: choose one (continue the earlier run, or discard it)")
    if args.scheduler and args.dask:
        raise ExecutorError(f"scheduler={args.scheduler!r}: --scheduler and --dask: choose one")
    if args.scheduler:
        _check_scheduler_scheme(args.scheduler)
    spec = resolve_spec(args.campaign)
    if args.seed is not None:
        spec = spec.with_seed(args.seed)
    check_size(spec, args.max_memory, args.workers or os.cpu_count() or 1)  # before anything is allocated
    out = args.out or Path("wc-out") / spec.name
    outcome: _RunOutcome = args.outcome
    outcome.out = out
    unit = kind_handler(spec.kind).unit
    from .progress import RichProgress

    progress = None if args.quiet else RichProgress(spec.name, unit)

    def finalize(folder: Path) -> Path:
        if progress is not None:
            progress.close()  # one live display at a time: the run's bar ends before the report's
        outcome.staged(folder)
        return _render(folder, spec.name, args.quiet)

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
    print(f"{spec.name}: report -> {out / REPORT}")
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
    # Shared with other readers, refused while a run holds the folder: the report describes the
    # results beside it, and no run swaps them away while it is written.
    with Store(args.folder).reading():  # checksums, row counts and the manifest's own checksum
        path = _render(args.folder, args.folder.name, args.quiet)
    print(path)
    return 0


def _show_results(args: argparse.Namespace) -> int:
    from .kinds.worst_results import stored_worst_cases, worst_cases_document

    with Store(args.folder).reading():
        if args.format == "json":
            text = json.dumps(worst_cases_document(args.folder), indent=2, allow_nan=False) + "\n"
        else:
            text = stored_worst_cases(args.folder).to_csv(index=False)  # repr: every float64 bit
    sys.stdout.write(text)
    return 0


_COMMANDS = {"run": _run, "list": lambda a: _list(), "show": _show, "validate": _validate, "report": _report,
             "show-results": _show_results}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``wc-campaign``; returns the exit status."""
    interrupts.forget()
    if _AS_COMMAND:
        interrupts.catch_ctrl_c()  # from here on: KeyboardInterrupt, remembered even if a finalizer drops it
    outcome = _RunOutcome()
    held, callers_locks = None, held_locks()
    try:
        try:
            code = _dispatch(argv, outcome)
        finally:
            held = _hold_ctrl_c()  # a later press waits for the handler of the shutdown below
        interrupts.raise_if_interrupted()
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
        _say(_interrupted_line(outcome))
    finally:
        release_held(keep=callers_locks)
    if held is not None:
        _exit_130_on_ctrl_c(outcome, said=code == EXIT_INTERRUPTED)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
    # CPython records a KeyboardInterrupt that ends a string exec (a dataclass's generated
    # __init__ while a lazy import runs) even if it is caught, and `python -m` then dies by
    # SIGINT (-2) instead of exiting with `code`. Every string exec clears that record first.
    exec("pass", {})
    return code


def _dispatch(argv: list[str] | None, outcome: _RunOutcome) -> int:
    args = build_parser().parse_args(argv)
    args.outcome = outcome
    try:
        code = _COMMANDS[args.command](args)
        sys.stdout.flush()  # a closed stdout shows here, not in the interpreter's last flush
        return code
    except BrokenPipeError:
        _quiet_stdout()  # `| head` has read what it wanted: as Unix tools do, end quietly
        return 0
    except (ValueError, OSError) as exc:
        # SpecError, StoreError, ExecutorError, CampaignError and the packages' typed errors all
        # subclass ValueError: bad input, one line, no traceback.
        if os.environ.get(_DEBUG_ENV):
            raise
        where = outcome.describe() if isinstance(exc, OSError) else ""
        _say(f"error: {_error_text(exc)}" + (f"; {where}" if where else ""))
        return EXIT_BAD_INPUT
    except Exception as exc:
        if os.environ.get(_DEBUG_ENV):
            raise
        where = outcome.describe()
        _say(f"error: {type(exc).__name__}: {_one_line(exc)} ({where + '; ' if where else ''}"
             f"{_DEBUG_ENV}=1 shows the traceback)")
        return EXIT_FAILED


def _interrupted_line(outcome: _RunOutcome) -> str:
    where = outcome.describe()
    return f"interrupted; {where}" if where else "interrupted"


def _say(text: str) -> None:
    try:
        print(f"wc-campaign: {text}", file=sys.stderr, flush=True)
    except OSError:
        pass  # stderr is closed too: the exit status still tells


def _quiet_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass  # stdout is no file descriptor (a test's capture): nothing will flush into a pipe


def _hold_ctrl_c():
    """Block SIGINT (the command's own process only, started as a command); return the old mask."""
    if not _AS_COMMAND:
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _exit_130_on_ctrl_c(outcome: _RunOutcome, *, said: bool) -> None:
    """From here to the interpreter's end, Ctrl-C prints one line (unless said) and exits 130 at once."""
    line = _interrupted_line(outcome)

    def stop(signum, frame) -> None:
        if not said:
            _say(line)
        try:
            sys.stdout.flush()
        except (OSError, ValueError):
            pass
        os._exit(EXIT_INTERRUPTED)

    signal.signal(signal.SIGINT, stop)


def _ignore_ctrl_c_at_the_very_end() -> None:
    # Registered first, so run last: the interpreter then resets handlers to the default,
    # under which a press would kill the process by the signal with a traceback-less -2.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


if _AS_COMMAND:
    atexit.register(_ignore_ctrl_c_at_the_very_end)


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, OSError) and not isinstance(exc, WriteError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: errno={errno.errorcode.get(exc.errno, exc.errno)}: {exc.strerror}"
    return _one_line(exc)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
