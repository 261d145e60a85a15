"""Forming's pictures: the load steps of a forming run (:mod:`solver.forming`), the force against
the end displacement, the shear maps of the specimen and, for the bias extension, the central
shear angle against the pin-jointed net."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from . import style

__all__ = [
    "CENTRAL_FIGURE",
    "FORCE_FIGURE",
    "MAPS_FIGURE",
    "forming_figures",
    "plot_central_angle",
    "plot_force_displacement",
    "plot_shear_maps",
]

FORCE_FIGURE = "force_displacement.png"
CENTRAL_FIGURE = "central_shear_angle.png"
MAPS_FIGURE = "shear_angle_maps.png"
DISPLACEMENT_LABEL = "end displacement d [mm]"


def forming_figures(
    steps: list[dict[str, Any]],
    shots: list[tuple[dict[str, Any], dict[str, np.ndarray]]],
    folder: Path,
    *,
    title: str,
    locking: float,
    central: bool,
) -> None:
    """The pictures of a forming run into ``folder``: :data:`FORCE_FIGURE`,
    :data:`MAPS_FIGURE` and, with ``central`` (bias extension), :data:`CENTRAL_FIGURE`.

    Args:
        steps: the accepted load steps' records.
        shots: (record, snapshot) of the steps to map; a snapshot has ``polygons`` and
            ``gamma``.
        folder: where the PNGs go.
        title: the figures' title.
        locking: the locking angle [deg], above which a cell is outlined.
        central: draw the central shear angle too.
    """
    plot_force_displacement(steps, folder / FORCE_FIGURE, title=title)
    plot_shear_maps(shots, folder / MAPS_FIGURE, locking=locking)
    if central:
        plot_central_angle(steps, folder / CENTRAL_FIGURE, title=title)


def plot_force_displacement(steps: list[dict[str, Any]], path: Path, *, title: str) -> None:
    """force_displacement.png: the pull force against the end displacement.

    Args:
        steps: the load steps' records (``displacement``, ``force``).
        path: the PNG to write.
        title: the figure's title.
    """
    plt = style.pyplot()
    d = [0.0] + [s["displacement"] for s in steps]
    f = [0.0] + [s["force"]["x"] for s in steps]
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    ax.plot(d, f, "o-", ms=3)
    ax.set_xlabel(DISPLACEMENT_LABEL)
    ax.set_ylabel("pull force F [N]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    style.finish(fig, path, dpi=120)


def plot_shear_maps(
    shots: list[tuple[dict[str, Any], dict[str, np.ndarray]]], path: Path, *, locking: float
) -> None:
    """shear_angle_maps.png: |γ| on the deformed specimen at several load steps, the cells
    beyond the locking angle outlined in red (with a legend entry).

    Args:
        shots: (record, snapshot) per map; a snapshot has ``polygons`` (m, k, 2) and ``gamma``.
        path: the PNG to write.
        locking: the locking angle [deg].
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch

    plt = style.pyplot()
    vmax = max(float(s["gamma"].max(initial=0.0)) for _, s in shots) or 1.0
    fig, axes = plt.subplots(
        len(shots), 1, figsize=(6.5, 2.1 * len(shots) + 0.9), layout="constrained", squeeze=False
    )
    any_locked = False
    for ax, (record, shot) in zip(axes[:, 0], shots, strict=True):
        pc = PolyCollection(
            shot["polygons"],
            array=shot["gamma"],
            cmap=style.SEQUENTIAL,
            edgecolors="face",
            linewidths=0.2,
        )
        pc.set_clim(0.0, vmax)
        ax.add_collection(pc)
        locked = shot["gamma"] > locking
        if locked.any():
            any_locked = True
            ax.add_collection(
                PolyCollection(
                    shot["polygons"][locked], facecolors="none", edgecolors="red", linewidths=0.6
                )
            )
        ax.autoscale_view()
        ax.set_aspect("equal")
        text = (
            f"d = {record['displacement']:.1f} mm, max |γ| = {record['max_shear_angle_deg']:.1f}°"
        )
        if "central_shear_angle_deg" in record:
            text += f", centre {record['central_shear_angle_deg']:.1f}°"
            if record.get("kinematic_shear_angle_deg") is not None:
                text += f" (kinematic {record['kinematic_shear_angle_deg']:.1f}°)"
        ax.set_title(text, fontsize=9)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
    if any_locked:
        fig.legend(
            handles=[
                Patch(
                    facecolor="none",
                    edgecolor="red",
                    linewidth=0.8,
                    label=f"locked: |γ| > {locking:g}° (the locking angle)",
                )
            ],
            loc="outside lower center",
            fontsize=9,
            frameon=False,
        )
    style.colour_bar(
        fig,
        pc,
        label="shear angle |γ| [deg]",
        lo=0.0,
        hi=vmax,
        n=6,
        ax=axes[:, 0].tolist(),
        shrink=0.8,
    )
    style.finish(fig, path, dpi=120)


def plot_central_angle(steps: list[dict[str, Any]], path: Path, *, title: str) -> None:
    """central_shear_angle.png: the central-zone shear angle against the kinematic prediction.

    Args:
        steps: the load steps' records (``central_shear_angle_deg``,
            ``kinematic_shear_angle_deg``).
        path: the PNG to write.
        title: the figure's title.
    """
    plt = style.pyplot()
    d = [0.0] + [s["displacement"] for s in steps]
    fe = [0.0] + [s["central_shear_angle_deg"] for s in steps]
    kin = [0.0] + [s["kinematic_shear_angle_deg"] for s in steps]
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    ax.plot(d, fe, "o", ms=4, label="warpweft, central zone")
    ax.plot(d, [math.nan if k is None else k for k in kin], "-", label="pin-jointed net")
    ax.set_xlabel(DISPLACEMENT_LABEL)
    ax.set_ylabel("shear angle γ in the central zone [deg]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    style.finish(fig, path, dpi=120)
