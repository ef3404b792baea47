"""Command line: ``identboard [--host H] [--port P] [--session FILE] [--workers N] [--dask ADDRESS]`` starts the app;
``identboard export-script SESSION.idb -o FILE.py`` writes a session as a Python script."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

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


def build_export_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="identboard export-script",
        description="Write a session file as a Python script that replays it: the session's own arrays "
                    "beside it (FILE.npz) or embedded, then one line per action. "
                    "`python FILE.py --save OUT.idb` rebuilds the session.")
    p.add_argument("session", metavar="SESSION.idb", help="the session file")
    p.add_argument("-o", "--output", required=True, metavar="FILE.py", help="the script to write")
    return p


def export_script(argv: Sequence[str]) -> int:
    args = build_export_parser().parse_args(argv)
    from boards.session import Session
    from engines.data import DataError

    try:
        written = Session.load(args.session).to_script(args.output)
    except (DataError, OSError) as e:
        print(f"identboard export-script: {e}", file=sys.stderr)
        return 2
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["export-script"]:
        return export_script(argv[1:])
    args = build_parser().parse_args(argv)
    from boards.compute import default_workers

    from .server import serve

    return serve(host=args.host, port=args.port, session_file=args.session, sessions_dir=args.sessions_dir,
                 dask=args.dask, workers=default_workers() if args.workers is None else args.workers)


if __name__ == "__main__":
    sys.exit(main())
