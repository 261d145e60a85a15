"""Draping's pictures: the blank formed over a punch (:mod:`solver.draping`).

* ``punch_force.png``: the punch force against the stroke.
* ``formed_shear_angle.png``: the signed shear angle γ on the formed blank, in a diverging
  colour map centred on 0 over a symmetric range (fixed with ``shear_range``), with the edge of
  the contact with the punch drawn on it (when the snapshot says where that is).
* ``formed_slip.png``, ``formed_pressure.png`` (the interlayer pressure p) and
  ``formed_tool_pressure.png`` (the tools' contact pressure p_t, when the snapshot has it).
* ``formed_on_mould.png``: the formed blank over the translucent tools (when they are given,
  e.g. by :func:`hemisphere_tools`).

A snapshot (``shot``) is a dict of arrays on rank 0: ``points`` (n, 3) mm, ``cells`` (m, 3|4),
per cell ``gamma`` [deg], ``slip`` [mm], ``pressure`` [MPa] (the interlayer p), and optionally
``tool_pressure`` [MPa] (the tools' contact pressure, summed over the tools) and ``contact``
(bool, in contact with the punch; default ``tool_pressure > 0``).
A tool is a dict ``{"name", "points" (n, 3), "faces" (m, 3)}``, in the blank's coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import scene, style

__all__ = [
    "FORMED_FIGURES",
    "MOULD_FIGURE",
    "PUNCH_FORCE_FIGURE",
    "TOOL_PRESSURE_FIGURE",
    "contact_edges",
    "draping_figures",
    "formed_picture",
    "hemisphere_tools",
    "mould_picture",
    "plot_punch_force",
    "render_formed",
]

PUNCH_FORCE_FIGURE = "punch_force.png"
FORMED_FIGURES = {  # shot key: (file name, colour-bar title)
    "gamma": ("formed_shear_angle.png", "shear angle\nγ [deg]"),
    "slip": ("formed_slip.png", "slip\n|u¹ − u²| [mm]"),
    "pressure": ("formed_pressure.png", "interlayer\npressure p [MPa]"),
}
TOOL_PRESSURE_FIGURE = "formed_tool_pressure.png"
TOOL_PRESSURE_TITLE = "tool contact\npressure [MPa]"
MOULD_FIGURE = "formed_on_mould.png"
SHEAR_FLOOR = 1e-3  # degrees: the shear map's half range is at least this (below: round-off)
CONTACT_COLOUR = "#111111"
NAMES = {
    "gamma": "Shear angle γ between the yarns",
    "slip": "Slip |u¹ − u²| between the layers",
    "pressure": "Interlayer pressure p between the layers",
    "tool_pressure": "Contact pressure of the tools (punch, die, holder) on the blank",
}
SYMBOLS = {"slip": "|u¹ − u²|", "pressure": "p", "tool_pressure": "the tools' pressure"}


def draping_figures(
    steps: list[dict[str, Any]],
    shot: dict[str, np.ndarray],
    folder: Path,
    *,
    title: str,
    shear_range: float | None = None,
    tools: Sequence[dict[str, Any]] | None = None,
) -> None:
    """The pictures of a draping run into ``folder`` (see the module doc).

    Args:
        steps: the accepted load steps' records (``punch_stroke_mm``, ``punch_force_N``).
        shot: the formed blank (module doc), on rank 0.
        folder: where the PNGs go.
        title: the pictures' title.
        shear_range: the half range of the shear map [deg], e.g. 40 for ±40°; None: max |γ|.
        tools: the tools' surfaces, for :data:`MOULD_FIGURE` (None: no such picture).
    """
    folder = Path(folder)
    plot_punch_force(steps, folder / PUNCH_FORCE_FIGURE, title=title)
    render_formed(shot, folder, title=title, shear_range=shear_range)
    if tools:
        mould_picture(shot, tools, folder / MOULD_FIGURE, title=title, shear_range=shear_range)


def plot_punch_force(steps: list[dict[str, Any]], path: Path, *, title: str) -> None:
    """punch_force.png: the punch force against the stroke.

    Args:
        steps: the load steps' records (``punch_stroke_mm``, ``punch_force_N``).
        path: the PNG to write.
        title: the figure's title.
    """
    plt = style.pyplot()
    s = [0.0] + [r["punch_stroke_mm"] for r in steps]
    f = [0.0] + [r["punch_force_N"] for r in steps]
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    ax.plot(s, f, "o-", ms=3)
    ax.set_xlabel("punch stroke s [mm]")
    ax.set_ylabel("punch force F [N]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    style.finish(fig, path, dpi=120)


def render_formed(
    shot: dict[str, np.ndarray], out: Path, *, title: str, shear_range: float | None = None
) -> None:
    """The formed blank in 3D, coloured by γ, by the slip, by the interlayer pressure and (if
    the snapshot has it) by the tools' contact pressure: :data:`FORMED_FIGURES` and
    :data:`TOOL_PRESSURE_FIGURE` in ``out``.

    Args:
        shot: the formed blank (module doc).
        out: the folder.
        title: the pictures' title.
        shear_range: the shear map's half range [deg] (None: max |γ|).
    """
    out = Path(out)
    for key, (name, _) in FORMED_FIGURES.items():
        formed_picture(shot, out / name, field=key, title=title, shear_range=shear_range)
    if "tool_pressure" in shot:
        formed_picture(shot, out / TOOL_PRESSURE_FIGURE, field="tool_pressure", title=title)


def _contact(shot: dict[str, np.ndarray]) -> np.ndarray | None:
    if "contact" in shot:
        return np.asarray(shot["contact"], dtype=bool)
    if "tool_pressure" in shot:
        return np.asarray(shot["tool_pressure"]) > 0
    return None


def contact_edges(cells: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """The edges (pairs of nodes) of the contact zone's outline: the cell edges with a cell in
    contact on one side only (or on the blank's boundary).

    Args:
        cells: (m, k) node indices, in order around each cell.
        contact: (m,) True where the cell is in contact.
    """
    k = cells.shape[1]
    edges = np.stack([cells, np.roll(cells, -1, axis=1)], axis=2).reshape(-1, 2)
    edges = np.sort(edges, axis=1)
    inside = np.repeat(np.asarray(contact, dtype=bool), k)
    unique, index = np.unique(edges, axis=0, return_inverse=True)
    count = np.bincount(index.ravel(), weights=inside.astype(float), minlength=len(unique))
    return unique[count == 1]


def _outline_mesh(shot: dict[str, np.ndarray], grid, contact: np.ndarray):
    """The contact outline as lines, lifted off the surface along its normals (0.3 % of the
    blank's size) so that it is drawn over it."""
    pv = scene.load_pyvista()
    edges = contact_edges(shot["cells"], contact)
    if not len(edges):
        return None
    surface = grid.extract_surface().compute_normals(
        cell_normals=False, point_normals=True, split_vertices=False, consistent_normals=True
    )
    normals = np.asarray(surface.point_data["Normals"])
    ids = np.asarray(surface.point_data.get("vtkOriginalPointIds", np.arange(len(normals))))
    n = np.zeros_like(grid.points)
    n[ids] = normals
    n[n[:, 2] < 0] *= -1.0  # towards the viewer above the blank
    size = float(np.ptp(grid.points, axis=0).max())
    points = grid.points + 0.003 * size * n
    lines = np.hstack([np.full((len(edges), 1), 2), edges]).ravel()
    return pv.PolyData(points, lines=lines)


def formed_picture(
    shot: dict[str, np.ndarray],
    path: Path,
    *,
    field: str,
    title: str,
    shear_range: float | None = None,
) -> tuple[float, float]:
    """One field on the formed blank (pyvista), with the contact outline (if known).

    Args:
        shot: the formed blank (module doc).
        path: the PNG to write.
        field: ``gamma`` (signed, diverging map centred on 0), ``slip``, ``pressure`` or
            ``tool_pressure``.
        title: the picture's title.
        shear_range: for ``gamma``, the half range [deg] (None: max |γ|).

    Returns:
        The field's minimum and maximum.
    """
    values = np.asarray(shot[field], dtype=float)
    lo, hi = float(values.min()), float(values.max())
    grid = scene.cell_grid(shot["points"], shot["cells"])
    grid.cell_data[field] = values
    bar = TOOL_PRESSURE_TITLE if field == "tool_pressure" else FORMED_FIGURES[field][1]
    signed = field == "gamma"
    shown = (
        style.symmetric_range(values, shear_range, floor=SHEAR_FLOOR)
        if signed
        else scene.clim(lo, hi)
    )
    pl = scene.plotter()
    pl.add_mesh(
        grid,
        scalars=field,
        cmap=style.SIGNED if signed else style.SEQUENTIAL,
        clim=shown,
        show_edges=True,
        edge_color="#555555",
        line_width=0.3,
        scalar_bar_args=scene.bar_args(bar),
    )
    contact = _contact(shot)
    notes = []
    if contact is not None:
        outline = _outline_mesh(shot, grid, contact)
        if outline is not None:
            pl.add_mesh(outline, color=CONTACT_COLOUR, line_width=4)
            notes.append("black line: the edge of the blank's contact with the punch")
        else:
            notes.append("no cell in contact with the punch")
    unit = {"gamma": "°", "slip": " mm"}.get(field, " MPa")
    span = f"from {lo:.4g}{unit} to {hi:.4g}{unit}"
    if signed:
        fixed = "fixed" if shear_range is not None else "max |γ|"
        notes.append(
            f"γ {span}; colours over ±{shown[1]:.3g}° ({fixed}), red: the yarns close up (γ > 0)"
        )
    else:
        notes.append(f"{SYMBOLS[field]} {span}")
    scene.finish_bar(pl, *(shown if signed else (lo, hi)))
    scene.add_text(pl, f"{NAMES[field]}  ({title})")
    scene.add_text(pl, "\n".join(notes), position="lower_left", size=12)
    _camera(pl, grid)
    scene.save(pl, path)
    return lo, hi


def _camera(pl, grid, *, elevation: float = 28.0) -> None:
    """From the front, above, slightly from the right, framing ``grid`` left of the bar."""
    lo, hi = np.asarray(grid.bounds[::2]), np.asarray(grid.bounds[1::2])
    centre = 0.5 * (lo + hi)
    size = float(np.max(hi - lo))
    e = np.radians(elevation)
    direction = np.array([0.35 * np.cos(e), -np.cos(e), np.sin(e)])
    direction /= np.linalg.norm(direction)
    focal = centre + np.array([0.06 * size, 0.0, 0.0])  # leaves room for the colour bar
    pl.camera.focal_point = tuple(focal)
    pl.camera.position = tuple(focal + 2.6 * size * direction)
    pl.camera.up = (0.0, 0.0, 1.0)
    pl.camera.view_angle = 26.0


def mould_picture(
    shot: dict[str, np.ndarray],
    tools: Sequence[dict[str, Any]],
    path: Path,
    *,
    title: str,
    shear_range: float | None = None,
) -> None:
    """The formed blank, coloured by the signed shear angle, over the translucent tools.

    Args:
        shot: the formed blank (module doc).
        tools: the tools' surfaces, ``{"name", "points", "faces"}`` (:func:`hemisphere_tools`).
        path: the PNG to write.
        title: the picture's title.
        shear_range: the shear map's half range [deg] (None: max |γ|).
    """
    pv = scene.load_pyvista()
    values = np.asarray(shot["gamma"], dtype=float)
    shown = style.symmetric_range(values, shear_range, floor=SHEAR_FLOOR)
    grid = scene.cell_grid(shot["points"], shot["cells"])
    grid.cell_data["gamma"] = values
    pl = scene.plotter()
    pl.enable_depth_peeling()  # translucent tools in front of and behind the blank
    pl.add_mesh(
        grid,
        scalars="gamma",
        cmap=style.SIGNED,
        clim=shown,
        show_edges=True,
        edge_color="#666666",
        line_width=0.2,
        scalar_bar_args=scene.bar_args(FORMED_FIGURES["gamma"][1]),
    )
    shades = {"punch": ("#5d6d7e", 0.35), "die": ("#95a5a6", 0.15), "holder": ("#95a5a6", 0.15)}
    names = []
    size = float(np.ptp(grid.points, axis=0).max())
    # drawn a little off the blank, which lies on them (and into them by the penalty's
    # penetration): the rings off the flat flange, the punch below the formed dome
    lift = {"die": 0.004 * size, "holder": -0.004 * size, "punch": -0.008 * size}
    for tool in tools:
        faces = np.asarray(tool["faces"], dtype=np.int64)
        points = np.array(tool["points"], dtype=float)
        points[:, 2] += lift.get(tool["name"], 0.0)
        mesh = pv.PolyData(points, np.hstack([np.full((len(faces), 1), 3), faces]).ravel())
        colour, opacity = shades.get(tool["name"], ("#95a5a6", 0.25))
        pl.add_mesh(mesh, color=colour, opacity=opacity, smooth_shading=True)
        names.append(tool["name"])
    scene.finish_bar(pl, *shown)
    scene.add_text(pl, f"The formed blank over the tools  ({title})")
    scene.add_text(
        pl,
        f"colours: the shear angle γ over ±{shown[1]:.3g}°; grey, translucent: " + ", ".join(names),
        position="lower_left",
        size=12,
    )
    _camera(pl, grid, elevation=18.0)
    scene.save(pl, path)


def _revolve(profile: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """A surface of revolution about z: ``profile`` (k, 2) of (ρ, z); returns points, triangles."""
    k = len(profile)
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    rho, z = profile[:, 0], profile[:, 1]
    points = np.stack(
        [
            np.outer(rho, np.cos(phi)),
            np.outer(rho, np.sin(phi)),
            np.repeat(z[:, None], segments, 1),
        ],
        axis=2,
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(k - 1), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c, d = a + segments, b + segments
    faces = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    return points, faces


def hemisphere_tools(
    *,
    punch_radius: float,
    stroke: float,
    die_opening_radius: float,
    die_entry_radius: float,
    extent: float,
    holder_gap: float = 0.0,
    thickness: float | None = None,
    segments: int = 96,
) -> list[dict[str, Any]]:
    """The analytic tools of :mod:`solver.draping` as triangulated surfaces, in the blank's
    coordinates (the punch axis at x = y = 0, the flat blank at z = 0), at the stroke ``stroke``.

    Args:
        punch_radius: R_p [mm], the hemisphere's radius (its pole at z = stroke).
        stroke: the punch's stroke [mm].
        die_opening_radius: R_d [mm].
        die_entry_radius: r_d [mm], the rounding of the die's and the holder's inner edge.
        extent: the rings' outer radius [mm] (about the blank's half size).
        holder_gap: the holder's face at z = −holder_gap [mm].
        thickness: the rings' height above the rounded edge and the punch shaft's length
            [mm] (default max(2 r_d, R_p / 10)).
        segments: points around the axis.

    Returns:
        [punch, die, holder], each ``{"name", "points", "faces"}``.
    """
    rp, rd, r_e = punch_radius, die_opening_radius, die_entry_radius
    t = max(2.0 * r_e, 0.1 * rp) if thickness is None else thickness
    zc = stroke - rp
    a = np.linspace(0.0, 0.5 * np.pi, 24)
    punch = np.vstack(
        [np.stack([rp * np.sin(a), zc + rp * np.cos(a)], 1), [[rp, zc - t], [0.0, zc - t]]]
    )
    rc = rd + r_e
    psi = np.linspace(-0.5 * np.pi, -np.pi, 12)  # the rounded edge, about (ρ, z) = (rc, r_e)
    die = np.vstack(
        [
            [[extent, 0.0]],
            np.stack([rc + r_e * np.cos(psi), r_e + r_e * np.sin(psi)], 1),
            [[rd, r_e + t]],
        ]
    )
    holder = die.copy()
    holder[:, 1] = -holder_gap - holder[:, 1]
    out = []
    for name, profile in (("punch", punch), ("die", die), ("holder", holder)):
        points, faces = _revolve(np.asarray(profile, dtype=float), segments)
        out.append({"name": name, "points": points, "faces": faces})
    return out
