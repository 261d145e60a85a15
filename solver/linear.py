"""The linear solver inside Newton: a direct factorisation, or CG + algebraic multigrid.

``solver.linear`` chooses (see benchmarks/records/ for the measurements):

- ``"direct"``: MUMPS Cholesky/LU, as the inner solvers set it;
- ``"iterative"``: CG preconditioned by smoothed-aggregation GAMG with the rigid motions of
  both layers as the near-nullspace and Chebyshev/point-block-Jacobi smoothing,
  Eisenstat–Walker forcing (an inexact Newton step) and the multigrid interpolation kept
  across Newton and outer steps;
- ``"auto"`` (the default): iterative from :data:`AUTO_CROSSOVER` unknowns on, direct below
  (in a nested iteration that slides, iterative from :data:`NESTED_CROSSOVER`); and direct at
  any size (within memory) where nested iteration's coarsest solve finds that
  the layers stick everywhere (:func:`solver.sequencing.plan`): a Jacobian that hardly changes
  between Newton steps is one factorisation, where CG + GAMG needs many iterations on the
  stiff stick term (benchmarks/defaults.json).

With ``solver.pc_variables = "wd"`` the iterative path's preconditioner works in the variables
(w, d) = ((u¹ + u²)/2, u¹ − u²) of each node (:class:`WDSplit`); the default is "u".

Both work on the *blocked* layout, one vector field (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ) of block size 4, where
the friction term, which couples the layers node by node, is point-block diagonal: the model
uses it wherever it derives from an energy of the two displacements alone (regularised
friction, outer pressure loop).  Exact friction and the coupled pressure keep the mixed space
(u¹, u², λ or p) and the direct solver.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from dolfinx import fem, la
from mpi4py import MPI
from petsc4py import PETSc

# unknowns from which "auto" takes the iterative path (measured: benchmarks/records/; the
# stick/slip case at 136 x 76 (42k) is as fast either way, at 272 x 152 (167k) iterative is
# 1.3x faster, benchmarks/growth7.json)
AUTO_CROSSOVER = 100_000
# ... and from which it takes it on each mesh of a nested iteration whose coarsest solve slides
# (solver/sequencing.py): started near the answer, the stick/slip Newton steps are cheap with
# the multigrid setup kept, where each costs a factorisation on the direct path (paper-slip at
# 136 x 76, 42k unknowns: nested iterative 4.6 s, cold direct 5.5 s; benchmarks/defaults.json)
NESTED_CROSSOVER = 20_000

# primal-dual Newton keeps the multigrid setup of an earlier Jacobian while CG needs at most
# this many iterations with it (-1: a new setup, on the kept interpolation, at every Jacobian;
# measured: benchmarks/records/)
REFRESH_ITS = 30
# ... whatever Newton's rate: with multigrid CG's iteration count alone says whether the kept
# setup still preconditions the new Jacobian (a factorisation is judged by |F|'s fall as well)
REFRESH_DROP = math.inf

# CG + GAMG for the symmetric positive definite Jacobians of the blocked layout
ITERATIVE_PETSC: dict[str, Any] = {
    "ksp_type": "cg",
    "ksp_rtol": 1e-8,  # the first step's; Eisenstat–Walker sets the later ones
    "ksp_max_it": 400,
    "ksp_norm_type": "unpreconditioned",
    "pc_type": "gamg",
    "pc_gamg_type": "agg",
    "pc_gamg_agg_nsmooths": 1,
    "pc_gamg_threshold": 0.01,
    "pc_gamg_reuse_interpolation": True,
    "mg_levels_ksp_type": "chebyshev",
    "mg_levels_pc_type": "pbjacobi",
    "mg_levels_ksp_max_it": 2,
    # Chebyshev estimates each level's largest eigenvalue with a few Krylov steps; CG (the
    # operators are symmetric positive definite) keeps 3 work vectors where the default GMRES
    # keeps one per step, about 14 vectors of the finest level (benchmarks/memory.md)
    "mg_levels_esteig_ksp_type": "cg",
    "snes_ksp_ew": True,
    "snes_ksp_ew_rtol0": 0.1,
    "snes_ksp_ew_rtolmax": 0.1,
}


def resolve(choice: str, dofs: int) -> str:
    """The linear solver, direct or iterative, of ``solver.linear = choice`` on ``dofs``."""
    if choice == "auto":
        return "iterative" if dofs >= AUTO_CROSSOVER else "direct"
    return choice


def rigid_motions(V: fem.FunctionSpace) -> PETSc.NullSpace:
    """The 6 rigid motions of the blocked layout, orthonormalised: per layer α the translations
    along x and y and the rotation (−y, x), on the components (2α, 2α+1) only."""
    x = V.tabulate_dof_coordinates()
    n = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    basis = [fem.Function(V) for _ in range(6)]
    for layer in range(2):
        c = 2 * layer
        tx, ty, rot = (basis[3 * layer + i].x.array.reshape(-1, 4) for i in range(3))
        tx[:n, c] = 1.0
        ty[:n, c + 1] = 1.0
        rot[:n, c] = -x[:n, 1]
        rot[:n, c + 1] = x[:n, 0]
    la.orthonormalize([b.x for b in basis])
    return PETSc.NullSpace().create(vectors=[b.x.petsc_vec for b in basis], comm=V.mesh.comm)


def change_of_variables(A: PETSc.Mat) -> PETSc.Mat:
    """T with u = T (w, d) on the blocked layout of ``A``: per node (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ) =
    (wₓ + dₓ/2, wᵧ + dᵧ/2, wₓ − dₓ/2, wᵧ − dᵧ/2), block diagonal with block size 4."""
    lo, hi = A.getOwnershipRange()
    rows = np.arange(lo, hi, dtype=PETSc.IntType)
    w = rows - 2 * ((rows % 4) // 2)  # the w dof of each row's node and direction
    cols = np.stack([w, w + 2], axis=1).ravel()  # (w, d) of that direction
    layer2 = (rows % 4) >= 2
    vals = np.stack([np.ones(rows.size), np.where(layer2, -0.5, 0.5)], axis=1).ravel()
    indptr = np.arange(0, 2 * rows.size + 1, 2, dtype=PETSc.IntType)
    T = PETSc.Mat().createAIJ(A.getSizes(), bsize=4, csr=(indptr, cols, vals), comm=A.comm)
    T.assemble()
    return T


class WDSplit:
    """A preconditioner of J in the variables (w, d) of each node: M⁻¹ = T B⁻¹ Tᵀ, where B is
    the ``inner`` PC (GAMG, as configured from the options) built on J_wd = Tᵀ J T.

    With u¹ = w + d/2 and u² = w − d/2 the energy's Hessian has the blocks K¹ + K² (w, w),
    (K¹ − K²)/2 (w, d) and (K¹ + K²)/4 + the friction stiffness (d, d): the stiff stick term acts
    on d alone instead of coupling u¹ and u² at every node.  Where both layers are fixed on the
    same dofs, T maps J's Dirichlet rows onto Dirichlet rows of J_wd (elsewhere M⁻¹ is still
    symmetric positive definite).  The rigid motions of the layers span the laminate's motions
    on w and the relative ones on d, so the near-nullspace of J serves J_wd as it is.  The inner
    PC is set up whenever J's values change, as a PC would be.
    """

    def __init__(self, inner: PETSc.PC) -> None:
        self.inner = inner
        self.T: PETSc.Mat | None = None
        self.J_wd: PETSc.Mat | None = None

    def setUp(self, pc: PETSc.PC) -> None:
        _, P = pc.getOperators()
        if self.T is None:
            self.T = change_of_variables(P)
            self.J_wd = P.ptap(self.T)
            self.work = (self.J_wd.createVecLeft(), self.J_wd.createVecRight())
        else:
            P.ptap(self.T, result=self.J_wd)
        nullspace = P.getNearNullSpace()
        if nullspace.handle:
            self.J_wd.setNearNullSpace(nullspace)
        self.inner.setOperators(self.J_wd, self.J_wd)
        self.inner.setUp()

    def apply(self, pc: PETSc.PC, x: PETSc.Vec, y: PETSc.Vec) -> None:
        r, z = self.work
        self.T.multTranspose(x, r)
        self.inner.apply(r, z)
        self.T.mult(z, y)

    def destroy(self, pc: PETSc.PC) -> None:
        for obj in (self.inner, self.T, self.J_wd, *getattr(self, "work", ())):
            if obj is not None:
                obj.destroy()


def precondition_in_wd(ksp: PETSc.KSP) -> None:
    """Wrap the KSP's PC, configured from the options, in :class:`WDSplit` (a python PC)."""
    inner = ksp.getPC()
    inner.incRef()  # the KSP lets go of it
    shell = PETSc.PC().createPython(WDSplit(inner), comm=ksp.comm)
    ksp.setPC(shell)
    shell.destroy()


def inner_pc(pc: PETSc.PC) -> PETSc.PC:
    """The PC that does the work: WDSplit's inner one, else ``pc`` itself."""
    if pc.getType() == PETSc.PC.Type.PYTHON and isinstance(pc.getPythonContext(), WDSplit):
        return pc.getPythonContext().inner
    return pc


def describe(snes: PETSc.SNES, *, kind: str, layout: str, iterations: int) -> dict[str, Any]:
    """What ran: the kind, the layout, KSP and PC types, the factor package, the Krylov
    iterations of the whole solve (summary.json's ``linear_solver``)."""
    ksp = snes.getKSP()
    outer = ksp.getPC()
    pc = inner_pc(outer)
    out: dict[str, Any] = {
        "kind": kind,
        "layout": layout,
        # the unknowns the preconditioner works in: (w, d) through WDSplit, else those of J
        "pc_variables": "w, d" if pc.handle != outer.handle else "u",
        "ksp": ksp.getType(),
        "pc": pc.getType(),
        "iterations": int(iterations),
        "eisenstat_walker": bool(snes.getUseEW()),
    }
    if pc.getType() in ("lu", "cholesky"):
        out["factor_package"] = pc.getFactorSolverType()
    if pc.getType() == "gamg":
        out["multigrid_levels"] = pc.getMGLevels()
    return out


def peak_memory_mb(comm: MPI.Comm) -> float:
    """The largest resident set of any rank so far, in MB (ru_maxrss is in KiB on Linux)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return round(comm.allreduce(own, op=MPI.MAX), 1)
