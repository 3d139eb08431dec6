#!/usr/bin/env python
"""Write docs/parameters.md: every parameter of the model with its source, assumption, calibration knob or origin in
the code (:mod:`cosurgeon.study.sources`), generated from the code.

    python scripts/parameter-table.py            # (re)write docs/parameters.md
    python scripts/parameter-table.py --check    # exit 1 if docs/parameters.md differs from the code's table
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosurgeon.study.sources import markdown

DOC = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the file differs; write nothing")
    parser.add_argument("--out", type=Path, default=DOC, help=f"the file [default {DOC}]")
    args = parser.parse_args(argv)
    text = markdown()
    if args.check:
        same = args.out.is_file() and args.out.read_text() == text
        if not same:
            print(f"{args.out} is out of date: run python scripts/parameter-table.py", file=sys.stderr)
        return 0 if same else 1
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
