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

``warpweft converge CASE --steps-levels N`` is the same study in the load step of a forming case
(forming.steps ≥ 1): the case's mesh, s·2^k load steps for k = 0 … N − 1 (the increment Δt = 1/steps
halves), the same orders and the same asymptotic test on the stepped quantities of the forming
summary.  The two studies are separate: one command does one of them.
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

from . import meshing, postprocess, sequencing, simulation
from .config import Config, InputError
from .transfer import carry_state

CONVERGENCE_FILE = "convergence.json"
CONVERGENCE_PICTURE = "convergence.png"
RATIO = 2.0  # h is halved from one level to the next
ORDER_AGREEMENT = 0.25  # the last two observed orders agree within 25 %: asymptotic
SAFETY = 1.25  # Roache's factor of safety of the grid convergence index (three meshes or more)
ACTIVE_AREA_DELTAS = (0.05, 0.1, 0.25, 0.5, 0.75, 0.9)  # the levels of active_area_by_delta
# the time left of a study: a level's work grows as its unknowns to this power (the defaults'
# stick/slip solve time, 68 x 38 to 272 x 152, benchmarks/defaults.json)
WORK_EXPONENT = 1.1
BAND_SAMPLES = 4001  # points along x = L/2 at which the slip is evaluated for the band width

# the figures of merit whose convergence is measured (keys of a level record)
QUANTITIES = (
    "reaction_right_x",
    "friction_dissipation",
    "slip_area_fraction",
    "clear_slip_area_fraction",
    "active_area_fraction",
    "max_slip",
    "slip_band_width_mm",
)
# the stepped quantities of a forming run (keys of a steps_levels record; the central shear
# angle only for the bias-extension specimen)
STEP_QUANTITIES = (
    "force",
    "central_shear_angle_deg",
    "max_shear_angle_deg",
    "slip_fraction",
    "friction_dissipation",
)
UNITS = {
    "force": "N",
    "central_shear_angle_deg": "deg",
    "max_shear_angle_deg": "deg",
    "slip_fraction": "",
    "reaction_right_x": "N",
    "friction_dissipation": "N mm",
    "slip_area_fraction": "",
    "clear_slip_area_fraction": "",
    "active_area_fraction": "",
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


def extrapolate(
    values: list[float], *, ratio: float = RATIO, levels: str = "meshes"
) -> dict[str, Any]:
    """Richardson's extrapolation of the values on meshes of ratio ``ratio``, where the observed
    orders show the asymptotic range (see the module docstring); else the reason why not.
    ``levels`` names the levels in the notes ("meshes", "step sizes")."""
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
        entry["note"] = f"an observed order needs three {levels}"
    elif change == 0.0 and abs(values[-2] - values[-3]) == 0.0:
        entry.update(value=fine, error_estimate=0.0, asymptotic=True)
        entry["note"] = f"unchanged on the last three {levels}"
    elif p is None:
        entry["note"] = "the last changes alternate in sign or vanish: no order"
    elif p <= 0.0:
        entry["note"] = f"the changes do not shrink (order {p:.2f})"
    elif len(orders) < 2 or orders[-2] is None:
        entry["note"] = f"one order ({p:.2f}) from the last three {levels}: not confirmed"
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
        "active_area_fraction": s["active_area_fraction"],
        "active_area_delta": s["active_area_delta"],
        # the same area at other levels 1 − δ, to show how the choice of δ converges
        "active_area_by_delta": dict(
            zip(
                (str(d) for d in ACTIVE_AREA_DELTAS),
                postprocess.active_area_fractions(model, deltas=ACTIVE_AREA_DELTAS),
                strict=True,
            )
        ),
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
        raise InputError(
            "converge --levels solves the static problem on finer meshes; forming.steps must be "
            "0 (--steps-levels N studies the load step)"
        )
    if levels < 3:
        raise InputError(f"--levels {levels}: an observed order needs at least 3 meshes")
    scale = 2 ** (levels - 1)
    meshing.check_size(plate["nx"] * scale, plate["ny"] * scale, linear=cfg["solver"]["linear"])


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
    nested = cfg["solver"]["grid_sequence"] != 0  # "auto" (the default) or a count
    record["nested"] = nested
    initial = None
    # the work of each level for the time left: unknowns to the power GROWTH (benchmarks/)
    work = [sequencing.vertex_dofs(nx * 2**k, ny * 2**k) ** WORK_EXPONENT for k in range(levels)]
    for k in range(levels):
        overrides = {"plate.nx": nx * 2**k, "plate.ny": ny * 2**k}
        if nested:  # the level starts from the previous one's solution, not its own sequence
            overrides["solver.grid_sequence"] = 0
        level_cfg = cfg.with_overrides(overrides)
        t_level = time.perf_counter()
        try:
            sim = simulation.run(
                level_cfg,
                comm=comm,
                petsc_options=petsc_options,
                quiet=True,
                initial=initial,
                progress=lambda line, k=k: log(f"  level {k + 1}/{levels}: {line}"),
            )
        except ConvergenceError as err:
            err.partial = record
            err.args = (f"level {k + 1} ({nx * 2**k} x {ny * 2**k}): {err}",)
            raise
        if nested and k + 1 < levels:
            initial = carry_state(sim.model)
        row = level_record(sim)
        row["wall_time_s"] = comm.allreduce(time.perf_counter() - t_level, op=MPI.MAX)
        row["initial"] = "previous level" if nested and k > 0 else "cold"
        record["levels"].append(row)
        left = simulation.time_left(time.perf_counter() - t0, sum(work[: k + 1]), sum(work))
        log(
            f"level {k + 1}/{levels}: {row['nx']} x {row['ny']}, {row['dofs']} unknowns, "
            f"Rx = {row['reaction_right_x']:.6f} N, dissipation = "
            f"{row['friction_dissipation']:.4f} N mm, slip area = "
            f"{100 * row['slip_area_fraction']:.3f} % at the {row['slip_area_points']} (clear slip "
            f"{100 * row['clear_slip_area_fraction']:.3f} %), active area = "
            f"{100 * row['active_area_fraction']:.3f} %, band = "
            f"{row['slip_band_width_mm']:.3f} mm ({row['wall_time_s']:.1f} s{left})"
        )
    _orders(record, record["levels"])
    record["wall_time_s"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    return record


def _orders(record: dict[str, Any], rows: list[dict[str, Any]], *, levels: str = "meshes") -> None:
    """``observed_order``, ``observed_orders`` and ``extrapolated`` of ``record["quantities"]``
    from the levels ``rows`` (ratio 2)."""
    record["observed_order"] = {}
    record["observed_orders"] = {}
    record["extrapolated"] = {}
    for q in record["quantities"]:
        values = [row[q] for row in rows]
        orders = observed_orders(values)
        record["observed_orders"][q] = orders
        record["observed_order"][q] = orders[-1] if orders else None
        record["extrapolated"][q] = extrapolate(values, levels=levels)


# --- the study in the load step -----------------------------------------------------------------


def check_steps(cfg: Config, *, steps_levels: int) -> None:
    """Refuse a load-step study that cannot run, before any solve (InputError)."""
    fcfg = cfg["forming"]
    steps = fcfg["steps"]
    if steps < 1:
        raise InputError(
            f"--steps-levels halves the load step of a forming case; {cfg.name} is static "
            "(forming.steps = 0): give --steps S"
        )
    if cfg["draping"]["stroke"] > 0:
        raise InputError(
            f"--steps-levels studies the plate's forming runs; {cfg.name} is a draping case "
            "(draping.stroke > 0)"
        )
    if steps_levels < 3:
        raise InputError(f"--steps-levels {steps_levels}: an observed order needs 3 step sizes")
    finest = steps * 2 ** (steps_levels - 1)
    if 1.0 / finest < fcfg["min_step"] * (1 - 1e-12):
        raise InputError(
            f"--steps-levels {steps_levels}: the finest level's {finest} steps would make the "
            f"increment 1/{finest} smaller than forming.min_step = {fcfg['min_step']:g}"
        )


class SwitchCounter:
    """Counts the stick→slip switches of a forming run: after each accepted step, the points of
    the friction integral that add irreversible slip (more than friction.SLIDING ε) for the first
    time.  ``onset_steps`` is the number of steps in which at least one point switches; once it
    stops growing as the step halves, every switch has a step of its own."""

    def __init__(self, model) -> None:
        from . import friction

        self.model = model
        self.comm = model.mesh.comm
        im = model.Lq.dofmap.index_map
        self.owned = im.size_local * model.Lq.dofmap.index_map_bs
        self.previous = model.slip_plastic.x.array[: self.owned].copy()
        self.threshold = friction.SLIDING * float(model.params.eps.value)
        self.slid = np.zeros(self.owned // 2, dtype=bool)
        self.points = self.comm.allreduce(self.owned // 2, op=MPI.SUM)
        self.onset_steps = 0

    def __call__(self, record: dict[str, Any], state: dict[str, Any] | None = None) -> None:
        """After an accepted step (the driver's ``on_accept``)."""
        current = self.model.slip_plastic.x.array[: self.owned]
        step = np.linalg.norm((current - self.previous).reshape(-1, 2), axis=1)
        new = (step > self.threshold) & ~self.slid
        self.slid |= new
        self.previous = current.copy()
        if self.comm.allreduce(int(np.count_nonzero(new)), op=MPI.SUM):
            self.onset_steps += 1

    @property
    def sliding_points(self) -> int:
        return self.comm.allreduce(int(np.count_nonzero(self.slid)), op=MPI.SUM)


def step_record(
    cfg: Config, result, switches: SwitchCounter, *, wall_time_s: float
) -> dict[str, Any]:
    """The stepped quantities of one forming run (one entry of ``steps_levels``), as the forming
    summary has them: at the last step the pull force (x, on the loaded boundary), the shear
    angles and the fraction of the area that slides during that step; the friction dissipation
    summed over the steps; and the switch counts of :class:`SwitchCounter`."""
    last = result.steps[-1]
    steps = cfg["forming"]["steps"]
    row = {
        "steps": steps,
        "dt": 1.0 / steps,
        "accepted_steps": len(result.steps),
        "step_cuts": result.cuts,
        "force": last["force"]["x"],
        "max_shear_angle_deg": last["max_shear_angle_deg"],
        "slip_fraction": last["slip_fraction"],
        "friction_dissipation": sum(s["dissipation_step"] for s in result.steps),
        "points": switches.points,
        "sliding_points": switches.sliding_points,
        "onset_steps": switches.onset_steps,
        "newton_iterations": sum(result.newton_iterations),
        "wall_time_s": wall_time_s,
    }
    if "central_shear_angle_deg" in last:
        row["central_shear_angle_deg"] = last["central_shear_angle_deg"]
    return row


def step_study(
    cfg: Config,
    *,
    steps_levels: int,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    log: Callable[[str], None] = lambda message: None,
) -> dict[str, Any]:
    """Solve the forming case ``cfg`` on its mesh with s·2^k load steps, k = 0 … steps_levels − 1
    (s = forming.steps), and return the convergence record in the load step.  A level that
    fails raises ConvergenceError with ``partial``, the record of the levels before it."""
    from . import forming
    from .model import refuse_rigid_motions
    from .nonlinear import ConvergenceError

    check_steps(cfg, steps_levels=steps_levels)
    s0 = cfg["forming"]["steps"]
    bias = cfg["forming"]["specimen"] == "bias-extension"
    record: dict[str, Any] = {
        "case": cfg.name,
        "study": "steps",
        "ranks": comm.size,
        "ratio": RATIO,
        "nx": cfg["plate"]["nx"],
        "ny": cfg["plate"]["ny"],
        "steps_levels": [],
        "quantities": [q for q in STEP_QUANTITIES if bias or q != "central_shear_angle_deg"],
        "parameters": cfg.data,
    }
    plate = None
    t0 = time.perf_counter()
    for k in range(steps_levels):
        steps = s0 * 2**k
        t_level = time.perf_counter()
        level_cfg = cfg.with_overrides({"forming.steps": steps})
        try:
            model = forming.build_model(level_cfg, comm=comm, plate=plate)
            refuse_rigid_motions(model)
            switches = SwitchCounter(model)
            result = simulation.solve_steps(
                forming.Steps(model),
                petsc_options=petsc_options,
                log=lambda message: None,
                on_accept=switches,
            )
        except ConvergenceError as err:
            err.partial = record
            err.args = (f"level {k + 1} ({steps} load steps): {err}",)
            raise
        plate = model.plate  # the same mesh on every level
        wall = comm.allreduce(time.perf_counter() - t_level, op=MPI.MAX)
        row = step_record(level_cfg, result, switches, wall_time_s=wall)
        record["steps_levels"].append(row)
        angle = (
            f"central shear angle = {row['central_shear_angle_deg']:.5f} deg, "
            if "central_shear_angle_deg" in row
            else f"max shear angle = {row['max_shear_angle_deg']:.5f} deg, "
        )
        log(
            f"level {k + 1}/{steps_levels}: {steps} load steps (dt = {row['dt']:.4g}, "
            f"{row['step_cuts']} cuts), F = {row['force']:.6f} N, {angle}slip "
            f"{100 * row['slip_fraction']:.3f} %, dissipation = "
            f"{row['friction_dissipation']:.5f} N mm, {row['sliding_points']} points switch to "
            f"slip in {row['onset_steps']} steps ({row['wall_time_s']:.1f} s)"
        )
    _orders(record, record["steps_levels"], levels="step sizes")
    record["wall_time_s"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    return record


def report(record: dict[str, Any]) -> list[str]:
    """The lines printed after the study: per quantity its order and extrapolated value, or why
    there is none."""
    lines = []
    finest = "finest level" if "steps_levels" in record else "finest mesh"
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
                f"  {q}: not asymptotic ({e['note']}); {finest} {e['finest']:.6g}{unit}, "
                f"last change {e['last_change']:.2g}"
            )
    return lines


# --- the picture ---------------------------------------------------------------------------------

# each quantity of the picture: (words, unit, scale); fractions are drawn in %
PLOT_LABELS = {
    "reaction_right_x": ("reaction Rₓ at x = L", "N", 1.0),
    "friction_dissipation": ("frictional dissipation", "N mm", 1.0),
    "slip_area_fraction": ("slip area, |u¹ − u²| ≥ ε", "%", 100.0),
    "clear_slip_area_fraction": ("slip area, |u¹ − u²| ≥ 10 ε", "%", 100.0),
    "active_area_fraction": (r"active area, $|\sigma^*_T| \geq (1 - \delta)(\mu p)^*$", "%", 100.0),
    "max_slip": ("largest slip max |u¹ − u²|", "mm", 1.0),
    "slip_band_width_mm": ("slip band at the free edges", "mm", 1.0),
    "force": ("pull force F", "N", 1.0),
    "central_shear_angle_deg": ("central shear angle", "deg", 1.0),
    "max_shear_angle_deg": ("largest shear angle", "deg", 1.0),
    "slip_fraction": ("slip area of the step", "%", 100.0),
}


def plot(record: dict[str, Any], path: Path) -> None:
    """Each quantity against h (or, for the load-step study, against Δt), with the extrapolated
    value and its error estimate where the levels are asymptotic; fractions in %, the levels'
    meshes (or step counts) on the top axis, one legend for every mark.

    Args:
        record: a convergence record (convergence.json).
        path: the PNG to write.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .figures import finish, log_ticks, pyplot, sci

    plt = pyplot()
    steps = "steps_levels" in record
    rows = record["steps_levels"] if steps else record["levels"]
    qs = list(record["quantities"])
    if (
        not steps
        and "active_area_fraction" not in qs
        and all("active_area_fraction" in row for row in rows)
    ):
        qs.append("active_area_fraction")  # the slip measure that converges
    ncols = (len(qs) + 2) // 2  # room for the legend in a panel of its own
    fig, axes = plt.subplots(2, ncols, figsize=(3.9 * ncols, 8.4), dpi=110, squeeze=False)
    x = np.array([row["dt"] if steps else row["h_mm"] for row in rows])
    names = [f"{row['steps']}" if steps else f"{row['nx']}×{row['ny']}" for row in rows]
    colour, band = "#1f77b4", "#d62728"
    for q, ax in zip(qs, axes.ravel(), strict=False):
        words, unit, scale = PLOT_LABELS.get(q, (q, UNITS.get(q, ""), 1.0))
        values = scale * np.array([row[q] for row in rows])
        ax.semilogx(x, values, "o-", color=colour)
        e = record["extrapolated"].get(q)
        if e is not None and e["asymptotic"]:
            value, error = scale * e["value"], scale * e["error_estimate"]
            ax.axhline(value, color=band, linestyle="--")
            ax.axhspan(value - error, value + error, color=band, alpha=0.15)
            p = record["observed_order"][q]
            title = f"observed order {p:.2f}" if p is not None else "unchanged"
        else:
            title = "not asymptotic" if e is not None else "not extrapolated"
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("load increment Δt [-]" if steps else "element size h [mm]")
        ax.set_ylabel(f"{words} [{unit}]" if unit else words)
        ax.ticklabel_format(axis="y", style="plain", useOffset=False)
        ax.invert_xaxis()
        log_ticks(ax, x, fmt="%.3g")
        if steps and all(abs(row["dt"] * row["steps"] - 1.0) < 1e-9 for row in rows):
            ax.set_xticks(x, labels=[f"1/{row['steps']}" for row in rows])  # Δt = 1/steps
        ax.tick_params(axis="x", labelsize=8)
        top = ax.secondary_xaxis("top")
        top.set_xticks(x, labels=names, fontsize=7)
        top.minorticks_off()
        top.set_xlabel("load steps" if steps else "mesh", fontsize=8)
        ax.grid(True, which="major", alpha=0.3)
    free = axes.ravel()[len(qs) :]
    free[0].set_axis_off()  # the legend's panel
    for ax in free[1:]:
        ax.set_visible(False)
    handles = [
        Line2D([], [], color=colour, marker="o", label="load-step levels" if steps else "meshes"),
        Line2D([], [], color=band, linestyle="--", label="Richardson extrapolation"),
        Patch(color=band, alpha=0.15, label="its error estimate"),
    ]
    free[0].legend(handles=handles, loc="center", fontsize=10, frameon=False)
    if steps:
        title = (
            f"Load-step convergence of {record['case']} on {record['nx']} × {record['ny']} "
            "(Δt halved per level)"
        )
    else:
        title = f"Mesh convergence of {record['case']} (h halved per level)"
    prm = record.get("parameters", {})
    if "material" in prm and "contact" in prm:
        c = prm["contact"]
        title += (
            f": θ = {prm['material']['theta']:g}°, η = {c['eta']:g} MPa, μ = {c['mu']:g}, "
            f"ε = {sci(c['eps'])} mm"
        )
    fig.suptitle(title)
    finish(fig, path)
