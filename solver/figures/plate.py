"""The plate's pictures (Koko's figures 3 to 12 and more): the mesh, the deformed layers, the
contact pressure as a surface and as labelled contours, the slip, the shear angle, an adapted
mesh, and a static run's summary picture.

Every field picture returns the colour-bar range it used, ``(low, high)``: the field's minimum
and maximum, as in summary.json.  Signed fields (the shear angle) are drawn over a symmetric
range in a diverging colour map centred on 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import scene, style
from .gathered import Gathered, gather
from .style import LAYER_COLOURS, SLIP_COLOUR, STICK_COLOUR, VTK_QUAD, Ranges
from .xserver import offscreen

__all__ = [
    "RUN_SUMMARY_FIGURE",
    "adapted_mesh_picture",
    "case_pictures",
    "deformed_picture",
    "magnification",
    "mesh_picture",
    "pressure_contour_picture",
    "pressure_surface_picture",
    "render",
    "render_run_summary",
    "run_summary",
    "shear_angle_picture",
    "slip_picture",
]

RUN_SUMMARY_FIGURE = "summary.png"  # a static run's picture: both layers' slip and pressure
PRESSURE_BAR = "contact pressure\np [MPa]"
SLIP_LABEL = "slip |u¹ − u²| [mm]"
PRESSURE_LABEL = "contact pressure p [MPa]"
SHEAR_FLOOR = 1e-3  # degrees: a shear map's half range is at least this (below it: round-off)


def mesh_picture(data: Gathered, path: Path) -> None:
    """Figure 3: the undeformed mesh, with the clamped and the loaded edges.
    Args:
        data: the gathered solution.
        path: the PNG to write.
    """
    pl = scene.plotter()
    pl.add_mesh(
        scene.grid(data),
        color="#f4f1e8",
        show_edges=True,
        edge_color="black",
        line_width=1,
        lighting=False,
    )
    pv = scene.load_pyvista()
    for nodes, colour in ((data.clamped, "#1f4e9c"), (data.loaded, "#c0392b")):
        line = np.zeros((len(nodes), 3))
        line[:, :2] = data.points[nodes][np.argsort(data.points[nodes, 1])]
        pl.add_mesh(pv.lines_from_points(line), color=colour, line_width=7)
    kind = "quadrilaterals (Q1)" if data.cell_type == VTK_QUAD else "triangles (P1)"
    scene.add_text(pl, f"Undeformed mesh: {len(data.cells)} {kind}, {len(data.points)} nodes")
    lx, ly = data.points.max(axis=0)
    scene.add_text(
        pl,
        "blue: clamped edge Γ₀ (x = 0)    red: loaded edge Γ₁ (x = L, u = (5, 0) mm)",
        position="lower_left",
        size=12,
    )
    scene.add_text(pl, f"L = {lx:g} mm, W = {ly:g} mm", position="upper_right", size=12)
    scene.plan_view(pl, data.points, bar=False)
    scene.save(pl, path)


def magnification(data: Gathered) -> tuple[float, float]:
    """(M, M_slip): the mean displacement is drawn ×M, the slip u¹ − u² ×M_slip ≥ M (``data``:
    the gathered solution).

    M makes the largest displacement 15 % of the plate size.  Where the layers slide, M_slip
    makes the largest slip 70 % of a cell, so that the two meshes separate visibly ("duplicated
    lines"), but no more than keeps a sticking slip (< ε) below 2 % of a cell, invisible."""
    size = np.ptp(data.points, axis=0).max()
    mean = 0.5 * (data.u1 + data.u2)
    umax = np.linalg.norm(mean, axis=1).max()
    m = _round_factor(0.15 * size / umax) if umax > 0 else 1.0
    smax = data.slip.max()
    if smax < data.eps:  # no sliding: the meshes coincide, nothing to separate
        return m, m
    h = np.sqrt(np.ptp(data.points[:, 0]) * np.ptp(data.points[:, 1]) / len(data.cells))
    return m, max(m, _round_factor(min(0.7 * h / smax, 0.02 * h / data.eps)))


def _round_factor(x: float) -> float:
    """Down to 1, 2 or 5 times a power of ten."""
    e = np.floor(np.log10(x))
    for f in (5.0, 2.0, 1.0):
        if f * 10**e <= x:
            return float(f * 10**e)
    return float(10**e)


def deformed_picture(data: Gathered, path: Path, *, case: str) -> tuple[float, float]:
    """Figures 4, 7, 10: both layers' deformed meshes overlaid, over a fill of the slip
    indicator.  Returns the indicator's range.

    Args:
        data: the gathered solution.
        path: the PNG to write.
        case: the case's name, for the title.
    """
    m, ms = magnification(data)
    mean = 0.5 * (data.u1 + data.u2)
    half = 0.5 * (data.u1 - data.u2)
    pl = scene.plotter()
    fill = scene.grid(data, m * mean)
    fill.point_data["sliding"] = data.sliding
    pl.add_mesh(
        fill,
        scalars="sliding",
        cmap=[STICK_COLOUR, SLIP_COLOUR],
        clim=(0.0, 1.0),
        n_colors=2,
        show_scalar_bar=False,
        interpolate_before_map=True,  # a sharp edge where the indicator crosses 1/2
        lighting=False,
    )
    for sign, colour in ((1.0, LAYER_COLOURS[0]), (-1.0, LAYER_COLOURS[1])):
        layer = scene.grid(data, m * mean + sign * ms * half)
        layer.points[:, 2] = 0.01 * (1 + sign)  # both above the fill
        pl.add_mesh(layer.extract_all_edges(), color=colour, line_width=2.5)
    outline = scene.grid(data).extract_feature_edges(
        boundary_edges=True, feature_edges=False, manifold_edges=False
    )
    pl.add_mesh(outline, color="#333333", line_width=2)
    scene.add_text(pl, "Deformed layers  " + scene.case_title(data, case))
    if ms > m:
        scale = (
            f"displacements ×{m:g}, and the slip u¹ − u² ×{ms:g}, so that the sliding zones "
            "show as duplicated lines"
        )
    else:
        scale = f"displacements ×{m:g}; the two meshes coincide: no sliding"
    scene.add_text(
        pl,
        "blue: layer 1 (weft) mesh    red: layer 2 (warp) mesh    "
        "dark grey line: undeformed plate\n"
        "orange fill: sliding, |u¹ − u²| ≥ ε    light grey fill: sticking    "
        f"slip area: {100 * data.slip_area:.1f} % of the plate\n" + scale,
        position="lower_left",
        size=12,
    )
    scene.plan_view(pl, np.vstack([data.points, data.points + m * mean]), bar=False)
    scene.save(pl, path)
    return float(data.sliding.min()), float(data.sliding.max())


def pressure_surface_picture(data: Gathered, path: Path, *, case: str) -> tuple[float, float]:
    """Figures 5, 8, 11: p as a surface, each cell at the height of its (DG0) value.

    Args:
        data: the gathered solution.
        path: the PNG to write.
        case: the case's name, for the title.
    """
    lo, hi = float(data.p.min()), float(data.p.max())
    size = np.ptp(data.points, axis=0).max()
    relief = 0.25 * size / (hi - lo) if hi > lo else 0.0
    z = relief * (data.nodal(data.p) - lo)
    grid = scene.grid(data, z=z)
    grid.cell_data["p [MPa]"] = data.p
    pl = scene.plotter()
    pl.add_mesh(
        grid,
        scalars="p [MPa]",
        cmap=style.SEQUENTIAL,
        clim=scene.clim(lo, hi),
        show_edges=True,
        edge_color="#333333",
        line_width=0.5,
        scalar_bar_args=scene.bar_args(PRESSURE_BAR),
    )
    flat = scene.grid(data, z=np.full(len(data.points), -0.02 * size))
    pl.add_mesh(flat.extract_all_edges(), color="#bbbbbb", line_width=0.5, opacity=0.5)
    scene.finish_bar(pl, lo, hi)
    scene.add_text(pl, "Contact pressure p  " + scene.case_title(data, case))
    scene.add_text(
        pl,
        f"surface: height ∝ p − p_min (nodal average of the cell values), colours: p per cell\n"
        f"p from {lo:.6g} to {hi:.6g} MPa",
        position="lower_left",
        size=12,
    )
    # look from the front (x₂ < 0), above, slightly from the right; x₁ runs left to right
    lo_xy, hi_xy = data.points.min(axis=0), data.points.max(axis=0)
    centre = np.array([*(0.5 * (lo_xy + hi_xy)), 0.5 * z.max()])
    direction = np.array([0.25, -1.0, 0.85])
    pl.camera.focal_point = tuple(centre)
    pl.camera.position = tuple(centre + 2.3 * size * direction / np.linalg.norm(direction))
    pl.camera.up = (0.0, 0.0, 1.0)
    pl.camera.view_angle = 24.0
    # the axes in the lower right corner, clear of the notes and of the colour bar
    pl.add_axes(xlabel="x1", ylabel="x2", zlabel="p", color="black", viewport=(0.8, 0, 0.95, 0.14))
    scene.save(pl, path)
    return lo, hi


def pressure_contour_picture(data: Gathered, path: Path, *, case: str) -> tuple[float, float]:
    """Figures 6, 9, 12: labelled contour lines of p (matplotlib: tricontour and clabel).

    Args:
        data: the gathered solution.
        path: the PNG to write.
        case: the case's name, for the title.
    """
    import matplotlib
    from matplotlib.tri import Triangulation

    plt = style.pyplot()
    lo, hi = float(data.p.min()), float(data.p.max())
    nodal = data.nodal(data.p)
    fig, ax = plt.subplots(figsize=(12, 7.5), dpi=130)
    t = Triangulation(data.points[:, 0], data.points[:, 1], _triangles(data.cells))
    norm = matplotlib.colors.Normalize(*scene.clim(lo, hi))
    levels, level_format = style.round_ticks(float(nodal.min()), float(nodal.max()), n=14)
    levels = levels[(levels > nodal.min()) & (levels < nodal.max())]
    if len(levels):
        cs = ax.tricontour(
            t, nodal, levels=levels, cmap=style.SEQUENTIAL, norm=norm, linewidths=1.4
        )
        ax.clabel(cs, fmt=level_format, fontsize=9, inline=True)
    ax.plot(*_outline(data), color="black", linewidth=1)
    _plan_axes(ax)
    ax.set_title(
        "Contour lines of the contact pressure p, labelled in MPa (nodal averages)\n"
        + scene.case_title(data, case),
        fontsize=11,
    )
    style.colour_bar(
        fig,
        matplotlib.cm.ScalarMappable(norm=norm, cmap=style.SEQUENTIAL),
        label=PRESSURE_LABEL,
        lo=lo,
        hi=hi,
        n=8,
        cax=_bar_axes(ax),
    )
    style.finish(fig, path)
    return lo, hi


def _triangles(cells: np.ndarray) -> np.ndarray:
    if cells.shape[1] == 3:
        return cells
    return np.vstack([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]])


def _outline(data: Gathered) -> tuple[np.ndarray, np.ndarray]:
    (x0, y0), (x1, y1) = data.points.min(axis=0), data.points.max(axis=0)
    return np.array([x0, x1, x1, x0, x0]), np.array([y0, y0, y1, y1, y0])


def _plan_axes(ax) -> None:
    ax.set_aspect("equal")
    ax.set_xlabel("x₁ [mm]")
    ax.set_ylabel("x₂ [mm]")


def _bar_axes(ax):
    """An axes for the colour bar at the right of ``ax``, exactly as high."""
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    return make_axes_locatable(ax).append_axes("right", size="2.5%", pad=0.2)


def _slip_panel(fig, ax, data: Gathered) -> str:
    """|u¹ − u²| at the nodes on ``ax`` (interpolated in each triangle), the cells' edges, the
    stick/slip boundary |u¹ − u²| = ε with a legend entry, and a colour bar; returns what the
    boundary line says (or why there is none)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.lines import Line2D
    from matplotlib.tri import Triangulation

    slip = data.slip
    lo, hi = float(slip.min()), float(slip.max())
    t = Triangulation(data.points[:, 0], data.points[:, 1], _triangles(data.cells))
    vmin, vmax = scene.clim(lo, hi)
    mappable = ax.tripcolor(t, slip, shading="gouraud", cmap="magma", vmin=vmin, vmax=vmax)
    ax.add_collection(
        PolyCollection(
            data.points[data.cells], facecolors="none", edgecolors="#9a9a9a", linewidths=0.3
        )
    )
    if lo < data.eps <= hi:
        ax.tricontour(t, slip, levels=[data.eps], colors="#00e5ff", linewidths=2.0)
        note = f"stick/slip boundary |u¹ − u²| = ε = {style.sci(data.eps)} mm"
        ax.legend(
            handles=[Line2D([], [], color="#00e5ff", linewidth=2.0, label=note)],
            loc="upper center",
            bbox_to_anchor=(0.5, -0.14),
            fontsize=9,
            frameon=False,
        )
    else:
        where = "everywhere" if hi < data.eps else "nowhere"
        note = f"|u¹ − u²| < ε = {style.sci(data.eps)} mm {where}: no stick/slip boundary"
        ax.text(0.0, -0.16, note, transform=ax.transAxes, fontsize=9, va="top")
    ax.plot(*_outline(data), color="black", linewidth=1)
    (x0, y0), (x1, y1) = data.points.min(axis=0), data.points.max(axis=0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    _plan_axes(ax)
    style.colour_bar(fig, mappable, label=SLIP_LABEL, lo=lo, hi=hi, n=6, cax=_bar_axes(ax))
    return note


def _pressure_panel(fig, ax, data: Gathered) -> None:
    """p per cell on ``ax`` (DG0: one colour per cell) with a colour bar."""
    from matplotlib.collections import PolyCollection

    lo, hi = float(data.p.min()), float(data.p.max())
    cells = PolyCollection(
        data.points[data.cells],
        array=data.p,
        cmap=style.SEQUENTIAL,
        edgecolors="face",
        linewidths=0.2,
    )
    cells.set_clim(*scene.clim(lo, hi))
    ax.add_collection(cells)
    (x0, y0), (x1, y1) = data.points.min(axis=0), data.points.max(axis=0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    _plan_axes(ax)
    style.colour_bar(fig, cells, label=PRESSURE_LABEL, lo=lo, hi=hi, n=6, cax=_bar_axes(ax))


def slip_picture(data: Gathered, path: Path, *, case: str) -> tuple[float, float]:
    """|u¹ − u²| with the stick/slip boundary |u¹ − u²| = ε drawn, on axes in mm (matplotlib).

    Args:
        data: the gathered solution.
        path: the PNG to write.
        case: the case's name, for the title.
    """
    plt = style.pyplot()
    slip = data.slip
    lo, hi = float(slip.min()), float(slip.max())
    fig, ax = plt.subplots(figsize=(12, 7.5), dpi=130)
    _slip_panel(fig, ax, data)
    ax.set_title(
        f"Slip |u¹ − u²| between the layers: max {style.sci(hi, 4)} mm, slip area "
        f"{100 * data.slip_area:.2f} % of the plate\n" + scene.case_title(data, case),
        fontsize=11,
    )
    style.finish(fig, path)
    return lo, hi


def shear_angle_picture(data: Gathered, path: Path, *, case: str) -> tuple[float, float]:
    """φ, the change of the angle between the warp and the weft yarns (DG0), in a diverging
    colour map centred on 0 over a symmetric range.

    Args:
        data: the gathered solution.
        path: the PNG to write.
        case: the case's name, for the title.
    """
    lo, hi = float(data.phi.min()), float(data.phi.max())
    shown = style.symmetric_range(data.phi, floor=SHEAR_FLOOR)
    grid = scene.grid(data, 0.5 * (data.u1 + data.u2))
    grid.cell_data["phi [deg]"] = data.phi
    pl = scene.plotter()
    pl.add_mesh(
        grid,
        scalars="phi [deg]",
        cmap=style.SIGNED,
        clim=shown,
        show_edges=True,
        edge_color="#555555",
        line_width=0.4,
        scalar_bar_args=scene.bar_args("shear angle\nφ [deg]"),
        lighting=False,
    )
    scene.finish_bar(pl, *shown)
    scene.add_text(pl, "Shear angle φ between warp and weft  " + scene.case_title(data, case))
    scene.add_text(
        pl,
        "φ = 90° − ∠(F¹a₁, F²a₂), per cell, on the mean deformed plate (true scale)\n"
        "red: the yarns close up (φ > 0), blue: they open (φ < 0), white: φ = 0\n"
        f"φ from {lo:.4g}° to {hi:.4g}°",
        position="lower_left",
        size=12,
    )
    scene.plan_view(pl, data.points + 0.5 * (data.u1 + data.u2))
    scene.save(pl, path)
    return lo, hi


def case_pictures(data: Gathered, out: Path, *, tag: str, case: str) -> Ranges:
    """The five pictures of one solution, named ``{prefix}_{tag}.png``.

    Args:
        data: the gathered solution.
        out: the folder.
        tag: e.g. ``theta30_slip``.
        case: the case's name, for the titles.

    Returns:
        {file name: (low, high)}, the fields' ranges.
    """
    out = Path(out)
    ranges: Ranges = {}
    for prefix, draw in (
        ("deformed", deformed_picture),
        ("pressure_surface", pressure_surface_picture),
        ("pressure_contour", pressure_contour_picture),
        ("slip", slip_picture),
        ("shear_angle", shear_angle_picture),
    ):
        name = f"{prefix}_{tag}.png"
        ranges[name] = draw(data, out / name, case=case)
    return ranges


def render(model, out: Path, *, tag: str, case: str, mesh: bool = False) -> Ranges:
    """Gather ``model``'s solution and draw :func:`case_pictures` on rank 0.  Collective.

    Args:
        model: the solved plane model.
        out: the folder.
        tag: e.g. ``theta30_slip``.
        case: the case's name, for the titles.
        mesh: also draw mesh.png.

    Returns:
        The ranges of :func:`case_pictures`, on every rank.
    """
    comm = model.mesh.comm
    data = gather(model)
    ranges: Ranges | None = None
    error = None
    if comm.rank == 0:
        try:
            with offscreen():
                if mesh:
                    mesh_picture(data, Path(out) / "mesh.png")
                ranges = case_pictures(data, out, tag=tag, case=case)
        except Exception as err:  # every rank must learn of it, or they would wait forever
            error = err
    error, ranges = comm.bcast((None if error is None else repr(error), ranges), root=0)
    if error is not None:
        raise RuntimeError(f"rendering failed on rank 0: {error}")
    return ranges


def adapted_mesh_picture(data: Gathered, path: Path, *, case: str) -> None:
    """The mesh of an adaptive run over a fill of the slip indicator (orange: |u¹ − u²| ≥ ε),
    with the stick/slip boundary |u¹ − u²| = ε drawn in cyan.

    Args:
        data: the gathered solution.
        path: the PNG to write.
        case: the case's name, for the title.
    """
    pl = scene.plotter()
    grid = scene.grid(data)
    grid.point_data["sliding"] = data.sliding
    grid.point_data["slip"] = data.slip
    pl.add_mesh(
        grid,
        scalars="sliding",
        cmap=[STICK_COLOUR, SLIP_COLOUR],
        clim=(0.0, 1.0),
        n_colors=2,
        show_scalar_bar=False,
        interpolate_before_map=True,
        lighting=False,
    )
    edges = grid.extract_all_edges()
    edges.points[:, 2] = 0.01
    pl.add_mesh(edges, color="#333333", line_width=0.6)
    lo, hi = float(data.slip.min()), float(data.slip.max())
    if lo < data.eps <= hi:
        boundary = grid.contour(isosurfaces=[data.eps], scalars="slip")
        boundary.points[:, 2] = 0.02
        pl.add_mesh(boundary, color="#00b8d4", line_width=4)
        note = f"cyan line: the stick/slip boundary |u¹ − u²| = ε = {style.sci(data.eps)} mm"
    else:
        note = "no stick/slip boundary (|u¹ − u²| on one side of ε everywhere)"
    scene.add_text(
        pl, f"Adapted mesh: {len(data.cells)} triangles, {len(data.points)} nodes  ({case})"
    )
    scene.add_text(
        pl,
        f"orange: sliding, light grey: sticking;  {note}\n" + scene.case_title(data, case),
        position="lower_left",
        size=12,
    )
    scene.plan_view(pl, data.points, bar=False)
    scene.save(pl, path)


# --- a static run's summary picture ------------------------------------------------------------


def run_summary(data: Gathered, path: Path, *, case: str) -> None:
    """One PNG of a static run: the slip between the layers with its stick/slip boundary, and
    the contact pressure, on the undeformed plate with axes in mm.

    Args:
        data: the gathered solution (:func:`solver.figures.gather`), on rank 0.
        path: the PNG to write (:data:`RUN_SUMMARY_FIGURE` in the run's folder).
        case: the case's name, for the title.
    """
    plt = style.pyplot()
    (x0, y0), (x1, y1) = data.points.min(axis=0), data.points.max(axis=0)
    wide = (x1 - x0) >= (y1 - y0)
    fig, (a, b) = plt.subplots(
        2 if wide else 1, 1 if wide else 2, figsize=(9.5, 10) if wide else (14, 6.5), dpi=130
    )
    _slip_panel(fig, a, data)
    hi = float(data.slip.max())
    a.set_title(
        f"Slip |u¹ − u²|: max {style.sci(hi, 4)} mm, "
        f"slip area {100 * data.slip_area:.2f} % of the plate",
        fontsize=11,
    )
    _pressure_panel(fig, b, data)
    b.set_title(
        f"Contact pressure p (per cell): {data.p.min():.6g} to {data.p.max():.6g} MPa", fontsize=11
    )
    fig.suptitle(scene.case_title(data, case), fontsize=12)
    style.finish(fig, path)


def render_run_summary(model, path: Path, *, case: str) -> bool:
    """Gather ``model``'s solution and draw :func:`run_summary` on rank 0.  Collective.

    Args:
        model: the solved model of a static run (a plane two-layer model).
        path: the PNG to write.
        case: the case's name, for the title.

    Returns:
        False, drawing nothing, for a model that is not a plane two-layer model (a draping
        blank in space); else True.
    """
    u1 = getattr(model, "u1", None)
    if u1 is None or tuple(u1.ufl_shape) != (2,):
        return False
    data = gather(model)
    style.on_rank0(model.mesh.comm, _draw_summary, data, Path(path), case=case)
    return True


def _draw_summary(data: Gathered, path: Path, *, case: str) -> None:
    with offscreen():
        run_summary(data, path, case=case)
