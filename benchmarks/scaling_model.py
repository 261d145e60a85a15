"""A strong and weak scaling model for 8–256 ranks, from the 1- and 2-rank runs of one bench.

python3 benchmarks/scaling_model.py [benchmarks/results.json] [--png FILE.png]

It reads, for the largest mesh that has serial and 2-rank records of a run, the serial time of
each part and, from the 2-rank record, PETSc's per-rank messages and bytes, and predicts the
solve time on P ranks, for the direct runs (``floor``, ``paper``, ``slip``) and the iterative
ones (``floor-it``, ``paper-it`` or ``paper-gs-it``, ``slip-it`` or ``slip-gs-it``):

- assembly (residuals, Jacobians, λ) and everything local: divided by P (no communication
  beyond the ghost layer, which DOLFINx exchanges with its neighbours);
- iterative (CG + GAMG): per Krylov iteration the local work divided by P, plus the messages
  of one iteration (halo exchanges on every level of the V-cycle) at latency ALPHA each and
  their bytes at BYTE_TIME each, with 2D subdomains: bytes per rank ∝ √(N/P), and NEIGHBOURS
  neighbours instead of the single one at 2 ranks; plus REDUCTIONS global reductions per
  iteration at ALPHA·log₂P each, and the coarse grid, which GAMG gathers onto one rank: a
  fixed COARSE_FRACTION of the serial iteration time plus a gather at ALPHA·log₂P (it does not
  shrink with P: it is what stops strong scaling first); multigrid setup like an iteration
  (local part / P, plus its messages); iterations per Newton step and Newton steps as measured
  (mesh-independent iterations is an assumption backed by the floor's 15–28 iterations from
  10.8k to 1.49M). With nested iteration (``-gs-``) the coarse levels are counted in the
  run's times and iterations, and so scale like the fine one;
- direct (MUMPS): the numeric factorisation as Amdahl's law with the serial fraction s fitted
  to the measured 1 → 2 rank speed-up of PCSetUp (on a 2-core machine whose cores share the
  memory bandwidth, so s is an upper bound), growing with N as N^γ, γ fitted to the serial
  floor runs (γ → 1.5 for 2D nested dissection once the top separators dominate); the
  triangular solves likewise.

Weak scaling keeps N/P = WEAK_PER_RANK. The Newton steps of stick/slip from a cold start grow
as N^NEWTON_GROWTH; nested iteration's fine-mesh steps do not grow (9 + 1 to 10 + 2 from 10.8k
to 1.49M in results.json).  Every run is calibrated on ``results.json`` (the full run of
2026-12-17 on the idle machine), times as measured; a run that it lacks at 1 and 2 ranks
(direct ``slip``) comes from ``--reference`` (results_direct_idle.json, 2026-12-16, idle).
Everything is an extrapolation from two ranks: the plot says so.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent

ALPHA = 2e-6  # s per message: an InfiniBand-class network (assumption)
BYTE_TIME = 1.0 / 10e9  # s per byte: 10 GB/s per link (assumption)
NEIGHBOURS = 8  # a 2D subdomain's neighbours (edges and corners) against 1 in a 2-rank strip
REDUCTIONS = 3  # global reductions per CG iteration (two inner products and the norm)
COARSE_FRACTION = 0.02  # of a serial iteration: the coarse-grid solve on one rank (assumption)
NEWTON_GROWTH = 0.2  # Newton steps ∝ N^0.2 on paper-slip (measured, benchmarks/records/)
WEAK_PER_RANK = 250_000  # unknowns per rank of the weak-scaling curves
RANKS = [1, 2, 4, 8, 16, 32, 64, 128, 256]


def _by(results: list[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    ok = [r for r in results if "error" not in r and r.get("converged")]
    return {(r["run"], r["nx"], r["ny"], r["ranks"]): r for r in ok}


def _largest_pair(by: dict[tuple, dict[str, Any]], run: str) -> tuple[dict, dict] | None:
    pairs = [
        (r["dofs"], r, by[(run, nx, ny, 2)])
        for (name, nx, ny, k), r in by.items()
        if name == run and k == 1 and (run, nx, ny, 2) in by
    ]
    if not pairs:
        return None
    _, serial, parallel = max(pairs, key=lambda p: p[0])
    return serial, parallel


def _rank_max(record: dict[str, Any], event: str, key: str) -> float:
    return max(rank[event][key] for rank in record["per_rank"])


def _krylov_only(record: dict[str, Any], key: str) -> float:
    """KSPSolve's count without the PCSetUp nested in it, on the busiest rank."""
    return max(rank["KSPSolve"][key] - rank["PCSetUp"][key] for rank in record["per_rank"])


def growth(by: dict[tuple, dict[str, Any]], run: str) -> float:
    """The exponent of the serial solve time against N over the measured meshes ≥ 10⁴."""
    pts = sorted(
        (r["dofs"], r["solve_s"])
        for (name, *_, k), r in by.items()
        if name == run and k == 1 and r["dofs"] >= 1e4
    )
    if len(pts) < 2:
        return 1.0
    (n0, t0), (n1, t1) = pts[0], pts[-1]
    return math.log(t1 / t0) / math.log(n1 / n0)


def iterative_model(serial: dict[str, Any], parallel: dict[str, Any]):
    """t(N, P) for the iterative path: serial costs from ``serial``, messages and bytes per
    iteration and per setup from the 2-rank record ``parallel`` (bytes scaled to the interface
    length)."""
    n0 = serial["dofs"]
    rank0 = serial["per_rank"][0]
    its = sum(serial["krylov_iterations"])
    setups = max(rank0["PCSetUp"]["count"], 1)
    t_it = rank0["KSPSolve"]["time"] / max(its, 1)  # one serial iteration
    t_setup = rank0["PCSetUp"]["time"] / setups
    t_local = serial["solve_s"] - t_it * its - t_setup * setups  # assembly, λ, vectors
    its2 = max(sum(parallel["krylov_iterations"]), 1)
    setups2 = max(parallel["per_rank"][0]["PCSetUp"]["count"], 1)
    interface = math.sqrt(n0 / parallel["dofs"])  # the 2-rank counts at this mesh
    msg_it = _rank_max(parallel, "KSPSolve", "numMessages") / its2
    bytes_it = _rank_max(parallel, "KSPSolve", "messageLength") / its2 * interface
    msg_setup = _rank_max(parallel, "PCSetUp", "numMessages") / setups2
    bytes_setup = _rank_max(parallel, "PCSetUp", "messageLength") / setups2 * interface

    def t(n: float, p: int, *, newton_scale: float = 1.0) -> float:
        scale = n / n0
        if p == 1:
            comm_it = comm_setup = logp = 0.0
        else:  # per rank: NEIGHBOURS interfaces of length √(N/P) against 1 of √(N0·...) at 2
            halo = NEIGHBOURS / 2 * math.sqrt(scale * 2 / p)
            logp = math.log2(p)
            comm_it = msg_it * NEIGHBOURS * ALPHA + bytes_it * halo * BYTE_TIME
            comm_setup = msg_setup * NEIGHBOURS * ALPHA + bytes_setup * halo * BYTE_TIME
        per_it = (
            t_it * (1 - COARSE_FRACTION) * scale / p
            + t_it * COARSE_FRACTION  # the coarse grid, on one rank
            + comm_it
            + (REDUCTIONS + 2) * ALPHA * logp  # the reductions and the coarse gather
        )
        per_setup = t_setup * scale / p + comm_setup
        return newton_scale * (its * per_it + setups * per_setup + t_local * scale / p)

    info = {
        "dofs": n0,
        "krylov_iterations": its,
        "multigrid_setups": setups,
        "newton_iterations": sum(serial["newton_iterations"]),
        "serial_iteration_s": t_it,
        "serial_setup_s": t_setup,
        "local_s": t_local,
        "messages_per_iteration_2_ranks": msg_it,
        "bytes_per_iteration_2_ranks": bytes_it,
        "messages_per_setup_2_ranks": msg_setup,
        "bytes_per_setup_2_ranks": bytes_setup,
    }
    return t, info


def direct_model(serial: dict[str, Any], parallel: dict[str, Any], gamma: float):
    """t(N, P) for the direct path: Amdahl on the factorisation and solves (s fitted to the 1 →
    2 rank speed-up), the rest / P; the factorisation grows as N^gamma."""
    n0 = serial["dofs"]
    f1, f2 = serial["factorisation_s"], parallel["factorisation_s"]
    speedup = f1 / f2 if f2 > 0 else 1.0
    s = min(max((2.0 / speedup - 1.0), 0.0), 1.0)  # 1/S = s + (1 − s)/2
    lin1 = serial["linear_solve_s"]
    rest = serial["solve_s"] - f1 - lin1

    def t(n: float, p: int, *, newton_scale: float = 1.0) -> float:
        scale = n / n0
        amdahl = s + (1 - s) / p
        return newton_scale * (
            f1 * scale**gamma * amdahl + lin1 * scale * amdahl + rest * scale / p
        )

    info = {
        "dofs": n0,
        "factorisation_s": f1,
        "factorisation_2_ranks_s": f2,
        "serial_fraction": s,
        "gamma": gamma,
    }
    return t, info


def _largest_serial(by: dict[tuple, dict[str, Any]], run: str) -> dict[str, Any] | None:
    rs = [r for (name, *_, k), r in by.items() if name == run and k == 1]
    return max(rs, key=lambda r: r["dofs"]) if rs else None


# the runs of the model: (kind, candidates, the mesh of the strong-scaling curve, whether the
# Newton steps grow with the mesh); the first candidate that has a 1- and 2-rank pair is used
PATHS = {
    "floor": ("direct", ("floor",), 16e6, False),
    "paper": ("direct", ("paper",), 16e6, False),
    "slip": ("direct", ("slip",), 6e6, True),
    "floor-it": ("iterative", ("floor-it",), 16e6, False),
    "paper-it": ("iterative", ("paper-gs-it", "paper-it"), 16e6, False),
    "slip-it": ("iterative", ("slip-gs-it", "slip-it"), 6e6, True),
}


def model(data: dict[str, Any], reference: dict[str, Any]) -> dict[str, Any]:
    """The model of every path in PATHS, from ``data``, or from ``reference`` for a run that
    ``data`` does not hold on 1 and 2 ranks."""
    sources = [_by(data["results"]), _by(reference["results"])]
    out: dict[str, Any] = {
        "assumptions": {
            "alpha_s": ALPHA,
            "byte_time_s": BYTE_TIME,
            "neighbours": NEIGHBOURS,
            "reductions_per_iteration": REDUCTIONS,
            "coarse_fraction": COARSE_FRACTION,
            "newton_growth": NEWTON_GROWTH,
        },
        "paths": {},
    }
    for kind, candidates, strong_n, steps_grow in PATHS.values():
        found = [
            (run, by, pair)
            for by in sources
            for run in candidates
            if (pair := _largest_pair(by, run)) is not None
        ]
        if not found:
            continue
        run, by, (serial, parallel) = found[0]
        if kind == "direct":
            t, info = direct_model(serial, parallel, growth(by, "floor"))
        else:
            t, info = iterative_model(serial, parallel)
        info["run"] = run
        info["source"] = "data" if by is sources[0] else "reference"
        n0 = serial["dofs"]
        growth_n = NEWTON_GROWTH if steps_grow and "-gs" not in run else 0.0
        strong = {p: t(strong_n, p, newton_scale=(strong_n / n0) ** growth_n) for p in RANKS}
        weak = {
            p: t(WEAK_PER_RANK * p, p, newton_scale=(WEAK_PER_RANK * p / n0) ** growth_n)
            for p in RANKS
        }
        out["paths"][run] = {
            "kind": kind,
            "calibration": info,
            "measured_s": {1: serial["solve_s"], 2: parallel["solve_s"]},
            "model_at_measured_s": {1: t(n0, 1), 2: t(n0, 2)},
            "strong_dofs": strong_n,
            "strong_s": strong,
            "weak_dofs_per_rank": WEAK_PER_RANK,
            "weak_s": weak,
        }
    return out


def plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    colours = {
        "floor": "k",
        "paper": "0.5",
        "slip": "r",
        "floor-it": "b",
        "paper-gs-it": "c",
        "slip-gs-it": "m",
        "slip-it": "m",
    }
    for run, m in result["paths"].items():
        c = colours.get(run, "g")
        ps = sorted(m["strong_s"], key=int)
        n = m["strong_dofs"]
        ax1.loglog(
            ps,
            [m["strong_s"][p] for p in ps],
            "-",
            color=c,
            label=f"{run} ({m['kind']}), N = {n / 1e6:.0f}M (model)",
        )
        ax2.loglog(
            ps,
            [m["weak_s"][p] for p in ps],
            "-",
            color=c,
            label=f"{run} ({m['kind']}), {m['weak_dofs_per_rank'] / 1e3:.0f}k/rank (model)",
        )
        meas = m["measured_s"]
        ax1.loglog(list(meas), list(meas.values()), "o", color=c)
    ax1.set_xlabel("ranks P")
    ax1.set_ylabel("solve time [s] (extrapolated)")
    ax1.set_title(
        "strong: 16M (floor, paper), 6M (stick/slip); dots: measured, calibration mesh", fontsize=9
    )
    ax2.set_xlabel("ranks P")
    ax2.set_ylabel("solve time [s]")
    ax2.set_title("weak scaling, 250k unknowns per rank (model)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "warpweft: a scaling model calibrated on 1 and 2 ranks (an extrapolation)", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(result: dict[str, Any]) -> str:
    """The model's predictions as Markdown tables (for benchmarks/records/)."""
    ps = [p for p in RANKS if p >= 8 or p <= 2]
    head = "| path | kind | calibrated on | " + " | ".join(f"P = {p}" for p in ps) + " |"
    rule = "|" + "---|" * (3 + len(ps))
    lines = []
    for title, key, n_key in (
        ("strong scaling, solve seconds at N unknowns", "strong_s", "strong_dofs"),
        ("weak scaling, solve seconds at 250k unknowns per rank", "weak_s", "weak_dofs_per_rank"),
    ):
        lines += [f"*{title}*", "", head, rule]
        for run, m in result["paths"].items():
            cal = m["calibration"]
            vals = " | ".join(f"{m[key][p]:.3g}" for p in ps)
            lines.append(
                f"| {run} (N = {m[n_key] / 1e6:.2f}M{' per rank' if key == 'weak_s' else ''}) "
                f"| {m['kind']} | {cal['dofs']:,} unknowns | {vals} |"
            )
        lines.append("")
    return "\n".join(lines)


def per_rank_table(data: dict[str, Any]) -> str:
    """Work and communication per rank of the 2-rank runs, against the serial ones."""
    by = _by(data["results"])
    events = ("SNESFunctionEval", "SNESJacobianEval", "PCSetUp", "KSPSolve")
    lines = [
        "| run | ranks | event | count | time s (per rank) | Mflop (per rank) | messages | kB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (run, nx, ny, k), r in sorted(by.items()):
        if k != 2 or not run.startswith(("slip", "floor", "paper")):
            continue
        serial = by.get((run, nx, ny, 1))
        for rec in (serial, r):
            if rec is None:
                continue
            for e in events:
                ranks = rec["per_rank"]
                lines.append(
                    f"| {run} {nx}×{ny} | {rec['ranks']} | {e} | {ranks[0][e]['count']} | "
                    + " / ".join(f"{x[e]['time']:.2f}" for x in ranks)
                    + " | "
                    + " / ".join(f"{x[e]['flops'] / 1e6:.0f}" for x in ranks)
                    + " | "
                    + " / ".join(f"{x[e]['numMessages']:.0f}" for x in ranks)
                    + " | "
                    + " / ".join(f"{x[e]['messageLength'] / 1e3:.0f}" for x in ranks)
                    + " |"
                )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default=str(HERE / "results.json"))
    ap.add_argument(
        "--reference",
        default=str(HERE / "results_direct_idle.json"),
        help="a run for the paths that RESULTS lacks on 1 and 2 ranks",
    )
    ap.add_argument("--png", default=str(HERE / "scaling_model.png"))
    ap.add_argument("--json", action="store_true", help="print the model as JSON")
    args = ap.parse_args(argv)
    data = json.loads(Path(args.results).read_text())
    result = model(data, json.loads(Path(args.reference).read_text()))
    plot(result, Path(args.png))
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(per_rank_table(data) + "\n\n" + markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
