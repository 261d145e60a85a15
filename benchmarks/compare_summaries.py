"""Compare two summary.json files number for number, skipping timings and provenance.

``python3 benchmarks/compare_summaries.py BEFORE/summary.json AFTER/summary.json`` prints every
number (and string, boolean) that differs between the two, at any depth, and exits 1 if any
does (NaN equals NaN).  Keys that measure the machine (``*_s``, ``peak_memory_mb``,
``created``, ``versions``, ...) are skipped, and keys present on one side only are listed apart
(new keys are not differences of the answer).  ``--ignore KEY`` skips more keys (a dotted path
such as ``parameters.solver.linear`` or a bare key name).  Used for the bit-for-bit check of
the defaults of issue #30 (benchmarks/defaults.json).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

TIMING_SUFFIXES = ("_s",)
SKIP = {"peak_memory_mb", "created", "versions", "schema_version", "host", "git", "command"}


def timing(key: str) -> bool:
    return key.endswith(TIMING_SUFFIXES) or key in SKIP


def walk(a: Any, b: Any, path: str, ignore: set[str], out: dict[str, list]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            sub = f"{path}.{key}" if path else key
            if timing(key) or key in ignore or sub in ignore:
                continue
            if key not in a or key not in b:
                out["one_side"].append((sub, "before" if key in a else "after"))
                continue
            walk(a[key], b[key], sub, ignore, out)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out["different"].append((path, f"length {len(a)}", f"length {len(b)}"))
            return
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            walk(x, y, f"{path}[{k}]", ignore, out)
        return
    out["compared"].append(path)
    both_nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    if (a != b and not both_nan) or type(a) is not type(b):
        out["different"].append((path, a, b))


def compare(before: dict, after: dict, ignore: set[str] = frozenset()) -> dict[str, list]:
    out: dict[str, list] = {"compared": [], "different": [], "one_side": []}
    walk(before, after, "", set(ignore), out)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--ignore", action="append", default=[])
    args = ap.parse_args(argv)
    with open(args.before) as f, open(args.after) as g:
        out = compare(json.load(f), json.load(g), set(args.ignore))
    for path, x, y in out["different"]:
        print(f"differs: {path}: {x!r} -> {y!r}")
    for path, side in out["one_side"]:
        print(f"only {side}: {path}")
    print(
        f"{len(out['compared'])} values compared, {len(out['different'])} differ, "
        f"{len(out['one_side'])} keys on one side only"
    )
    return 1 if out["different"] else 0


if __name__ == "__main__":
    sys.exit(main())
