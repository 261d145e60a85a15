"""The solvers: PETSc SNES Newton for the reduced problem, and the outer pressure loop of §5.2."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from .friction import QUADRATURE, dual_friction_tangent, lagged_friction_operator, safe_norm
from .model import TwoLayerModel

# Newton with the bt line search on the residual-norm merit, and a direct solve by MUMPS.
DEFAULT_PETSC: dict[str, Any] = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "bt",
    "snes_max_it": 50,
    "snes_rtol": 1e-50,  # the tolerance is absolute, scaled by the load (see NewtonSolver)
    "snes_stol": 1e-12,
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
}

_REASONS = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
_KSP_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
_PC_FAILURES = {v: k for k, v in vars(PETSc.PC.FailedReason).items() if isinstance(v, int)}
# Newton stopped by its line search with |F| under NewtonSolver.roundoff_floor
CONVERGED_ROUNDOFF = 100
_REASONS[CONVERGED_ROUNDOFF] = "CONVERGED_ROUNDOFF"
_prefixes = itertools.count()
# new factorisations with a doubled MUMPS workspace margin, after it ran out (see NewtonSolver)
WORKSPACE_RETRIES = 3


class ConvergenceError(RuntimeError):
    """A solve that did not converge: the message names the reason, residual and outer step."""

    def __init__(self, message: str, history: list[dict[str, Any]]) -> None:
        super().__init__(message)
        self.history = history


def failure(newton: NewtonSolver, its: int, reason: int, fnorm: float) -> str:
    """How a Newton solve that did not converge ended, in words that are true: after a NaN or
    an infinity PETSc reports the last finite |F|, which is then said to be the last finite;
    a linear solve that failed first (a factorisation, say) is named as the cause."""
    name = reason_name(reason)
    linear = newton.linear_failure()
    if linear is not None:
        return (
            f"{name} after {its} iterations, because the linear solve failed: {linear} "
            f"(the last finite |F| was {fnorm:.3e}, atol {newton.atol:.3e})"
        )
    if reason == PETSc.SNES.ConvergedReason.DIVERGED_FNORM_NAN:
        return (
            f"{name} after {its} iterations: |F| became NaN or infinite (the last finite |F| "
            f"was {fnorm:.3e}, atol {newton.atol:.3e})"
        )
    return f"{name} after {its} iterations, |F| = {fnorm:.3e} (atol {newton.atol:.3e})"


def reason_name(reason: int) -> str:
    return _REASONS.get(reason, str(reason))


class NewtonSolver:
    """SNES Newton on F(u) = 0 with Jacobian J and Dirichlet conditions ``bcs``.

    PETSc options come from :data:`DEFAULT_PETSC`, then the user's (configuration and command
    line), all under a private prefix so that several solvers can live in one process.
    """

    def __init__(
        self,
        residual: fem.Form,
        jacobian: fem.Form,
        u: fem.Function,
        bcs: list[fem.DirichletBC],
        *,
        options: dict[str, Any] | None = None,
        atol_factor: float = 1e-9,
        objective: fem.Form | None = None,
    ) -> None:
        """``objective``, the energy whose gradient is ``residual`` if there is one, makes the
        line search descend the energy rather than |F| (robust across the kink of ρ_ε)."""
        self.L, self.a, self.u, self.bcs = residual, jacobian, u, bcs
        self.objective = objective
        self.comm = u.function_space.mesh.comm
        self.atol_factor = atol_factor
        self.b = fem_petsc.create_vector(residual)
        self.A = fem_petsc.create_matrix(jacobian)
        self.x = self.b.copy()  # SNES iterates in its own vector, never in u's

        self.prefix = f"warpweft{next(_prefixes)}_"
        db = PETSc.Options()
        self.options = {**DEFAULT_PETSC, **(options or {})}
        for key, value in self.options.items():
            db[f"{self.prefix}{key}"] = _petsc_value(value)
        self.snes = PETSc.SNES().create(self.comm)
        self.snes.setOptionsPrefix(self.prefix)
        self.snes.setFunction(self._F, self.b)
        self.snes.setJacobian(self._J, self.A)
        if objective is not None:
            self.snes.setObjective(self._objective)
        self.snes.setFromOptions()
        self.snes.getKSP().setFromOptions()
        self.atol: float | None = None
        self.assemble_time = 0.0
        self.linear_iterations = 0  # Krylov iterations of all solves
        self.workspace_retries = 0  # solves repeated after MUMPS ran out of workspace

    # PETSc callbacks -------------------------------------------------------------------------

    def _copy_in(self, x: PETSc.Vec) -> None:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(self.u.x.petsc_vec)
        self.u.x.scatter_forward()

    def _F(self, snes: PETSc.SNES, x: PETSc.Vec, b: PETSc.Vec) -> None:
        self._assemble_residual(self.L, x, b)

    def _assemble_residual(self, form: fem.Form, x: PETSc.Vec, b: PETSc.Vec) -> None:
        """``form`` at u = x into b, with the Dirichlet rows b = x − g."""
        t0 = time.perf_counter()
        self._copy_in(x)
        with b.localForm() as b_local:
            b_local.set(0.0)
        fem_petsc.assemble_vector(b, form)
        fem_petsc.apply_lifting(b, [self.a], bcs=[self.bcs], x0=[x], alpha=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(b, self.bcs, x, -1.0)
        self.assemble_time += time.perf_counter() - t0

    def _objective(self, snes: PETSc.SNES, x: PETSc.Vec) -> float:
        self._copy_in(x)
        return self.comm.allreduce(fem.assemble_scalar(self.objective), op=MPI.SUM)

    def _J(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        self._assemble_jacobian(A)

    def _assemble_jacobian(self, A: PETSc.Mat) -> None:
        """J at the current u (and, for the subclasses, the current auxiliary state) into A."""
        t0 = time.perf_counter()
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, self.a, bcs=self.bcs)
        A.assemble()
        self.assemble_time += time.perf_counter() - t0

    # -----------------------------------------------------------------------------------------

    def residual_norm(self) -> float:
        """|F(u)| at the current u."""
        self.u.x.petsc_vec.copy(self.x)
        self._F(self.snes, self.x, self.b)
        return self.b.norm()

    def roundoff_floor(self) -> float:
        """10 ε_mach ‖J‖∞ ‖u‖∞: a bound on the residual's round-off at the current u.

        In stick zones the friction stiffness μp/ε multiplies u¹ and u², which nearly cancel; the
        residual cannot fall below this, and a tolerance under it would fail (large μ, small ε).
        """
        self.u.x.petsc_vec.copy(self.x)
        self._assemble_jacobian(self.A)
        eps = float(np.finfo(PETSc.RealType).eps)
        return (
            10.0 * eps * self.A.norm(PETSc.NormType.INFINITY) * self.x.norm(PETSc.NormType.INFINITY)
        )

    def solve(self) -> tuple[int, int, float]:
        """Newton from the current u; returns (iterations, converged reason, final |F|)."""
        if self.atol is None:
            # Absolute tolerance scaled by the load: |F(u₀)| with u₀ the lifted boundary values.
            # A relative one would chase round-off after a warm start, where |F(u₀)| is tiny.
            self.set_atol(max(self.atol_factor * self.residual_norm(), 1e-300))
        start = self._state()
        for _ in range(WORKSPACE_RETRIES + 1):
            self.u.x.petsc_vec.copy(self.x)
            self.snes.solve(None, self.x)
            self.linear_iterations += self.snes.getLinearSolveIterations()
            self.x.copy(self.u.x.petsc_vec)
            self.u.x.scatter_forward()
            if self.snes.getConvergedReason() > 0 or not self._grow_mumps_workspace():
                break
            self._restore(start)  # and Newton again, from where it started
        reason, fnorm = self.snes.getConvergedReason(), self.snes.getFunctionNorm()
        stalled = reason == PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH
        if stalled and fnorm <= self.roundoff_floor():
            reason = CONVERGED_ROUNDOFF  # no descent left: the residual is round-off
        return self.snes.getIterationNumber(), reason, fnorm

    def linear_failure(self) -> str | None:
        """Why the last linear solve failed, or None if it did not: the KSP's reason, the
        preconditioner's, and for a MUMPS factorisation its error code INFOG(1) with INFOG(2)
        (-9 and -8: too little workspace, cured by a larger ``mat_mumps_icntl_14``)."""
        ksp = self.snes.getKSP()
        reason = ksp.getConvergedReason()
        if reason >= 0:
            return None
        words = _KSP_REASONS.get(reason, str(reason))
        pc = ksp.getPC()
        pc_reason = pc.getFailedReason()
        if pc_reason != PETSc.PC.FailedReason.NOERROR:
            words += f", {_PC_FAILURES.get(pc_reason, str(pc_reason))}"
        if pc.getType() in ("lu", "cholesky") and pc.getFactorSolverType() == "mumps":
            factor = pc.getFactorMatrix()
            infog = factor.getMumpsInfog(1), factor.getMumpsInfog(2)
            if infog[0] != 0:
                words += f", MUMPS INFOG(1) = {infog[0]}, INFOG(2) = {infog[1]}"
        return words

    def _grow_mumps_workspace(self) -> bool:
        """After a MUMPS factorisation that ran out of workspace (INFOG(1) = -8 or -9, which
        MUMPS's dynamic scheduling on several ranks can cause at random), whether its workspace
        margin ICNTL(14) has been doubled for a new factorisation.  PETSc does not factorise
        again with a factor that failed, so the preconditioner is reset (analysis included)."""
        pc = self.snes.getKSP().getPC()
        if pc.getType() not in ("lu", "cholesky") or pc.getFactorSolverType() != "mumps":
            return False
        factor = pc.getFactorMatrix()
        if factor.getMumpsInfog(1) not in (-8, -9):
            return False
        margin = 2 * max(factor.getMumpsIcntl(14), 10)
        PETSc.Options()[f"{self.prefix}mat_mumps_icntl_14"] = margin
        self.options["mat_mumps_icntl_14"] = margin  # so that destroy() clears it
        pc.reset()
        self.workspace_retries += 1
        return True

    def _state(self) -> list[Any]:
        """Copies of what a Newton solve changes: u, and the subclasses' own iterates."""
        return [self.u.x.array.copy()]

    def _restore(self, state: list[Any]) -> None:
        self.u.x.array[:] = state[0]

    def set_atol(self, atol: float) -> None:
        """Newton's absolute tolerance on |F|, for this and the later solves (the other SNES
        tolerances stay as they are)."""
        self.atol = atol
        rtol, _, stol, max_it = self.snes.getTolerances()
        self.snes.setTolerances(atol=self.atol, rtol=rtol, stol=stol, max_it=max_it)

    def set_near_nullspace(self, space: PETSc.NullSpace) -> None:
        """The near-nullspace of the preconditioning matrix, for algebraic multigrid."""
        self.A.setNearNullSpace(space)

    def destroy(self) -> None:
        db = PETSc.Options()
        for key in self.options:
            db.delValue(f"{self.prefix}{key}")
        self.snes.destroy()
        self.A.destroy()
        self.b.destroy()
        self.x.destroy()


# --- the forms of one solver each -------------------------------------------------------------


def _elastic_hessian(model: TwoLayerModel, v, du) -> ufl.Form:
    return ufl.derivative(ufl.derivative(model.elastic, model.u, v), model.u, du)


def substitution_jacobian(model: TwoLayerModel) -> fem.Form:
    """The matrix of one successive-substitution step (eq. 25) at the current u: the elastic
    operator plus μ p times the lagged friction operator."""
    v, du = ufl.TestFunction(model.V), ufl.TrialFunction(model.V)
    dv1, dv2 = model.split(v)[:2]
    dd1, dd2 = model.split(du)[:2]
    elastic = _elastic_hessian(model, v, du)
    prm = model.params
    lagged = lagged_friction_operator(dd1 - dd2, dv1 - dv2, model.slip, prm.eps)
    friction = model.friction_law.bound(model) * lagged * model.dx_friction
    return fem.form(elastic + friction)


# the cells of one piece of primal-dual Newton's λ update (PrimalDual.update)
UPDATE_CHUNK = 2**16


@dataclass
class PrimalDual:
    """The friction force λ of primal–dual Newton, its update and the Jacobian that uses it."""

    u: fem.Function
    u_prev: fem.Function  # the iterate of the previous update
    lam: fem.Function  # λ, projected onto |λ| ≤ μp
    first: fem.Expression  # P(λ) at the first iterate
    linearised: fem.Expression  # P(λ linearised at the previous iterate)
    jacobian: fem.Form

    def update(self, *, first: bool) -> None:
        """λ ← P(λ linearised at the previous iterate, evaluated at the current one)."""
        # in place: an interpolation evaluates all its cells before it writes, and λ's values
        # belong to one cell each (quadrature points)
        for cells in self._chunks():
            self.lam.interpolate(self.first if first else self.linearised, cells0=cells)
        self.u_prev.x.array[:] = self.u.x.array

    def _chunks(self) -> list[np.ndarray]:
        return cell_chunks(self.lam)


def cell_chunks(lam: fem.Function) -> list[np.ndarray]:
    """The cells of λ's mesh (owned and ghost, as a whole-mesh interpolation takes them) in
    pieces of at most UPDATE_CHUNK: an interpolation packs the expression's coefficients (u,
    u_prev, λ, p) of all its cells and evaluates them at once, temporaries several times λ's size
    that a whole-mesh update adds to the peak memory of the solve (benchmarks/memory.md); each
    cell's values are the same either way."""
    cell_map = lam.function_space.mesh.topology.index_map(2)
    cells = np.arange(cell_map.size_local + cell_map.num_ghosts, dtype=np.int32)
    return np.array_split(cells, max(1, -(-cells.size // UPDATE_CHUNK)))


def primal_dual(model: TwoLayerModel) -> PrimalDual:
    """The forms of primal–dual Newton (see :func:`friction.dual_friction_tangent`): the
    friction force λ lives at the quadrature points of the friction term."""
    prm = model.params
    qe = basix.ufl.quadrature_element(
        model.mesh.topology.cell_name(), value_shape=(2,), degree=QUADRATURE["quadrature_degree"]
    )
    L = fem.functionspace(model.mesh, qe)
    lam = fem.Function(L, name="lambda")
    u_prev = fem.Function(model.V)
    mu_p, eps = model.friction_law.bound(model), prm.eps
    slip, prev = model.slip, model.split(u_prev)[0] - model.split(u_prev)[1]
    slides = lambda x: ufl.gt(ufl.dot(x, x), eps**2)  # noqa: E731
    # λ linearised at the previous iterate; at the first iterate λ = μ p ∂ρ_ε(ū) (Newton)
    stick = mu_p * slip / eps
    first = ufl.conditional(slides(slip), mu_p * slip / safe_norm(slip, eps), stick)
    tangent = dual_friction_tangent(slip - prev, prev, lam, mu_p=mu_p, eps=eps)
    linearised = ufl.conditional(slides(prev), mu_p * prev / safe_norm(prev, eps) + tangent, stick)

    def projected(trial):  # onto |λ| ≤ μp, in the same expression (no field for the trial λ)
        size = ufl.sqrt(ufl.dot(trial, trial))
        shrunk = mu_p * trial / ufl.max_value(size, 1e-300)
        return ufl.conditional(ufl.gt(size, mu_p), shrunk, trial)

    points = L.element.interpolation_points()
    v, du = ufl.TestFunction(model.V), ufl.TrialFunction(model.V)
    dv, dd = model.split(v), model.split(du)
    v_bar, d_bar = dv[0] - dv[1], dd[0] - dd[1]
    sliding = ufl.conditional(slides(slip), 1.0, 0.0)
    friction = sliding * ufl.dot(
        dual_friction_tangent(d_bar, slip, lam, mu_p=mu_p, eps=eps), v_bar
    ) + (1.0 - sliding) * (mu_p / eps) * ufl.dot(d_bar, v_bar)
    return PrimalDual(
        u=model.u,
        u_prev=u_prev,
        lam=lam,
        first=fem.Expression(projected(first), points),
        linearised=fem.Expression(projected(linearised), points),
        jacobian=fem.form(_elastic_hessian(model, v, du) + friction * model.dx),
    )


class SubstitutionSolver(NewtonSolver):
    """The paper's successive substitution (eq. 25): each step solves the linear system with
    the friction operator frozen at the previous iterate (:func:`substitution_jacobian`).

    It is SNES with full steps and that operator in place of the Jacobian: at u^{k-1} the lagged
    residual equals F(u^{k-1}), so u^k = u^{k-1} − A(u^{k-1})⁻¹F(u^{k-1}) is eq. (25).  The sparsity
    never changes, so PETSc (MUMPS) reuses the symbolic factorisation.  It stops on the same
    absolute |F| as Newton (the same answer); the linear rate makes that many steps at small ε.
    """

    # symmetric positive definite operator: MUMPS Cholesky, as primal-dual Newton
    PETSC: dict[str, Any] = {
        "snes_linesearch_type": "basic",
        "snes_max_it": 5000,
        "snes_stol": 1e-14,  # a round-off increment; at a linear rate a larger one is no test
        "pc_type": "cholesky",
    }

    def __init__(self, model: TwoLayerModel, *, options=None, atol_factor: float = 1e-9) -> None:
        super().__init__(
            model.residual,
            substitution_jacobian(model),
            model.u,
            model.bcs,
            options={**self.PETSC, **(options or {})},
            atol_factor=atol_factor,
        )


class PrimalDualNewtonSolver(NewtonSolver):
    """Newton on the primal–dual form of the regularised friction, with full steps.

    The friction force λ (at the quadrature points) is an iterate of its own: before each
    Jacobian it is linearised from the previous iterate and projected onto |λ| ≤ μp, and the
    Jacobian (:func:`primal_dual`) uses it in :func:`friction.dual_friction_tangent`.  Primal
    Newton (λ = μp ū/|ū|) has no stiffness along the slip direction where a point has just
    started to slide, so its bt line search takes tiny steps there; the primal–dual tangent keeps
    that stiffness (the step counts of both are in benchmarks/records/).  The residual, its
    tolerance and so the answer are those of Newton.
    """

    # The Jacobian is symmetric positive definite: MUMPS Cholesky (half LU's work), and CG
    # preconditioned by the last factorisation.  It is kept at the start of a solve (the next
    # outer step) and where Newton converges fast (|F| fell by reuse_drop), while CG needs at
    # most refactor_its iterations with it; else the Jacobian is factorised afresh.  Keeping it
    # is SNES's preconditioner lag of -1 (SNES sets the PC's reuse flag after the Jacobian
    # callback, which so sets the PC up itself when it refactors): CG multiplies by the new
    # Jacobian, PCSetUp is skipped, and no copy of the matrix is stored.
    PETSC: dict[str, Any] = {
        "snes_linesearch_type": "basic",
        "snes_max_linear_solve_fail": 1000,
        "ksp_type": "cg",
        "ksp_rtol": 1e-6,
        "ksp_max_it": 15,
        "pc_type": "cholesky",
        "snes_lag_preconditioner": -2,  # built once, then kept (-1) unless _J sets it up
    }

    def __init__(
        self,
        model: TwoLayerModel,
        *,
        options=None,
        atol_factor: float = 1e-9,
        refactor_its: int = 8,
        reuse_drop: float = 0.1,
    ) -> None:
        self.pd = primal_dual(model)
        self._first = self._new_solve = True
        self._last_fnorm = 0.0
        self.refactor_its, self.reuse_drop = refactor_its, reuse_drop
        self.factorisations = 0
        super().__init__(
            model.residual,
            self.pd.jacobian,
            model.u,
            model.bcs,
            options={**self.PETSC, **(options or {})},
            atol_factor=atol_factor,
        )

    def _J(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        t0 = time.perf_counter()
        self._copy_in(x)
        self.pd.update(first=self._first)
        ksp = snes.getKSP()
        fnorm = snes.getFunctionNorm()
        refactor = (
            self._first
            or ksp.getType() == PETSc.KSP.Type.PREONLY
            or ksp.getIterationNumber() > self.refactor_its
            or ksp.getConvergedReason() < 0
            or not (self._new_solve or fnorm <= self.reuse_drop * self._last_fnorm)
        )
        self._first = self._new_solve = False
        self._last_fnorm = fnorm
        self.assemble_time += time.perf_counter() - t0
        self._assemble_jacobian(A)
        if refactor:  # set up here, on the new Jacobian; SNES's lag of -1 then keeps it
            self.factorisations += 1
            ksp.setOperators(A, P)
            pc = ksp.getPC()
            pc.setReusePreconditioner(False)
            pc.setUp()

    def solve(self) -> tuple[int, int, float]:
        self._new_solve = True
        return super().solve()

    def _state(self) -> list[Any]:
        pd = self.pd
        return [*super()._state(), pd.lam.x.array.copy(), pd.u_prev.x.array.copy(), self._first]

    def _restore(self, state: list[Any]) -> None:
        super()._restore(state)
        self.pd.lam.x.array[:], self.pd.u_prev.x.array[:], self._first = state[1:]
        self._new_solve = True


def progress_monitor(
    newton: NewtonSolver,
    model: TwoLayerModel,
    log: Callable[[str], None],
    *,
    every: float = 2.0,
) -> None:
    """Print Newton's progress inside a long solve: iteration, |F|, the norm of the step, the
    Krylov iterations and the slip area (the model's ``sliding()``, as in summary.json, if it
    has one), at most once per ``every`` seconds (rank 0 decides, so that every rank takes part
    in the norms)."""
    comm = model.mesh.comm
    sliding = getattr(model, "sliding", None)
    state: dict[str, Any] = {"last": time.perf_counter(), "start": time.perf_counter()}

    def monitor(snes: PETSc.SNES, its: int, fnorm: float) -> None:
        if its == 0:
            state["start"] = state["last"] = time.perf_counter()
            return
        now = time.perf_counter()
        if not comm.bcast(now - state["last"] >= every, root=0):
            return
        state["last"] = now
        if "slip" not in state and sliding is not None:  # compiled on first use
            dxf = model.dx_friction
            state["slip"] = fem.form(sliding() * dxf)
            state["area"] = comm.allreduce(
                fem.assemble_scalar(fem.form(fem.Constant(model.mesh, 1.0) * dxf)), op=MPI.SUM
            )
        slip = ""
        if sliding is not None:
            newton._copy_in(snes.getSolution())
            area = comm.allreduce(fem.assemble_scalar(state["slip"]), op=MPI.SUM) / state["area"]
            slip = f", slip area {100 * area:.2f} %"
        step = snes.getSolutionUpdate().norm()
        log(
            f"  newton {its:3d}: |F| = {fnorm:.3e} (atol {newton.atol:.1e}), |du| = {step:.2e}, "
            f"krylov {snes.getKSP().getIterationNumber()}{slip}, {now - state['start']:.0f} s"
        )

    newton.snes.setMonitor(monitor)


def _petsc_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return "" if value is None else str(value)


@dataclass
class RunResult:
    """What a solve did, static or stepped: one entry of ``history`` per outer step of the
    pressure loop, in order (for a stepped run, of every load step tried, a cut one's too);
    ``steps``: the accepted load steps of a stepped run (:func:`solver.simulation.solve_steps`);
    ``cuts``: how often a load step was halved."""

    converged: bool = False
    history: list[dict[str, Any]] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    cuts: int = 0

    @property
    def newton_iterations(self) -> list[int]:
        """The Newton iterations of each outer step."""
        return [h["newton_iterations"] for h in self.history]


def outer_loop(
    model: TwoLayerModel,
    newton: NewtonSolver,
    solver: Mapping[str, Any] | None = None,
    *,
    tol: float | None = None,
    max_outer: int | None = None,
    log: Callable[[str], None] = print,
    on_step: Callable[[int], None] | None = None,
) -> RunResult:
    """The fixed point on the pressure of §5.2: p^{k+1} = p(u^k), until the relative change in
    L² is below ``outer_tol``, in at most ``max_outer`` steps: the keys of ``solver`` (the
    ``[solver]`` table of the case), unless ``tol`` or ``max_outer`` is given.  Each solve is
    warm-started from the previous u; ``on_step(k)`` is called after outer step k."""
    if tol is None or max_outer is None:
        if solver is None:
            raise TypeError("outer_loop needs the [solver] table, or tol and max_outer")
        tol = solver["outer_tol"] if tol is None else tol
        max_outer = solver["max_outer"] if max_outer is None else max_outer
    comm = model.mesh.comm
    p_new = fem.Function(model.p.function_space)
    change_form = fem.form((p_new - model.p) ** 2 * ufl.dx(domain=model.mesh))
    size_form = fem.form(p_new**2 * ufl.dx(domain=model.mesh))
    result = RunResult(converged=False)
    model.lift_boundary_values()
    for k in range(1, max_outer + 1):
        t0 = time.perf_counter()
        retries = newton.workspace_retries
        its, reason, fnorm = newton.solve()
        retries = newton.workspace_retries - retries
        step = {
            "outer": k,
            "newton_iterations": its,
            "reason": reason_name(reason),
            "residual": fnorm,
            "linear_iterations": newton.snes.getLinearSolveIterations(),
            "time_s": time.perf_counter() - t0,
        }
        if retries:
            step["workspace_retries"] = retries
            log(f"outer {k:2d}: MUMPS ran out of workspace; factorised again with more")
        if reason <= 0:
            result.history.append(step)
            raise ConvergenceError(
                f"Newton did not converge at outer step {k}: {failure(newton, its, reason, fnorm)}",
                result.history,
            )
        model.update_pressure(p_new)
        num = comm.allreduce(fem.assemble_scalar(change_form), op=MPI.SUM)
        den = comm.allreduce(fem.assemble_scalar(size_form), op=MPI.SUM)
        change = (num / den) ** 0.5 if den > 0 else 0.0
        step["pressure_change"] = change
        result.history.append(step)
        model.p.x.array[:] = p_new.x.array
        log(
            f"outer {k:2d}: newton {its:2d} its ({reason_name(reason)}, |F| = {fnorm:.2e}), "
            f"|dp|/|p| = {change:.2e}"
        )
        if on_step is not None:
            on_step(k)
        # a model may ask for more outer steps once p has converged (draping: its proximal term)
        if change < tol and model.settle():
            result.converged = True
            return result
    last = result.history[-1]["pressure_change"]
    why = f"last |dp|/|p| = {last:.3e} > {tol:g}"
    if last < tol:  # p converged, the model's own test did not pass
        why = f"|dp|/|p| = {last:.3e} < {tol:g}, but {model.unsettled}"
    raise ConvergenceError(
        f"the pressure loop did not converge in {max_outer} outer steps ({why})",
        result.history,
    )


def coupled_solve(
    model: TwoLayerModel, newton: NewtonSolver, *, log: Callable[[str], None] = print
) -> RunResult:
    """p = p(u) inside the residual (contact.pressure = "coupled"): one Newton solve with the
    full, non-symmetric Jacobian, from the lifted boundary values and p = η; no outer loop.

    Φ(u, v) is not convex in u and the residual derives from no energy: Newton converges only
    locally and the line search has no energy to descend. A failure raises ConvergenceError
    (simulation.run then falls back to the outer loop and says so)."""
    if not model.coupled:
        raise ValueError("coupled_solve needs a model with contact.pressure = 'coupled'")
    model.lift_boundary_values()
    _, dofs = model.V.sub(model.V.num_sub_spaces - 1).collapse()
    model.u.x.array[dofs] = model.params.eta.value
    model.u.x.scatter_forward()
    t0 = time.perf_counter()
    its, reason, fnorm = newton.solve()
    step = {
        "outer": 1,
        "newton_iterations": its,
        "reason": reason_name(reason),
        "residual": fnorm,
        "time_s": time.perf_counter() - t0,
    }
    result = RunResult(converged=reason > 0, history=[step])
    if reason <= 0:
        raise ConvergenceError(
            f"coupled Newton did not converge: {failure(newton, its, reason, fnorm)}",
            result.history,
        )
    model.p.interpolate(model.u.sub(model.V.num_sub_spaces - 1))
    model.p.x.scatter_forward()
    log(f"coupled: newton {its:2d} its ({reason_name(reason)}, |F| = {fnorm:.2e})")
    return result
