"""A solution gathered on rank 0 for drawing: nodes and cells in a canonical order.

Under MPI the solution is gathered to rank 0 and drawn there only; the gathered nodes and cells
are put in a canonical order (by coordinates), so that the pictures do not depend on the number
of ranks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .style import VTK_QUAD, VTK_TRIANGLE

__all__ = ["Gathered", "gather"]


@dataclass
class Gathered:
    """A solution on rank 0: nodes and cells in canonical order, nodal u¹, u², cell p and φ."""

    points: np.ndarray  # (n, 2) mm
    cells: np.ndarray  # (m, k) node indices, VTK order (counter-clockwise)
    u1: np.ndarray  # (n, 2) mm
    u2: np.ndarray  # (n, 2) mm
    p: np.ndarray  # (m,) MPa, DG0
    phi: np.ndarray  # (m,) degrees, DG0
    theta: float  # degrees
    eta: float
    mu: float
    eps: float
    clamped: np.ndarray  # node indices on x = 0
    loaded: np.ndarray  # node indices on x = L
    sliding: np.ndarray | None = None  # (n,) 1 where the layers slide (model.sliding()), else 0
    slip_area: float = 0.0  # slip_area_fraction of summary.json (area, at quadrature points)

    @property
    def slip(self) -> np.ndarray:
        """|u¹ − u²| at the nodes."""
        return np.linalg.norm(self.u1 - self.u2, axis=1)

    @property
    def cell_type(self) -> int:
        return VTK_QUAD if self.cells.shape[1] == 4 else VTK_TRIANGLE

    def nodal(self, cell_values: np.ndarray) -> np.ndarray:
        """A cell field averaged onto the nodes (mean over the cells around each node)."""
        total = np.zeros(len(self.points))
        count = np.zeros(len(self.points))
        for j in range(self.cells.shape[1]):
            np.add.at(total, self.cells[:, j], cell_values)
            np.add.at(count, self.cells[:, j], 1.0)
        return total / np.maximum(count, 1.0)


def gather(model) -> Gathered | None:
    """Collect the solution of ``model`` on rank 0 (None on the other ranks).  Collective.

    Args:
        model: a plane two-layer model (:class:`solver.model.TwoLayerModel`, u^α ∈ R²).
    """
    import ufl
    from dolfinx import plot

    from ..postprocess import interpolate, shear_angle_field, slip_area_fraction

    comm = model.mesh.comm
    W, Q = model.W, model.p.function_space
    u1 = interpolate(W, model.u1, "u1")
    u2 = interpolate(W, model.u2, "u2")
    # the stick/slip test of the model (the indicator of fields.xdmf), on u's nodes
    sliding = interpolate(W, ufl.as_vector([model.sliding(), 0.0]), "sliding")
    phi = shear_angle_field(model)
    topology, _, x = plot.vtk_mesh(W)  # owned cells, VTK node order, local node numbers
    imap = W.dofmap.index_map
    n_owned = imap.size_local
    gid = imap.local_to_global(np.arange(n_owned + imap.num_ghosts, dtype=np.int32))
    k = W.dofmap.dof_layout.num_dofs
    local_cells = topology.reshape(-1, k + 1)[:, 1:]
    n_cells = model.mesh.topology.index_map(2).size_local
    if Q.ufl_element().embedded_superdegree != 0:  # a nodal p (the vertex rule): per cell
        from dolfinx import fem

        cell_p = fem.Function(fem.functionspace(model.mesh, ("DG", 0)))
        cell_p.interpolate(model.p)  # its value at the cell's centre
    else:
        cell_p = model.p
    cell_dofs = cell_p.function_space.dofmap.list[:n_cells, 0]
    phi_dofs = phi.function_space.dofmap.list[:n_cells, 0]
    mine = (
        gid[:n_owned],
        x[:n_owned, :2],
        u1.x.array.reshape(-1, 2)[:n_owned],
        u2.x.array.reshape(-1, 2)[:n_owned],
        sliding.x.array.reshape(-1, 2)[:n_owned, 0],
        gid[local_cells],
        cell_p.x.array[cell_dofs],
        phi.x.array[phi_dofs],
    )
    slip_area = slip_area_fraction(model)  # collective: before rank 0 goes its own way
    parts = comm.gather(mine, root=0)
    if comm.rank != 0:
        return None
    ids, xs, a1, a2, sl, cells, p, ph = (np.concatenate(c) for c in zip(*parts, strict=True))
    n = imap.size_global
    points, v1, v2, slides = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2)), np.empty(n)
    points[ids], v1[ids], v2[ids], slides[ids] = xs, a1, a2, sl
    # canonical order: nodes by (y, x), cells by their centres
    size = np.ptp(points, axis=0).max()
    key = np.round(points / size, 9)
    order = np.lexsort((key[:, 0], key[:, 1]))
    rank_of = np.empty(n, dtype=np.int64)
    rank_of[order] = np.arange(n)
    points, v1, v2, slides = points[order], v1[order], v2[order], slides[order]
    cells = rank_of[cells]
    centre = np.round(points[cells].mean(axis=1) / size, 9)
    corder = np.lexsort((centre[:, 0], centre[:, 1]))
    xmin, xmax = points[:, 0].min(), points[:, 0].max()
    tol = 1e-9 * size
    prm = model.params
    return Gathered(
        points=points,
        cells=cells[corder],
        u1=v1,
        u2=v2,
        p=p[corder],
        phi=ph[corder],
        theta=float(np.degrees(prm.theta.value)),
        eta=float(prm.eta.value),
        mu=float(prm.mu.value),
        eps=float(prm.eps.value),
        clamped=np.flatnonzero(np.abs(points[:, 0] - xmin) < tol),
        loaded=np.flatnonzero(np.abs(points[:, 0] - xmax) < tol),
        sliding=slides,
        slip_area=slip_area,
    )
