"""Adaptive refinement at the stick/slip front: estimate, mark (Dörfler), refine, solve again.

``warpweft run CASE --adapt`` solves the case, computes an a-posteriori error indicator per
cell, refines the smallest set of cells that carries half of the estimated error (Dörfler
marking, at most MAX_GROWTH times the unknowns per level), carries the solution to the refined
mesh as the next initial guess, and repeats until the estimated relative error of every goal
quantity (``--adapt-goal``: the DWR-corrected friction dissipation, the reaction Rx and the
active area, :func:`goal_estimates`) is at most ``--adapt-tol``, or the next mesh would exceed
``--adapt-max-dofs`` unknowns.  DOLFINx refines simplices (Plaza's algorithm), so an adaptive
run works on triangles: a quadrilateral case switches to triangles of the same nx × ny grid.

Three indicators (derived in docs/convergence.md): ``zz``, the energy error below, ``dwr``,
the error of the friction dissipation J = ∫ μ p |ū| dx by a dual-weighted residual
(:func:`dual_weighted_residual`): the dual problem is the Newton Jacobian at the solution (the
pressure frozen) transposed, loaded by J′ and solved in P2, and the residual, weighted by
z − i_h z, is localised by the P1 partition of unity; and ``dwr-front``, which marks the union
of dwr's Dörfler set and that of the slip-area indicator (:func:`front_indicator`): the area of
the cells whose stick/slip count can still change, those the front crosses and their
neighbours.  ``dwr-front`` is the default.

The energy indicator.  Each layer α solves −div(e σ^α) ∓ σ_T = 0
with the friction force σ_T (on layer 1, −σ_T on layer 2) as a load.  Per cell K, in energy
units (N mm), with e E = e κ max(E₁, E₂) the stiffest layer's stiffness per unit area,

    η_E,K² = (1/(e E)) Σ_α ‖e σ^α_h − (e σ^α_h)*‖²_K          (Zienkiewicz–Zhu, elastic)
    η_F,K² = (1/(e E)) 2 h_K² ‖σ_T − σ*_T‖²_K                  (friction, the load's error)

where (·)* is the lumped L² projection onto the vertices (P1).  The law σ_T(ū) is linear in
stick (μp ū/ε) and a unit vector times μp in slip, so σ_T − σ*_T is O(h²) in either zone; it
has a kink at |ū| = ε, so η_F is of order μp only in the cells that the stick/slip front
crosses and in the stick-zone oscillation beside it.  Both parts are assembled cell integrals
(no interior facets), hence the same on any number of ranks.  The reported ``estimate`` is
(Σ η_K²)^½ / (2 Π_el)^½, relative to the energy norm of the solution.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem, la
from dolfinx import mesh as dmesh
from mpi4py import MPI

from . import convergence, figures, meshing, postprocess, simulation
from .config import Config, InputError
from .meshing import Plate
from .model import TwoLayerModel
from .transfer import carry_state

DEFAULT_TOL = 0.05  # relative estimate at which the refinement stops
DEFAULT_MAX_DOFS = 200_000
DORFLER = 0.5  # the marked cells carry this fraction of the estimated error squared
# ... but a level multiplies the unknowns by at most this: the marked set is cut to its cells
# of the largest indicators (the whole front and dwr's Dörfler set double the unknowns at every
# level, so a stop at tol lands on a mesh up to twice the one needed; with 1.5 the paper-slip
# run of --adapt-tol 0.01 stops at 14k unknowns instead of 22.6k, benchmarks/adaptivity_goals.json)
MAX_GROWTH = 1.5
MAX_LEVELS = 25
INDICATORS = ("zz", "dwr", "dwr-front")
# dwr-front: dissipation, Rx and slip area within 1 % at once with the fewest unknowns (the
# benchmark in docs/convergence.md); zz and dwr stay available
DEFAULT_INDICATOR = "dwr-front"
# the goal quantities whose estimated relative errors the stop tests (--adapt-goal)
GOALS = ("dissipation", "reaction", "active_area")
ADAPTED_MESH_PICTURE = figures.ADAPTED_MESH_FIGURE


def prepare(
    cfg: Config, *, tol: float | None = None, max_dofs: int | None = None, quiet: bool = False
) -> Config:
    """The configuration an adaptive run solves (triangles), or InputError for what it cannot
    refine; prints one line when a quadrilateral case switches to triangles."""
    if tol is not None and not tol > 0.0:
        raise InputError(f"--adapt-tol {tol:g}: must be > 0")
    if cfg["plate"]["mesh_file"]:
        raise InputError("--adapt refines the generated plate; it cannot start from a mesh file")
    if cfg["forming"]["steps"] > 0:
        raise InputError("--adapt solves the static problem; forming.steps must be 0")
    if cfg["solver"]["grid_sequence"] not in ("auto", 0):
        raise InputError("--adapt starts each mesh from the previous one; drop --grid-sequence")
    contact = cfg["contact"]
    if contact["friction"] != "regularised" or contact["pressure"] != "outer":
        raise InputError(
            "--adapt needs contact.friction = 'regularised' and contact.pressure = 'outer'"
        )
    if contact["friction_quadrature"] == "vertex":
        raise InputError("--adapt needs the Gauss-point friction (contact.friction_quadrature)")
    if cfg["plate"]["cell"] == "quadrilateral":
        if MPI.COMM_WORLD.rank == 0 and not quiet:
            print(
                f"warpweft: --adapt refines triangles: case {cfg.name} switches from "
                f"quadrilaterals to triangles on its {cfg['plate']['nx']} x "
                f"{cfg['plate']['ny']} grid",
                flush=True,
            )
        cfg = cfg.with_overrides({"plate.cell": "triangle"})
    return cfg


# --- the indicator --------------------------------------------------------------------------


def layer_stress(model: TwoLayerModel, layer: int) -> ufl.core.expr.Expr:
    """e σ^α in the plate's axes, N/mm: the fibre-frame stress (eqs. 1, 4) rotated back."""
    from . import materials
    from .model import strain

    prm = model.params
    u = (model.u1, model.u2)[layer - 1]
    eps_f = materials.fibre_strain(strain(u), model.R)
    s = materials.stress_fibre(eps_f, prm.S[layer - 1], prm.kappa[layer - 1])
    tensor = ufl.as_matrix([[s[0], s[2]], [s[2], s[1]]])
    return prm.thickness * model.R * tensor * model.R.T


def recovered_stress(model: TwoLayerModel, stress: ufl.core.expr.Expr) -> fem.Function:
    """σ*: a cellwise stress averaged onto the vertices (P1 tensor), by the lumped L²
    projection σ*_i = ∫ σ φ_i / ∫ φ_i (Zienkiewicz–Zhu's recovery, assembled, so it is the
    same on any number of ranks)."""
    space = fem.functionspace(model.mesh, ("Lagrange", 1, (2, 2)))
    tau = ufl.TestFunction(space)
    rhs = fem.assemble_vector(fem.form(ufl.inner(stress, tau) * model.dx))
    ones = ufl.as_matrix([[1.0, 1.0], [1.0, 1.0]])
    mass = fem.assemble_vector(fem.form(ufl.inner(ones, tau) * model.dx))
    for vec in (rhs, mass):
        vec.scatter_reverse(la.InsertMode.add)
    out = fem.Function(space)
    n = space.dofmap.index_map.size_local * space.dofmap.index_map_bs
    out.x.array[:n] = rhs.array[:n] / mass.array[:n]
    out.x.scatter_forward()
    return out


def indicators(model: TwoLayerModel) -> tuple[fem.Function, fem.Function]:
    """(η_E², η_F²) per cell, DG0 Functions: the elastic and the friction part (N mm)."""
    mesh = model.mesh
    w = ufl.TestFunction(model.Q)
    h = ufl.CellDiameter(mesh)
    modulus = max(max(layer.E1, layer.E2) * layer.knockdown for layer in model.layers)
    stiffness = modulus * float(model.params.thickness.value)
    scale = fem.Constant(mesh, default_scalar_type(1.0 / stiffness))
    elastic = 0
    for layer in (1, 2):
        s = layer_stress(model, layer)
        diff = s - recovered_stress(model, s)
        elastic += ufl.inner(diff, diff) * w * model.dx
    sigma_t = model.coulomb_traction()
    diff_t = sigma_t - postprocess.recovered_traction(model)
    friction = 2.0 * h**2 * ufl.dot(diff_t, diff_t) * w * model.dx
    parts = []
    n_local = model.Q.dofmap.index_map.size_local
    for form in (elastic, friction):
        vec = fem.assemble_vector(fem.form(scale * form))
        f = fem.Function(model.Q)
        f.x.array[:n_local] = vec.array[:n_local]
        f.x.scatter_forward()
        parts.append(f)
    return parts[0], parts[1]


# --- the goal-oriented indicator of the friction dissipation -----------------------------------


def dissipation_derivative(model: TwoLayerModel) -> ufl.Form:
    """J'(u)[v] = ∫ μ p (ū/|ū|)·v̄ dx, v a test function of ``model.V``: the load of the dual
    problem, the derivative of the friction dissipation J(u) = ∫ μ p |ū| dx (the summary's
    ``friction_dissipation``, at the friction's points) with the pressure p frozen."""
    from .friction import safe_norm

    prm = model.params
    parts = model.split(ufl.TestFunction(model.V))
    slip = model.slip
    unit = slip / safe_norm(slip, 1e-12 * prm.eps)
    return prm.mu * model.p * ufl.dot(unit, parts[0] - parts[1]) * model.dx_friction


# the local edges of a P2 triangle (basix): dof 3 + j sits on the edge between these vertices
P2_EDGES = ((1, 2), (0, 2), (0, 1))


def _constrained(model: TwoLayerModel) -> list[np.ndarray]:
    """Per component (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ), at the vertices (the dofs of ``model.N``): whether
    the Dirichlet conditions prescribe it."""
    marker = fem.Function(model.V)
    for bc in model.bcs:
        dofs, _ = bc.dof_indices()
        marker.x.array[dofs] = 1.0
    marker.x.scatter_forward()
    out = []
    for c in range(4):
        f = fem.Function(model.N)
        f.interpolate(fem.Expression(marker[c], model.N.element.interpolation_points()))
        out.append(f.x.array > 0.5)
    return out


def dual_weight(model: TwoLayerModel) -> fem.Function:
    """w = z − i_h z: the weight of the dual-weighted residual, a P2 field of 4 components that
    vanishes at the vertices.  z solves the dual problem in P2,

        F'(u_h)[v, z] = J'(u_h)[v]  for all v in P2 vanishing where u is prescribed,

    with F'(u_h) the Newton Jacobian of the discrete problem at the solution (the pressure
    frozen, as in each outer step), tested in the quadratic space and solved directly (MUMPS,
    transposed); i_h is the P1 interpolation."""
    from dolfinx.fem import petsc as fem_petsc
    from petsc4py import PETSc

    mesh = model.mesh
    space = fem.functionspace(mesh, ("Lagrange", 2, (4,)))
    v, du = ufl.TestFunction(model.V), ufl.TrialFunction(model.V)
    v2, du2 = ufl.TestFunction(space), ufl.TrialFunction(space)
    a = fem.form(ufl.replace(model.jacobian_ufl, {v: v2, du: du2}))
    load = fem.form(ufl.replace(dissipation_derivative(model), {v: v2}))
    cells2 = space.dofmap.list
    cells1 = model.N.dofmap.list  # the vertices of each cell, in the local order of P2's
    fixed = _constrained(model)
    im = space.dofmap.index_map
    mask = np.zeros((im.size_local + im.num_ghosts, 4), dtype=bool)
    for c in range(4):  # a vertex as in P1; an edge midpoint where both its vertices are
        for j in range(3):
            mask[cells2[:, j], c] = fixed[c][cells1[:, j]]
        for j, (ia, ib) in enumerate(P2_EDGES):
            both = fixed[c][cells1[:, ia]] & fixed[c][cells1[:, ib]]
            mask[cells2[both, 3 + j], c] = True
    owned = np.flatnonzero(mask[: im.size_local].ravel()).astype(PETSc.IntType)
    A = fem_petsc.assemble_matrix(a)
    A.assemble()
    A.zeroRowsColumns(owned + 4 * im.local_range[0], diag=1.0)
    b = fem_petsc.assemble_vector(load)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    b.array[owned] = 0.0
    z = fem.Function(space, name="dual")
    ksp = PETSc.KSP().create(mesh.comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    ksp.solveTranspose(b, z.x.petsc_vec)
    reason = ksp.getConvergedReason()
    for obj in (ksp, A, b):
        obj.destroy()
    if reason < 0:
        raise RuntimeError(f"the dual problem of the dissipation indicator: KSP reason {reason}")
    z.x.scatter_forward()
    w = fem.Function(space, name="dual weight")
    zv, wv = z.x.array.reshape(-1, 4), w.x.array.reshape(-1, 4)
    for j, (ia, ib) in enumerate(P2_EDGES):
        mid = cells2[:, 3 + j]
        wv[mid] = zv[mid] - 0.5 * (zv[cells2[:, ia]] + zv[cells2[:, ib]])
    w.x.scatter_forward()
    return w


def dual_weighted_residual(model: TwoLayerModel) -> tuple[fem.Function, fem.Function, float]:
    """The goal-oriented indicator of the friction dissipation J, localised by the P1
    partition of unity ψ_i (no facet terms):

        J(u) − J(u_h) ≈ ρ(u_h; z − i_h z) = Σ_i η_i,   η_i = ρ(u_h; (z − i_h z) ψ_i),

    with ρ(u_h; v) = −F(u_h)[v] the residual of the discrete problem (pressure frozen) and
    z − i_h z from :func:`dual_weight`.  Returns (η_K per cell, DG0, N mm: the |η_i| shared among
    the cells around vertex i in proportion to ∫_K ψ_i; η_i, P1; the signed estimate Σ_i η_i)."""
    comm = model.mesh.comm
    w = dual_weight(model)
    psi = ufl.TestFunction(model.N)
    v = ufl.TestFunction(model.V)
    vector = fem.assemble_vector(fem.form(-ufl.replace(model.residual_ufl, {v: psi * w})))
    vector.scatter_reverse(la.InsertMode.add)
    mass = fem.assemble_vector(fem.form(psi * model.dx))
    mass.scatter_reverse(la.InsertMode.add)
    n = model.N.dofmap.index_map.size_local
    nodal = fem.Function(model.N, name="dissipation indicator at the vertices")
    nodal.x.array[:n] = vector.array[:n]
    nodal.x.scatter_forward()
    signed = comm.allreduce(float(vector.array[:n].sum()), op=MPI.SUM)
    share = fem.Function(model.N)
    share.x.array[:n] = np.abs(vector.array[:n]) / mass.array[:n]
    share.x.scatter_forward()
    cells = fem.assemble_vector(fem.form(share * ufl.TestFunction(model.Q) * model.dx))
    out = fem.Function(model.Q, name="dissipation indicator")
    nq = model.Q.dofmap.index_map.size_local
    out.x.array[:nq] = cells.array[:nq]
    out.x.scatter_forward()
    return out, nodal, signed


# --- the slip-area indicator: the cells at the stick/slip front ---------------------------------

# a cell's share of sliding friction points strictly between these counts as mixed
MIXED = 1e-9


def front_indicator(model: TwoLayerModel) -> tuple[fem.Function, float]:
    """η_A,K per cell (DG0, mm²) and Σ η_A,K: |K| on the cells whose contribution to the slip
    area A_h = ∫ [|ū_h| ≥ ε] dx (at the friction's points) can still change, 0 elsewhere.
    Those are the front cells, where the sliding state is mixed (among the cell's friction
    points, or between its vertices' nodal slips), and the cells that share a facet with one
    (the stick-zone oscillation beside the front).  |A − A_h| ≤ Σ_K η_A,K if the exact front
    lies in them."""
    mesh = model.mesh
    comm = mesh.comm
    tdim = mesh.topology.dim
    w = ufl.TestFunction(model.Q)
    cell_dofs = model.Q.dofmap.list[:, 0]  # the DG0 value of each local cell
    nq = model.Q.dofmap.index_map.size_local
    owned = cell_dofs[:nq]
    size = fem.assemble_vector(fem.form(w * model.dx_friction)).array[owned]
    sliding = fem.assemble_vector(fem.form(model.sliding() * w * model.dx_friction))
    share = sliding.array[owned] / size
    mixed = (share > MIXED) & (share < 1.0 - MIXED)
    # the nodal slip: a front between two vertices of the cell
    slip = fem.Function(model.N)
    magnitude = ufl.sqrt(ufl.dot(model.slip, model.slip))
    slip.interpolate(fem.Expression(magnitude, model.N.element.interpolation_points()))
    state = slip.x.array[model.N.dofmap.list[:nq]] >= float(model.params.eps.value)
    mixed |= state.any(axis=1) & ~state.all(axis=1)
    # one layer of facet neighbours: each facet counts its mixed (owned) cells, summed over
    # the ranks that share it, so a neighbour on another rank is seen without ghost cells
    mesh.topology.create_connectivity(tdim, tdim - 1)
    c2f = mesh.topology.connectivity(tdim, tdim - 1)
    facets = c2f.array.reshape(-1, c2f.offsets[1] - c2f.offsets[0])[:nq]
    count = la.vector(mesh.topology.index_map(tdim - 1))
    np.add.at(count.array, facets[mixed].ravel(), 1.0)
    count.scatter_reverse(la.InsertMode.add)
    count.scatter_forward()
    front = mixed | (count.array[facets] > 0.0).any(axis=1)
    out = fem.Function(model.Q, name="slip-area indicator")
    out.x.array[owned] = np.where(front, size, 0.0)
    out.x.scatter_forward()
    return out, comm.allreduce(float(out.x.array[owned].sum()), op=MPI.SUM)


def dorfler(eta2: np.ndarray, comm: MPI.Comm, *, fraction: float = DORFLER) -> np.ndarray:
    """The owned cells of the smallest set with Σ_marked η_K² ≥ fraction · Σ η_K² (the same
    threshold on every rank: the sorted values are gathered)."""
    everything = np.sort(np.concatenate(comm.allgather(eta2)))[::-1]
    total = everything.sum()
    if total <= 0.0:
        return np.zeros(0, dtype=np.int32)
    k = int(np.searchsorted(np.cumsum(everything), fraction * total))
    threshold = everything[min(k, len(everything) - 1)]
    # values equal to the threshold up to round-off are all marked, on any number of ranks
    return np.flatnonzero(eta2 >= threshold * (1.0 - 1e-9)).astype(np.int32)


# --- refinement and transfer ----------------------------------------------------------------


def refine(plate: Plate, cells: np.ndarray) -> Plate:
    """The plate with ``cells`` (owned, local) refined, and its boundary tags transferred."""
    mesh = plate.mesh
    tdim = mesh.topology.dim
    mesh.topology.create_entities(1)
    mesh.topology.create_connectivity(tdim, 1)
    edges = dmesh.compute_incident_entities(mesh.topology, cells, tdim, 1)
    fine, parent_cell, parent_facet = dmesh.refine(
        mesh, edges, partitioner=None, option=dmesh.RefinementOption.parent_cell_and_facet
    )
    fine.topology.create_entities(tdim - 1)
    fine.topology.create_connectivity(tdim - 1, tdim)
    tags = dmesh.transfer_meshtag(plate.facet_tags, fine, parent_cell, parent_facet)
    return Plate(mesh=fine, facet_tags=tags, tags=plate.tags)


def refine_at_most(
    plate: Plate, cells: np.ndarray, fields: list, most: float, comm: MPI.Comm, *, tries: int = 4
) -> tuple[Plate, int]:
    """The plate with ``cells`` refined, or with the part of them of the largest indicators
    (``fields``: the marking's cell fields, each relative to its own largest value, the first
    breaking ties) if the refined mesh would have more than ``most`` unknowns; (the refined
    plate, its unknowns).  The cut is the same on any number of ranks (the priorities are
    gathered); a few refinements, each cheap beside a solve, find its size."""
    fine = refine(plate, cells)
    dofs = 4 * fine.mesh.topology.index_map(0).size_global  # two layers of vector P1
    if dofs <= most:
        return fine, dofs
    priority = np.zeros(len(cells))
    for f in fields:
        values = f.x.array[cells]
        top = comm.allreduce(float(values.max(initial=0.0)), op=MPI.MAX)
        priority = np.maximum(priority, values / top if top > 0 else values)
    first = fields[0].x.array[cells]
    top = comm.allreduce(float(first.max(initial=0.0)), op=MPI.MAX)
    priority = priority + 1e-6 * (first / top if top > 0 else first)  # ties: the first field
    ranked = np.sort(np.concatenate(comm.allgather(priority)))[::-1]
    before = 4 * plate.mesh.topology.index_map(0).size_global
    keep = len(ranked)
    for _ in range(tries):
        # the new vertices grow about in proportion to the marked cells
        keep = max(1, int(keep * (most - before) / max(dofs - before, 1) * 0.95))
        threshold = ranked[min(keep, len(ranked)) - 1]
        fine = refine(plate, cells[priority >= threshold])
        dofs = 4 * fine.mesh.topology.index_map(0).size_global
        if dofs <= most:
            break
    return fine, dofs


# --- the adaptive loop ----------------------------------------------------------------------


def run(
    cfg: Config,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    quiet: bool = False,
    tol: float | None = None,
    max_dofs: int | None = None,
    out=None,
    fraction: float = DORFLER,
    max_levels: int = MAX_LEVELS,
    indicator: str = DEFAULT_INDICATOR,
    goals: str | tuple[str, ...] | list[str] | None = None,
    growth: float = MAX_GROWTH,
) -> simulation.Simulation:
    """Solve ``cfg`` (triangles, see :func:`prepare`) adaptively; the last level's Simulation,
    whose summary carries ``adaptivity`` = {levels, converged, ...}.  ``out`` (an
    results.OutputDir) receives the picture of the adapted mesh.

    The stop: each of ``goals`` (:data:`GOALS`, or a comma-separated string of them; default
    all three) has an estimated error at each level (:func:`goal_estimates`), and the run stops,
    converged, at the first level where every one is at most ``tol`` relative to its value.
    ``growth``: the most a level may multiply the unknowns by (:func:`refine_at_most`)."""
    tol = DEFAULT_TOL if tol is None else tol
    max_dofs = DEFAULT_MAX_DOFS if max_dofs is None else max_dofs
    goals = parse_goals(goals)
    cfg = prepare(cfg, tol=tol, max_dofs=max_dofs, quiet=True)
    if indicator not in INDICATORS:
        raise InputError(f"--adapt-indicator {indicator!r}: one of {', '.join(INDICATORS)}")
    t0 = time.perf_counter()

    log = simulation.logger(comm, quiet=quiet)
    plate = meshing.from_config(cfg["plate"], comm=comm)
    levels: list[dict[str, Any]] = []
    initial = None
    converged, stop = False, ""
    for k in range(max_levels):
        sim = simulation.run(
            cfg, comm=comm, petsc_options=petsc_options, quiet=True, plate=plate, initial=initial
        )
        record = level_record(sim, indicator=indicator, dual="dissipation" in goals)
        record["goals"] = goal_estimates(record, levels[-1] if levels else None, goals)
        levels.append(record)
        worst = worst_error(record)
        log(level_line(k, record, tol=tol, left=_time_left(levels, tol, max_dofs)))
        if worst <= tol:
            converged = True
            stop = (
                ", ".join(f"{g} {v['relative_error']:.2e}" for g, v in record["goals"].items())
                + f" <= tol {tol:g} (estimated relative errors)"
            )
            break
        n = sim.model.Q.dofmap.index_map.size_local
        marked = [dorfler(f.x.array[:n], comm, fraction=fraction) for f in sim.marking]
        cells = np.unique(np.concatenate(marked)).astype(np.int32)
        fine, dofs = refine_at_most(plate, cells, sim.marking, record["dofs"] * growth, comm)
        if dofs > max_dofs:
            stop = f"the next mesh would have {dofs} unknowns > --adapt-max-dofs {max_dofs}"
            break
        initial = carry_state(sim.model)
        plate = fine
    else:
        stop = f"{max_levels} levels"
    log(f"adapt: {'converged' if converged else 'stopped'}: {stop}")
    log(f"adapt: the answer at {levels[-1]['dofs']} unknowns: {answer_line(levels[-1])}")
    sim.summary["adaptivity"] = {
        "levels": levels,
        "converged": converged,
        "stop": stop,
        "goals": list(goals),
        # the last level's goals: each value (the dissipation DWR-corrected) and its estimated
        # error, the answer of the run
        "answer": levels[-1]["goals"],
        "tol": tol,
        "max_dofs": max_dofs,
        "marking_fraction": fraction,
        "max_growth": growth,
        "indicator": indicator,
    }
    sim.summary["wall_time_s"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    if out is not None:
        from . import figures

        data = figures.gather(sim.model)
        figures.on_rank0(
            comm,
            figures.adapted_mesh_picture,
            data,
            Path(out.tmp) / ADAPTED_MESH_PICTURE,
            case=cfg.name,
        )
    return sim


def estimate(model: TwoLayerModel, elastic_energy: float):
    """(relative estimate, its elastic and friction parts, the two DG0 indicator fields)."""
    comm = model.mesh.comm
    eta_e, eta_f = indicators(model)
    n = model.Q.dofmap.index_map.size_local
    parts = [comm.allreduce(float(f.x.array[:n].sum()), op=MPI.SUM) for f in (eta_e, eta_f)]
    norm2 = max(2.0 * elastic_energy, 1e-300)
    total = ((parts[0] + parts[1]) / norm2) ** 0.5
    return total, (parts[0] / norm2) ** 0.5, (parts[1] / norm2) ** 0.5, (eta_e, eta_f)


def level_record(
    sim: simulation.Simulation, *, indicator: str = DEFAULT_INDICATOR, dual: bool = False
) -> dict:
    """One entry of ``adaptivity.levels``; the fields it marks on are kept on ``sim``:
    ``sim.indicators`` (η_E², η_F²) and ``sim.marking``, a list of cell fields whose Dörfler
    sets are refined together: [η_E² + η_F²] for ``zz``, [the dual-weighted residual's η_K]
    for ``dwr``, and [η_K, the slip-area indicator η_A,K] for ``dwr-front``.  ``dual``: compute
    the dissipation's dual-weighted residual with ``zz`` too (for the dissipation goal)."""
    s = sim.summary
    model = sim.model
    comm = model.mesh.comm
    t0 = time.perf_counter()
    total, elastic, friction, fields = estimate(model, s["elastic_energy"])
    sim.indicators = fields
    marking_s = time.perf_counter() - t0
    record = {
        "cells": model.mesh.topology.index_map(model.mesh.topology.dim).size_global,
        "dofs": s["dofs"],
        "estimate": total,
        "estimate_elastic": elastic,
        "estimate_friction": friction,
        "friction_dissipation": s["friction_dissipation"],
        "reaction_right_x": s["reaction_right"]["x"],
        "slip_area_fraction": s["slip_area_fraction"],
        "slip_area_points": s["slip_area_points"],
        "clear_slip_area_fraction": s["clear_slip_area_fraction"],
        "active_area_fraction": s["active_area_fraction"],
        "active_area_by_delta": dict(
            zip(
                (str(d) for d in convergence.ACTIVE_AREA_DELTAS),
                postprocess.active_area_fractions(model, deltas=convergence.ACTIVE_AREA_DELTAS),
                strict=True,
            )
        ),
        "max_slip": s["max_slip"],
        "slip_band_width_mm": convergence.slip_band_width(model)["mean"],
        "newton_iterations": sum(s["newton_iterations"]),
        "wall_time_s": s["wall_time_s"],
    }
    if indicator in ("dwr", "dwr-front") or dual:
        t0 = time.perf_counter()
        cells, _, signed = dual_weighted_residual(model)
        n = model.Q.dofmap.index_map.size_local
        bound = comm.allreduce(float(cells.x.array[:n].sum()), op=MPI.SUM)
        sim.marking = [cells]
        if indicator == "dwr-front":
            front, area = front_indicator(model)
            sim.marking.append(front)
            slip = s["slip_area_fraction"] * s["area"]
            record.update(
                estimate_slip_area=area / slip if slip > 0.0 else 0.0,
                slip_area_error_bound=area / s["area"],
            )
        record.update(
            estimate_dissipation=bound / max(abs(s["friction_dissipation"]), 1e-300),
            dissipation_error_estimate=signed,
            dissipation_error_indicators=bound,
            dissipation_corrected=s["friction_dissipation"] + signed,
        )
        marking_s += time.perf_counter() - t0
    if indicator == "zz":
        eta_e, eta_f = fields
        marking = fem.Function(model.Q)
        marking.x.array[:] = eta_e.x.array + eta_f.x.array
        sim.marking = [marking]
    # estimating is part of what reaching the next level costs
    record["marking_s"] = comm.allreduce(marking_s, op=MPI.MAX)
    record["wall_time_s"] += record["marking_s"]
    return record


# --- the goals: their values and estimated errors, the stop, the progress line -----------------


def parse_goals(goals: str | tuple[str, ...] | list[str] | None) -> tuple[str, ...]:
    """The goals of ``--adapt-goal`` ("dissipation,reaction,active_area", or a sequence; None:
    all of :data:`GOALS`), in GOALS order, or InputError in one line."""
    if goals is None:
        return GOALS
    names = [g.strip() for g in goals.split(",")] if isinstance(goals, str) else list(goals)
    unknown = [g for g in names if g not in GOALS]
    if unknown or not names:
        raise InputError(
            f"--adapt-goal {','.join(map(str, names))!r}: a comma-separated list of "
            f"{', '.join(GOALS)}"
        )
    return tuple(g for g in GOALS if g in names)


def goal_estimates(
    record: dict[str, Any], previous: dict[str, Any] | None, goals: tuple[str, ...]
) -> dict[str, dict[str, Any]]:
    """Each goal's value at this level and its estimated error (summary: ``adaptivity.levels
    [k].goals``).  The values: ``dissipation``, the DWR-corrected dissipation J(u_h) + Σ η_i
    (``dissipation_corrected``); ``reaction``, Rx on the loaded edge; ``active_area``, the
    ``active_area_fraction``.

    The estimate, from level 1 on, is Richardson's on the adapted sequence: with the error
    falling as 1/N (second order in h, as the uniform meshes show for the dissipation and Rx),
    the error of level k is |V_k − V_{k−1}| / (N_k/N_{k−1} − 1); and, so that a change that is
    small by chance (a value crossing its limit) does not stop the run, at least the previous
    level's such estimate carried to this level, divided by N_k/N_{k−1}.  On the first level
    there is none (null: no stop there), except for the dissipation, whose |Σ η_i| (the
    dual-weighted estimate of the uncorrected J's error, signed in ``dwr_error_estimate``)
    bounds the corrected value's.  The effectivity of Σ η_i (its ratio to the actual error of
    the uncorrected J) is recorded by benchmarks/adaptivity_goals.py."""
    out: dict[str, dict[str, Any]] = {}
    keys = {
        "dissipation": "dissipation_corrected",
        "reaction": "reaction_right_x",
        "active_area": "active_area_fraction",
    }
    for goal in goals:
        key = keys[goal]
        value = record[key]
        entry: dict[str, Any] = {"value": value}
        if goal == "dissipation":
            entry["uncorrected"] = record["friction_dissipation"]
            entry["dwr_error_estimate"] = record["dissipation_error_estimate"]
        error, how = None, "none on the first level"
        if previous is not None and key in previous:
            growth = record["dofs"] / previous["dofs"]
            error = abs(value - previous[key]) / max(growth - 1.0, 1e-12)
            how = "Richardson: |change| / (N_k/N_k-1 - 1)"
            carried = (previous.get("goals", {}).get(goal) or {}).get("richardson")
            if carried is not None and carried / growth > error:
                error, how = carried / growth, "the previous level's estimate / (N_k/N_k-1)"
            entry["richardson"] = abs(value - previous[key]) / max(growth - 1.0, 1e-12)
        elif goal == "dissipation":
            error = abs(record["dissipation_error_estimate"])
            how = "|dual-weighted residual| (first level)"
        relative = None if error is None or not value else error / abs(value)
        entry.update(error_estimate=error, relative_error=relative, estimated_by=how)
        out[goal] = entry
    return out


def worst_error(record: dict[str, Any]) -> float:
    """The largest estimated relative error of a level's goals (inf where one has none)."""
    values = [g["relative_error"] for g in record["goals"].values()]
    return max(math.inf if v is None else v for v in values)


GOAL_UNITS = {"dissipation": ("dissipation", "N mm", 1.0), "reaction": ("Rx", "N", 1.0)}


def level_line(k: int, record: dict[str, Any], *, tol: float, left: str = "") -> str:
    """The progress line of adaptive level k: the mesh, each goal's value ± its estimated
    error (relative), the time and what is left."""
    parts = []
    for goal, g in record["goals"].items():
        name, unit, scale = GOAL_UNITS.get(goal, ("active area", "%", 100.0))
        rel = "no estimate yet" if g["relative_error"] is None else f"{g['relative_error']:.1e}"
        err = "" if g["error_estimate"] is None else f" ± {scale * g['error_estimate']:.3g}"
        parts.append(f"{name} {scale * g['value']:.6g}{err} {unit} ({rel})")
    return (
        f"adapt {k:2d}: {record['dofs']} unknowns, {', '.join(parts)}; tol {tol:g} "
        f"({record['wall_time_s']:.1f} s{left})"
    )


def answer_line(record: dict[str, Any]) -> str:
    """Each goal of a level as value ± estimated error with its unit (the run's last line)."""
    parts = []
    for goal, g in record["goals"].items():
        name, unit, scale = GOAL_UNITS.get(goal, ("active area", "%", 100.0))
        if goal == "dissipation":
            name = "dissipation (DWR-corrected)"
        err = "" if g["error_estimate"] is None else f" ± {scale * g['error_estimate']:.3g}"
        parts.append(f"{name} = {scale * g['value']:.6g}{err} {unit}")
    return ", ".join(parts)


def _time_left(levels: list[dict[str, Any]], tol: float, max_dofs: int) -> str:
    """ ", about N levels and T s left" from the rate at which the worst goal's estimate fell
    over the last two levels and the growth of the meshes, or "" where it cannot be told."""
    if len(levels) < 3:
        return ""
    worst = [worst_error(r) for r in levels[-2:]]
    if not all(math.isfinite(w) and w > 0 for w in worst) or worst[1] <= tol:
        return ""
    rate = worst[1] / worst[0]
    if rate >= 1.0:
        return ", the estimate did not fall: no time left known"
    count = max(1, math.ceil(math.log(tol / worst[1]) / math.log(rate)))
    growth = max(levels[-1]["dofs"] / levels[-2]["dofs"], 1.0)
    time_growth = max(levels[-1]["wall_time_s"] / max(levels[-2]["wall_time_s"], 1e-9), 1.0)
    dofs, seconds, n = levels[-1]["dofs"], 0.0, 0
    step = levels[-1]["wall_time_s"]
    while n < count and dofs * growth <= max_dofs:
        dofs, step, n = dofs * growth, step * time_growth, n + 1
        seconds += step
    if n == 0:
        return ", the next mesh would pass --adapt-max-dofs"
    return f", about {n} level{'s' if n != 1 else ''} and {seconds:.0f} s left"
