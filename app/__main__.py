"""Command line: ``identboard [--host H] [--port P] [--session FILE] [--workers N] [--dask ADDRESS]`` starts the app;
``identboard export-script SESSION.idb -o FILE.py`` writes a session as a Python script;
``identboard report SESSION.idb -o FILE.html`` writes a session as an HTML report."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Callable, Sequence

# One BLAS thread per computation: the server runs many users' work in parallel threads, and
# multithreaded BLAS on top of that oversubscribes the cores (measured 20-100x slower under load).
# Must be set before numpy is first imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="identboard",
        description="identboard: a browser workbench for identification for control "
                    "(CLOSID, FREQID, ORTTOOL, robust RST design). Open the printed address in a browser.",
        # the subcommand is dispatched by main() before this parser runs: say it here, or --help hides it
        epilog="other commands:\n"
               "  identboard export-script SESSION.idb -o FILE.py\n"
               "                        write a session file as a Python script that replays it\n"
               "                        (identboard export-script --help for more)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1, loopback only; 0.0.0.0 for a LAN classroom)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    p.add_argument("--session", default=None, metavar="FILE",
                   help="session file (.idb) to preload for every new browser instead of the demo session")
    p.add_argument("--sessions-dir", default=None, metavar="DIR",
                   help="where per-browser sessions are autosaved (default ~/.identboard/sessions)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes that run the tabs' engine work (identifications, fits, scans, ...); "
                        "default: one per core; 0: everything in the server process")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="send every tab's engine work and the order scans to this Dask scheduler (e.g. "
                        "tcp://10.0.0.5:8786; needs pip install 'identboard[dask]'); default: the local pool")
    return p


def _session_parser(command: str, description: str, output: str, what: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"identboard {command}", description=description)
    p.add_argument("session", metavar="SESSION.idb", help="the session file")
    p.add_argument("-o", "--output", required=True, metavar=output, help=f"the {what} to write")
    return p


def build_export_parser() -> argparse.ArgumentParser:
    return _session_parser(
        "export-script", "Write a session file as a Python script that replays it: the session's own arrays "
                         "beside it (FILE.npz) or embedded, then one line per action. "
                         "`python FILE.py --save OUT.idb` rebuilds the session.", "FILE.py", "script")


def _write_session(command: str, session_file: str, write: Callable[[Any], list[Any]]) -> int:
    """Load a session file and write what ``write(session)`` writes; a refusal is one line on stderr."""
    from boards.session import Session
    from engines.data import DataError

    try:
        written = write(Session.load(session_file))
    except (DataError, OSError) as e:
        print(f"identboard {command}: {e}", file=sys.stderr)
        return 2
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def export_script(argv: Sequence[str]) -> int:
    args = build_export_parser().parse_args(argv)
    return _write_session("export-script", args.session, lambda s: s.to_script(args.output))


def build_report_parser() -> argparse.ArgumentParser:
    p = _session_parser(
        "report", "Write a session file as one self-contained HTML report (opens offline; print it to PDF "
                  "from a browser): data sets, models with their bands and closed-loop views, controllers, "
                  "the robust procedure, and the session's script as an appendix.", "FILE.html", "report")
    p.add_argument("--title", default=None, help="the report's title (default: identboard report)")
    return p


def report(argv: Sequence[str]) -> int:
    args = build_report_parser().parse_args(argv)
    return _write_session("report", args.session, lambda s: s.report(args.output, title=args.title))


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["export-script"]:
        return export_script(argv[1:])
    if argv[:1] == ["report"]:
        return report(argv[1:])
    args = build_parser().parse_args(argv)
    from boards.compute import default_workers

    from .server import serve

    return serve(host=args.host, port=args.port, session_file=args.session, sessions_dir=args.sessions_dir,
                 dask=args.dask, workers=default_workers() if args.workers is None else args.workers)


if __name__ == "__main__":
    sys.exit(main())
