"""Markdown tables of benchmarks/results.json (for benchmarks/records/performance.md).

python3 benchmarks/table.py [benchmarks/results.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def tables(data: dict) -> str:
    ok = [r for r in data["results"] if "error" not in r and r.get("converged")]
    lines = [
        "| run | mesh | unknowns | ranks | solve s | assembly s | factorisation s | "
        "linear solves s | numeric factorisations | Newton | Krylov | peak MB/rank | "
        "Rx N | max slip mm | slip area |",
        "|" + "---|" * 15,
    ]
    for r in sorted(ok, key=lambda r: (r["dofs"], r["ranks"], r["run"])):
        s = r["summary"]
        lines.append(
            f"| {r['run']} | {r['nx']}×{r['ny']} | {r['dofs']:,} | {r['ranks']} | "
            f"{r['solve_s']:.2f} | {r['assembly_s']:.2f} | {r['factorisation_s']:.2f} | "
            f"{r['linear_solve_s']:.2f} | {r['factorisations']['numeric']} | "
            f"{'+'.join(map(str, r['newton_iterations']))} | "
            f"{'+'.join(map(str, r['krylov_iterations']))} | "
            f"{'/'.join(f'{m:.0f}' for m in r['peak_memory_mb'])} | "
            f"{s['reaction_right']['x']:.6g} | {s['max_slip']:.6e} | "
            f"{100 * s['slip_area_fraction']:.3f} % |"
        )
    bad = [r for r in data["results"] if "error" in r or not r.get("converged", True)]
    for r in bad:
        lines.append(
            f"| {r['run']} | {r['nx']}×{r['ny']} | | {r['ranks']} | "
            f"{r.get('error', 'not converged')} |"
        )
    for r in data.get("skipped", []):
        lines.append(f"| {r['run']} | {r['nx']}×{r['ny']} | | {r['ranks']} | skipped |")
    t = data.get("targets", {})
    lines += ["", "| ratio | " + " | ".join(["value per mesh"]) + " |", "|---|---|"]
    for key in ("slip_over_floor", "paper_over_floor", "substitution_over_newton"):
        vals = ", ".join(f"{m}: {v:.2f}" for m, v in t.get(key, {}).items())
        lines.append(f"| {key} | {vals} |")
    for run, vals in t.get("serial_over_2_ranks", {}).items():
        lines.append(
            f"| serial/2 ranks, {run} | "
            + ", ".join(f"{m}: {v:.2f}" for m, v in vals.items())
            + " |"
        )
    for run, v in t.get("growth_exponent", {}).items():
        lines.append(f"| growth exponent, {run} | {v:.2f} |")
    if "size" in t:
        lines.append(
            f"| size: {t['size']['dofs']:,} unknowns | "
            f"{t['size']['peak_memory_gb']:.2f} GB peak, {t['size']['solve_s']:.1f} s |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    path = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).with_name("results.json"))
    print(tables(json.loads(path.read_text())))
