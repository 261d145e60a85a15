"""The plate mesh: sizes and boundary groups of meshes/plate.geo, and a user's .msh."""

from __future__ import annotations

import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from solver import config, meshing, simulation

COMM = MPI.COMM_WORLD


def _global(n_local: int) -> int:
    return COMM.allreduce(n_local, op=MPI.SUM)


@pytest.mark.parametrize(("cell", "per_quad"), [("quadrilateral", 1), ("triangle", 2)])
def test_structured_plate_sizes_and_groups(cell: str, per_quad: int) -> None:
    """nx × ny cells (two triangles per quad), (nx+1)(ny+1) nodes, Γ₀ and Γ₁ of length W."""
    nx, ny, length, width = 9, 5, 450.0, 250.0
    plate = meshing.build(length=length, width=width, nx=nx, ny=ny, cell=cell, comm=COMM)
    mesh = plate.mesh
    tdim = mesh.topology.dim
    assert mesh.topology.index_map(tdim).size_global == per_quad * nx * ny
    assert mesh.geometry.index_map().size_global == (nx + 1) * (ny + 1)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=plate.facet_tags)
    one = fem.Constant(mesh, 1.0)
    for name, expected in (
        ("clamped", width),
        ("loaded", width),
        ("bottom", length),
        ("top", length),
    ):
        measured = COMM.allreduce(
            fem.assemble_scalar(fem.form(one * ds(plate.tags[name]))), op=MPI.SUM
        )
        assert measured == pytest.approx(expected, rel=1e-12)
    area = COMM.allreduce(fem.assemble_scalar(fem.form(one * ufl.dx(domain=mesh))), op=MPI.SUM)
    assert area == pytest.approx(length * width, rel=1e-12)


def test_a_users_msh_gives_the_generated_plate_answer(tmp_path_factory) -> None:
    """The same plate written to a .msh by gmsh and read back (--mesh) solves to the same
    summary as the plate meshed from meshes/plate.geo."""
    import gmsh

    folder = COMM.bcast(str(tmp_path_factory.mktemp("msh")) if COMM.rank == 0 else None)
    path = f"{folder}/plate.msh"
    if COMM.rank == 0:
        gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        for name, value in (("L", 450.0), ("W", 250.0), ("nx", 17), ("ny", 10), ("quads", 1)):
            gmsh.parser.setNumber(name, [float(value)])
        gmsh.merge(str(meshing.geometry_file()))
        gmsh.model.mesh.generate(2)
        gmsh.write(path)
        gmsh.finalize()
    COMM.barrier()
    base = config.load("paper-slip").with_overrides({"plate.nx": 17, "plate.ny": 10})
    generated = simulation.run(base, quiet=True).summary
    read = simulation.run(base.with_overrides({"plate.mesh_file": path}), quiet=True).summary
    assert read["dofs"] == generated["dofs"]
    assert read["slip_area_fraction"] > 0.05  # a sliding case: the comparison is not trivial
    for key in ("slip_area_fraction", "max_slip", "elastic_energy", "friction_dissipation"):
        assert read[key] == pytest.approx(generated[key], rel=1e-8)
    assert read["reaction_right"]["x"] == pytest.approx(generated["reaction_right"]["x"], rel=1e-10)


def test_a_msh_with_a_surface_outside_the_plate(tmp_path_factory) -> None:
    """Nodes of a meshed surface outside the physical groups are left out: the plate has the
    cells and the area of its physical surface alone (DOLFINx aborts MPI on a node of no cell)."""
    import gmsh

    folder = COMM.bcast(str(tmp_path_factory.mktemp("extra")) if COMM.rank == 0 else None)
    path = f"{folder}/extra.msh"
    cells = None
    if COMM.rank == 0:
        gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        plate = gmsh.model.occ.addRectangle(0, 0, 0, 450, 250)
        gmsh.model.occ.addRectangle(0, 300, 0, 450, 50)  # a meshed surface of no group
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [plate], name="plate")
        for name, x in (("clamped", 0.0), ("loaded", 450.0)):
            curves = [
                t
                for _, t in gmsh.model.getEntities(1)
                if abs(gmsh.model.occ.getCenterOfMass(1, t)[0] - x) < 1e-9
                and gmsh.model.occ.getCenterOfMass(1, t)[1] < 250
            ]
            gmsh.model.addPhysicalGroup(1, curves, name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 40.0)
        gmsh.model.mesh.generate(2)
        cells = sum(len(tags) for tags in gmsh.model.mesh.getElements(2, plate)[1])
        gmsh.write(path)
        gmsh.finalize()
    cells = COMM.bcast(cells, root=0)
    built = meshing.build(length=450.0, width=250.0, nx=1, ny=1, mesh_file=path, comm=COMM)
    mesh = built.mesh
    assert mesh.topology.index_map(2).size_global == cells
    area = COMM.allreduce(fem.assemble_scalar(fem.form(1.0 * ufl.dx(domain=mesh))), op=MPI.SUM)
    assert area == pytest.approx(450.0 * 250.0, rel=1e-12)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=built.facet_tags)
    loaded = fem.form(fem.Constant(mesh, 1.0) * ds(built.tags["loaded"]))
    assert COMM.allreduce(fem.assemble_scalar(loaded), op=MPI.SUM) == pytest.approx(250.0)
