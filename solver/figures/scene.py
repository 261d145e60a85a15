"""pyvista plumbing: plotters on the private X server, grids, corner texts, colour bars at round
ticks with DejaVu Sans (it has the Greek letters), plan views, screenshots."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import style
from .gathered import Gathered
from .style import MARGIN, VTK_QUAD, VTK_TRIANGLE, WINDOW
from .xserver import display

__all__ = [
    "add_text",
    "bar_args",
    "case_title",
    "cell_grid",
    "clim",
    "describe_plotter",
    "finish_bar",
    "font_file",
    "grid",
    "load_pyvista",
    "plan_view",
    "plotter",
    "save",
]


def load_pyvista():
    """pyvista, off screen, on a display that answers (:func:`solver.figures.display`)."""
    import pyvista

    display()
    pyvista.OFF_SCREEN = True
    return pyvista


def cell_grid(points: np.ndarray, cells: np.ndarray):
    """A pyvista UnstructuredGrid of triangles or quadrilaterals.

    Args:
        points: (n, 3) node coordinates.
        cells: (m, 3) or (m, 4) node indices, VTK order.
    """
    pv = load_pyvista()
    k = cells.shape[1]
    flat = np.hstack([np.full((len(cells), 1), k), cells]).ravel()
    types = np.full(len(cells), VTK_QUAD if k == 4 else VTK_TRIANGLE, dtype=np.uint8)
    return pv.UnstructuredGrid(flat, types, np.asarray(points, dtype=float))


def grid(data: Gathered, displacement: np.ndarray | None = None, z: np.ndarray | None = None):
    """The plate of ``data`` as a grid in the plane z = 0 (or at the heights ``z``).

    Args:
        data: the gathered solution.
        displacement: (n, 2) added to the nodes (a deformed plate).
        z: (n,) the nodes' heights.
    """
    xyz = np.zeros((len(data.points), 3))
    xyz[:, :2] = data.points if displacement is None else data.points + displacement
    if z is not None:
        xyz[:, 2] = z
    return cell_grid(xyz, data.cells)  # VTK_QUAD, not 70


def font_file() -> str | None:
    """DejaVu Sans, if installed."""
    return style.FONT if Path(style.FONT).is_file() else None


def plotter():
    """An off-screen plotter of :data:`WINDOW` pixels, white, anti-aliased."""
    pv = load_pyvista()
    pl = pv.Plotter(off_screen=True, window_size=list(WINDOW))
    pl.set_background("white")
    pl.enable_anti_aliasing("ssaa")  # msaa leaves the quads' diagonals as faint seams
    return pl


def add_text(pl, text: str, *, position: str = "upper_left", size: int = 14) -> None:
    """``text`` in a corner of the picture, anchored :data:`MARGIN` pixels inside the frame so
    that it grows away from the edge.

    Args:
        pl: the plotter.
        text: the text (several lines allowed).
        position: upper_left, upper_right or lower_left.
        size: the font size.
    """
    width, height = WINDOW
    upper, right = position.startswith("upper"), position.endswith("right")
    anchor = (width - MARGIN if right else MARGIN, height - MARGIN if upper else MARGIN)
    actor = pl.add_text(text, position=anchor, font_size=size, color="black", font_file=font_file())
    prop = actor.GetTextProperty()
    prop.SetLineSpacing(1.3)  # room for descenders (the _ of slip_area_fraction) between lines
    prop.SetJustificationToRight() if right else prop.SetJustificationToLeft()
    prop.SetVerticalJustificationToTop() if upper else prop.SetVerticalJustificationToBottom()


def bar_args(title: str) -> dict[str, Any]:
    """``scalar_bar_args`` of a vertical colour bar at the right.

    Args:
        title: the bar's title, in words with the unit, e.g. ``"contact pressure p [MPa]"``.
    """
    return {
        "title": title,
        "color": "black",
        "vertical": True,
        "position_x": 0.86,
        "position_y": 0.14,
        "height": 0.66,
        "width": 0.05,
        "title_font_size": 18,
        "label_font_size": 16,
    }


def finish_bar(pl, lo: float, hi: float, *, n: int = 8) -> None:
    """The colour bars: labels at round ticks (:func:`style.bar_ticks`), the title clear of the
    top label, DejaVu Sans; a field constant to round-off gets one tick and "(constant)".

    Args:
        pl: the plotter.
        lo, hi: the range of the ticks.
        n: at most ``n`` + 1 ticks.
    """
    import vtk

    ticks, fmt, note = style.bar_format(lo, hi, n=n)
    font = font_file()
    for bar in pl.scalar_bars.values():
        labels = vtk.vtkDoubleArray()
        for t in ticks:
            labels.InsertNextValue(float(t))
        bar.SetUseCustomLabels(True)
        bar.SetCustomLabels(labels)
        bar.SetLabelFormat(fmt)
        bar.SetVerticalTitleSeparation(14)
        if note and not bar.GetTitle().endswith(f"({note})"):
            bar.SetTitle(f"{bar.GetTitle()}\n({note})")
        if font is None:
            continue
        for prop in (bar.GetTitleTextProperty(), bar.GetLabelTextProperty()):
            prop.SetFontFamily(vtk.VTK_FONT_FILE)
            prop.SetFontFile(font)


def clim(lo: float, hi: float) -> tuple[float, float]:
    """The colour range to draw (a constant field still needs a non-empty one).

    Args:
        lo, hi: the field's range.
    """
    if hi > lo:
        return lo, hi
    pad = max(abs(lo), 1.0) * 1e-12
    return lo - pad, hi + pad


def plan_view(pl, points: np.ndarray, *, bar: bool = True) -> None:
    """Look down on the plate, filling the window (left of the colour bar, if there is one).

    Args:
        pl: the plotter.
        points: (n, 2) the points to frame.
        bar: leave room for a colour bar at the right.
    """
    pl.view_xy()
    pl.camera.parallel_projection = True
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, extent = 0.5 * (lo + hi), np.maximum(hi - lo, 1e-12)
    width = 0.78 if bar else 0.90  # fractions of the window
    middle = 0.44 if bar else 0.50
    px = min(width * WINDOW[0] / extent[0], 0.68 * WINDOW[1] / extent[1])  # pixels per mm
    focal_x = centre[0] + (0.5 - middle) * WINDOW[0] / px
    pl.camera.focal_point = (focal_x, centre[1], 0.0)
    pl.camera.position = (focal_x, centre[1], 10 * extent.max())
    pl.camera.up = (0.0, 1.0, 0.0)
    pl.camera.parallel_scale = 0.5 * WINDOW[1] / px


def describe_plotter(pl, path: Path) -> dict[str, Any]:
    """The texts of a pyvista picture: each colour bar's title, its labels as drawn (the custom
    labels through the label format) and colour range; the corner texts.

    Args:
        pl: the plotter, before it is closed.
        path: the file it goes to.
    """
    bars = []
    for bar in pl.scalar_bars.values():
        fmt = bar.GetLabelFormat()
        if bar.GetUseCustomLabels():
            values = bar.GetCustomLabels()
            labels = [fmt % values.GetValue(i) for i in range(values.GetNumberOfTuples())]
        else:
            labels = []
        lut = bar.GetLookupTable()
        bars.append(
            {
                "label": bar.GetTitle(),
                "ticks": labels,
                "limits": tuple(float(v) for v in lut.GetRange()),
                "colours": [
                    tuple(lut.GetTableValue(i)[:3])
                    for i in (0, lut.GetNumberOfColors() // 2, lut.GetNumberOfColors() - 1)
                ],
            }
        )
    texts = []
    for actor in pl.renderer.actors.values():
        get = getattr(actor, "GetInput", None)
        if get is not None and isinstance(get(), str):
            texts.append(get())
    return {"path": Path(path), "kind": "pyvista", "axes": [], "colour_bars": bars, "texts": texts}


def save(pl, path: Path) -> None:
    """Screenshot ``pl`` into ``path`` (its folder is made) and close it.

    Args:
        pl: the plotter.
        path: the PNG to write.
    """
    if style._records is not None:
        style.record(describe_plotter(pl, path))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pl.screenshot(str(path))
    pl.close()


def case_title(data: Gathered, case: str) -> str:
    """θ, η, μ, ε of ``data`` and the case's name, for a picture's title.

    Args:
        data: the gathered solution.
        case: the case's name.
    """
    return (
        f"θ = {data.theta:g}°, η = {data.eta:g} MPa, μ = {data.mu:g}, "
        f"ε = {style.sci(data.eps)} mm  ({case})"
    )
