"""Mesh convergence: a case solved on meshes that halve h, observed orders, Richardson.

``warpweft converge CASE`` solves CASE on the plates nx·2^k × ny·2^k, k = 0 … N − 1, from the
case's own mesh.  For a quantity q with values q₀, q₁, q₂ on three successive meshes (ratio
r = 2 of the element sizes), the observed order is

    p = ln(|q₁ − q₀| / |q₂ − q₁|) / ln r,

and, if the meshes are in the asymptotic range, Richardson's extrapolation and Roache's grid
convergence index (a factor of safety 1.25 for three meshes or more) give

    q* = q₂ + (q₂ − q₁)/(r^p − 1),   error estimate = 1.25 |q₂ − q₁|/(r^p − 1).

The asymptotic range is checked, not assumed: the changes must keep their sign, the order must be
positive, and the last two observed orders (four meshes or more) must agree within 25 %.  Where
they do not, the record says so (``"asymptotic": false`` with the reason) and gives no
extrapolated value, only the finest mesh's value and its last change.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import geometry
from mpi4py import MPI

from . import meshing, postprocess, simulation
from .config import Config, InputError

CONVERGENCE_FILE = "convergence.json"
CONVERGENCE_PICTURE = "convergence.png"
RATIO = 2.0  # h is halved from one level to the next
ORDER_AGREEMENT = 0.25  # the last two observed orders agree within 25 %: asymptotic
SAFETY = 1.25  # Roache's factor of safety of the grid convergence index (three meshes or more)
BAND_SAMPLES = 4001  # points along x = L/2 at which the slip is evaluated for the band width

# the figures of merit whose convergence is measured (keys of a level record)
QUANTITIES = (
    "reaction_right_x",
    "friction_dissipation",
    "slip_area_fraction",
    "clear_slip_area_fraction",
    "max_slip",
    "slip_band_width_mm",
)
UNITS = {
    "reaction_right_x": "N",
    "friction_dissipation": "N mm",
    "slip_area_fraction": "",
    "clear_slip_area_fraction": "",
    "max_slip": "mm",
    "slip_band_width_mm": "mm",
}


# --- the slip band along the mid-line -----------------------------------------------------------


def slip_along_midline(model, *, samples: int = BAND_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """(y, |ū|(L/2, y)): the finite-element slip evaluated at ``samples`` points of the line
    x = (x_min + x_max)/2, from y_min to y_max (the same arrays on every rank)."""
    mesh = model.mesh
    comm = mesh.comm
    coords = mesh.geometry.x[:, :2]
    lo = [comm.allreduce(float(coords[:, i].min(initial=np.inf)), op=MPI.MIN) for i in (0, 1)]
    hi = [comm.allreduce(float(coords[:, i].max(initial=-np.inf)), op=MPI.MAX) for i in (0, 1)]
    y = np.linspace(lo[1], hi[1], samples)
    points = np.zeros((samples, 3))
    points[:, 0] = 0.5 * (lo[0] + hi[0])
    points[:, 1] = y
    slip = postprocess.interpolate(model.W, model.slip, "slip")
    tdim = mesh.topology.dim
    tree = geometry.bb_tree(mesh, tdim)
    colliding = geometry.compute_colliding_cells(
        mesh, geometry.compute_collisions_points(tree, points), points
    )
    owned = mesh.topology.index_map(tdim).size_local
    found, cells = [], []
    for i in range(samples):
        links = colliding.links(i)
        links = links[links < owned]
        if len(links):
            found.append(i)
            cells.append(links[0])
    values = np.zeros((0, 2))
    if found:
        values = slip.eval(points[found], np.asarray(cells, dtype=np.int32)).reshape(-1, 2)
    parts = comm.gather((np.asarray(found, dtype=np.int64), np.linalg.norm(values, axis=1)))
    size = None
    if comm.rank == 0:
        size = np.full(samples, np.nan)
        for idx, norms in parts:
            size[idx] = norms
    size = comm.bcast(size, root=0)
    if np.isnan(size).any():
        raise RuntimeError("the mid-line x = L/2 is not covered by the mesh")
    return y, size


def band_from_edge(distance: np.ndarray, slip: np.ndarray, threshold: float) -> float:
    """The width of the band |ū| ≥ threshold that starts at distance 0 (an edge): the distance to
    the first crossing below the threshold, linearly interpolated between the samples."""
    if slip[0] < threshold:
        return 0.0
    below = np.flatnonzero(slip < threshold)
    if below.size == 0:
        return float(distance[-1])
    j = int(below[0])
    s0, s1 = slip[j - 1], slip[j]
    return float(distance[j - 1] + (distance[j] - distance[j - 1]) * (s0 - threshold) / (s0 - s1))


def band_front(distance: np.ndarray, slip: np.ndarray, *, eps: float) -> float:
    """Where the band that starts at distance 0 ends, from the quadratic growth of the slip
    behind a stick/slip front: ū ≈ c (d_f − d)², so √|ū| is linear in d (the shear-lag
    solution, ū = τ ξ² (1/k₁ + 1/k₂)/2, is exactly so).  The least-squares line through
    √|ū| over the band's first three quarters (|ū| ≥ |ū|(0)/16, clear of the element that
    holds the front, once the band spans a few elements) is extrapolated to 0.  0 if the slip
    at the edge is below ε; the ε crossing if fewer than two samples qualify or if the line
    puts the front beyond twice the crossing (no quadratic growth to fit)."""
    if slip[0] < eps:
        return 0.0
    crossing = band_from_edge(distance, slip, eps)
    inside = (distance < crossing) & (slip >= slip[0] / 16.0)
    if inside.sum() < 2 or crossing >= distance[-1]:
        return crossing
    slope, intercept = np.polyfit(distance[inside], np.sqrt(slip[inside]), 1)
    front = -intercept / slope if slope < 0.0 else np.inf
    if front > 2.0 * crossing:  # no quadratic growth to fit: a band of barely sliding points
        return crossing
    return float(front)


def slip_band_width(model) -> dict[str, float]:
    """The sliding bands at the free edges along the mid-line x = L/2, in mm.

    ``bottom`` and ``top``: the width of the band that starts at y = 0 (y = W), located by
    :func:`band_front` (the quadratic growth of the slip behind the front); ``mean``, their
    average, is the ``slip_band_width_mm`` of the convergence record.  ``bottom_crossing`` and
    ``top_crossing``: the distance to where the finite-element slip first falls below ε, which
    a front inside an element places at that element's sticking node (O(h))."""
    y, slip = slip_along_midline(model)
    eps = float(model.params.eps.value)
    out = {}
    for edge, d, s in (("bottom", y - y[0], slip), ("top", (y[-1] - y)[::-1], slip[::-1])):
        out[edge] = band_front(d, s, eps=eps)
        out[f"{edge}_crossing"] = band_from_edge(d, s, eps)
    out["mean"] = 0.5 * (out["bottom"] + out["top"])
    return out


# --- observed orders and Richardson's extrapolation ----------------------------------------------


def observed_orders(values: list[float], *, ratio: float = RATIO) -> list[float | None]:
    """The order of each three successive values (None where the changes alternate in sign or
    vanish: no order is defined)."""
    orders: list[float | None] = []
    for a, b, c in zip(values, values[1:], values[2:], strict=False):
        d1, d2 = b - a, c - b
        if d1 == 0.0 or d2 == 0.0 or (d1 > 0) != (d2 > 0):
            orders.append(None)
        else:
            orders.append(math.log(abs(d1 / d2)) / math.log(ratio))
    return orders


def extrapolate(values: list[float], *, ratio: float = RATIO) -> dict[str, Any]:
    """Richardson's extrapolation of the values on meshes of ratio ``ratio``, where the observed
    orders show the asymptotic range (see the module docstring); else the reason why not."""
    orders = observed_orders(values, ratio=ratio)
    fine = values[-1]
    change = abs(values[-1] - values[-2]) if len(values) > 1 else None
    entry: dict[str, Any] = {
        "value": None,
        "error_estimate": None,
        "asymptotic": False,
        "finest": fine,
        "last_change": change,
    }
    p = orders[-1] if orders else None
    if not orders:
        entry["note"] = "an observed order needs three meshes"
    elif change == 0.0 and abs(values[-2] - values[-3]) == 0.0:
        entry.update(value=fine, error_estimate=0.0, asymptotic=True)
        entry["note"] = "unchanged on the last three meshes"
    elif p is None:
        entry["note"] = "the last changes alternate in sign or vanish: no order"
    elif p <= 0.0:
        entry["note"] = f"the changes do not shrink (order {p:.2f})"
    elif len(orders) < 2 or orders[-2] is None:
        entry["note"] = f"one order ({p:.2f}) from the last three meshes: not confirmed"
    elif abs(p - orders[-2]) > ORDER_AGREEMENT * p:
        entry["note"] = f"the last two orders disagree ({orders[-2]:.2f}, {p:.2f})"
    else:
        factor = ratio**p - 1.0
        entry.update(
            value=fine + (values[-1] - values[-2]) / factor,
            error_estimate=SAFETY * change / factor,
            asymptotic=True,
        )
    return entry


# --- the study ----------------------------------------------------------------------------------


def level_record(sim: simulation.Simulation) -> dict[str, Any]:
    """The figures of merit of one mesh (one entry of ``levels``)."""
    model = sim.model
    s = sim.summary
    plate = sim.cfg["plate"]
    band = slip_band_width(model)
    cells = model.mesh.topology.index_map(model.mesh.topology.dim).size_global
    return {
        "nx": plate["nx"],
        "ny": plate["ny"],
        "cells": cells,
        "dofs": s["dofs"],
        "h_mm": max(plate["length"] / plate["nx"], plate["width"] / plate["ny"]),
        "reaction_right_x": s["reaction_right"]["x"],
        "friction_dissipation": s["friction_dissipation"],
        "slip_area_fraction": s["slip_area_fraction"],
        "slip_area_points": s.get("slip_area_points", "quadrature"),
        "clear_slip_area_fraction": s["clear_slip_area_fraction"],
        "max_slip": s["max_slip"],
        "slip_band_width_mm": band["mean"],
        "slip_band_mm": {k: v for k, v in band.items() if k != "mean"},
        "newton_iterations": sum(s["newton_iterations"]),
        "wall_time_s": s["wall_time_s"],
    }


def check(cfg: Config, *, levels: int) -> None:
    """Refuse what cannot be refined by halving h, before any solve (InputError)."""
    plate = cfg["plate"]
    if plate["mesh_file"]:
        raise InputError(
            "converge halves h of the generated plate (plate.nx, plate.ny); it cannot refine "
            f"the mesh file {plate['mesh_file']!r}"
        )
    if cfg["forming"]["steps"] > 0:
        raise InputError("converge solves the static problem; forming.steps must be 0")
    if levels < 3:
        raise InputError(f"--levels {levels}: an observed order needs at least 3 meshes")
    scale = 2 ** (levels - 1)
    meshing.check_size(plate["nx"] * scale, plate["ny"] * scale)


def study(
    cfg: Config,
    *,
    levels: int = 4,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    log: Callable[[str], None] = lambda message: None,
) -> dict[str, Any]:
    """Solve ``cfg`` on ``levels`` meshes halving h and return the convergence record.  A level
    that fails raises ConvergenceError with ``partial``, the record of the levels before it."""
    from .nonlinear import ConvergenceError

    check(cfg, levels=levels)
    nx, ny = cfg["plate"]["nx"], cfg["plate"]["ny"]
    record: dict[str, Any] = {
        "case": cfg.name,
        "ranks": comm.size,
        "ratio": RATIO,
        "levels": [],
        "quantities": list(QUANTITIES),
        "parameters": cfg.data,
    }
    t0 = time.perf_counter()
    for k in range(levels):
        level_cfg = cfg.with_overrides({"plate.nx": nx * 2**k, "plate.ny": ny * 2**k})
        try:
            sim = simulation.run(level_cfg, comm=comm, petsc_options=petsc_options, quiet=True)
        except ConvergenceError as err:
            err.partial = record
            err.args = (f"level {k + 1} ({nx * 2**k} x {ny * 2**k}): {err}",)
            raise
        row = level_record(sim)
        record["levels"].append(row)
        log(
            f"level {k + 1}/{levels}: {row['nx']} x {row['ny']}, {row['dofs']} unknowns, "
            f"Rx = {row['reaction_right_x']:.6f} N, dissipation = "
            f"{row['friction_dissipation']:.4f} N mm, slip area = "
            f"{100 * row['slip_area_fraction']:.3f} % at the {row['slip_area_points']} (clear slip "
            f"{100 * row['clear_slip_area_fraction']:.3f} %), band = "
            f"{row['slip_band_width_mm']:.3f} mm ({row['wall_time_s']:.1f} s)"
        )
    record["observed_order"] = {}
    record["observed_orders"] = {}
    record["extrapolated"] = {}
    for q in QUANTITIES:
        values = [row[q] for row in record["levels"]]
        orders = observed_orders(values)
        record["observed_orders"][q] = orders
        record["observed_order"][q] = orders[-1] if orders else None
        record["extrapolated"][q] = extrapolate(values)
    record["wall_time_s"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    return record


def report(record: dict[str, Any]) -> list[str]:
    """The lines printed after the study: per quantity its order and extrapolated value, or why
    there is none."""
    lines = []
    for q in record["quantities"]:
        e = record["extrapolated"][q]
        p = record["observed_order"][q]
        order = "order -" if p is None else f"order {p:.2f}"
        unit = f" {UNITS[q]}" if UNITS[q] else ""
        if e["asymptotic"]:
            lines.append(
                f"  {q}: {order}, extrapolated {e['value']:.6g} ± {e['error_estimate']:.2g}{unit}"
            )
        else:
            lines.append(
                f"  {q}: not asymptotic ({e['note']}); finest mesh {e['finest']:.6g}{unit}, "
                f"last change {e['last_change']:.2g}"
            )
    return lines


# --- the picture ---------------------------------------------------------------------------------


def plot(record: dict[str, Any], path: Path) -> None:
    """Each quantity against h, with the extrapolated value and its error estimate where the
    meshes are asymptotic."""
    from .figures import _finish, _pyplot

    plt = _pyplot()
    qs = record["quantities"]
    fig, axes = plt.subplots(2, (len(qs) + 1) // 2, figsize=(15, 8), dpi=110)
    h = np.array([row["h_mm"] for row in record["levels"]])
    for q, ax in zip(qs, axes.ravel(), strict=False):
        values = np.array([row[q] for row in record["levels"]])
        ax.semilogx(h, values, "o-", color="#1f77b4", label="uniform meshes")
        e = record["extrapolated"][q]
        if e["asymptotic"]:
            ax.axhline(e["value"], color="#d62728", linestyle="--", label="Richardson")
            ax.axhspan(
                e["value"] - e["error_estimate"],
                e["value"] + e["error_estimate"],
                color="#d62728",
                alpha=0.15,
            )
            title = f"{q} (order {record['observed_order'][q]:.2f})"
        else:
            title = f"{q}: not asymptotic"
        for row, value in zip(record["levels"], values, strict=True):
            ax.annotate(f"{row['nx']}×{row['ny']}", (row["h_mm"], value), fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("h [mm]")
        unit = UNITS[q]
        ax.set_ylabel(f"{q} [{unit}]" if unit else q)
        ax.invert_xaxis()
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes.ravel()[len(qs) :]:
        ax.set_visible(False)
    fig.suptitle(f"Mesh convergence of {record['case']} (h halved per level)")
    _finish(fig, path)
