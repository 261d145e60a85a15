"""Pictures, the gathered solution behind them, and the ParaView files (serial and 2 ranks)."""

from __future__ import annotations

import os
import re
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
from solver.figures import scene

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
    pv = scene.load_pyvista()
    pl = scene.plotter()
    lo, hi = 1.8737372588673242, 1.8844827149407006
    grid = pv.ImageData(dimensions=(3, 3, 1))
    grid.point_data["p"] = np.linspace(lo, hi, grid.n_points)
    pl.add_mesh(grid, scalars="p", clim=(lo, hi), scalar_bar_args=scene.bar_args("p [MPa]"))
    scene.finish_bar(pl, lo, hi)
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
        "from solver import figures; d = figures.display(); print(figures.xserver._xvfb.pid, d)"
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
    assert "cannot be written" in bad.stderr or "in a system folder" in bad.stderr
    unknown = cli("demo", "no_such_demo")
    assert unknown.returncode == 2 and "paper_plate" in unknown.stderr


# --- what each kind of figure says: labels, units, ticks, legends ------------------------------


def _round_labels(labels: list[str]) -> np.ndarray:
    """The tick labels as numbers: distinct, evenly spaced by 1, 2 or 5 times a power of ten,
    all with the same decimals (the labels of round_ticks)."""
    assert labels and len(set(labels)) == len(labels), labels
    values = np.array([float(t.replace("−", "-").rstrip(" %")) for t in labels])
    if len(values) > 1:
        steps = np.diff(np.sort(values))
        assert np.allclose(steps, steps[0], rtol=1e-6), labels
        mantissa = steps[0] / 10.0 ** np.floor(np.log10(steps[0]) + 1e-9)
        assert min(abs(mantissa - m) for m in (1.0, 2.0, 5.0)) < 1e-6, labels
        decimals = {len(t.split(".")[1]) if "." in t else 0 for t in labels}
        assert len(decimals) == 1, labels
    return values


def _by_name(records: list[dict]) -> dict[str, dict]:
    return {Path(r["path"]).name: r for r in records}


def test_bar_ticks_of_a_constant_field_say_so():
    ticks, labels, note = figures.bar_ticks(1.87, 1.87 * (1 + 1e-13))
    assert note == "constant" and labels == ["1.87"] and len(ticks) == 1
    ticks, labels, note = figures.bar_ticks(1.8737372588673242, 1.8844827149407006, n=5)
    assert note == "" and 3 <= len(labels) <= 6
    _round_labels(labels)
    assert labels != ["1.87", "1.88", "1.88", "1.88", "1.88"]
    assert figures.symmetric_range(np.array([-0.3, 1.2])) == (-1.2, 1.2)
    assert figures.symmetric_range(np.array([4.54e-12]), floor=1e-3) == (-1e-3, 1e-3)
    assert figures.symmetric_range(np.array([3.0]), 40.0) == (-40.0, 40.0)
    fig, ax = figures.pyplot().subplots()
    image = ax.imshow([[0.0, 7.055e-9]])
    bar = figures.style.colour_bar(fig, image, label="slip [mm]", lo=0.0, hi=7.055e-9, cax=None)
    assert bar.ax.get_ylabel() == "slip [10⁻⁹ mm]"  # not ticks of "2e-09"
    assert [t.get_text() for t in bar.ax.get_yticklabels()] == ["0", "2", "4", "6"]
    figures.pyplot().close(fig)
    assert [figures.sci(x) for x in (1e-5, 2.5e-6, 0.3, 1870.0, -1e-5)] == [
        "10⁻⁵",
        "2.5×10⁻⁶",
        "0.3",
        "1870",
        "−10⁻⁵",
    ]


def test_plate_pictures_label_their_axes_bars_and_marks(sim):
    """The plate's pictures and the run summary: axes in mm, colour bars titled in words with
    the unit at round ticks, the signed shear angle centred on 0 in a diverging map, the
    stick/slip boundary in a legend."""
    data = figures.gather(sim.model)
    if data is None:
        return
    out = Path(tempfile.mkdtemp(prefix="warpweft-fig-"))
    with figures.offscreen(), figures.recording() as records:
        figures.case_pictures(data, out, tag="t", case="paper-slip")
        figures.run_summary(data, out / figures.RUN_SUMMARY_FIGURE, case="paper-slip")
    shot = _by_name(records)
    assert set(shot) == {
        *(f"{p}_t.png" for p in ("deformed", *FIELD_PICTURES)),
        figures.RUN_SUMMARY_FIGURE,
    }
    for name in ("slip_t.png", "pressure_contour_t.png"):
        (ax,) = shot[name]["axes"]
        assert (ax["xlabel"], ax["ylabel"]) == ("x₁ [mm]", "x₂ [mm]"), name
        _round_labels(ax["xticks"]), _round_labels(ax["yticks"])
        (bar,) = shot[name]["colour_bars"]
        assert not bar["minor_ticks"]
        _round_labels(bar["ticks"])
    assert shot["slip_t.png"]["colour_bars"][0]["label"] == "slip |u¹ − u²| [mm]"
    assert shot["slip_t.png"]["axes"][0]["legend"] == [
        "stick/slip boundary |u¹ − u²| = ε = 10⁻⁵ mm"
    ]
    assert shot["pressure_contour_t.png"]["colour_bars"][0]["label"] == "contact pressure p [MPa]"
    (phi,) = shot["shear_angle_t.png"]["colour_bars"]
    assert "φ [deg]" in phi["label"]
    values = _round_labels(phi["ticks"])
    assert 0.0 in values and np.allclose(np.sort(values), -np.sort(values)[::-1])
    lo, hi = phi["limits"]
    assert lo == -hi == -np.abs(data.phi).max()
    assert min(phi["colours"][1]) > 0.9  # white at 0
    assert phi["colours"][0][2] > phi["colours"][0][0]  # blue below
    assert phi["colours"][2][0] > phi["colours"][2][2]  # red above
    (p,) = shot["pressure_surface_t.png"]["colour_bars"]
    assert "p [MPa]" in p["label"]
    _round_labels(p["ticks"])
    summary = shot[figures.RUN_SUMMARY_FIGURE]
    assert [(a["xlabel"], a["ylabel"]) for a in summary["axes"]] == [("x₁ [mm]", "x₂ [mm]")] * 2
    assert [b["label"] for b in summary["colour_bars"]] == [
        "slip |u¹ − u²| [mm]",
        "contact pressure p [MPa]",
    ]
    for bar in summary["colour_bars"]:
        _round_labels(bar["ticks"])
    assert "slip area" in summary["axes"][0]["title"] and "MPa" in summary["axes"][1]["title"]
    png_is_a_picture(out / figures.RUN_SUMMARY_FIGURE)


def test_render_run_summary_is_collective(sim):
    comm = MPI.COMM_WORLD
    path = shared_tmpdir(comm) / figures.RUN_SUMMARY_FIGURE
    assert figures.render_run_summary(sim.model, path, case="paper-slip")
    if comm.rank == 0:
        png_is_a_picture(path)
    assert figures.RUN_SUMMARY_FIGURE in figures.RUN_FIGURES


def _level(nx, ny, h, **q):
    return {"nx": nx, "ny": ny, "h_mm": h, **q}


def test_convergence_plot_reads_in_words_and_percent(tmp_path):
    """convergence.png: axes in words with units, fractions in %, h ticks at the meshes' h
    (no "6×10⁰"), the meshes on the top axis instead of labels over the markers, one legend
    for every mark, and active_area_fraction."""
    from solver import convergence

    if MPI.COMM_WORLD.rank > 0:
        return
    table = [  # docs/convergence.md, θ = 30°
        (34, 19, 13.24, 18375.467, 131.839, 0.12152, 0.11765, 0.0973, 0.04994, 18.576),
        (68, 38, 6.62, 18352.070, 97.218, 0.11010, 0.10797, 0.1018, 0.05451, 14.564),
        (136, 76, 3.31, 18342.383, 89.036, 0.10754, 0.10565, 0.1029, 0.05549, 13.102),
        (272, 152, 1.65, 18338.292, 87.752, 0.10234, 0.09700, 0.1026, 0.05568, 12.892),
    ]
    qs = list(convergence.QUANTITIES)
    rows = [_level(*t[:3], **dict(zip(qs, t[3:], strict=True))) for t in table]
    record = {
        "case": "paper-slip",
        "quantities": [q for q in qs if q != "active_area_fraction"],  # an older record
        "levels": rows,
        "observed_order": {q: 1.2 for q in qs},
        "extrapolated": {
            q: {"asymptotic": q == "reaction_right_x", "value": 18335.3, "error_estimate": 3.7}
            for q in qs
        },
    }
    with figures.recording() as records:
        convergence.plot(record, tmp_path / "convergence.png")
    (picture,) = records
    axes = picture["axes"]
    assert len(axes) == len(qs) + 1  # one panel per quantity, and the legend's
    legend, panels = axes[-1], axes[:-1]
    assert legend["legend"] == ["meshes", "Richardson extrapolation", "its error estimate"]
    ylabels = [a["ylabel"] for a in panels]
    assert any(y.startswith("active area") for y in ylabels)
    for a in panels:
        assert not re.search(r"[a-z]_[a-z]", a["ylabel"]), a["ylabel"]  # words, not JSON keys
        assert a["ylabel"].endswith("]"), a["ylabel"]
        assert a["xlabel"] == "element size h [mm]"
        assert a["xticks"] == ["1.65", "3.31", "6.62", "13.2"]  # on an inverted axis
        assert not a["xticks_minor"] and not a["texts"] and not a["legend"]
    for a in panels:
        if a["ylabel"].endswith("[%]"):
            assert 5 < float(a["yticks"][len(a["yticks"]) // 2]) < 20  # 10 %, not 0.1
    assert sum(a["ylabel"].endswith("[%]") for a in panels) == 3
    assert panels[0]["title"] == "observed order 1.20" and panels[1]["title"] == "not asymptotic"
    png_is_a_picture(tmp_path / "convergence.png")


def test_convergence_plot_of_the_load_steps_labels_dt_as_fractions(tmp_path):
    from solver import convergence

    if MPI.COMM_WORLD.rank > 0:
        return
    qs = ["force", "slip_fraction"]
    rows = [
        {"steps": n, "dt": 1.0 / n, "force": 4880 - 1 / n, "slip_fraction": 0.29}
        for n in (8, 16, 32, 64)
    ]
    record = {
        "case": "bias-extension",
        "nx": 12,
        "ny": 6,
        "quantities": qs,
        "steps_levels": rows,
        "observed_order": {"force": 1.0, "slip_fraction": None},
        "extrapolated": {q: {"asymptotic": True, "value": 1.0, "error_estimate": 0.1} for q in qs},
    }
    with figures.recording() as records:
        convergence.plot(record, tmp_path / "convergence.png")
    (picture,) = records
    *panels, legend = picture["axes"]
    assert legend["legend"][0] == "load-step levels"
    for a in panels:
        assert a["xlabel"] == "load increment Δt [-]"
        assert sorted(a["xticks"]) == sorted(["1/8", "1/16", "1/32", "1/64"])
    assert [a["ylabel"] for a in panels] == ["pull force F [N]", "slip area of the step [%]"]
    assert [a["title"] for a in panels] == ["observed order 1.00", "unchanged"]


def _study_rows(meshes=((34, 19, 13.24),)):
    rows = []
    for nx, ny, h in meshes:
        for theta in (30.0, 45.0):
            for eta in (0.3, 1.0, 1.87, 10.0, 1870.0):
                for eps in (1e-3, 1e-4, 1e-5):
                    slip = 0.1 / eta * (1 + eps)
                    rows.append(
                        {
                            "nx": nx,
                            "ny": ny,
                            "h_mm": h,
                            "theta": theta,
                            "eta": eta,
                            "eps": eps,
                            "slip_area_fraction": slip,
                            "clear_slip_area_fraction": 0.9 * slip,
                            "friction_dissipation": 100 / eta,
                            "reaction_x": 2e4 * (1 + eps),
                            "slip_band_width_mm": 24 / eta,
                            "dofs": 1000,
                        }
                    )
    return rows


def test_study_plots_have_one_legend_for_every_mark(tmp_path):
    if MPI.COMM_WORLD.rank > 0:
        return
    rows = _study_rows()
    eta_rows = [r for r in rows if r["eps"] == 1e-5]
    eps_rows = [r for r in rows if r["eta"] == 1.87]
    meshes = _study_rows(((34, 19, 13.24), (68, 38, 6.62)))
    with figures.recording() as records:
        figures.eta_study_plot(eta_rows, tmp_path / "eta.png", onsets={30.0: 0.77, 45.0: 7.4})
        figures.eps_study_plot(eps_rows, tmp_path / "eps.png")
        figures.eta_mesh_study_plot(
            [r for r in meshes if r["eps"] == 1e-5], tmp_path / "eta_meshes.png"
        )
        figures.eps_mesh_study_plot([r for r in meshes if r["eta"] == 1.87], tmp_path / "eps_m.png")
    shot = _by_name(records)
    eta, eps = shot["eta.png"], shot["eps.png"]
    assert eta["legend"] == [
        "θ = 30°",
        "θ = 45°",
        "|u¹ − u²| ≥ ε",
        "|u¹ − u²| ≥ 10 ε",
        "onset of sliding η*",
    ]
    assert (
        eps["legend"][:2] == ["θ = 30°", "θ = 45°"] and "onset of sliding η*" not in eps["legend"]
    )
    for a in eta["axes"]:
        assert a["xlabel"] == "initial contact pressure η [MPa]"
        assert a["xticks"] == ["1", "10", "100", "1000"] and not a["xticks_minor"]
    assert eta["axes"][0]["ylabel"] == "slip area [% of the plate]"
    for a in eps["axes"]:
        assert a["xlabel"] == "regularisation ε [mm]"
        assert a["xticks"] == ["10⁻⁵", "10⁻⁴", "10⁻³"] and not a["xticks_minor"]
    for a in eps["axes"][1:]:  # less than a decade in view: 1, 2, 5 or linear, but labelled
        assert len(a["yticks"]) >= 2, a["yticks"]
    assert eps["axes"][2]["ylabel"].endswith("[%]")
    for name in ("eta_meshes.png", "eps_m.png"):
        assert shot[name]["legend"][:2] == ["34 × 19, h = 13.2 mm", "68 × 38, h = 6.62 mm"]
        for a in shot[name]["axes"]:
            assert not a["legend"], name  # no legend repeated in every panel
            assert "[" in a["xlabel"] and "[" in a["ylabel"]
    assert "24 mm MPa / η" in shot["eta_meshes.png"]["legend"]
    for name in shot:
        png_is_a_picture(tmp_path / name)


def _dome(n: int = 8, radius: float = 40.0):
    """A quadrilateral blank n × n lifted into a spherical cap, with a signed field."""
    s = np.linspace(-50.0, 50.0, n + 1)
    x, y = np.meshgrid(s, s)
    r2 = x**2 + y**2
    z = np.where(r2 < radius**2, np.sqrt(np.maximum(radius**2 - r2, 0.0)) - 0.3 * radius, 0.0)
    points = np.stack([x.ravel(), y.ravel(), np.maximum(z.ravel(), 0.0)], axis=1)
    ids = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    cells = np.stack(
        [ids[:-1, :-1].ravel(), ids[:-1, 1:].ravel(), ids[1:, 1:].ravel(), ids[1:, :-1].ravel()],
        axis=1,
    )
    centre = points[cells].mean(axis=1)
    rc = np.hypot(centre[:, 0], centre[:, 1])
    gamma = 18.0 * np.sin(2 * np.arctan2(centre[:, 1], centre[:, 0])) * rc / 70
    contact = rc < 30.0
    return {
        "points": points,
        "cells": cells,
        "gamma": gamma,
        "slip": 0.01 * rc,
        "pressure": 0.2 + 0.001 * rc,
        "tool_pressure": np.where(contact, 0.5 - 0.01 * rc, 0.0),
        "contact": contact,
    }


def test_contact_edges_outline_the_contact_cells():
    cells = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])  # two quads side by side
    edges = figures.contact_edges(cells, np.array([True, False]))
    assert sorted(map(tuple, edges)) == [(0, 1), (0, 3), (1, 4), (3, 4)]
    assert len(figures.contact_edges(cells, np.array([True, True]))) == 6
    assert len(figures.contact_edges(cells, np.array([False, False]))) == 0


def test_draping_pictures(tmp_path):
    """Signed shear in a diverging map over a fixed symmetric range, the contact outline, the
    tools' and the interlayer pressure apart, the punch force with units, the mould."""
    if MPI.COMM_WORLD.rank > 0:
        return
    shot = _dome()
    steps = [{"punch_stroke_mm": s, "punch_force_N": 30.0 * s} for s in (5.0, 10.0, 15.0)]
    tools = figures.hemisphere_tools(
        punch_radius=40.0, stroke=15.0, die_opening_radius=45.0, die_entry_radius=5.0, extent=55.0
    )
    assert [t["name"] for t in tools] == ["punch", "die", "holder"]
    punch = tools[0]["points"]
    assert np.isclose(punch[:, 2].max(), 15.0)  # the pole at the stroke
    assert np.hypot(punch[:, 0], punch[:, 1]).max() == pytest.approx(40.0)
    with figures.offscreen(), figures.recording() as records:
        figures.draping_figures(steps, shot, tmp_path, title="dome", shear_range=40.0, tools=tools)
    shot_of = _by_name(records)
    assert set(shot_of) == {
        figures.PUNCH_FORCE_FIGURE,
        *(name for name, _ in figures.FORMED_FIGURES.values()),
        figures.TOOL_PRESSURE_FIGURE,
        figures.MOULD_FIGURE,
    }
    (force,) = shot_of[figures.PUNCH_FORCE_FIGURE]["axes"]
    assert (force["xlabel"], force["ylabel"]) == ("punch stroke s [mm]", "punch force F [N]")
    for name in ("formed_shear_angle.png", figures.MOULD_FIGURE):
        (bar,) = shot_of[name]["colour_bars"]
        assert "γ [deg]" in bar["label"]
        assert bar["limits"] == (-40.0, 40.0)
        values = _round_labels(bar["ticks"])
        assert values.min() == -40.0 and values.max() == 40.0 and 0.0 in values
        assert min(bar["colours"][1]) > 0.9
    texts = "\n".join(shot_of["formed_shear_angle.png"]["texts"])
    assert "edge of the blank's contact with the punch" in texts and "fixed" in texts
    pressure = shot_of["formed_pressure.png"]["colour_bars"][0]["label"]
    tool = shot_of[figures.TOOL_PRESSURE_FIGURE]["colour_bars"][0]["label"]
    assert "interlayer" in pressure and "[MPa]" in pressure and "contact" not in pressure
    assert "tool contact" in tool and "[MPa]" in tool
    for name in shot_of:
        if name != figures.PUNCH_FORCE_FIGURE:
            for bar in shot_of[name]["colour_bars"]:
                _round_labels(bar["ticks"])
        png_is_a_picture(tmp_path / name)


def test_forming_pictures(tmp_path):
    if MPI.COMM_WORLD.rank > 0:
        return
    shot = _dome(6)
    polygons = shot["points"][shot["cells"]][:, :, :2]
    gamma = np.abs(shot["gamma"]) * 3.5  # up to 51°: some cells locked
    steps = [
        {
            "displacement": d,
            "force": {"x": 100.0 * d},
            "max_shear_angle_deg": float(gamma.max()) * d / 20,
            "central_shear_angle_deg": 1.5 * d,
            "kinematic_shear_angle_deg": 1.6 * d,
        }
        for d in (10.0, 20.0)
    ]
    shots = [
        (steps[0], {"polygons": polygons, "gamma": gamma / 2}),
        (steps[1], {"polygons": polygons, "gamma": gamma}),
    ]
    with figures.recording() as records:
        figures.forming_figures(steps, shots, tmp_path, title="bias", locking=40.0, central=True)
    shot_of = _by_name(records)
    (force,) = shot_of[figures.FORCE_FIGURE]["axes"]
    assert (force["xlabel"], force["ylabel"]) == ("end displacement d [mm]", "pull force F [N]")
    maps = shot_of[figures.MAPS_FIGURE]
    assert maps["legend"] == ["locked: |γ| > 40° (the locking angle)"]
    (bar,) = maps["colour_bars"]
    assert bar["label"] == "shear angle |γ| [deg]"
    assert _round_labels(bar["ticks"])[0] == 0.0
    for a in maps["axes"]:
        assert (a["xlabel"], a["ylabel"]) == ("x [mm]", "y [mm]")
    (central,) = shot_of[figures.CENTRAL_FIGURE]["axes"]
    assert central["ylabel"].endswith("[deg]") and central["legend"]
    for name in shot_of:
        png_is_a_picture(tmp_path / name)


def test_add_field_bar_in_words_round_ticks_and_constant(tmp_path):
    """Result.plot's colour bar (figures.add_field): a title with the unit, round distinct
    ticks (not "1.87 1.88 1.88 1.88 1.88"), "(constant)" for a constant field, and the signed
    shear angle centred on 0."""
    if MPI.COMM_WORLD.rank > 0:
        return
    pv = scene.load_pyvista()
    grid = pv.ImageData(dimensions=(4, 4, 1))
    cases = {
        "p": np.linspace(1.8737372588673242, 1.8844827149407006, grid.n_points),
        "u1": np.full(grid.n_points, 1.87),
        "shear_angle": np.linspace(-0.3, 1.1, grid.n_points),
    }
    with figures.offscreen():
        for name, values in cases.items():
            grid.point_data[name] = values
            pl = scene.plotter()
            figures.add_field(pl, grid, name)
            (bar,) = scene.describe_plotter(pl, tmp_path / name)["colour_bars"]
            pl.close()
            if name == "p":
                assert bar["label"] == "contact pressure p [MPa]"
                assert 3 <= len(bar["ticks"]) <= 6
                _round_labels(bar["ticks"])
            elif name == "u1":
                assert bar["label"].endswith("(constant)") and "[mm]" in bar["label"]
                assert bar["ticks"] == ["1.87"]
            else:
                assert bar["limits"] == (-1.1, 1.1) and "[deg]" in bar["label"]
                assert "0.0" in bar["ticks"] or "0" in bar["ticks"]
