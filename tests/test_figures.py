"""Pictures, the gathered solution behind them, and the ParaView files (serial and 2 ranks)."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, cli, mpirun
from mpi4py import MPI

from solver import config, figures, results, simulation, studies

SMALL = {"plate.nx": 12, "plate.ny": 6}
# θ = 45°, η = 1 MPa on the 12 x 6 mesh: about half of the plate slides (stick and slip both)
STICK_SLIP = {**SMALL, "material.theta": 45.0, "contact.eta": 1.0}
FIELD_PICTURES = ("pressure_surface", "pressure_contour", "slip", "shear_angle")


def shared_tmpdir(comm: MPI.Comm) -> Path:
    """One temporary folder for all ranks (pytest's tmp_path differs between ranks)."""
    path = tempfile.mkdtemp(prefix="warpweft-fig-") if comm.rank == 0 else None
    return Path(comm.bcast(path, root=0))


@pytest.fixture(scope="module")
def sim():
    cfg = config.load("paper-slip").with_overrides(STICK_SLIP)
    return simulation.run(cfg, comm=MPI.COMM_WORLD, quiet=True)


@pytest.fixture(scope="module")
def gallery():
    """studies.gallery on the small mesh, one θ and short studies: every kind of picture."""
    comm = MPI.COMM_WORLD
    out = shared_tmpdir(comm) / "gallery"
    record = studies.gallery(
        out,
        comm=comm,
        overrides=SMALL,
        thetas=(45.0,),
        etas=(0.3, 1.0, 1870.0),
        epss=(1e-3, 1e-5),
        quiet=True,
    )
    return out, record


def png_is_a_picture(path: Path) -> None:
    """The file is a PNG with more than one colour and a pixel variance well above zero."""
    from PIL import Image

    assert path.is_file(), path
    rgb = np.asarray(Image.open(path).convert("RGB"))
    assert rgb.shape[0] > 300 and rgb.shape[1] > 300
    image = rgb.astype(float)
    r, g, b = (rgb[..., i].astype(np.int32) for i in range(3))
    packed = (r << 16) | (g << 8) | b
    colours = np.unique(packed)
    assert len(colours) > 16, f"{path.name}: {len(colours)} colours"
    assert image.var() > 100.0, f"{path.name}: pixel variance {image.var():.1f}"


# --- the gathered solution --------------------------------------------------------------------


def test_gathered_fields_are_the_summary_fields(sim):
    data = figures.gather(sim.model)
    if MPI.COMM_WORLD.rank > 0:
        assert data is None
        return
    s = sim.summary
    imap = sim.model.W.dofmap.index_map
    assert data.points.shape == (imap.size_global, 2)
    assert len(data.cells) == sim.model.mesh.topology.index_map(2).size_global
    assert data.cell_type == figures.VTK_QUAD
    assert (data.p.min(), data.p.max()) == (s["pressure"]["min"], s["pressure"]["max"])
    assert data.slip.max() == s["max_slip"]
    phi = s["shear_angle_deg"]
    assert (data.phi.min(), data.phi.max()) == (phi["min"], phi["max"])
    # the clamped edge does not move; the loaded edge moves by the prescribed (5, 0) mm
    assert np.all(data.u1[data.clamped] == 0.0) and np.all(data.u2[data.clamped] == 0.0)
    for u in (data.u1, data.u2):
        assert np.allclose(u[data.loaded], [5.0, 0.0])
    # cells are counter-clockwise (VTK order): positive signed areas
    x = data.points[data.cells]
    area = 0.5 * np.sum(
        x[:, :, 0] * np.roll(x[:, :, 1], -1, axis=1) - np.roll(x[:, :, 0], -1, axis=1) * x[:, :, 1],
        axis=1,
    )
    assert np.all(area > 0) and np.isclose(area.sum(), s["area"])
    # both stick and slip are present, so the pictures show a stick/slip boundary
    assert 0.0 < data.sliding.mean() < 1.0
    # the deformed picture quotes the summary's measure of sliding: an area, not a node count
    assert data.slip_area == s["slip_area_fraction"]


def test_gathered_solution_does_not_depend_on_the_ranks(sim):
    """Rank 0 solves the same case alone: its gathered solution equals the distributed one."""
    comm = MPI.COMM_WORLD
    data = figures.gather(sim.model)
    if comm.rank != 0:
        return
    alone = simulation.run(sim.cfg, comm=MPI.COMM_SELF, quiet=True)
    ref = figures.gather(alone.model)
    assert np.abs(ref.points - data.points).max() < 1e-12 * np.ptp(ref.points)
    assert np.array_equal(ref.cells, data.cells)
    scale = np.abs(ref.u1).max()
    assert np.abs(ref.u1 - data.u1).max() < 1e-7 * scale
    assert np.abs(ref.u2 - data.u2).max() < 1e-7 * scale
    assert np.abs(ref.p - data.p).max() < 1e-9 * ref.p.max()


def test_magnification_separates_only_sliding_nodes(sim):
    data = figures.gather(sim.model)
    if data is None:
        return
    m, ms = figures.magnification(data)
    size = np.ptp(data.points, axis=0).max()
    h = size / 12
    assert 0.05 * size <= m * np.linalg.norm(0.5 * (data.u1 + data.u2), axis=1).max() <= 0.15 * size
    assert ms >= m
    stick = data.sliding == 0.0
    assert ms * data.slip[stick].max() <= 0.02 * h  # sticking nodes: no visible separation
    assert ms * data.slip.max() > 0.1 * h  # sliding nodes: visibly duplicated lines


# --- the pictures -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "lo, hi",
    [
        (0.0, 0.07984545327696427),  # slip at θ = 30°, η = 1.87 MPa
        (1.8737372588673242, 1.8844827149407006),  # p at η = 1.87 MPa
        (1879.027394248219, 1880.518034322643),  # p at η = 1870 MPa
        (0.0, 7.05518288123992e-09),  # slip where everything sticks
        (-1.0732294374669933, -0.45843189478943375),  # φ in degrees
        (-0.20871975014916228, 0.20871975014915498),
    ],
)
@pytest.mark.parametrize("n", [6, 8, 14])
def test_round_ticks(lo, hi, n):
    """Colour bars and contour lines are labelled at round values, written as they are."""
    ticks, fmt = figures.round_ticks(lo, hi, n=n)
    assert 3 <= len(ticks) <= n + 1
    assert np.all(ticks >= lo - 1e-9 * (hi - lo)) and np.all(ticks <= hi + 1e-9 * (hi - lo))
    steps = np.diff(ticks)
    assert np.allclose(steps, steps[0], rtol=1e-9, atol=0)
    mantissa = steps[0] / 10.0 ** np.floor(np.log10(steps[0]) + 1e-9)
    assert min(abs(mantissa - m) for m in (1.0, 2.0, 5.0)) < 1e-9, steps[0]
    labels = [fmt % t for t in ticks]
    assert len(set(labels)) == len(labels)  # distinct
    assert len({len(label.lstrip("-")) for label in labels}) == 1  # the same digits on each
    for label, tick in zip(labels, ticks, strict=True):
        assert float(label) == pytest.approx(tick, rel=1e-12, abs=1e-12 * (hi - lo)), label
        assert len(label.lstrip("-").replace(".", "").lstrip("0")) <= 6, label  # no 0.015969


def test_colour_bar_labels_are_the_round_ticks():
    """The scalar bar of a picture uses round_ticks' values and format, not n evenly spaced
    labels between the extremes."""
    if MPI.COMM_WORLD.rank > 0:
        return
    pv = figures._pv()
    pl = figures._plotter()
    lo, hi = 1.8737372588673242, 1.8844827149407006
    grid = pv.ImageData(dimensions=(3, 3, 1))
    grid.point_data["p"] = np.linspace(lo, hi, grid.n_points)
    pl.add_mesh(grid, scalars="p", clim=(lo, hi), scalar_bar_args=figures._bar("p [MPa]"))
    figures._finish_bar(pl, lo, hi)
    ticks, fmt = figures.round_ticks(lo, hi, n=8)
    (bar,) = pl.scalar_bars.values()
    assert bar.GetUseCustomLabels()
    values = bar.GetCustomLabels()
    assert [values.GetValue(i) for i in range(values.GetNumberOfTuples())] == list(ticks)
    assert bar.GetLabelFormat() == fmt == "%.3f"
    pl.close()


def test_case_pictures_ranges_are_field_min_max(sim):
    comm = MPI.COMM_WORLD
    out = shared_tmpdir(comm)
    ranges = figures.render(sim.model, out, tag="theta45_test", case="paper-slip", mesh=True)
    s = sim.summary
    p = (s["pressure"]["min"], s["pressure"]["max"])
    assert ranges["pressure_surface_theta45_test.png"] == p
    assert ranges["pressure_contour_theta45_test.png"] == p
    lo, hi = ranges["slip_theta45_test.png"]
    assert lo == 0.0 and hi == s["max_slip"]  # the clamped edge: no slip
    phi = s["shear_angle_deg"]
    assert ranges["shear_angle_theta45_test.png"] == (phi["min"], phi["max"])
    assert ranges["deformed_theta45_test.png"] == (0.0, 1.0)  # the slip indicator
    if comm.rank == 0:
        for name in [*ranges, "mesh.png"]:
            png_is_a_picture(out / name)


def test_gallery_writes_every_picture(gallery):
    out, record = gallery
    names = {"mesh.png", "eta_study.png", "eps_study.png"}
    for case in ("paper", "slip"):
        for prefix in ("deformed", *FIELD_PICTURES):
            names.add(f"{prefix}_theta45_{case}.png")
    assert set(record["pictures"]) == names
    if MPI.COMM_WORLD.rank == 0:
        for name in names:
            png_is_a_picture(out / name)
        assert (out / studies.FIGURES_FILE).is_file()
        assert not list(out.glob(".partial-*"))


def test_gallery_colour_ranges_equal_summary_min_max(gallery):
    _, record = gallery
    for name, entry in record["pictures"].items():
        if not entry:
            continue
        s = record["cases"][entry["case"]]
        prefix = name.rsplit("_theta", 1)[0]
        expected = {
            "pressure_surface": (s["pressure"]["min"], s["pressure"]["max"]),
            "pressure_contour": (s["pressure"]["min"], s["pressure"]["max"]),
            "slip": (0.0, s["max_slip"]),
            "shear_angle": (s["shear_angle_deg"]["min"], s["shear_angle_deg"]["max"]),
            "deformed": (0.0, 1.0 if s["max_slip"] >= s["eps"] else 0.0),  # the indicator
        }[prefix]
        assert tuple(entry["range"]) == expected, name


def test_gallery_cases_are_the_shipped_cases(gallery):
    """The reused model gives what a fresh simulation.run of paper / paper-slip gives."""
    _, record = gallery
    for tag, name in studies.CASES.items():
        cfg = config.load(name).with_overrides({**SMALL, "material.theta": 45.0})
        ref = simulation.run(cfg, comm=MPI.COMM_WORLD, quiet=True).summary
        row = record["cases"][f"theta45_{tag}"]
        assert row["eta"] == cfg["contact"]["eta"]
        assert row["reaction_x"] == pytest.approx(ref["reaction_right"]["x"], rel=1e-8)
        assert row["max_slip"] == pytest.approx(ref["max_slip"], rel=1e-5, abs=1e-9)
        assert row["slip_area_fraction"] == pytest.approx(ref["slip_area_fraction"], abs=1e-12)


def test_eta_study_onset_brackets_the_change(gallery):
    """Below the onset something slides, above it everything sticks."""
    _, record = gallery
    onset = record["eta_study"]["sliding_onset"]
    assert set(onset) == {45.0}
    cfg = config.load("paper").with_overrides(SMALL)
    with studies.Sweep(cfg, comm=MPI.COMM_WORLD) as sweep:
        assert sweep.solve(theta=45.0, eta=onset[45.0])["slip_area_fraction"] > 0.0
        assert sweep.solve(theta=45.0, eta=1.2 * onset[45.0])["slip_area_fraction"] == 0.0


# --- the ParaView files -----------------------------------------------------------------------


def read_xdmf(path: Path) -> dict[str, dict]:
    """{attribute name: {"center", "values" per time}} of a DOLFINx XDMF file (via h5py)."""
    import h5py

    out: dict[str, dict] = {}
    root = ET.parse(path).getroot()
    for grid in root.iter("Grid"):
        time = grid.find("Time")
        for attr in grid.findall("Attribute"):
            item = attr.find("DataItem")
            h5name, dataset = item.text.strip().split(":")
            with h5py.File(path.parent / h5name, "r") as h5:
                values = np.asarray(h5[dataset])
            entry = out.setdefault(attr.get("Name"), {"center": attr.get("Center"), "t": []})
            entry["t"].append((float(time.get("Value")), values))
    return out


NAMES = {
    "u1": "Node",
    "u2": "Node",
    "slip": "Node",
    "sliding": "Node",
    "p": "Cell",
    "shear_angle": "Cell",
    "sigma_T": "Node",
}


@pytest.mark.serial_only
@pytest.mark.parametrize("ranks", [1, 2])
def test_fields_and_series_reopen_with_named_fields(tmp_path, ranks):
    import meshio

    args = (
        "run",
        "paper-slip",
        "--nx",
        "12",
        "--ny",
        "6",
        "--theta",
        "45",
        "--eta",
        "1",
        "--series",
        "--quiet",
        "--out",
        str(tmp_path),
    )
    done = cli(*args) if ranks == 1 else mpirun(ranks, *args)
    assert done.returncode == 0, done.stderr
    points, cells = meshio.xdmf.TimeSeriesReader(tmp_path / results.FIELDS_FILE).read_points_cells()
    assert points.shape == (13 * 7, 2) and cells[0].type == "quad" and len(cells[0].data) == 72
    fields = read_xdmf(tmp_path / results.FIELDS_FILE)
    assert {n: fields[n]["center"] for n in NAMES if n in fields} == NAMES
    values = {n: f["t"][0][1] for n, f in fields.items()}
    for name, center in NAMES.items():
        assert values[name].shape[0] == (91 if center == "Node" else 72), name
    names = ("u1", "u2", "slip")
    u1, u2, bar = (values[n][:, :2] for n in names)
    assert np.allclose(bar, u1 - u2, atol=1e-12)
    eps = 1e-5
    sliding = values["sliding"][:, 0]
    assert np.array_equal(sliding, (np.linalg.norm(bar, axis=1) >= eps).astype(float))
    assert 0 < sliding.sum() < 91
    import json

    summary = json.loads((tmp_path / results.SUMMARY_FILE).read_text())
    p = values["p"][:, 0]
    assert (p.min(), p.max()) == (summary["pressure"]["min"], summary["pressure"]["max"])
    # the series: one time value per outer step, p converging to the final p
    series = read_xdmf(tmp_path / results.SERIES_FILE)
    assert set(series) == set(fields)
    steps = series["p"]["t"]
    assert [t for t, _ in steps] == [float(k) for k in range(1, summary["outer_iterations"] + 1)]
    assert np.array_equal(steps[-1][1][:, 0], p)


# --- the X server and the command line -------------------------------------------------------


@pytest.mark.serial_only
def test_private_xvfb_is_stopped_at_exit():
    code = (
        "import os; os.environ.pop('DISPLAY', None)\n"
        "from solver import figures; d = figures.display(); print(figures._xvfb.pid, d)"
    )
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**env, "PYTHONPATH": str(ROOT)},
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    pid, display = done.stdout.split()
    assert display.startswith(":")
    assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text()
    assert not Path(f"/tmp/.X11-unix/X{display[1:]}").exists()


@pytest.mark.serial_only
def test_figures_and_demo_bad_input_is_one_line():
    bad = cli("figures", "--out", "/proc/warpweft-cannot-write")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1, bad.stderr
    assert "cannot be written" in bad.stderr
    unknown = cli("demo", "no_such_demo")
    assert unknown.returncode == 2 and "paper_plate" in unknown.stderr
