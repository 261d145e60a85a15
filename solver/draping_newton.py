"""A draping step by pseudo-transient continuation (Ψtc), with the pressure updated inside it.

At the early strokes the blank between the punch and the die is slack: the holder's friction
(tens of N) is all that tensions it, so the out-of-plane stiffness of the free annulus is of
the order of 10⁻⁴ of the Jacobian's largest entries per unit mass (measured on 16 × 16 at
2 mm: the lowest eigenvalues of the symmetric part, 0.8–2 × 10⁻⁴, all out-of-plane modes of
the annulus).  Newton with a line search on |F| stalls there, and the proximal outer loop that
replaced it took 500 Newton iterations for the first step.

Ψtc (Kelley and Keyes, SIAM J. Numer. Anal. 35 (1998) 508–523; Coffey, Kelley and Keyes, SIAM
J. Sci. Comput. 25 (2003) 636–650) takes instead one linear solve per iteration,

    (J(u_k) + σ_k M) δu = −F(u_k),   u_{k+1} = u_k + δu,

with M the mass matrix of the two layers and the pseudo-time step 1/σ_k grown by switched
evolution relaxation, σ_{k+1} = σ_k min(|F(u_{k+1})| / |F(u_k)|, :data:`SHRINK`): a damped step
where the residual is large, Newton's own as it vanishes (quadratic convergence at the end).
A step along which |F| does not fall is halved up to :data:`BACKTRACK` times (the stick/slip
switches of the two frictions make |F| kinked).  F is the residual of
the stated problem (no proximal term), so the converged state is its equilibrium whatever the
path: the viscosity c only sets σ₀.  A step that makes |F| grow by more than :data:`GROWTH`
times the least |F| of the step so far, or is not finite, is rejected and retried with σ ten
times larger.

The contact pressure p(u) of eqs. (10–11) is updated after every iteration (a Picard update
inside the continuation, in place of the outer loop of §5.2), and the step ends when
|F| ≤ atol (the driver's tolerance) and |Δp|/|p| < ``solver.outer_tol``.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

TRACE = bool(os.environ.get("WARPWEFT_PTC_TRACE"))  # one line per iteration, for studies
# after an accepted step σ ← σ min(|F_new|/|F|, SHRINK): SER (Kelley and Keyes), but at least a
# factor SHRINK (plain SER, SHRINK = 1, stalls at the slack first step: 117 iterations at 2 %
# of |F| each on 16 × 16, benchmarks/draping_newton.json)
SHRINK = 0.25
# a step is rejected (σ ← 10σ) where |F| would exceed GROWTH times the least |F| of the load
# step so far: |F| may rise on the way (the contact set changes), but it cannot creep up, as it
# did with the growth measured from the last iterate (|F| to 1e8 in 200 iterations, at 22–29 mm
# on 16 × 16); a monotone |F| (GROWTH = 1) cut the early steps 21 times
GROWTH = 10.0
# halvings of a step whose |F| does not fall, before it is judged (0: full steps).  Without
# them the steps from 22 mm on (16 × 16) wandered at |F| ~ 10³ and were cut 9 times (685
# solves in all); with 3, the 30 mm stroke takes 106 solves and no cut
BACKTRACK = 3
SIGMA_MAX = 1e8  # relative to σ₀: beyond, the step fails
SIGMA_OFF = 1e-8  # relative to σ₀: below, σ = 0 (Newton's step)


class StepFailed(RuntimeError):
    """A step that Ψtc could not converge (the driver cuts it)."""


class PseudoTransient:
    """Ψtc on the draping model's residual and Jacobian (with the proximal weight at 0)."""

    def __init__(
        self,
        model,
        *,
        sigma0: float,
        max_it: int = 200,
        shrink: float = SHRINK,
        growth: float = GROWTH,
        backtrack: int = BACKTRACK,
    ) -> None:
        self.model = m = model
        self.backtrack = backtrack
        self.sigma0 = sigma0
        self.shrink, self.growth = shrink, growth
        self.max_it = max_it
        self.comm = m.mesh.comm
        v, du = ufl.TestFunction(m.V), ufl.TrialFunction(m.V)
        v1, v2 = ufl.split(v)[:2]
        d1, d2 = ufl.split(du)[:2]
        self._mass = fem.form((ufl.dot(d1, v1) + ufl.dot(d2, v2)) * m.dx)
        self.M = fem_petsc.assemble_matrix(self._mass)
        self.M.assemble()
        self.A = fem_petsc.create_matrix(m.jacobian)
        self.b = fem_petsc.create_vector(m.residual)
        self.du = self.b.duplicate()
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOperators(self.A)
        self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        self.p_new = fem.Function(m.P)
        self._change = fem.form((self.p_new - m.p) ** 2 * ufl.dx(domain=m.mesh))
        self._size = fem.form(self.p_new**2 * ufl.dx(domain=m.mesh))
        self.linear_solves = 0
        self.rejected = 0
        self.linear_time = 0.0  # assembling and solving the linear systems

    def residual(self) -> float:
        """F(u) into b; returns |F|."""
        b = self.b
        with b.localForm() as local:
            local.set(0.0)
        fem_petsc.assemble_vector(b, self.model.residual)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b.norm()

    def linear_step(self, sigma: float) -> None:
        """δu = −(J + σ M)⁻¹ F at the current u (b holds F)."""
        t0 = time.perf_counter()
        A = self.A
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, self.model.jacobian)
        A.assemble()
        if sigma > 0:
            A.axpy(sigma, self.M, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        self.ksp.setOperators(A)
        self.ksp.solve(self.b, self.du)
        self.du.scale(-1.0)
        self.linear_solves += 1
        self.linear_time += time.perf_counter() - t0

    def pressure_update(self) -> float:
        """p ← p(u); returns |Δp|/|p|."""
        m = self.model
        m.update_pressure(self.p_new)
        num = self.comm.allreduce(fem.assemble_scalar(self._change), op=MPI.SUM)
        den = self.comm.allreduce(fem.assemble_scalar(self._size), op=MPI.SUM)
        m.p.x.array[:] = self.p_new.x.array
        return math.sqrt(num / den) if den > 0 else 0.0

    def solve(self, *, atol: float, outer_tol: float) -> dict:
        """Ψtc from the current u to |F| ≤ atol with the pressure converged; returns the
        iterations (accepted linear solves), the rejected ones, and the final |F|."""
        m = self.model
        u = m.u.x.petsc_vec
        sigma = self.sigma0
        change = self.pressure_update()
        fnorm = self.residual()
        its = rejected = 0
        best = fnorm  # the least |F| of the step so far: the growth is measured from it
        start = u.copy()
        try:
            while not (fnorm <= atol and change < outer_tol):
                if its >= self.max_it:
                    raise StepFailed(
                        f"pseudo-transient continuation did not converge in {its} iterations "
                        f"(|F| = {fnorm:.3e}, atol {atol:.3e}, |dp|/|p| = {change:.2e})"
                    )
                self.linear_step(sigma)
                u.copy(start)
                p_start = m.p.x.array.copy()
                u.axpy(1.0, self.du)
                m.u.x.scatter_forward()
                new = self.residual()
                length = 1.0
                for _ in range(self.backtrack):  # halve the step while |F| does not fall
                    if np.isfinite(new) and new < fnorm:
                        break
                    length *= 0.5
                    u.axpy(-length, self.du)
                    m.u.x.scatter_forward()
                    new = self.residual()
                if not np.isfinite(new) or new > self.growth * best:
                    start.copy(u)
                    m.u.x.scatter_forward()
                    m.p.x.array[:] = p_start
                    self.rejected += 1
                    rejected += 1
                    sigma = max(10.0 * sigma, self.sigma0)
                    if sigma > SIGMA_MAX * self.sigma0:
                        raise StepFailed(
                            f"pseudo-transient continuation: the pseudo-time step fell below "
                            f"{1 / sigma:.2e} (|F| = {fnorm:.3e}, atol {atol:.3e})"
                        )
                    self.residual()
                    continue
                its += 1
                if TRACE:
                    print(
                        f"    ptc {its:3d}: |F| {fnorm:.3e} -> {new:.3e} (step {length:g}), "
                        f"sigma {sigma:.3e}, dp {change:.1e}",
                        flush=True,
                    )
                # switched evolution relaxation: the pseudo-time step grows as |F| falls
                sigma = sigma * min(new / fnorm, self.shrink) if fnorm > 0 else 0.0
                if sigma < SIGMA_OFF * self.sigma0:
                    sigma = 0.0
                change = self.pressure_update()
                fnorm = self.residual()
                best = min(best, fnorm)
        finally:
            start.destroy()
        return {"iterations": its, "rejected": rejected, "residual": fnorm}

    def destroy(self) -> None:
        for obj in (self.ksp, self.A, self.M, self.b, self.du):
            obj.destroy()
