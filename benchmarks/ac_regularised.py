"""Newton steps of the regularised friction (eq. 21) written as an Alart–Curnier complementarity.

    python3 benchmarks/ac_regularised.py --meshes 34x19,68x38,136x76,272x152 --scales 1,0.1 \
        --out benchmarks/ac_regularised.json

The regularised law λ = μp ∂ρ_ε(ū) (λ the friction force) has the same solutions as

    λ = P_{B(μp)}(λ + r (ū − (ε/μp) λ))        for every r > 0

(inside the disc: (ε/μp) λ = ū, the stick law |ū| ≤ ε; on its rim: λ = μp ū/|ū| with |ū| > ε).
r = μp/ε gives back λ = P(μp ū/ε), Newton on the primal problem; a moderate r, such as the
exact friction's e E/h² (``friction.augmentation``), keeps λ as an iterate of its own, and
semismooth Newton on (u¹, u², λ) is that of exact friction (ε = 0) with a compliance ε/μp.

For each mesh it runs ``paper-slip`` (r a ``--scales`` multiple of e E/h²):

- ``newton``: the regularised law at the vertices (lumped quadrature, P1 pressure) by plain
  Newton, the reference of the two runs below at that rule;
- ``ac``: the complementarity at the vertices on exact friction's machinery: λ a P1 field in the
  mixed space, plain Newton, MUMPS LU;
- ``gauss``: the complementarity at the Gauss points of the default discretisation, λ at the
  quadrature points eliminated point by point (:func:`complementarity`), a Cholesky
  factorisation per step; it stops on Newton's own test as well, so its answer is the default's.

None of these is a solver of the package; the JSON records Newton steps per outer step, the
solve time and the summary figures.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from solver import config, friction, model, nonlinear, simulation

SCALE = 1.0  # r = SCALE × friction.augmentation, in both forms of the complementarity


@dataclass
class Complementarity:
    """The friction force λ of complementarity Newton, its update and the condensed forms."""

    u: fem.Function
    u_prev: fem.Function  # the iterate λ was last updated at
    lam: fem.Function  # λ at the quadrature points of the friction term, not projected
    primal: fem.Expression  # λ = μp ∂ρ_ε(ū), the law itself: the first λ
    condensed: fem.Expression  # λ̃(u): λ after the Newton step from (u_prev, λ) to u
    residual: fem.Form  # the u-equation with λ̃(u) in place of the friction force
    jacobian: fem.Form

    def update(self, expression: fem.Expression) -> None:
        """λ ← ``expression`` (at the current u), then u_prev ← u."""
        for cells in nonlinear.cell_chunks(self.lam):  # in place, as PrimalDual.update
            self.lam.interpolate(expression, cells0=cells)
        self.u_prev.x.array[:] = self.u.x.array


def complementarity(model) -> Complementarity:
    """The forms of complementarity Newton: the regularised law λ = μp ∂ρ_ε(ū) written as

        R(ū, λ) = λ − P(λ + r (ū − (ε/μp) λ)) = 0,        P the projection onto |λ| ≤ μp,

    which has the same solutions for every r > 0 (inside the disc (ε/μp) λ = ū, on its rim
    λ = μp ū/|ū| with |ū| > ε); r is exact friction's e E/h² (:func:`friction.augmentation`).
    Semismooth Newton on (u, λ), with λ eliminated at each quadrature point: where the trial
    z = (1 − c) λ + r ū (c = rε/μp, at the last iterate) lies in the disc, λ̃ = (μp/ε) ū;
    outside it, with n = z/|z|, a = μp/|z| and M = I − (1 − c) DP(z) (DP = a (I − n nᵀ)),

        λ̃(u) = λ − M⁻¹ R + r a/(1 − a(1 − c)) (I − n nᵀ)(ū − ū_prev).

    The u-equation with λ̃(u) in place of the friction force is affine in u, so its derivative
    is the condensed Jacobian (symmetric, positive definite)."""
    prm = model.params
    qe = basix.ufl.quadrature_element(
        model.mesh.topology.cell_name(),
        value_shape=(2,),
        degree=friction.QUADRATURE["quadrature_degree"],
    )
    L = fem.functionspace(model.mesh, qe)
    lam = fem.Function(L, name="lambda")
    u_prev = fem.Function(model.V)
    mu_p, eps = prm.mu * model.p_friction, prm.eps
    r = fem.Constant(model.mesh, PETSc.ScalarType(SCALE * friction.augmentation(model)))
    c = r * eps / ufl.max_value(mu_p, 1e-300)
    slip, prev = model.slip, model.split(u_prev)[0] - model.split(u_prev)[1]
    z = (1.0 - c) * lam + r * prev
    size = friction.safe_norm(z, 1e-300)
    n, a = z / size, mu_p / size
    residual_lam = lam - mu_p * n
    along = ufl.dot(n, residual_lam) * n
    inverse_m_r = along + (residual_lam - along) / (1.0 - a * (1.0 - c))
    step = slip - prev
    gain = r * a / (1.0 - a * (1.0 - c))
    sliding = lam - inverse_m_r + gain * (step - ufl.dot(n, step) * n)
    condensed = ufl.conditional(ufl.gt(ufl.dot(z, z), mu_p**2), sliding, (mu_p / eps) * slip)
    slides = ufl.gt(ufl.dot(slip, slip), eps**2)
    primal = ufl.conditional(
        slides, mu_p * slip / friction.safe_norm(slip, eps), (mu_p / eps) * slip
    )

    v, du = ufl.TestFunction(model.V), ufl.TrialFunction(model.V)
    dv = model.split(v)
    v_bar = dv[0] - dv[1]
    smooth = ufl.derivative(model.energy - model.friction, model.u, v)
    residual = model.complete_residual(smooth + ufl.dot(condensed, v_bar) * model.dx_friction, v)
    points = L.element.interpolation_points()
    return Complementarity(
        u=model.u,
        u_prev=u_prev,
        lam=lam,
        primal=fem.Expression(primal, points),
        condensed=fem.Expression(condensed, points),
        residual=fem.form(residual),
        jacobian=fem.form(ufl.derivative(residual, model.u, du)),
    )


class ComplementarityNewtonSolver(nonlinear.NewtonSolver):
    """Semismooth Newton on the regularised law as a complementarity (:func:`complementarity`),
    with full steps and a Cholesky factorisation per step.

    SNES iterates on u; λ is carried along: each new iterate first updates λ ← λ̃(u) from the
    previous one, then the residual and the Jacobian are the condensed ones there.  The solve
    stops when that residual is below the tolerance *and* so is the primal residual F(u) (the
    regularised law with λ = μp ∂ρ_ε(ū)), Newton's own test: the answer is Newton's."""

    PETSC: dict[str, Any] = {"snes_linesearch_type": "basic", "pc_type": "cholesky"}

    def __init__(self, model, *, options=None, atol_factor: float = 1e-9) -> None:
        self.cp = complementarity(model)
        self.primal_residual = model.residual
        self._started = False
        super().__init__(
            self.cp.residual,
            self.cp.jacobian,
            model.u,
            model.bcs,
            options={**self.PETSC, **(options or {})},
            atol_factor=atol_factor,
        )
        self.b_primal = self.b.copy()
        self.snes.setConvergenceTest(self._converged)

    def _F(self, snes: PETSc.SNES, x: PETSc.Vec, b: PETSc.Vec) -> None:
        t0 = time.perf_counter()
        self._copy_in(x)
        if not self._started:  # λ from the law at the first iterate of all
            self.cp.update(self.cp.primal)
            self._started = True
        elif not np.array_equal(self.u.x.array, self.cp.u_prev.x.array):
            self.cp.update(self.cp.condensed)  # a new iterate: λ follows the Newton step
        self.assemble_time += time.perf_counter() - t0
        self._assemble_residual(self.L, x, b)

    def _converged(self, snes: PETSc.SNES, its: int, norms: tuple[float, float, float]) -> int:
        _, _, fnorm = norms
        reasons = PETSc.SNES.ConvergedReason
        if not np.isfinite(fnorm):
            return reasons.DIVERGED_FNORM_NAN
        if fnorm <= self.atol and self._primal_norm(snes.getSolution()) <= self.atol:
            return reasons.CONVERGED_FNORM_ABS
        if its >= snes.getTolerances()[3]:
            return reasons.DIVERGED_MAX_IT
        return reasons.ITERATING

    def _primal_norm(self, x: PETSc.Vec) -> float:
        """|F(u)| of the regularised law at x, with the model's Dirichlet rows."""
        self._assemble_residual(self.primal_residual, x, self.b_primal)
        return self.b_primal.norm()

    def _state(self) -> list[Any]:
        cp = self.cp
        return [*super()._state(), cp.lam.x.array.copy(), cp.u_prev.x.array.copy(), self._started]

    def _restore(self, state: list[Any]) -> None:
        super()._restore(state)
        self.cp.lam.x.array[:], self.cp.u_prev.x.array[:], self._started = state[1:]

    def destroy(self) -> None:
        self.b_primal.destroy()
        super().destroy()


class ComplianceFriction(friction.ExactFriction):
    """The regularised law in the complementarity form above (λ in the mixed space)."""

    name = "exact"  # exact friction's model and solver paths: λ in the space, plain Newton

    energy = friction.RegularisedFriction.energy
    sliding = friction.RegularisedFriction.sliding

    def residual(self, model, v_bar, tests) -> ufl.core.expr.Expr:
        prm = model.params
        r = SCALE * self.augmentation
        mu_p = prm.mu * model.p_friction
        trial = self.lam + r * (model.slip - (prm.eps / mu_p) * self.lam)
        projected = friction.disc_projection(trial, mu_p)
        return ufl.dot(self.lam, v_bar) + ufl.dot(self.lam - projected, tests[2])


def _gauss_inner(model, cfg, *, options):
    return ComplementarityNewtonSolver(
        model, options=options, atol_factor=cfg["solver"]["atol_factor"]
    )


def run(nx: int, ny: int, law: str, scale: float) -> dict:
    global SCALE
    SCALE = scale
    cfg = config.load("paper-slip").with_overrides({"plate.nx": nx, "plate.ny": ny})
    if law != "gauss":
        cfg = cfg.with_overrides({"contact.friction_quadrature": "vertex"})
    original = model.friction_from_config, simulation.inner_solver
    if law == "ac":
        model.friction_from_config = lambda cfg: ComplianceFriction(friction.VertexQuadrature())
        cfg = cfg.with_overrides({"contact.friction": "exact"})
    elif law == "gauss":
        simulation.inner_solver = _gauss_inner
    t0 = time.perf_counter()
    try:
        summary = simulation.run(cfg, quiet=True).summary
        error = None
    except Exception as err:  # a divergence is a result here
        summary, error = {}, str(err).splitlines()[0]
    finally:
        model.friction_from_config, simulation.inner_solver = original
    record = {"mesh": f"{nx}x{ny}", "law": law, "scale": None if law == "newton" else scale}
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
    parser.add_argument("--laws", default="newton,ac,gauss", help="the runs, comma-separated")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/ac_regularised.json"))
    args = parser.parse_args()
    laws = args.laws.split(",")
    scales = [float(s) for s in args.scales.split(",")]
    records = []
    for mesh in args.meshes.split(","):
        nx, ny = map(int, mesh.split("x"))
        runs = [("newton", 1.0)] if "newton" in laws else []
        runs += [(law, s) for law in ("ac", "gauss") if law in laws for s in scales]
        for law, scale in runs:
            record = run(nx, ny, law, scale)
            records.append(record)
            if MPI.COMM_WORLD.rank == 0:
                print(json.dumps(record), flush=True)
    if MPI.COMM_WORLD.rank == 0:
        args.out.write_text(json.dumps({"records": records}, indent=1) + "\n")


if __name__ == "__main__":
    main()
