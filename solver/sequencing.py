"""Nested iteration (grid sequencing): Newton on the case's mesh starts from a coarser solution.

With ``solver.grid_sequence = N`` (``--grid-sequence N``) the case is first solved on the meshes
⌈nx/2ᵏ⌉ × ⌈ny/2ᵏ⌉, k = N, …, 1, each solve starting from the previous one's solution carried
over by :func:`solver.transfer.carry_state`, and the case's own mesh last.  The stick/slip front
is then nearly in place when the fine Newton starts, so the fine mesh's Newton steps stop growing
with the mesh, and the coarse solves cost a fraction (about 1/4 + 1/16 + …) of a fine one.  The
answer is the fine mesh's, to the same Newton tolerance (a cold start's); only the starting point
changes.  The coarse meshes are solved to looser tolerances (COARSE_OUTER_TOL,
COARSE_ATOL_FACTOR).

``solver.grid_sequence = "auto"`` (the default) chooses the count (:func:`plan`): none below
:data:`AUTO_MIN_DOFS` unknowns, and otherwise coarsening down to the last mesh with at least
:data:`COARSEST_DOFS` unknowns (about the paper's 34 × 19).  The coarsest solve also tells
whether the layers stick everywhere; with ``solver.linear = "auto"`` the rest is then solved
with the direct solver, and with ``"auto"`` here from a cold start: where nothing slides the
cold Newton takes one step per outer step, and the finer coarse solves would only add their
cost.  Where it slides, ``"auto"`` takes the iterative solver on the meshes from
linear.NESTED_CROSSOVER unknowns (benchmarks/defaults.json).

Static runs on a generated mesh only: a forming or draping run steps in load instead, and a
user's .msh cannot be coarsened ("auto" is 0 there).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .config import Config, InputError
from .linear import NESTED_CROSSOVER
from .transfer import carry_state

MIN_CELLS = 2  # the coarsest mesh keeps at least this many cells along each side
# A coarse solution is only a starting point, whose discretisation error is far above these
# tolerances: solving it as tightly as the fine mesh would buy nothing.  Looser still, the fine
# mesh needs more Newton steps than the coarse ones save (benchmarks/records/performance.md).
COARSE_OUTER_TOL = 1e-3
COARSE_ATOL_FACTOR = 1e-4
# "auto" applies nested iteration from this many unknowns of the case's mesh: the cold direct
# stick/slip solve and the nested iterative one cost the same at 68 x 38 (11k unknowns, 0.86 s and
# 0.88 s), the nested one is faster at 136 x 76 (42k: 4.6 s against 5.5 s), benchmarks/
# defaults.json; with it solver.linear = "auto" takes the iterative path from
# linear.NESTED_CROSSOVER where the coarsest mesh slides
AUTO_MIN_DOFS = NESTED_CROSSOVER
# ... and coarsens down to the last mesh with at least this many unknowns (34 x 19 has 2800):
# coarser, the front is too far from the fine one's to save fine Newton steps
COARSEST_DOFS = 2_500


def vertex_dofs(nx: int, ny: int) -> int:
    """The unknowns of the two layers' P1 displacements on the generated nx × ny plate."""
    return 4 * (int(nx) + 1) * (int(ny) + 1)


def most_levels(nx: int, ny: int) -> int:
    """The most coarse levels an nx × ny plate allows (MIN_CELLS along each side)."""
    return int(math.floor(math.log2(min(nx, ny) / MIN_CELLS))) if min(nx, ny) >= MIN_CELLS else 0


def auto_levels(nx: int, ny: int) -> int:
    """The coarse levels of ``"auto"`` on a mesh that takes nested iteration: down to the last
    mesh with at least COARSEST_DOFS unknowns."""
    levels, most = 0, most_levels(nx, ny)
    while levels < most and vertex_dofs(*coarse_sizes(nx, ny, levels + 1)[0]) >= COARSEST_DOFS:
        levels += 1
    return levels


@dataclass
class Plan:
    """What nested iteration does on a run: ``requested`` (solver.grid_sequence, "auto" or a
    count), ``levels`` (the coarse meshes to solve) and ``reason`` (why, in words)."""

    requested: str | int
    levels: int
    reason: str

    def describe(self) -> str:
        """``grid sequence 4 levels (auto: ...)`` for the run's first line."""
        count = f"{self.levels} level{'s' if self.levels != 1 else ''}" if self.levels else "none"
        how = "auto" if self.requested == "auto" else "requested"
        return f"grid sequence {count} ({how}: {self.reason})"


def plan(cfg: Config, *, given: str = "") -> Plan:
    """The nested iteration of ``cfg``: the requested count (checked, InputError in one line),
    or what ``"auto"`` chooses by size.  ``given``: what the caller supplies that nested
    iteration would make itself (a mesh, body forces, an initial guess), which makes "auto" 0
    (and an explicit count an error, raised by the driver)."""
    requested = cfg["solver"]["grid_sequence"]
    if requested != "auto":
        return Plan(requested, check(cfg), "solver.grid_sequence" if requested else "none asked")
    if cfg["forming"]["steps"] > 0 or cfg["draping"]["stroke"] > 0:
        return Plan(requested, 0, "a stepped run steps in load")
    if cfg["plate"]["mesh_file"]:
        return Plan(requested, 0, "a mesh file cannot be coarsened")
    if given:
        return Plan(requested, 0, f"the caller gives the {given}")
    nx, ny = cfg["plate"]["nx"], cfg["plate"]["ny"]
    dofs = vertex_dofs(nx, ny)
    if dofs < AUTO_MIN_DOFS:
        return Plan(requested, 0, f"below {AUTO_MIN_DOFS} unknowns")
    levels = auto_levels(nx, ny)
    if levels == 0:
        return Plan(requested, 0, "no coarser mesh keeps the plate's shape")
    coarsest = coarse_sizes(nx, ny, levels)[0]
    return Plan(
        requested,
        levels,
        f"from {AUTO_MIN_DOFS} unknowns on, down to {coarsest[0]} x {coarsest[1]}",
    )


def coarse_sizes(nx: int, ny: int, levels: int) -> list[tuple[int, int]]:
    """The coarse meshes, coarsest first: (⌈nx/2ᵏ⌉, ⌈ny/2ᵏ⌉) for k = levels, …, 1."""
    return [(math.ceil(nx / 2**k), math.ceil(ny / 2**k)) for k in range(levels, 0, -1)]


def check(cfg: Config) -> int:
    """The number of coarse levels of ``cfg``, or InputError in one line saying why not
    ("auto": the count that :func:`plan` chooses)."""
    levels = cfg["solver"]["grid_sequence"]
    if levels == "auto":
        return plan(cfg).levels
    if levels == 0:
        return 0
    key = f"solver.grid_sequence = {levels}"
    if cfg["forming"]["steps"] > 0 or cfg["draping"]["stroke"] > 0:
        raise InputError(f"{key}: nested iteration is for static runs (forming.steps = 0)")
    if cfg["plate"]["mesh_file"]:
        raise InputError(f"{key}: a mesh file cannot be coarsened; use plate.nx and plate.ny")
    nx, ny = cfg["plate"]["nx"], cfg["plate"]["ny"]
    most = most_levels(nx, ny)
    if levels > most:
        raise InputError(
            f"{key}: the coarsest mesh of {nx} x {ny} would have fewer than {MIN_CELLS} cells "
            f"along a side; at most {most} level(s) here"
        )
    return levels


def sticks(model) -> bool:
    """Whether the layers of a solved model stick everywhere: no friction point slides
    (|ū| ≥ ε, the summary's ``slip_area_fraction`` = 0)."""
    from .postprocess import slip_area_fraction

    return slip_area_fraction(model) == 0.0


def coarse_config(cfg: Config, nx: int, ny: int, *, linear: str | None = None) -> Config:
    """``cfg`` on the coarse nx × ny mesh, with the coarse tolerances (and ``linear``)."""
    solver = cfg["solver"]
    return cfg.with_overrides(
        {
            "plate.nx": nx,
            "plate.ny": ny,
            "solver.grid_sequence": 0,
            "solver.outer_tol": max(solver["outer_tol"], COARSE_OUTER_TOL),
            "solver.atol_factor": max(solver["atol_factor"], COARSE_ATOL_FACTOR),
            **({"solver.linear": linear} if linear else {}),
        }
    )


def solve_level(
    cfg: Config,
    nx: int,
    ny: int,
    *,
    solve: Callable[..., Any],
    initial: Callable | None,
    linear: str | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Solve one coarse level: (its Simulation, its record in ``grid_sequence.levels``)."""
    t0 = time.perf_counter()
    sim = solve(coarse_config(cfg, nx, ny, linear=linear), initial=initial)
    summary = sim.summary
    record = {
        "nx": nx,
        "ny": ny,
        "dofs": summary["dofs"],
        "outer_iterations": summary["outer_iterations"],
        "newton_iterations": summary["newton_iterations"],
        "wall_time_s": summary.get("wall_time_s", time.perf_counter() - t0),
    }
    return sim, record


def level_line(record: dict[str, Any], k: int, levels: int, *, left: float | None = None) -> str:
    """The progress line of coarse level k of ``levels``."""
    eta = f", about {left:.0f} s left" if left is not None else ""
    return (
        f"grid sequence {k}/{levels}: {record['nx']} x {record['ny']}, {record['dofs']} "
        f"unknowns, Newton {' + '.join(str(n) for n in record['newton_iterations'])} "
        f"({record['wall_time_s']:.1f} s{eta})"
    )


def initial_guess(
    cfg: Config,
    *,
    solve: Callable[..., Any],
    log: Callable[[str], None],
    levels: int | None = None,
    first: tuple[Any, dict[str, Any]] | None = None,
    linear: str | None = None,
) -> tuple[Callable | None, list[dict[str, Any]]]:
    """Solve ``cfg`` on its coarse meshes; ``(initial, records)``: ``initial(model)`` sets the
    fine model's starting point, ``records`` has one entry per coarse level.

    ``solve(cfg, initial=...)`` solves one mesh (the driver's own static solve, without nested
    iteration) and returns its Simulation.  ``levels``: the count (default :func:`check`'s);
    ``first``: the coarsest level already solved (:func:`solve_level`), to continue from;
    ``linear``: solver.linear on the coarse levels still to solve (default the case's), or
    ``"nested"``: iterative on the levels from linear.NESTED_CROSSOVER unknowns, direct below."""
    levels = check(cfg) if levels is None else levels
    initial, records = None, []
    plate = cfg["plate"]
    sizes = coarse_sizes(plate["nx"], plate["ny"], levels)
    fine_dofs = vertex_dofs(plate["nx"], plate["ny"])
    t_start = time.perf_counter()
    for k, (nx, ny) in enumerate(sizes, start=1):
        if k == 1 and first is not None:
            sim, record = first
        else:
            chosen = linear
            if linear == "nested":
                chosen = "iterative" if vertex_dofs(nx, ny) >= NESTED_CROSSOVER else "direct"
            sim, record = solve_level(cfg, nx, ny, solve=solve, initial=initial, linear=chosen)
        records.append(record)
        # the time left: the levels to come (and the fine mesh) in proportion to their size
        done = sum(r["dofs"] for r in records)
        rest = sum(vertex_dofs(*size) for size in sizes[k:]) + fine_dofs
        spent = time.perf_counter() - t_start + (first[1]["wall_time_s"] if first else 0.0)
        log(level_line(record, k, levels, left=spent / max(done, 1) * rest))
        initial = carry_state(sim.model)
    return initial, records
