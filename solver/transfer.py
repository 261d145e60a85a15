"""A solution carried to another mesh of the same plate, as the initial guess of a new solve.

Adaptive refinement (:mod:`solver.adaptivity`) and nested iteration (:mod:`solver.sequencing`)
both start Newton on a new mesh from the solution on the previous one.  The layers' displacements
u¹ and u² are interpolated between the non-matching meshes (``interpolate_nonmatching``, which
works on any number of ranks), whatever the layout of each model's unknowns (the mixed space or
the blocked 4-component field, see :mod:`solver.linear`).  Extra fields of the mixed space (the
friction force λ of exact friction, the pressure of the coupled formulation) are carried too when
both models have them; the frozen pressure of the outer loop is recomputed as p(u) (§5.2).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from dolfinx import fem

from .model import TwoLayerModel

PADDING = 1e-10  # the tolerance of the point location, relative to the cell size


def _onto(space: fem.FunctionSpace, source: fem.Function) -> fem.Function:
    """source, a Function on another mesh, interpolated into ``space``."""
    mesh = space.mesh
    cells = np.arange(mesh.topology.index_map(mesh.topology.dim).size_local, dtype=np.int32)
    data = fem.create_interpolation_data(space, source.function_space, cells, padding=PADDING)
    target = fem.Function(space)
    target.interpolate_nonmatching(source, cells, data)
    target.x.scatter_forward()
    return target


def _extra_fields(model: TwoLayerModel) -> list[fem.Function]:
    """The fields of the mixed space after u¹ and u² (λ, p), collapsed; none if blocked."""
    if model.blocked:
        return []
    return [model.u.sub(i).collapse() for i in range(2, model.V.num_sub_spaces)]


def carry_state(old: TwoLayerModel) -> Callable[[TwoLayerModel], None]:
    """``initial(model)``: sets the model's (u, p) from ``old``'s solution on another mesh."""
    layers = [old.layer_displacement(a, f"u{a}") for a in (1, 2)]
    extra = _extra_fields(old)

    def initial(model: TwoLayerModel) -> None:
        model.set_layers(*(_onto(model.W, layer) for layer in layers))
        if not model.blocked:
            mine = _extra_fields(model)
            if len(mine) == len(extra):
                for i, (source, like) in enumerate(zip(extra, mine, strict=True), start=2):
                    model.u.sub(i).interpolate(_onto(like.function_space, source))
        model.u.x.scatter_forward()
        model.update_pressure(model.p)

    return initial
