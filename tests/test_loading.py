"""The loading specs (solver/loading.py): typed items from [loading], the boundary conditions of
fixed values and of a load factor on the same dofs, and the facets both layers hold."""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from solver import config, forming, loading, meshing
from solver.model import TwoLayerModel

COMM = MPI.COMM_WORLD


def _cfg(**overrides) -> config.Config:
    return config.load("paper-slip").with_overrides({"plate.nx": 4, "plate.ny": 2, **overrides})


def _plate(cfg: config.Config) -> meshing.Plate:
    return meshing.from_config(cfg["plate"], comm=COMM)


def test_items_are_typed() -> None:
    cfg = config.load("paper-slip").with_overrides(
        {
            "loading.dirichlet": [
                {"boundary": "clamped", "layers": [1, 2], "value": [0, "free"]},
                {"boundary": "loaded", "layers": [2], "value": [5.0, 0.0]},
            ],
            "loading.traction": [{"boundary": "loaded", "layers": [1], "value": [1.0, 0.0]}],
        }
    )
    spec = loading.Loading.from_config(cfg["loading"])
    assert spec.dirichlet == (
        loading.Dirichlet(boundary="clamped", layers=(1, 2), value=(0.0, None)),
        loading.Dirichlet(boundary="loaded", layers=(2,), value=(5.0, 0.0)),
    )
    assert spec.traction == (loading.Traction(boundary="loaded", layers=(1,), value=(1.0, 0.0)),)
    plate = _plate(cfg)
    # x: clamped holds both layers, loaded only layer 2; y: nothing holds both on clamped
    both_x = spec.fixed_by_both_layers(plate, 0)
    assert np.array_equal(both_x, np.sort(plate.facets("clamped")))
    assert spec.fixed_by_both_layers(plate, 1).size == 0


def _values_on(bcs, size: int) -> np.ndarray:
    """The prescribed values, NaN off the constrained dofs."""
    out = np.full(size, np.nan)
    for bc in bcs:
        dofs, _ = bc.dof_indices()
        values = np.zeros(size)
        bc.set(values)
        out[dofs] = values[dofs]
    return out


def _by_point(model: TwoLayerModel, values: np.ndarray) -> np.ndarray:
    """The owned ``values`` of u's dofs ordered by layer, component and point: the same order
    whatever the layout (the blocked 4-component field, or the mixed space of forming)."""
    out = []
    for layer in (1, 2):
        for comp in (0, 1):
            space, dofs = model.component_space(layer, comp).collapse()
            n = space.dofmap.index_map.size_local
            x = space.tabulate_dof_coordinates()[:n]
            out.append(values[np.asarray(dofs)[:n]][np.lexsort((x[:, 1], x[:, 0]))])
    return np.concatenate(out)


@pytest.mark.parametrize("t", [0.25, 1.0])
def test_load_factor_is_t_times_the_fixed_values(t: float) -> None:
    """A load factor t prescribes t g on exactly the dofs that the fixed values prescribe g."""
    cfg = _cfg()
    plate = _plate(cfg)
    fixed = TwoLayerModel(plate, cfg)
    model = forming.FormingModel(plate, cfg)
    model.set_load(t)
    want, got = (_by_point(m, _values_on(m.bcs, m.u.x.array.size)) for m in (fixed, model))
    assert np.array_equal(np.isnan(want), np.isnan(got))
    held = ~np.isnan(want)
    assert COMM.allreduce(int(held.sum()), op=MPI.SUM) > 0
    assert np.allclose(got[held], t * want[held], rtol=0, atol=1e-14)
    assert float(model.load.value) == t


def test_traction_work_is_scaled_by_the_load_factor() -> None:
    """∫ t·u ds of a traction on 'loaded', at u = 1 along x: the length of the edge times t_x,
    and the load factor's share of it."""
    cfg = _cfg(**{"loading.traction": [{"boundary": "loaded", "layers": [1], "value": [2.0, 0.0]}]})
    plate = _plate(cfg)
    for model, factor in (
        (TwoLayerModel(plate, cfg), 1.0),
        (forming.FormingModel(plate, cfg), 0.5),
    ):
        model.set_layers(*(fem.Constant(model.mesh, np.array(v)) for v in ([1.0, 0.0], [0.0, 0.0])))
        if factor != 1.0:
            model.set_load(factor)
        work = model.supports.external(model.external)
        value = COMM.allreduce(fem.assemble_scalar(fem.form(work)), op=MPI.SUM)
        assert value == pytest.approx(factor * 2.0 * cfg["plate"]["width"], rel=1e-12)
