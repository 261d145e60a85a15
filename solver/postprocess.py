"""Post-processing: the figures of merit of a solution (summary.json) and its fields.

The reactions (the residual tested with a unit field), the slip area at the friction's own
points, the a-posteriori check of Coulomb's law (eqs. 7–8), the recovered traction, and the
fields that :mod:`solver.results` writes for ParaView and the checkpoint.  Nothing here writes a
file.
"""

from __future__ import annotations

from typing import Any

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem, la
from mpi4py import MPI

from .model import TwoLayerModel

# --- figures of merit -------------------------------------------------------------------------


def _sum(comm: MPI.Comm, form: fem.Form) -> float:
    return float(comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))


def _boundary_dofs(model: TwoLayerModel, boundary: str, comp: int) -> np.ndarray:
    """The owned dofs of the ``comp`` component of both layers on ``boundary``."""
    facets = model.plate.facets(boundary)
    owned = model.V.dofmap.index_map.size_local * model.V.dofmap.index_map_bs
    dofs = [
        fem.locate_dofs_topological(
            model.component_space(layer, comp), model.mesh.topology.dim - 1, facets
        )
        for layer in (1, 2)
    ]
    dofs = np.unique(np.concatenate(dofs))
    return dofs[dofs < owned]


def reactions(model: TwoLayerModel, boundaries) -> dict[str, dict[str, float]]:
    """Total force of both layers on each boundary, in N: the residual tested with a field that
    is 1 on the boundary's dofs of one component, i.e. the sum of those rows of F(u).  One
    assembly of F serves every boundary."""
    comm = model.mesh.comm
    residual = fem.assemble_vector(model.residual)
    residual.scatter_reverse(la.InsertMode.add)
    values = residual.array
    local = [
        values[_boundary_dofs(model, name, comp)].sum() for name in boundaries for comp in (0, 1)
    ]
    total = comm.allreduce(np.array(local, dtype=float), op=MPI.SUM)
    return {
        name: {"x": float(total[2 * i]), "y": float(total[2 * i + 1])}
        for i, name in enumerate(boundaries)
    }


def reaction(model: TwoLayerModel, boundary: str) -> dict[str, float]:
    """Total force of both layers on one boundary, in N (see :func:`reactions`)."""
    return reactions(model, [boundary])[boundary]


def slip_area_fraction(model: TwoLayerModel, *, area: float | None = None) -> float:
    """The fraction of the plate's area where the layers slide, counted at the friction's own
    points: |u¹ − u²| ≥ ε at the Gauss points, or exact friction's active set at the vertices
    (``slip_area_fraction`` of summary.json; ``slip_area_points`` names the set).  ``area``:
    the plate's area by the friction's quadrature, if known."""
    comm = model.mesh.comm
    dxf = model.dx_friction
    if area is None:
        area = _sum(comm, fem.form(fem.Constant(model.mesh, 1.0) * dxf))
    return _sum(comm, fem.form(model.sliding() * dxf)) / area


def summarise(model: TwoLayerModel) -> dict[str, Any]:
    """The summary figures of the current solution (the same on every rank)."""
    comm = model.mesh.comm
    prm = model.params
    dx = model.dx
    area = _sum(comm, fem.form(fem.Constant(model.mesh, 1.0) * dx))
    slip = model.slip
    dxf = model.dx_friction
    # the Gauss rule of the friction is the model's own: the same area
    area_f = area if dxf == dx else _sum(comm, fem.form(fem.Constant(model.mesh, 1.0) * dxf))
    # the slip that clearly exceeds the regularisation: the stick zone's points sit below ε
    threshold = CLEAR_SLIP_FACTOR * prm.eps
    clear = ufl.conditional(ufl.ge(ufl.dot(slip, slip), threshold**2), 1.0, 0.0)

    bar = interpolate(model.W, slip, "slip vector")
    nodal = bar.x.array.reshape(-1, 2)[: model.W.dofmap.index_map.size_local]
    max_slip = comm.allreduce(float(np.linalg.norm(nodal, axis=1).max(initial=0.0)), op=MPI.MAX)

    p_owned = model.p.x.array[: model.p.function_space.dofmap.index_map.size_local]
    phi = _owned(shear_angle_field(model), model.Q)
    reactions_ = reactions(model, list(model.plate.tags))  # by boundary name
    summary = {
        "reactions": reactions_,
        "reaction_right": reactions_["loaded"],
        "reaction_left": reactions_["clamped"],
        "max_slip": max_slip,
        "slip_area_fraction": slip_area_fraction(model, area=area_f),
        "slip_area_points": "vertices" if model.nodal else "quadrature",
        "clear_slip_area_fraction": _sum(comm, fem.form(clear * dxf)) / area_f,
        "clear_slip_threshold_mm": CLEAR_SLIP_FACTOR * float(prm.eps.value),
        "active_area_fraction": active_area_fraction(model),
        "active_area_delta": ACTIVE_AREA_DELTA,
        "pressure": {
            "min": comm.allreduce(float(p_owned.min(initial=np.inf)), op=MPI.MIN),
            "max": comm.allreduce(float(p_owned.max(initial=-np.inf)), op=MPI.MAX),
            "mean": _sum(comm, fem.form(model.p * dx)) / area,
        },
        "shear_angle_deg": {  # phi at the cell centres, the field of shear_angle*.png
            "min": comm.allreduce(float(phi.min(initial=np.inf)), op=MPI.MIN),
            "max": comm.allreduce(float(phi.max(initial=-np.inf)), op=MPI.MAX),
        },
        "coulomb": coulomb(model),
        "elastic_energy": _sum(comm, fem.form(model.elastic)),
        "friction_dissipation": _sum(comm, fem.form(model.friction_law.dissipation(model))),
        "area": area,
    }
    return summary


# clear_slip_area_fraction counts |ū| ≥ CLEAR_SLIP_FACTOR · ε (see docs/convergence.md): beside
# a stick/slip front the stick zone's quadrature points sit just under ε, and counting |ū| ≥ ε
# tips an O(h) strip of them over; a slip ten times ε is past that strip on every mesh
CLEAR_SLIP_FACTOR = 10.0

# active_area_fraction counts r_h ≥ 1 − ACTIVE_AREA_DELTA (see docs/convergence.md)
ACTIVE_AREA_DELTA = 0.5


def recovered_traction(model: TwoLayerModel) -> fem.Function:
    """σ*_T: the friction traction σ_T averaged onto the vertices (P1), by the lumped L²
    projection σ*_i = ∫ σ_T φ_i / ∫ φ_i over the friction's quadrature.

    Where the discrete traction oscillates from one row of points to the next (the stick zone
    beside a stick/slip front) the average cancels the oscillation; where it is smooth it
    reproduces it to O(h²).  For exact friction (vertex rule) σ*_T is −λ at the vertices."""
    return _lumped_projection(model, model.coulomb_traction(), "sigma_T recovered [MPa]")


def _lumped_projection(model: TwoLayerModel, field: ufl.core.expr.Expr, name: str) -> fem.Function:
    """The vector ``field`` averaged onto the vertices (W): ∫ field φ_i / ∫ φ_i over the
    friction's quadrature."""
    w = ufl.TestFunction(model.W)
    dxf = model.dx_friction
    rhs = fem.assemble_vector(fem.form(ufl.dot(field, w) * dxf))
    mass = fem.assemble_vector(fem.form(ufl.dot(ufl.as_vector([1.0, 1.0]), w) * dxf))
    for vec in (rhs, mass):
        vec.scatter_reverse(la.InsertMode.add)
    out = fem.Function(model.W, name=name)
    n = model.W.dofmap.index_map.size_local * model.W.dofmap.index_map_bs
    out.x.array[:n] = rhs.array[:n] / mass.array[:n]
    out.x.scatter_forward()
    return out


def recovered_bound(model: TwoLayerModel) -> fem.Function:
    """(μp)*: the Coulomb bound μ p averaged onto the vertices by the same lumped L² projection
    as :func:`recovered_traction` (over the friction's quadrature, with the pressure the friction
    term uses), in both components of the vector P1 space W."""
    bound = model.friction_law.bound(model)
    return _lumped_projection(model, ufl.as_vector([bound, bound]), "mu p recovered [MPa]")


def recovered_traction_ratio(model: TwoLayerModel) -> np.ndarray:
    """r* = |σ*_T| / (μp)* at the vertices (the nodes of W, ghosts included): the recovered
    traction over the recovered Coulomb bound, 0 where the bound vanishes.  1 where the bound is
    active throughout a vertex's patch, below 1 where part of the patch sticks."""
    traction = recovered_traction(model).x.array.reshape(-1, 2)
    bound = recovered_bound(model).x.array.reshape(-1, 2)[:, 0]
    size = np.linalg.norm(traction, axis=1)
    return np.where(bound > 0.0, size / np.where(bound > 0.0, bound, 1.0), 0.0)


def triangle_superlevel_area(values: np.ndarray, coords: np.ndarray, level: float) -> np.ndarray:
    """Per triangle, the area of {f ≥ level} for the linear f with ``values`` (n, 3) at the
    vertices ``coords`` (n, 3, 2): exact, by clipping the triangle at the level line.

    With the values sorted f₀ ≤ f₁ ≤ f₂, the part below the level is the corner triangle at
    vertex 0 when f₀ < level ≤ f₁ (area fraction (level − f₀)²/((f₁ − f₀)(f₂ − f₀))), and the
    part above is the corner triangle at vertex 2 when f₁ < level < f₂ (fraction
    (f₂ − level)²/((f₂ − f₀)(f₂ − f₁))); the divisors are positive in their cases."""
    e1 = coords[:, 1] - coords[:, 0]
    e2 = coords[:, 2] - coords[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    f0, f1, f2 = np.sort(values, axis=1).T
    low = (f0 < level) & (level <= f1)
    high = (f1 < level) & (level < f2)
    one = np.ones_like(f0)
    below = (level - f0) ** 2 / (np.where(low, f1 - f0, one) * np.where(low, f2 - f0, one))
    above = (f2 - level) ** 2 / (np.where(high, f2 - f0, one) * np.where(high, f2 - f1, one))
    fraction = np.where(f0 >= level, 1.0, 0.0)
    fraction = np.where(low, 1.0 - below, fraction)
    fraction = np.where(high, above, fraction)
    return area * fraction


# a quadrilateral (DOLFINx's vertex order: 0 (0,0), 1 (1,0), 2 (0,1), 3 (1,1)) as four
# triangles around its centre, each an edge of the quadrilateral and the centre (index 4)
_QUAD_TRIANGLES = np.array([[0, 1, 4], [1, 3, 4], [3, 2, 4], [2, 0, 4]])


def superlevel_area(
    space: fem.FunctionSpace, values: np.ndarray, level: float
) -> tuple[float, float]:
    """(area of {f_h ≥ level}, area of the mesh) for the P1/Q1 field f_h of ``space`` with nodal
    ``values`` (one per node, ghosts included), summed over the ranks' owned cells.

    A triangle is clipped exactly (:func:`triangle_superlevel_area`).  A quadrilateral is split
    into four triangles around its centre, with the mean of its four values there (the
    bilinear field's value at the centre), and f_h is taken linear on each: the area moves
    continuously with the values, and is exact where f_h is affine."""
    mesh = space.mesh
    tdim = mesh.topology.dim
    owned = mesh.topology.index_map(tdim).size_local
    nodes = space.dofmap.list[:owned]
    xyz = mesh.geometry.x[mesh.geometry.dofmap[:owned]][:, :, :2]
    f = values[nodes]
    if nodes.shape[1] == 4:  # quadrilaterals: add the centre, then the four triangles
        f = np.concatenate([f, f.mean(axis=1, keepdims=True)], axis=1)
        xyz = np.concatenate([xyz, xyz.mean(axis=1, keepdims=True)], axis=1)
        f = f[:, _QUAD_TRIANGLES].reshape(-1, 3)
        xyz = xyz[:, _QUAD_TRIANGLES].reshape(-1, 3, 2)
    above = triangle_superlevel_area(f, xyz, level)
    total = triangle_superlevel_area(np.ones_like(f), xyz, 0.0)
    local = np.array([above.sum(), total.sum()])
    above_all, total_all = mesh.comm.allreduce(local, op=MPI.SUM)
    return float(above_all), float(total_all)


def active_area_fraction(model: TwoLayerModel, *, delta: float | None = None) -> float:
    """The fraction of the plate where the Coulomb bound is active, |σ_T| ≥ (1 − δ) μp, measured
    on recovered fields: the area of {r_h ≥ 1 − δ}, r_h the P1 (Q1: four triangles) field of
    r* = |σ*_T|/(μp)* (:func:`recovered_traction_ratio`), clipped exactly on each triangle
    (``active_area_fraction`` of summary.json, ``active_area_delta`` = δ, default
    :data:`ACTIVE_AREA_DELTA`).  It moves continuously with the front, not by rows of points."""
    delta = ACTIVE_AREA_DELTA if delta is None else delta
    return active_area_fractions(model, deltas=(delta,))[0]


def active_area_fractions(model: TwoLayerModel, *, deltas) -> list[float]:
    """:func:`active_area_fraction` for each δ of ``deltas``, from one recovery."""
    ratio = recovered_traction_ratio(model)
    out = []
    for delta in deltas:
        above, total = superlevel_area(model.W, ratio, 1.0 - delta)
        out.append(above / total)
    return out


def friction_points(model: TwoLayerModel, *, shape: tuple[int, ...] = ()) -> fem.FunctionSpace:
    """A space of values of ``shape`` whose dofs are the quadrature points of the friction
    integral: the vertices (P1) for the nodal rule, else the points of the degree-2 rule."""
    cell = model.mesh.topology.cell_name()
    if model.nodal:
        return fem.functionspace(model.mesh, ("Lagrange", 1, shape))
    degree = model.dx.metadata()["quadrature_degree"]
    element = basix.ufl.quadrature_element(cell, value_shape=shape, scheme="default", degree=degree)
    return fem.functionspace(model.mesh, element)


def coulomb(model: TwoLayerModel) -> dict[str, float]:
    """The a-posteriori check of Coulomb's law (eqs. 7–8), at the friction's quadrature points.

    σ_T (model.coulomb_traction) is the friction force per unit area on layer 1, with the
    pressure the solve used; it is compared with μ p(u), p(u) of eq. (13) at the final u (for
    the outer loop the two pressures differ by the last pressure change, < ε_p). Stick and slip
    are the model's (|ū| ≥ ε, or the active set of exact friction). ``slip_misalignment`` is
    assessed where the slip is at least ε (a smaller slip has no reliable direction):
    1 − (−σ_T·ū)/(|σ_T||ū|) is 0 when the slip opposes the traction, ū = −γ σ_T with γ > 0.
    """
    comm = model.mesh.comm
    prm = model.params
    sigma = model.coulomb_traction()
    slip = model.slip
    p_u = fem.Function(model.P)
    model.update_pressure(p_u)
    bound = model.friction_law.bound(model, p_u)
    size = ufl.sqrt(ufl.dot(sigma, sigma))
    ratio = ufl.conditional(ufl.gt(bound, 0.0), size / ufl.max_value(bound, 1e-300), 0.0)
    sliding = model.sliding()
    assessed = ufl.And(ufl.gt(sliding, 0.5), ufl.ge(ufl.dot(slip, slip), prm.eps**2))
    cosine = -ufl.dot(sigma, slip) / (
        ufl.max_value(size, 1e-150) * ufl.sqrt(ufl.max_value(ufl.dot(slip, slip), 1e-300))
    )
    # the three checks at the points in one interpolation (one pass over the cells)
    points = friction_points(model, shape=(3,))
    checks = ufl.as_vector(
        [
            ratio,
            ufl.conditional(assessed, 1.0 - cosine, 0.0),
            (1.0 - sliding) * ufl.sqrt(ufl.dot(slip, slip)),
        ]
    )
    n = points.dofmap.index_map.size_local
    ratios, misalignment, stick_slip = (
        interpolate(points, checks, "check").x.array.reshape(-1, 3)[:n].T
    )
    dxf = model.dx_friction
    area = _sum(comm, fem.form(fem.Constant(model.mesh, 1.0) * dxf))
    slip_fraction = _sum(comm, fem.form(sliding * dxf)) / area
    return {
        "max_traction_ratio": comm.allreduce(float(ratios.max(initial=0.0)), MPI.MAX),
        "stick_fraction": _sum(comm, fem.form((1.0 - sliding) * dxf)) / area,
        "slip_fraction": slip_fraction,
        "slip_misalignment": comm.allreduce(float(misalignment.max(initial=0.0)), MPI.MAX),
        "max_stick_slip": comm.allreduce(float(stick_slip.max(initial=0.0)), MPI.MAX),
        "points": "vertices" if model.nodal else "quadrature",
    }


# --- fields -----------------------------------------------------------------------------------


def interpolate(space: fem.FunctionSpace, expr, name: str) -> fem.Function:
    """A Function of ``space`` interpolating the UFL expression ``expr``."""
    f = fem.Function(space, name=name)
    f.interpolate(fem.Expression(expr, space.element.interpolation_points()))
    f.x.scatter_forward()
    return f


def _owned(f: fem.Function, space: fem.FunctionSpace) -> np.ndarray:
    """The values of ``f`` at the dofs this rank owns."""
    index_map = space.dofmap.index_map
    return f.x.array[: index_map.size_local * space.dofmap.index_map_bs]


def shear_angle_field(model: TwoLayerModel) -> fem.Function:
    """φ in degrees at the cell centres (DG0)."""
    from .model import shear_angle

    return interpolate(model.Q, shear_angle(model.u1, model.u2, R=model.R), "shear_angle")


# The fields of a solution, by the names they carry in every file (no spaces, so that ParaView,
# meshio and adios4dolfinx read them back), with their units; docs/api.md has the same table.
FIELD_UNITS = {
    "u1": "mm, layer 1 (weft) displacement",
    "u2": "mm, layer 2 (warp) displacement",
    "slip": "mm, the slip vector u1 - u2",
    "sliding": "1 where the layers slide (the model's stick/slip test at the node), 0 where "
    "they stick",
    "p": "MPa, the contact pressure",
    "shear_angle": "degrees, the shear angle phi between the layers' fibres (per cell)",
    "sigma_T": "MPa, the friction traction on layer 1",
}


def fields(model: TwoLayerModel) -> list[fem.Function]:
    """The fields written for ParaView and the checkpoint, named as in :data:`FIELD_UNITS`."""
    u1 = interpolate(model.W, model.u1, "u1")
    u2 = interpolate(model.W, model.u2, "u2")
    bar = interpolate(model.W, model.slip, "slip")
    indicator = interpolate(model.N, model.sliding(), "sliding")
    p = model.p.copy()
    p.name = "p"
    phi = shear_angle_field(model)
    traction = interpolate(model.W, model.coulomb_traction(), "sigma_T")
    return [u1, u2, bar, indicator, p, phi, traction]


def solution_fields(model) -> list[fem.Function]:
    """The fields of ``model`` for ParaView: its own ``output_fields()`` (a model in space has
    them), else :func:`fields`."""
    own = getattr(model, "output_fields", None)
    return own() if own is not None else fields(model)
