"""Adaptivity with a stop the user can trust (issue #30 item 2): the record of one run.

``./warpweft shell python3 benchmarks/adaptivity_goals.py [--tol 0.01] [--out FILE]`` solves
paper-slip (θ = 30°) as ``warpweft run paper-slip --theta 30 --adapt --adapt-tol TOL`` does
(adaptivity.run with its defaults: dwr-front marking, all three goals) and writes, per level,
each goal's value and estimated error, the actual errors against the references of
docs/convergence.md, and the estimator's effectivity: the dual-weighted estimate of the
dissipation's error ÷ the actual error of the uncorrected dissipation.  The target: the run
stops by itself (converged), every goal within 1 % of its reference, at most 16,700 unknowns;
effectivity in [0.5, 2] at every level.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

# the six-mesh Richardson values (dissipation, Rx) and the finest uniform mesh's active area
# (1088 x 608), benchmarks/adaptivity.json
REFERENCES = {"dissipation": 108.489, "reaction": 20792.52, "active_area": 0.10246}
TARGET_DOFS = 16_700


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--out", default=str(HERE / "adaptivity_goals.json"))
    ap.add_argument("--fraction", type=float, help="the Dörfler fraction (default the module's)")
    args = ap.parse_args(argv)
    from mpi4py import MPI

    from solver import adaptivity, config

    cfg = config.load("paper-slip").with_overrides({"material.theta": 30.0})
    t0 = time.perf_counter()
    extra = {} if args.fraction is None else {"fraction": args.fraction}
    sim = adaptivity.run(cfg, tol=args.tol, **extra)
    wall = time.perf_counter() - t0
    block = sim.summary["adaptivity"]
    rows = []
    for k, level in enumerate(block["levels"]):
        row = {"level": k, "dofs": level["dofs"], "wall_time_s": level["wall_time_s"]}
        for goal, g in level["goals"].items():
            ref = REFERENCES[goal]
            actual = abs(g["value"] - ref)
            row[goal] = {
                **g,
                "reference": ref,
                "actual_relative_error": actual / abs(ref),
                # the stop's estimate against the actual error of the value it is the error of
                "estimate_over_actual": (
                    g["error_estimate"] / actual
                    if g["error_estimate"] is not None and actual
                    else None
                ),
            }
        d = level["goals"].get("dissipation")
        if d is not None:
            actual = REFERENCES["dissipation"] - d["uncorrected"]
            row["effectivity"] = d["dwr_error_estimate"] / actual if actual else None
        rows.append(row)
    last = rows[-1]
    within = {g: last[g]["actual_relative_error"] <= 0.01 for g in block["goals"]}
    eff = [r["effectivity"] for r in rows if r.get("effectivity") is not None]
    record = {
        "command": f"./warpweft run paper-slip --theta 30 --adapt --adapt-tol {args.tol:g}"
        " (here through adaptivity.run, the same call; "
        f"./warpweft shell python3 benchmarks/adaptivity_goals.py --tol {args.tol:g}"
        + (f" --fraction {args.fraction:g}" if args.fraction is not None else "")
        + ")",
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - wall)),
        "ranks": MPI.COMM_WORLD.size,
        "references": REFERENCES,
        "tol": args.tol,
        "indicator": block["indicator"],
        "marking_fraction": block["marking_fraction"],
        "converged": block["converged"],
        "stop": block["stop"],
        "answer": block["answer"],
        "levels": rows,
        "wall_time_s": wall,
        "targets": {
            "converged": block["converged"],
            "within_1_percent": within,
            "dofs": last["dofs"],
            "dofs_at_most_16700": last["dofs"] <= TARGET_DOFS,
            "effectivity_range": [min(eff), max(eff)] if eff else None,
            "effectivity_in_0.5_2": all(0.5 <= e <= 2.0 for e in eff),
        },
    }
    if MPI.COMM_WORLD.rank == 0:
        Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
        print(json.dumps(record["targets"]))
        for r in rows:
            print(
                r["level"],
                r["dofs"],
                {g: round(100 * r[g]["actual_relative_error"], 3) for g in block["goals"]},
                {g: r[g]["relative_error"] for g in block["goals"]},
                {g: r[g]["estimate_over_actual"] for g in block["goals"]},
                r.get("effectivity"),
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
