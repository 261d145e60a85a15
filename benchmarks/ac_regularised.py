"""Newton steps of the regularised friction (eq. 21) written as an Alart–Curnier complementarity.

    python3 benchmarks/ac_regularised.py --meshes 34x19,68x38,136x76,272x152 \
        --out benchmarks/ac_regularised.json

The regularised law λ = μp ∂ρ_ε(ū) (λ the friction force) has the same solutions as

    λ = P_{B(μp)}(λ + r (ū − (ε/μp) λ))        for every r > 0

(inside the disc: (ε/μp) λ = ū, the stick law |ū| ≤ ε; on its rim: λ = μp ū/|ū| with |ū| > ε).
r = μp/ε gives back λ = P(μp ū/ε), Newton on the primal problem; a moderate r, such as the
exact friction's e E/h² (``friction.augmentation``), keeps λ as an iterate of its own, and
semismooth Newton on (u¹, u², λ) is that of exact friction (ε = 0) with a compliance ε/μp.

The experiment uses exact friction's machinery: λ a P1 field in the mixed space, the friction
law at the vertices (lumped quadrature, P1 pressure), plain Newton with MUMPS LU.  For each mesh
it runs ``paper-slip`` with that law (``ac``, for each ``--scales`` multiple of r) and with the
regularised law at the same vertex rule by plain Newton (``newton``); the two answers agree to
the tolerance of the solves.  Neither is the default path (the Gauss-point law by primal–dual
Newton), which ``benchmarks/run.py`` measures; the JSON records Newton steps per outer step,
the solve time and the summary figures.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import ufl
from mpi4py import MPI

from solver import config, friction, model, simulation


class ComplianceFriction(friction.ExactFriction):
    """The regularised law in the complementarity form above (λ in the mixed space)."""

    name = "exact"  # exact friction's model and solver paths: λ in the space, plain Newton
    scale = 1.0  # r = scale × friction.augmentation

    energy = friction.RegularisedFriction.energy
    sliding = friction.RegularisedFriction.sliding

    def residual(self, model, v_bar, tests) -> ufl.core.expr.Expr:
        prm = model.params
        r = self.scale * self.augmentation
        mu_p = prm.mu * model.p_friction
        trial = self.lam + r * (model.slip - (prm.eps / mu_p) * self.lam)
        projected = friction.disc_projection(trial, mu_p)
        return ufl.dot(self.lam, v_bar) + ufl.dot(self.lam - projected, tests[2])


def run(nx: int, ny: int, law: str, scale: float) -> dict:
    cfg = config.load("paper-slip").with_overrides(
        {"plate.nx": nx, "plate.ny": ny, "contact.friction_quadrature": "vertex"}
    )
    original = model.friction_from_config
    if law == "ac":
        ComplianceFriction.scale = scale
        model.friction_from_config = lambda cfg: ComplianceFriction(friction.VertexQuadrature())
        cfg = cfg.with_overrides({"contact.friction": "exact"})
    t0 = time.perf_counter()
    try:
        summary = simulation.run(cfg, quiet=True).summary
        error = None
    except Exception as err:  # a divergence is a result here
        summary, error = {}, str(err).splitlines()[0]
    finally:
        model.friction_from_config = original
    record = {"mesh": f"{nx}x{ny}", "law": law, "scale": scale if law == "ac" else None}
    record["wall_s"] = time.perf_counter() - t0
    if error:
        return {**record, "converged": False, "error": error}
    return {
        **record,
        "converged": True,
        "dofs": summary["dofs"],
        "newton": summary["newton_iterations"],
        "solve_s": summary["solve_s"],
        "reaction_x": summary["reaction_right"]["x"],
        "max_slip": summary["max_slip"],
        "elastic_energy": summary["elastic_energy"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", default="34x19,68x38,136x76")
    parser.add_argument("--scales", default="1", help="multiples of r, comma-separated")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/ac_regularised.json"))
    args = parser.parse_args()
    records = []
    for mesh in args.meshes.split(","):
        nx, ny = map(int, mesh.split("x"))
        runs = [("newton", 1.0)] + [("ac", float(s)) for s in args.scales.split(",")]
        for law, scale in runs:
            record = run(nx, ny, law, scale)
            records.append(record)
            if MPI.COMM_WORLD.rank == 0:
                print(json.dumps(record), flush=True)
    if MPI.COMM_WORLD.rank == 0:
        args.out.write_text(json.dumps({"records": records}, indent=1) + "\n")


if __name__ == "__main__":
    main()
