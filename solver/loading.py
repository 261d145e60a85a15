"""Loading: the typed items of ``[loading]``, and the boundary conditions and work they give.

:class:`Loading` is built once from the configuration (:meth:`Loading.from_config`); the model
asks it for its Dirichlet conditions and the external work.  Two ways to apply it:

* :class:`FixedValues`: the prescribed values themselves (the static problem);
* :class:`LoadFactor`: t times them, t a load factor raised by a quasi-static driver (or a
  prescribed motion at t), with the external work scaled by t.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI

from .meshing import Plate

if TYPE_CHECKING:
    from .model import TwoLayerModel

# A prescribed motion: (load factor t, points x of shape (3, n)) -> displacement (2, n).
Motion = Callable[[float, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Dirichlet:
    """u^α_j = value[j] on ``boundary`` for α in ``layers`` (None: component j is free)."""

    boundary: str
    layers: tuple[int, ...]
    value: tuple[float | None, ...]


@dataclass(frozen=True)
class Traction:
    """A traction t = value (N/mm) on ``boundary``, applied to each layer of ``layers``."""

    boundary: str
    layers: tuple[int, ...]
    value: tuple[float, float]


@dataclass(frozen=True)
class Loading:
    """The Dirichlet and traction items of ``[loading]``."""

    dirichlet: tuple[Dirichlet, ...]
    traction: tuple[Traction, ...]

    @classmethod
    def from_config(cls, loading: dict[str, Any]) -> Loading:
        """From the validated ``cfg["loading"]`` table."""
        return cls(
            dirichlet=tuple(
                Dirichlet(
                    boundary=item["boundary"],
                    layers=tuple(item["layers"]),
                    value=tuple(None if v is None else float(v) for v in item["value"]),
                )
                for item in loading["dirichlet"]
            ),
            traction=tuple(
                Traction(
                    boundary=item["boundary"],
                    layers=tuple(item["layers"]),
                    value=(float(item["value"][0]), float(item["value"][1])),
                )
                for item in loading["traction"]
            ),
        )

    def fixed_by_both_layers(self, plate: Plate, comp: int) -> np.ndarray:
        """The facets where component ``comp`` of both layers is prescribed."""
        fixed: list[set[int]] = [set(), set()]
        for item in self.dirichlet:
            if item.value[comp] is None:
                continue
            for layer in item.layers:
                fixed[layer - 1].update(plate.facets(item.boundary).tolist())
        return np.array(sorted(fixed[0] & fixed[1]), dtype=np.int32)

    def work(self, model: TwoLayerModel) -> ufl.Form:
        """Σ_α ∫_Γ t^α·u^α ds of the tractions on the plate's tagged boundaries."""
        zero = fem.Constant(model.mesh, default_scalar_type(0.0))
        work = zero * ufl.dot(model.u1, model.u1) * model.dx  # keeps the form non-empty
        if model.body_forces is not None:
            for f, ui in zip(model.body_forces, (model.u1, model.u2), strict=True):
                work = work + ufl.dot(f, ui) * model.dx
        plate = model.plate
        for item in self.traction:
            if item.boundary not in plate.tags:
                continue
            t = ufl.as_vector([item.value[0], item.value[1]])
            for layer in item.layers:
                ui = (model.u1, model.u2)[layer - 1]
                work = work + ufl.dot(t, ui) * model.ds(plate.tags[item.boundary])
        return work


class FixedValues:
    """The prescribed values as constants, one condition per item, layer and component."""

    def bcs(self, model: TwoLayerModel, loading: Loading) -> list[fem.DirichletBC]:
        fdim = model.mesh.topology.dim - 1
        bcs = []
        for item in loading.dirichlet:
            facets = model.plate.facets(item.boundary)
            for layer in item.layers:
                for comp, value in enumerate(item.value):
                    if value is None:  # "free"
                        continue
                    sub = model.component_space(layer, comp)
                    dofs = fem.locate_dofs_topological(sub, fdim, facets)
                    bcs.append(fem.dirichletbc(default_scalar_type(value), dofs, sub))
        return bcs

    def external(self, work: ufl.Form) -> ufl.Form:
        """The external work as the energy takes it."""
        return work


class LoadFactor(FixedValues):
    """One condition on all constrained dofs, valued by g = t g₁ (or the motion ``path`` at t);
    the external work is scaled by t.  A membrane (``components`` = 3) is held at z = 0 where
    its in-plane components are prescribed, and has no condition if nothing is prescribed."""

    def __init__(self, *, path: Motion | None = None, components: int = 2) -> None:
        self.path = path
        self.components = components
        self.load: fem.Constant | None = None

    def bcs(self, model: TwoLayerModel, loading: Loading) -> list[fem.DirichletBC]:
        self.load = fem.Constant(model.mesh, default_scalar_type(0.0))
        self.g = fem.Function(model.V, name="boundary values")
        self.g_final = fem.Function(model.V)
        fdim = model.mesh.topology.dim - 1
        constrained = [np.zeros(0, dtype=np.int32)]
        extra = (0.0,) * (self.components - 2)  # z = 0 for a membrane
        for item in loading.dirichlet:
            facets = model.plate.facets(item.boundary)
            for layer in item.layers:
                for comp, value in enumerate((*item.value, *extra)):
                    if value is None:  # "free"
                        continue
                    sub = model.component_space(layer, comp)
                    dofs = fem.locate_dofs_topological(sub, fdim, facets)
                    self.g_final.x.array[dofs] = value
                    constrained.append(dofs)
        dofs = np.unique(np.concatenate(constrained)).astype(np.int32)
        if self.components == 3 and model.mesh.comm.allreduce(len(dofs), MPI.SUM) == 0:
            return []
        return [fem.dirichletbc(self.g, dofs)]

    def external(self, work: ufl.Form) -> ufl.Form:
        return self.load * work

    def set(self, t: float) -> None:
        """Boundary values and external loads at load factor t."""
        self.load.value = t
        if self.path is None:
            self.g.x.array[:] = t * self.g_final.x.array
        else:
            for a in range(2):
                self.g.sub(a).interpolate(lambda x: self.path(t, x))
        self.g.x.scatter_forward()
