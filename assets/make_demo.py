"""Build the demo session deterministically and write it to assets/demo.idb.

Run from the project root:  python assets/make_demo.py
(the same code always gives the same bytes; see boards/demo.py for the contents).
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from boards.demo import build_demo  # noqa: E402


def main(path=ROOT / "assets" / "demo.idb"):
    session = build_demo()
    session.save(path)
    print(f"wrote {path} ({Path(path).stat().st_size} bytes): {session}")
    return path


if __name__ == "__main__":
    main()
