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


def _interpolator(space: fem.FunctionSpace, source_space: fem.FunctionSpace):
    """``onto(source)``: a Function of ``source_space`` (on another mesh) interpolated into
    ``space``.  The point location, most of the cost, is done once for every source."""
    mesh = space.mesh
    cells = np.arange(mesh.topology.index_map(mesh.topology.dim).size_local, dtype=np.int32)
    data = fem.create_interpolation_data(space, source_space, cells, padding=PADDING)

    def onto(source: fem.Function, target: fem.Function | None = None) -> fem.Function:
        target = fem.Function(space) if target is None else target
        target.interpolate_nonmatching(source, cells, data)
        target.x.scatter_forward()
        return target

    return onto


def _extra_fields(model: TwoLayerModel) -> list[fem.Function]:
    """The fields of the mixed space after u¹ and u² (λ, p), collapsed; none if blocked."""
    if model.blocked:
        return []
    return [model.u.sub(i).collapse() for i in range(2, model.V.num_sub_spaces)]


def carry_state(old: TwoLayerModel) -> Callable[[TwoLayerModel], None]:
    """``initial(model)``: sets the model's (u, p) from ``old``'s solution on another mesh."""
    # both blocked (the 4-component field of the same element): u in one interpolation
    whole = old.u if old.blocked else None
    layers = [] if old.blocked else [old.layer_displacement(a, f"u{a}") for a in (1, 2)]
    extra = _extra_fields(old)

    def initial(model: TwoLayerModel) -> None:
        same = whole is not None and model.V.ufl_element() == whole.function_space.ufl_element()
        if same and model.blocked:
            _interpolator(model.V, whole.function_space)(whole, model.u)
        else:
            sources = layers or [old.layer_displacement(a, f"u{a}") for a in (1, 2)]
            onto = _interpolator(model.W, sources[0].function_space)
            model.set_layers(*(onto(layer) for layer in sources))
        if not model.blocked:
            mine = _extra_fields(model)
            if len(mine) == len(extra):
                for i, (source, like) in enumerate(zip(extra, mine, strict=True), start=2):
                    onto = _interpolator(like.function_space, source.function_space)
                    model.u.sub(i).interpolate(onto(source))
        model.u.x.scatter_forward()
        model.update_pressure(model.p)

    return initial
