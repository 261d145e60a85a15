"""The (w, d) = ((u¹ + u²)/2, u¹ − u²) field split against today's iterative path, measured.

    python3 benchmarks/wd_split.py --meshes 68x38,136x76,272x152 --out benchmarks/wd_split.json

For each mesh it builds ``paper-slip`` (θ = 30°, η = 1.87 MPa) on the blocked layout of the
iterative path (solver/linear.py), and assembles primal–dual Newton's Jacobian J exactly as the
solver does (``nonlinear.primal_dual``, the model's forms, Dirichlet rows and columns set to
the identity) at two states:

- ``stick``: the first Newton step, u = the lifted boundary values, p = η (all points stick);
- ``converged``: the solution of ``simulation.run`` (iterative, nested iteration), with λ the
  Newton value μp ∂ρ_ε(ū) (sliding bands at the free edges).

The right-hand side is the first Newton step's residual F(u₀) in both states.  J is carried to
(w, d) by the per-node change of variables T (u¹ = w + d/2, u² = w − d/2, a block-diagonal
4 × 4 matrix): J_wd = Tᵀ J T (MatPtAP), b_wd = Tᵀ b, x = T x_wd.  Both layers are fixed on the
same nodes, so T maps the constrained dofs onto themselves and J_wd keeps decoupled Dirichlet
rows (diagonal 2 on w, 1/2 on d); the script checks this.

Solvers (CG to ‖r‖/‖b‖ < 1e-8, unpreconditioned norm, from x = 0; each in a fresh KSP):

- ``u-gamg``: today's path, GAMG as in ``linear.ITERATIVE_PETSC`` on J with the 6 rigid motions;
- ``wd-gamg``: the same GAMG on J_wd (the rigid motions' span in (w, d) is the same 6 vectors:
  the laminate's on w, the relative ones on d);
- ``wd-fs-{add,mult}-{pbjacobi,gamg}``: PCFIELDSPLIT on (w, d), additive or symmetric
  multiplicative, one V-cycle of GAMG (3 rigid motions) on w and point-block Jacobi or a
  V-cycle of GAMG (3 rigid motions) on d;
- ``wd-schur-diag``: the Schur complement split with the diagonal factorisation (scaled to stay
  positive definite), GAMG on w and GAMG on the "selfp" approximation of S;
- ``mumps``: Cholesky on J, the reference of every ``error`` (‖x − x_mumps‖ / ‖x_mumps‖).

It also measures how far J_wd is from block diagonal: the Frobenius norm ratios of its blocks,
and (up to ``--cbs-max-dofs`` unknowns) the strengthened Cauchy–Schwarz constant γ of the split,
γ² = λ_max(J_ww⁻¹ J_wd J_dd⁻¹ J_dw) by power iteration with exact block solves; the block-Jacobi
preconditioned operator then has condition number (1 + γ)/(1 − γ).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Any

METHODS = (
    "u-gamg",
    "wd-gamg",
    "wd-fs-add-pbjacobi",
    "wd-fs-mult-pbjacobi",
    "wd-fs-add-gamg",
    "wd-fs-mult-gamg",
    "wd-schur-diag",
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", default="68x38,136x76,272x152", help="NXxNY,...")
    ap.add_argument("--states", default="stick,converged", help="stick and/or converged")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--max-it", type=int, default=500, help="CG iterations before giving up")
    ap.add_argument("--cbs-max-dofs", type=int, default=200_000)
    ap.add_argument(
        "--newton",
        default="",
        help="NXxNY,...: also solve paper-slip end to end (iterative, nested iteration) with and "
        "without solver.pc_variables = 'wd'",
    )
    ap.add_argument("--out", default="benchmarks/wd_split.json")
    args = ap.parse_args(argv)
    try:
        meshes = parse_meshes(args.meshes)
        newton_meshes = parse_meshes(args.newton)
    except ValueError:
        sys.stderr.write("wd_split.py: --meshes/--newton: expected NXxNY,...\n")
        return 2
    states = args.states.split(",")
    methods = args.methods.split(",")
    bad = [s for s in states if s not in ("stick", "converged")]
    bad += [m for m in methods if m not in METHODS]
    if bad:
        sys.stderr.write(f"wd_split.py: unknown state or method {bad[0]!r}\n")
        return 2

    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    records: list[dict[str, Any]] = []
    newton: list[dict[str, Any]] = []
    for nx, ny in meshes:
        records += measure_mesh(nx, ny, states=states, methods=methods, args=args)
        if comm.rank == 0:  # written after every mesh: a long run keeps what it has
            write(args.out, records, newton, argv=sys.argv[1:], ranks=comm.size)
    for nx, ny in newton_meshes:
        for wd in (False, True):
            newton.append(solve_newton(nx, ny, wd=wd))
        if comm.rank == 0:
            write(args.out, records, newton, argv=sys.argv[1:], ranks=comm.size)
    return 0


def parse_meshes(text: str) -> list[tuple[int, int]]:
    meshes = [tuple(int(v) for v in m.split("x")) for m in text.split(",") if m]
    if any(len(m) != 2 or min(m) < 2 for m in meshes):
        raise ValueError(text)
    return meshes  # type: ignore[return-value]


def solve_newton(nx: int, ny: int, *, wd: bool) -> dict[str, Any]:
    """paper-slip through simulation.run (iterative, nested from about 34 × 19), with the
    preconditioner in (w, d) or in u: times, Newton and CG iterations, PCSetUp/KSPSolve time."""
    from mpi4py import MPI
    from petsc4py import PETSc

    from solver import config, simulation

    levels = max(0, int(math.floor(math.log2(nx / 34.0))))
    cfg = config.load("paper-slip").with_overrides(
        {
            "plate.nx": nx,
            "plate.ny": ny,
            "solver.linear": "iterative",
            "solver.grid_sequence": levels,
            "solver.pc_variables": "wd" if wd else "u",
        }
    )
    PETSc.Log.begin()
    before = {n: PETSc.Log.Event(n).getPerfInfo()["time"] for n in ("PCSetUp", "KSPSolve")}
    s = simulation.run(cfg, quiet=True).summary
    comm = MPI.COMM_WORLD
    events = {
        n: comm.allreduce(PETSc.Log.Event(n).getPerfInfo()["time"] - before[n], op=MPI.MAX)
        for n in before
    }
    out = {
        "mesh": f"{nx}x{ny}",
        "unknowns": s["dofs"],
        "ranks": comm.size,
        "wd_split": wd,
        "grid_sequence": levels,
        "setup_s": s["setup_s"],
        "solve_s": s["solve_s"],
        "assembly_s": s["assembly_s"],
        "pcsetup_s": round(events["PCSetUp"], 3),
        "kspsolve_s": round(events["KSPSolve"], 3),
        "newton_iterations": s["newton_iterations"],
        "krylov_iterations": [h.get("linear_iterations") for h in s["history"]],
        "linear_solver": s["linear_solver"],
        "reaction_x": s["reaction_right"]["x"],
        "friction_dissipation": s["friction_dissipation"],
        "slip_area_fraction": s["slip_area_fraction"],
        "peak_memory_mb": s["peak_memory_mb"],
    }
    if comm.rank == 0:
        print(json.dumps(out), flush=True)
    return out


def write(
    path: str,
    records: list[dict[str, Any]],
    newton: list[dict[str, Any]],
    *,
    argv: list[str],
    ranks: int,
) -> None:
    import dolfinx
    import petsc4py

    out = {
        "command": "python3 benchmarks/wd_split.py " + " ".join(argv),
        "ranks": ranks,
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "host": platform.node(),
        "load_average": list(__import__("os").getloadavg()),
        "dolfinx": dolfinx.__version__,
        "petsc4py": petsc4py.__version__,
        "records": records,
        "newton": newton,
    }
    Path(path).write_text(json.dumps(out, indent=1) + "\n")


# --- the matrices -----------------------------------------------------------------------------


def measure_mesh(nx: int, ny: int, *, states, methods, args) -> list[dict[str, Any]]:
    from dolfinx.fem import petsc as fem_petsc
    from mpi4py import MPI

    from solver import config, linear, nonlinear, simulation

    comm = MPI.COMM_WORLD
    levels = max(0, int(math.floor(math.log2(nx / 34.0))))  # nested from about 34 × 19
    cfg = config.load("paper-slip").with_overrides(
        {
            "plate.nx": nx,
            "plate.ny": ny,
            "solver.linear": "iterative",
            "solver.grid_sequence": levels if "converged" in states else 0,
        }
    )
    t0 = time.perf_counter()
    summary: dict[str, Any] = {}
    if "converged" in states:
        sim = simulation.run(cfg, quiet=True)
        model, summary = sim.model, sim.summary
    else:
        model = simulation.build_model(cfg)
    solve_s = time.perf_counter() - t0
    assert model.blocked and model.V.dofmap.index_map_bs == 4
    pd = nonlinear.primal_dual(model)
    u_star = model.u.x.array.copy()
    p_star = model.p.x.array.copy()

    # the first Newton step: lifted boundary values, p = η, λ = μp ū/ε (all stick)
    model.u.x.array[:] = 0.0
    model.lift_boundary_values()
    model.p.x.array[:] = cfg["contact"]["eta"]
    pd.update(first=True)
    jac = pd.jacobian
    J_stick = fem_petsc.assemble_matrix(jac, bcs=model.bcs)
    J_stick.assemble()
    b = residual(model, jac)

    matrices = {}
    if "stick" in states:
        matrices["stick"] = J_stick
    if "converged" in states:
        model.u.x.array[:] = u_star
        model.u.x.scatter_forward()
        model.p.x.array[:] = p_star
        pd.update(first=True)  # Newton's Jacobian at the solution
        J = fem_petsc.assemble_matrix(jac, bcs=model.bcs)
        J.assemble()
        matrices["converged"] = J

    dofs = model.V.dofmap.index_map.size_global * 4
    T = linear.change_of_variables(J_stick)
    consistent = dirichlet_consistent(model)
    out = []
    for state, J in matrices.items():
        rec: dict[str, Any] = {
            "mesh": f"{nx}x{ny}",
            "unknowns": dofs,
            "state": state,
            "ranks": comm.size,
            "dirichlet_pairs_consistent": consistent,
        }
        if state == "converged":
            rec["solution"] = {
                "solve_s": round(solve_s, 3),
                "grid_sequence": levels,
                "newton_iterations": summary["newton_iterations"],
                "slip_area_fraction": summary["slip_area_fraction"],
                "reaction_x": summary["reaction_right"]["x"],
            }
        t = time.perf_counter()
        J_wd = J.ptap(T)
        rec["transform_s"] = round(comm.allreduce(time.perf_counter() - t, op=MPI.MAX), 4)
        b_wd = J_wd.createVecLeft()
        T.multTranspose(b, b_wd)
        rec["dirichlet_rows_decoupled"] = dirichlet_rows_decoupled(J_wd, model)
        rec["blocks"] = block_norms(J_wd)
        if dofs <= args.cbs_max_dofs:
            rec["blocks"]["cbs_gamma"] = cbs_constant(J_wd)
        x_ref, ref = solve_mumps(J, b)
        rec["mumps"] = ref
        rec["methods"] = {}
        for name in methods:
            rec["methods"][name] = run_method(
                name, J=J, J_wd=J_wd, b=b, b_wd=b_wd, T=T, x_ref=x_ref, model=model, args=args
            )
            if comm.rank == 0:
                m = rec["methods"][name]
                print(
                    f"{nx}x{ny} {state:9s} {name:20s} its {m['iterations']:4d} "
                    f"({m['reason']}) setup {m['setup_s']:.2f} s solve {m['solve_s']:.2f} s "
                    f"error {m['error']:.1e}",
                    flush=True,
                )
        out.append(rec)
        if comm.rank == 0:
            print(json.dumps({k: rec[k] for k in ("mesh", "state", "blocks", "mumps")}), flush=True)
    return out


def residual(model, jac):
    """F(u) with the solver's Dirichlet treatment (NewtonSolver._F): zero on the fixed rows at
    the lifted boundary values."""
    from dolfinx.fem import petsc as fem_petsc
    from petsc4py import PETSc

    x = model.u.x.petsc_vec.copy()
    b = fem_petsc.create_vector(model.residual)
    with b.localForm() as local:
        local.set(0.0)
    fem_petsc.assemble_vector(b, model.residual)
    fem_petsc.apply_lifting(b, [jac], bcs=[model.bcs], x0=[x], alpha=-1.0)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fem_petsc.set_bc(b, model.bcs, x, -1.0)
    return b


def constrained_dofs(model):
    """The owned constrained dofs of the blocked layout, as local indices into u's array."""
    import numpy as np

    owned = model.V.dofmap.index_map.size_local * 4
    fixed = np.zeros(model.u.x.array.size, dtype=bool)
    for bc in model.bcs:
        dofs, _ = bc.dof_indices()
        fixed[dofs] = True
    return fixed[:owned]


def dirichlet_consistent(model) -> bool:
    """Whether every fixed component of layer 1 at a node is fixed for layer 2 there and vice
    versa (then T maps the constrained set onto itself)."""
    from mpi4py import MPI

    fixed = constrained_dofs(model).reshape(-1, 4)
    ok = bool((fixed[:, 0:2] == fixed[:, 2:4]).all())
    return model.mesh.comm.allreduce(ok, op=MPI.LAND)


def dirichlet_rows_decoupled(J_wd, model) -> dict[str, Any]:
    """On the fixed rows of J_wd: the largest off-diagonal entry and the diagonal values."""
    import numpy as np
    from mpi4py import MPI

    fixed = np.flatnonzero(constrained_dofs(model))
    lo, _ = J_wd.getOwnershipRange()
    off, diag = 0.0, set()
    for i in fixed:
        cols, vals = J_wd.getRow(lo + int(i))
        keep = cols != lo + i
        if keep.any():
            off = max(off, float(np.abs(vals[keep]).max()))
        diag.add(round(float(vals[~keep][0]), 12) if (~keep).any() else 0.0)
    comm = model.mesh.comm
    diag = sorted(set().union(*comm.allgather(diag)))
    return {
        "fixed_dofs": comm.allreduce(int(fixed.size), op=MPI.SUM),
        "max_offdiagonal": comm.allreduce(off, op=MPI.MAX),
        "diagonal_values": diag,
    }


def split_is(J_wd):
    """The index sets of w (components 0, 1 of each node) and d (2, 3), block size 2."""
    import numpy as np
    from petsc4py import PETSc

    lo, hi = J_wd.getOwnershipRange()
    nodes = np.arange(lo // 4, hi // 4, dtype=PETSc.IntType)
    is_w = PETSc.IS().createBlock(2, 2 * nodes, comm=J_wd.comm)
    is_d = PETSc.IS().createBlock(2, 2 * nodes + 1, comm=J_wd.comm)
    return is_w, is_d


def block_norms(J_wd) -> dict[str, float]:
    """Frobenius norms of the (w, d) blocks of J_wd and their ratios."""
    is_w, is_d = split_is(J_wd)
    n = {}
    for a, ia in (("w", is_w), ("d", is_d)):
        for c, ic in (("w", is_w), ("d", is_d)):
            sub = J_wd.createSubMatrix(ia, ic)
            n[a + c] = sub.norm()
            sub.destroy()
    return {
        "norm_ww": n["ww"],
        "norm_wd": n["wd"],
        "norm_dd": n["dd"],
        "wd_over_ww": n["wd"] / n["ww"],
        "wd_over_sqrt_ww_dd": n["wd"] / math.sqrt(n["ww"] * n["dd"]),
        # J_wd's coupling block is (K¹ − K²)/2 and its w block K¹ + K²
        "k1_minus_k2_over_k1_plus_k2": 2.0 * n["wd"] / n["ww"],
    }


def cbs_constant(J_wd, *, its: int = 300, tol: float = 1e-6) -> dict[str, Any]:
    """γ = sqrt(λ_max(J_ww⁻¹ J_wd J_dd⁻¹ J_dw)) by power iteration, the block solves by MUMPS."""

    is_w, is_d = split_is(J_wd)
    Aww = J_wd.createSubMatrix(is_w, is_w)
    Add = J_wd.createSubMatrix(is_d, is_d)
    Awd = J_wd.createSubMatrix(is_w, is_d)
    solvers = [mumps_cholesky(A) for A in (Aww, Add)]
    for ksp in solvers:
        ksp.setUp()
    v = Aww.createVecRight()
    v.setRandom()
    v.normalize()
    t1, s1 = Add.createVecRight(), Add.createVecRight()
    t2, s2 = Aww.createVecRight(), Aww.createVecRight()
    value, prev = 0.0, -1.0
    k = 0
    for k in range(1, its + 1):
        Awd.multTranspose(v, t1)  # J_dw v
        solvers[1].solve(t1, s1)
        Awd.mult(s1, t2)
        solvers[0].solve(t2, s2)
        value = s2.norm() / v.norm()
        s2.copy(v)
        v.normalize()
        if abs(value - prev) <= tol * value:
            break
        if k < its:
            prev = value
    for obj in (*solvers, Aww, Add, Awd):
        obj.destroy()
    gamma = math.sqrt(value)
    return {
        "gamma": gamma,
        "block_jacobi_condition_bound": (1 + gamma) / (1 - gamma) if gamma < 1 else math.inf,
        "power_iterations": k,
        "last_relative_change": abs(value - prev) / value,
    }


# --- the solvers ------------------------------------------------------------------------------


def gamg_options(prefix: str) -> dict[str, Any]:
    """The PC and smoother options of linear.ITERATIVE_PETSC under ``prefix``."""
    from solver import linear

    keys = [k for k in linear.ITERATIVE_PETSC if k.startswith(("pc_", "mg_"))]
    return {f"{prefix}{k}": linear.ITERATIVE_PETSC[k] for k in keys}


def split_nullspace(J_wd, model):
    """The 3 rigid motions of one 2-component field on the owned nodes, orthonormalised."""
    from petsc4py import PETSc

    lo, hi = J_wd.getOwnershipRange()
    n = (hi - lo) // 4
    x = model.V.tabulate_dof_coordinates()[:n]
    vecs = []
    for k in range(3):
        v = PETSc.Vec().createMPI((2 * n, PETSc.DECIDE), bsize=2, comm=J_wd.comm)
        a = v.getArray().reshape(-1, 2)
        a[:] = 0.0
        if k < 2:
            a[:, k] = 1.0
        else:
            a[:, 0], a[:, 1] = -x[:, 1], x[:, 0]
        v.setArray(a.ravel())
        for w in vecs:  # Gram–Schmidt
            v.axpy(-v.dot(w), w)
        v.normalize()
        vecs.append(v)
    return PETSc.NullSpace().create(vectors=vecs, comm=J_wd.comm)


def mumps_cholesky(A):
    """A direct solver of A: KSPPREONLY with MUMPS's Cholesky factorisation (not yet set up)."""
    from petsc4py import PETSc

    ksp = PETSc.KSP().create(A.comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("cholesky")
    pc.setFactorSolverType("mumps")
    return ksp


def solve_mumps(J, b):
    from mpi4py import MPI

    ksp = mumps_cholesky(J)
    x = J.createVecRight()
    t0 = time.perf_counter()
    ksp.setUp()
    t1 = time.perf_counter()
    ksp.solve(b, x)
    t2 = time.perf_counter()
    r = b.copy()
    J.mult(x, r)
    r.aypx(-1.0, b)
    comm = J.comm.tompi4py()
    out = {
        "factorisation_s": round(comm.allreduce(t1 - t0, op=MPI.MAX), 4),
        "solve_s": round(comm.allreduce(t2 - t1, op=MPI.MAX), 4),
        "relative_residual": r.norm() / b.norm(),
    }
    ksp.destroy()
    return x, out


_count = [0]


def run_method(name, *, J, J_wd, b, b_wd, T, x_ref, model, args) -> dict[str, Any]:
    from mpi4py import MPI
    from petsc4py import PETSc

    from solver import linear

    _count[0] += 1
    prefix = f"wd{_count[0]}_"
    opts: dict[str, Any] = {
        "ksp_type": "cg",
        "ksp_rtol": 1e-8,
        "ksp_atol": 0.0,
        "ksp_max_it": args.max_it,
        "ksp_norm_type": "unpreconditioned",
    }
    wd = name != "u-gamg"
    A, rhs = (J_wd, b_wd) if wd else (J, b)
    is_w, is_d = split_is(J_wd)
    if name in ("u-gamg", "wd-gamg"):
        opts |= gamg_options("")
        # the 6 vectors: the layers' rigid motions for u, the laminate's (w) and the relative
        # ones (d) for (w, d): the same arrays
        A.setNearNullSpace(linear.rigid_motions(model.V))
    else:
        ns = split_nullspace(J_wd, model)
        is_w.compose("nearnullspace", ns)
        is_d.compose("nearnullspace", ns)
        opts |= {"pc_type": "fieldsplit", "fieldsplit_w_ksp_type": "preonly"}
        opts |= {"fieldsplit_d_ksp_type": "preonly"}
        opts |= gamg_options("fieldsplit_w_")
        if name.startswith("wd-fs-"):
            kind = "additive" if "-add-" in name else "symmetric_multiplicative"
            opts["pc_fieldsplit_type"] = kind
            if name.endswith("pbjacobi"):
                opts["fieldsplit_d_pc_type"] = "pbjacobi"
            else:
                opts |= gamg_options("fieldsplit_d_")
        else:  # Schur, diagonal factorisation, +S so that the preconditioner stays SPD
            opts |= {
                "pc_fieldsplit_type": "schur",
                "pc_fieldsplit_schur_fact_type": "diag",
                "pc_fieldsplit_schur_scale": 1.0,
                "pc_fieldsplit_schur_precondition": "selfp",
            }
            opts |= gamg_options("fieldsplit_d_")
    db = PETSc.Options()
    for k, v in opts.items():
        db[prefix + k] = ("true" if v else "false") if isinstance(v, bool) else str(v)
    ksp = PETSc.KSP().create(A.comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    if wd and name != "wd-gamg":
        ksp.getPC().setType("fieldsplit")
        ksp.getPC().setFieldSplitIS(("w", is_w), ("d", is_d))
    ksp.setFromOptions()
    ksp.setConvergenceHistory(length=args.max_it + 1)
    x = A.createVecRight()
    comm = A.comm.tompi4py()
    comm.Barrier()
    t0 = time.perf_counter()
    ksp.setUp()
    if ksp.getPC().getType() == "fieldsplit":  # the splits' own setup, else lazy in the solve
        for sub in ksp.getPC().getFieldSplitSubKSP():
            pmat = sub.getOperators()[1]
            if pmat.getNearNullSpace().handle == 0:  # the Schur complement's selfp
                pmat.setNearNullSpace(split_nullspace(J_wd, model))
            sub.setUp()
    t1 = time.perf_counter()
    ksp.solve(rhs, x)
    t2 = time.perf_counter()
    if wd:
        y = J.createVecRight()
        T.mult(x, y)
        x = y
    err = x.copy()
    err.axpy(-1.0, x_ref)
    pc = ksp.getPC()
    info: dict[str, Any] = {
        "iterations": ksp.getIterationNumber(),
        "reason": int(ksp.getConvergedReason()),
        "setup_s": round(comm.allreduce(t1 - t0, op=MPI.MAX), 4),
        "solve_s": round(comm.allreduce(t2 - t1, op=MPI.MAX), 4),
        "error": err.norm() / x_ref.norm(),
    }
    info["total_s"] = round(info["setup_s"] + info["solve_s"], 4)
    # the iterations to lower reductions of the residual, as Eisenstat–Walker asks for
    history = ksp.getConvergenceHistory()
    info["iterations_to"] = {
        f"{tol:g}": next((k for k, r in enumerate(history) if r <= tol * history[0]), None)
        for tol in (1e-1, 1e-2, 1e-4, 1e-6)
    }
    if pc.getType() == "gamg":
        info["levels"] = pc.getMGLevels()
    if pc.getType() == "fieldsplit":
        subs = pc.getFieldSplitSubKSP()
        info["sub_pc"] = [s.getPC().getType() for s in subs]
        info["sub_levels"] = [
            s.getPC().getMGLevels() if s.getPC().getType() == "gamg" else 0 for s in subs
        ]
        info["sub_block_sizes"] = [s.getOperators()[1].getBlockSize() for s in subs]
        info["sub_nearnullspace"] = [
            s.getOperators()[1].getNearNullSpace().handle != 0 for s in subs
        ]
    for k in opts:
        db.delValue(prefix + k)
    ksp.destroy()
    return info


if __name__ == "__main__":
    raise SystemExit(main())
