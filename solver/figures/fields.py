"""A field of ``fields.xdmf`` on a pyvista plotter, for :meth:`solver.api.Result.plot`: a colour
bar titled in words with the unit, at round ticks; signed fields in a diverging colour map
centred on 0; a constant field says so."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import scene, style

__all__ = ["FIELD_LABELS", "SIGNED_FIELDS", "add_field", "field_label"]

# the colour-bar titles of the fields of postprocess.FIELD_UNITS (a vector field by its length)
FIELD_LABELS = {
    "u1": "|u¹|, layer 1 (weft) [mm]",
    "u2": "|u²|, layer 2 (warp) [mm]",
    "mean_u": "|(u¹ + u²)/2| [mm]",
    "slip": "slip |u¹ − u²| [mm]",
    "sliding": "sliding (1) or sticking (0)",
    "p": "contact pressure p [MPa]",
    "shear_angle": "shear angle φ [deg]",
    "sigma_T": "friction traction |σ_T| [MPa]",
    "min_fibre_strain": "smallest fibre strain [-]",
    "wrinkling": "wrinkling (1) or not (0)",
}
SIGNED_FIELDS = frozenset({"shear_angle", "min_fibre_strain"})


def field_label(name: str) -> str:
    """The colour-bar title of the field ``name``: :data:`FIELD_LABELS`, else the unit of
    ``postprocess.FIELD_UNITS`` in brackets, else the name.

    Args:
        name: the field's name in fields.xdmf.
    """
    if name in FIELD_LABELS:
        return FIELD_LABELS[name]
    try:
        from ..postprocess import FIELD_UNITS
    except ImportError:  # pragma: no cover - without DOLFINx
        FIELD_UNITS = {}
    unit = FIELD_UNITS.get(name, "").split(",")[0].strip()
    return f"{name} [{unit}]" if unit else name


def add_field(pl, grid, name: str, *, label: str | None = None, n: int = 5, **kwargs: Any):
    """Add ``grid`` to ``pl`` coloured by its array ``name`` (point or cell data), with a colour
    bar titled ``label`` at round ticks (at most ``n`` + 1); a signed field
    (:data:`SIGNED_FIELDS`) in a diverging map over a symmetric range.

    Args:
        pl: a pyvista Plotter.
        grid: the mesh, holding the array ``name``.
        name: the field's name.
        label: the bar's title (default :func:`field_label`).
        n: at most ``n`` + 1 ticks.
        kwargs: for ``Plotter.add_mesh`` (a ``cmap``, ``clim`` or ``scalar_bar_args`` given
            here wins).

    Returns:
        The mesh's actor.
    """
    values = np.asarray(grid[name], dtype=float)
    lo, hi = (float(values.min()), float(values.max())) if values.size else (0.0, 0.0)
    signed = name in SIGNED_FIELDS and "clim" not in kwargs
    clim = kwargs.pop("clim", None)
    if clim is None:
        clim = style.symmetric_range(values) if signed else scene.clim(lo, hi)
    if signed:
        kwargs.setdefault("cmap", style.SIGNED)
    bar = {"title": label or field_label(name), "color": "black"}
    bar.update(kwargs.pop("scalar_bar_args", {}))
    actor = pl.add_mesh(grid, scalars=name, clim=clim, scalar_bar_args=bar, **kwargs)
    if kwargs.get("show_scalar_bar", True):
        ticks = clim if signed else (lo, hi)
        scene.finish_bar(pl, *ticks, n=n)
    return actor
