"""Adaptive against uniform refinement on paper-slip at θ = 30°, η = 1.87 MPa.

    ./warpweft shell python3 benchmarks/adaptivity.py [--uniform F] [--extend K
        [--grid-sequence G] [--uniform-out F]] [--indicator NAME ...] [--keep F]
        [--max-dofs N] [--no-adaptive] [--out F]
    ./warpweft shell python3 benchmarks/adaptivity.py --rescore F [--uniform F] [--out F]

The uniform sequence is ``warpweft converge paper-slip --theta 30`` (34 × 19 to 272 × 152
quadrilaterals), solved here unless ``--uniform`` names the convergence.json of such a run (or a
record this script wrote, whose ``uniform`` it reuses).  ``--extend K`` adds K finer uniform
meshes, each twice the last one's nx × ny, solved with nested iteration from G coarser meshes
(``solver.grid_sequence``, same answer as a cold start, to the Newton tolerance), and recomputes
the observed orders and Richardson values; ``--uniform-out`` writes that record in the shape of
convergence.json.  The adaptive sequence is ``warpweft run paper-slip --theta 30 --adapt``
(triangles, from 34 × 19) with each ``--indicator`` (default: dwr-front, dwr, then zz), up to
``--max-dofs`` unknowns; ``--keep`` keeps an earlier record's runs of the other indicators,
scored against this uniform sequence.  ``--rescore`` scores an earlier record again from its
levels, against the uniform levels of ``--uniform`` where given (no solves).

The reference of each quantity is the Richardson value of the uniform sequence where it is
asymptotic, else the finest uniform value (and the record says which).  For each quantity of
SCORED the record names the first uniform mesh and the first adaptive level within 1 % of the
reference, and the first from which the sequence stays within 1 % (``*_and_stays``), with their
unknowns and wall times (the adaptive time is the sum over its levels, estimates included,
since each level needs the one before).  The target, read three ways: ``target_met``, each of
QUANTITIES within 1 % (and staying there) with at most 1/10 of the unknowns and less wall time
than the uniform mesh that does so; and for each set of JOINT (``jointly``: QUANTITIES;
``jointly_clear_slip``: the slip area counted at 10 ε) the same for the set at once.
``target`` names, per reading, the indicators that meet it and where each reference comes from.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from solver import adaptivity, config, convergence, simulation  # noqa: E402

# the three quantities; the slip area is also scored by the 10 ε count, which converges
QUANTITIES = ("friction_dissipation", "reaction_right_x", "slip_area_fraction")
SCORED = (*QUANTITIES, "clear_slip_area_fraction")
# the readings of the target for several quantities at once
JOINT = {
    "jointly": QUANTITIES,
    "jointly_clear_slip": ("friction_dissipation", "reaction_right_x", "clear_slip_area_fraction"),
}
TOLERANCE = 0.01


def first_within(
    rows: list[dict], key: str, ref: float, *, cumulative: bool, stays: bool = False
) -> dict | None:
    """The first row within TOLERANCE of ref (relative), with its unknowns and wall time;
    ``stays``: the first row from which every later row is within TOLERANCE too (a sequence
    that crosses the reference on its way is not counted there)."""
    inside = [abs(row[key] - ref) <= TOLERANCE * abs(ref) for row in rows]
    elapsed = 0.0
    for i, row in enumerate(rows):
        elapsed = elapsed + row["wall_time_s"] if cumulative else row["wall_time_s"]
        if inside[i] and (not stays or all(inside[i:])):
            return {"index": i, "dofs": row["dofs"], "wall_time_s": elapsed, "value": row[key]}
    return None


def jointly(uniform: list[dict], adaptive: list[dict], refs: dict[str, float]) -> dict:
    """The target for the quantities of ``refs`` at once: the first uniform mesh and the first
    adaptive level from which every one stays within TOLERANCE of its reference, and whether
    the adaptive one has at most a tenth of the unknowns and less (cumulative) wall time."""

    def first(rows: list[dict], *, cumulative: bool) -> dict | None:
        found = [first_within(rows, q, refs[q], cumulative=cumulative, stays=True) for q in refs]
        if any(f is None for f in found):
            return None
        i = max(f["index"] for f in found)
        wall = rows[i]["wall_time_s"]
        if cumulative:  # an adaptive run pays for every level before
            wall = sum(r["wall_time_s"] for r in rows[: i + 1])
        return {"index": i, "dofs": rows[i]["dofs"], "wall_time_s": wall}

    u, a = first(uniform, cumulative=False), first(adaptive, cumulative=True)
    ok = bool(u and a and a["dofs"] <= u["dofs"] / 10 and a["wall_time_s"] < u["wall_time_s"])
    return {"quantities": list(refs), "uniform": u, "adaptive": a, "target_met": ok}


def reference(extrapolated: dict) -> tuple[float, str]:
    """(the reference of one quantity, where it comes from): the Richardson value where the
    uniform sequence is asymptotic, else its finest value."""
    if extrapolated["asymptotic"]:
        return extrapolated["value"], "Richardson"
    return extrapolated["finest"], "finest uniform"


def score(uniform: dict, adaptive: list[dict], stop: str) -> dict:
    """One adaptive run scored against the ``uniform`` record (uniform_record's shape): per
    quantity of SCORED, the first uniform mesh and adaptive level within TOLERANCE of the
    reference (and from which the sequence stays there), and the target for each set of JOINT
    at once."""
    levels = uniform["levels"]
    run: dict = {"levels": adaptive, "stop": stop, "quantities": {}}
    for q in SCORED:
        e = uniform["extrapolated"][q]
        ref, source = reference(e)
        entry = {
            "reference": ref,
            "reference_from": source,
            "reference_error_estimate": e["error_estimate"],
            "reference_last_change": e["last_change"],
        }
        for stays in (False, True):
            u = first_within(levels, q, ref, cumulative=False, stays=stays)
            a = first_within(adaptive, q, ref, cumulative=True, stays=stays)
            ok = (
                u is not None
                and a is not None
                and a["dofs"] <= u["dofs"] / 10
                and a["wall_time_s"] < u["wall_time_s"]
            )
            tail = "_and_stays" if stays else ""
            entry[f"uniform_first_within{tail}"] = u
            entry[f"adaptive_first_within{tail}"] = a
            entry[f"target_met{tail}"] = ok
        run["quantities"][q] = entry
    # per quantity: each of the three within 1 %, with a tenth of the unknowns
    run["target_met"] = all(run["quantities"][q]["target_met_and_stays"] for q in QUANTITIES)
    for key, names in JOINT.items():
        run[key] = jointly(levels, adaptive, {q: run["quantities"][q]["reference"] for q in names})
    return run


def target(record: dict) -> dict:
    """What the record's runs meet, in each reading, and against which references."""
    out: dict = {"tolerance": TOLERANCE, "readings": {}}
    names = {"per_quantity": QUANTITIES, **JOINT}
    for reading, quantities in names.items():
        met = []
        for name, run in record["indicators"].items():
            ok = run["target_met"] if reading == "per_quantity" else run[reading]["target_met"]
            if ok:
                met.append(name)
        some = next(iter(record["indicators"].values()))["quantities"]
        out["readings"][reading] = {
            "quantities": list(quantities),
            "reference_from": {q: some[q]["reference_from"] for q in quantities},
            "met_by": met,
        }
    out["statement"] = "; ".join(
        f"{reading}: met by {', '.join(entry['met_by']) or 'no indicator'} ("
        + ", ".join(f"{q} against the {src} value" for q, src in entry["reference_from"].items())
        + ")"
        for reading, entry in out["readings"].items()
    )
    return out


def rescore(path: Path, *, uniform: dict | None = None) -> dict:
    """An earlier record of this script scored again from its levels (no solves): the uniform
    orders and Richardson values recomputed (from ``uniform``'s levels where given), and every
    adaptive run scored against them."""
    record = json.loads(path.read_text())
    levels = uniform["levels"] if uniform is not None else record["uniform"]
    ref = uniform_record(levels, name=record["case"])
    record["uniform"] = ref["levels"]
    record["uniform_observed_orders"] = ref["observed_orders"]
    record["uniform_extrapolated"] = ref["extrapolated"]
    for name, run in record["indicators"].items():
        record["indicators"][name] = {
            **run,
            **score(ref, run["levels"], run["stop"]),
        }
    return finish(record, record["indicator"])


def finish(record: dict, first: str) -> dict:
    """``record`` with the first indicator's run copied to the top level and ``target``."""
    run = record["indicators"][first]
    record.update(
        indicator=first,
        adaptive=run["levels"],
        adaptive_stop=run["stop"],
        quantities=run["quantities"],
        target_met=run["target_met"],
        **{key: run[key] for key in JOINT},
    )
    record["target"] = target(record)
    return record


def uniform_record(levels: list[dict], *, name: str) -> dict:
    """The convergence record (convergence.json's shape) of the uniform ``levels``."""
    record = {
        "case": name,
        "ranks": MPI.COMM_WORLD.size,
        "ratio": convergence.RATIO,
        "levels": levels,
        "quantities": list(convergence.QUANTITIES),
        "observed_order": {},
        "observed_orders": {},
        "extrapolated": {},
    }
    for q in convergence.QUANTITIES:
        values = [row[q] for row in levels]
        orders = convergence.observed_orders(values)
        record["observed_orders"][q] = orders
        record["observed_order"][q] = orders[-1] if orders else None
        record["extrapolated"][q] = convergence.extrapolate(values)
    return record


def extend(levels: list[dict], cfg: config.Config, *, count: int, grid_sequence: int) -> None:
    """Append ``count`` uniform levels to ``levels``, each halving the last one's h."""
    comm = MPI.COMM_WORLD
    for _ in range(count):
        nx, ny = 2 * levels[-1]["nx"], 2 * levels[-1]["ny"]
        level_cfg = cfg.with_overrides(
            {"plate.nx": nx, "plate.ny": ny, "solver.grid_sequence": grid_sequence}
        )
        sim = simulation.run(level_cfg, comm=comm, quiet=True)
        row = convergence.level_record(sim)
        row["grid_sequence"] = grid_sequence
        levels.append(row)
        if comm.rank == 0:
            print(
                f"uniform {nx} x {ny}: {row['dofs']} unknowns, Rx = "
                f"{row['reaction_right_x']:.6f} N, dissipation = "
                f"{row['friction_dissipation']:.4f} N mm, slip area = "
                f"{100 * row['slip_area_fraction']:.3f} % ({row['wall_time_s']:.1f} s, nested "
                f"iteration from {grid_sequence} coarser meshes)",
                flush=True,
            )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--uniform",
        help="convergence.json of warpweft converge paper-slip --theta 30, or a record of "
        "this script",
    )
    ap.add_argument("--extend", type=int, default=0, help="finer uniform meshes to add")
    ap.add_argument("--grid-sequence", type=int, default=4, help="nested iteration of those")
    ap.add_argument("--uniform-out", help="write the (extended) uniform record here")
    ap.add_argument("--no-adaptive", action="store_true", help="the uniform sequence only")
    ap.add_argument(
        "--indicator",
        nargs="+",
        default=["dwr-front", "dwr", "zz"],
        choices=adaptivity.INDICATORS,
        help="the adaptive runs, one per indicator (the first is the record's 'adaptive')",
    )
    ap.add_argument(
        "--keep",
        help="an earlier record of this script: keep its runs of the indicators not solved "
        "here, scored against this uniform sequence",
    )
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "adaptivity.json"))
    ap.add_argument("--max-dofs", type=int, default=150_000, help="the adaptive run's limit")
    ap.add_argument(
        "--rescore",
        help="an earlier record: score its levels again (no solves), against the uniform "
        "levels of --uniform where given",
    )
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    if args.rescore:
        given = json.loads(Path(args.uniform).read_text()) if args.uniform else None
        if given is not None and "levels" not in given:
            given = {"levels": given["uniform"]}
        record = rescore(Path(args.rescore), uniform=given)
        if comm.rank == 0:
            Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
            report(record)
        return 0
    cfg = config.load("paper-slip").with_overrides({"material.theta": 30.0})
    if args.uniform:
        given = json.loads(Path(args.uniform).read_text())
        levels = given["levels"] if "levels" in given else given["uniform"]
    else:
        levels = convergence.study(cfg, levels=4, comm=comm, log=print)["levels"]
    extend(levels, cfg, count=args.extend, grid_sequence=args.grid_sequence)
    uniform = uniform_record(levels, name=cfg.name)
    if args.uniform_out and comm.rank == 0:
        Path(args.uniform_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.uniform_out).write_text(json.dumps(uniform, indent=2) + "\n")
    if comm.rank == 0:
        print("\n".join(convergence.report(uniform)), flush=True)
    if args.no_adaptive:
        return 0
    record: dict = {
        "case": "paper-slip, theta = 30 deg, eta = 1.87 MPa",
        "ranks": comm.size,
        "tolerance": TOLERANCE,
        "uniform": uniform["levels"],
        "uniform_observed_orders": uniform["observed_orders"],
        "uniform_extrapolated": uniform["extrapolated"],
        "indicators": {},
    }
    for name in args.indicator:
        sim = adaptivity.run(cfg, comm=comm, tol=1e-4, max_dofs=args.max_dofs, indicator=name)
        block = sim.summary["adaptivity"]
        record["indicators"][name] = {
            "max_dofs": args.max_dofs,
            **score(uniform, block["levels"], block["stop"]),
        }
    if args.keep:
        earlier = json.loads(Path(args.keep).read_text())["indicators"]
        for name, run in earlier.items():
            if name not in record["indicators"]:
                record["indicators"][name] = {**run, **score(uniform, run["levels"], run["stop"])}
    record = finish(record, args.indicator[0])
    if comm.rank == 0:
        Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
        report(record)
        print(f"record in {args.out}")
    return 0


def report(record: dict) -> None:
    """The scores of every run, and the readings of the target, on the screen."""
    for name, run in record["indicators"].items():
        for q, r in run["quantities"].items():
            print(
                f"{name}: {q}: reference {r['reference']:.6g} ({r['reference_from']}); "
                f"uniform {r['uniform_first_within_and_stays']}; adaptive "
                f"{r['adaptive_first_within_and_stays']}; target met: "
                f"{r['target_met_and_stays']}"
            )
        print(f"{name}: target met per quantity: {run['target_met']}")
        for key in JOINT:
            print(f"{name}: {key}: {run[key]}")
    print(f"target: {record['target']['statement']}")


if __name__ == "__main__":
    raise SystemExit(main())
