"""Parameter studies: one mesh, one model, one Newton solver, solved again and again.

θ, η, μ and ε enter the forms as ``fem.Constant``: a new value needs neither a new mesh nor a
new compilation.  Every solve starts afresh from u = 0 and p¹ = η (§5.2, step 0), so a row does
not depend on the order of the study.

When Newton's line search on the |F| merit fails, the solve is repeated with the energy Π(u) as
the merit (SNES objective): for frozen p the reduced problem minimises a convex energy, and at
small ε the |F| merit stalls where Π still decreases (demos/eps_study.py shows where).

:func:`gallery` (``warpweft figures``) solves the paper's cases and both studies and draws every
picture of :mod:`solver.figures`, on one mesh (the paper's 34 × 19 by default).
:func:`on_meshes` repeats a study on meshes that halve h (one Sweep per mesh), which is what
``demos/eta_study.py --levels N`` and ``demos/eps_study.py --levels N`` draw: how much of a
study's answer is the mesh's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from dolfinx import fem
from mpi4py import MPI

from . import config, convergence, figures, meshing, plan, postprocess, results, simulation
from .config import Config
from .nonlinear import NewtonSolver, outer_loop

# small ε needs more Newton steps than the default 50 (about 200 at ε = 1e-7)
STUDY_PETSC = {"snes_max_it": 300}

# the figures of merit a study row keeps, besides the parameters and the mesh: the ε count
# (slip_area_fraction, at the points slip_area_points), the 10 ε count and the band at x = L/2
# (the two slip measures that converge under refinement; docs/convergence.md)
ROW_KEYS = (
    "slip_area_fraction",
    "slip_area_points",
    "clear_slip_area_fraction",
    "slip_band_width_mm",
    "friction_dissipation",
    "max_slip",
    "max_traction_ratio",
    "elastic_energy",
)
MESH_KEYS = ("nx", "ny", "dofs", "h_mm")  # the mesh of a row


class Sweep:
    """A model of ``cfg`` that can be solved for other values of θ, η, μ and ε."""

    def __init__(
        self,
        cfg: Config,
        *,
        comm: MPI.Comm = MPI.COMM_WORLD,
        petsc_options: dict[str, Any] | None = None,
        quiet: bool = True,
    ) -> None:
        self.cfg = cfg
        self.comm = comm
        self.log = simulation.logger(comm, quiet=quiet)
        self.model = simulation.build_model(cfg, comm=comm)
        model = self.model
        options = {**STUDY_PETSC, **cfg["solver"]["petsc"], **(petsc_options or {})}
        newtons = [
            NewtonSolver(
                model.residual,
                model.jacobian,
                model.u,
                model.bcs,
                options=options,
                atol_factor=cfg["solver"]["atol_factor"],
                objective=objective,  # the second line search descends Π(u)
            )
            for objective in (None, fem.form(model.energy))
        ]
        self.newton = _Fallback(*newtons)
        self.solves = 0
        self.theta = float(cfg["material"]["theta"])
        plate = cfg["plate"]
        space = model.V.dofmap
        self.mesh_info = {  # MESH_KEYS
            "nx": plate["nx"],
            "ny": plate["ny"],
            "dofs": space.index_map.size_global * space.index_map_bs,
            "h_mm": max(plate["length"] / plate["nx"], plate["width"] / plate["ny"]),
        }

    def __enter__(self) -> Sweep:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.newton.destroy()

    def solve(
        self,
        *,
        theta: float | None = None,
        eta: float | None = None,
        mu: float | None = None,
        eps: float | None = None,
    ) -> dict[str, Any]:
        """Solve with the given values (degrees, MPa, –, mm); the others are kept.  Returns
        postprocess.summarise() with the parameters, the iteration counts, ``reaction_x``, the
        mesh (MESH_KEYS) and the band at the free edges (``slip_band_width_mm``, with each
        edge's in ``slip_band_mm``; convergence.slip_band_width)."""
        prm = self.model.params
        if theta is not None:
            self.theta = float(theta)
            prm.theta.value = math.radians(theta)
        for constant, value in ((prm.eta, eta), (prm.mu, mu), (prm.eps, eps)):
            if value is not None:
                constant.value = value
        self.model.u.x.array[:] = 0.0
        self.model.p.x.array[:] = prm.eta.value  # p¹ = η
        result = outer_loop(self.model, self.newton, self.cfg["solver"], log=lambda _: None)
        self.solves += 1
        summary = postprocess.summarise(self.model)
        band = convergence.slip_band_width(self.model)
        row = {
            **self.mesh_info,
            "theta": self.theta,  # degrees, as given (not through radians and back)
            "eta": float(prm.eta.value),
            "mu": float(prm.mu.value),
            "eps": float(prm.eps.value),
            "outer_iterations": len(result.history),
            "newton_iterations": result.newton_iterations,
            "reaction_x": summary["reaction_right"]["x"],
            **summary,
            "max_traction_ratio": summary["coulomb"]["max_traction_ratio"],  # |σ_T|/(μp)
            "slip_band_width_mm": band["mean"],
            "slip_band_mm": {k: v for k, v in band.items() if k != "mean"},
        }
        self.log(
            f"  theta = {row['theta']:4g} deg, eta = {row['eta']:<9.4g} MPa, "
            f"eps = {row['eps']:.0e} mm: slip area {100 * row['slip_area_fraction']:6.2f} % "
            f"(10 eps: {100 * row['clear_slip_area_fraction']:6.2f} %), "
            f"band {row['slip_band_width_mm']:.3g} mm, "
            f"dissipation {row['friction_dissipation']:.4g} N mm, Rx = {row['reaction_x']:.6g} N"
            f"  ({len(result.history)} outer, {sum(result.newton_iterations)} Newton steps)"
        )
        return row


class _Fallback:
    """Newton with the |F| merit, and when that fails, again from the same u with the Π merit.

    The |F| merit stalls at small ε; the Π merit stalls near the solution, where the energy
    differences drown in round-off.  Each covers the other."""

    def __init__(self, plain: NewtonSolver, energy: NewtonSolver) -> None:
        self.plain, self.energy = plain, energy
        self.last = plain

    @property
    def snes(self):
        """The SNES of the last solve."""
        return self.last.snes

    @property
    def atol(self) -> float | None:
        return self.plain.atol

    @property
    def workspace_retries(self) -> int:
        """The solves that either solver repeated after MUMPS ran out of workspace."""
        return self.plain.workspace_retries + self.energy.workspace_retries

    def linear_failure(self) -> str | None:
        """Why the last solve's last linear solve failed, or None."""
        return self.last.linear_failure()

    def solve(self) -> tuple[int, int, float]:
        u = self.plain.u
        start = u.x.array.copy()
        self.last = self.plain
        its, reason, fnorm = self.plain.solve()
        if reason > 0:
            return its, reason, fnorm
        u.x.array[:] = start
        u.x.scatter_forward()
        if self.energy.atol is None:  # the same absolute tolerance as the first solver's
            self.energy.set_atol(self.plain.atol)
        self.last = self.energy
        more, reason, fnorm = self.energy.solve()
        return its + more, reason, fnorm

    def destroy(self) -> None:
        self.plain.destroy()
        self.energy.destroy()


def eta_study(sweep: Sweep, thetas: Iterable[float], etas: Iterable[float]) -> list[dict]:
    """Rows of (θ, η, figures of merit)."""
    rows = []
    for theta in thetas:
        for eta in sorted(etas, reverse=True):
            rows.append(_row(sweep.solve(theta=theta, eta=eta)))
    return rows


def sliding_onset(
    sweep: Sweep, theta: float, *, sticks: float, slides: float, steps: int = 8
) -> float:
    """The η below which some of the plate slides, by bisection in log η between an η at which
    everything sticks and one at which something slides; the returned η slides."""
    lo, hi = slides, sticks
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        if sweep.solve(theta=theta, eta=mid)["slip_area_fraction"] > 0.0:
            lo = mid
        else:
            hi = mid
    return lo


def eps_study(
    sweep: Sweep, thetas: Iterable[float], epss: Iterable[float], *, eta: float | None = None
) -> list[dict]:
    """Rows of (θ, ε, figures of merit), at η = ``eta`` (default: the current value)."""
    rows = []
    for theta in thetas:
        for eps in sorted(epss, reverse=True):
            rows.append(_row(sweep.solve(theta=theta, eps=eps, eta=eta)))
    return rows


def onset_bracket(rows: Iterable[dict], theta: float) -> tuple[float, float] | None:
    """(an η that sticks, the next smaller η that slides) from eta_study rows, or None."""
    rs = sorted((r for r in rows if r["theta"] == theta), key=lambda r: r["eta"])
    for low, high in zip(rs, rs[1:], strict=False):
        if low["slip_area_fraction"] > 0.0 and high["slip_area_fraction"] == 0.0:
            return high["eta"], low["eta"]
    return None


def _row(summary: dict[str, Any]) -> dict[str, Any]:
    keys = ("theta", "eta", "mu", "eps", *MESH_KEYS, "reaction_x", "outer_iterations", *ROW_KEYS)
    return {k: summary[k] for k in keys}


def refined(cfg: Config, levels: int) -> list[Config]:
    """``cfg`` on ``levels`` meshes nx·2^k × ny·2^k, k = 0 … levels − 1 (h halves), as
    ``warpweft converge`` refines."""
    if levels < 1:
        raise config.InputError(f"--levels {levels}: at least one mesh")
    plate = cfg["plate"]
    if plate["mesh_file"]:
        raise config.InputError(
            f"a mesh file ({plate['mesh_file']!r}) cannot be refined by halving h"
        )
    nx, ny = plate["nx"], plate["ny"]
    meshing.check_size(nx * 2 ** (levels - 1), ny * 2 ** (levels - 1))
    return [
        cfg.with_overrides({"plate.nx": nx * 2**k, "plate.ny": ny * 2**k}) for k in range(levels)
    ]


def on_meshes(
    cfgs: Sequence[Config],
    study: Callable[[Sweep], list[dict]],
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    quiet: bool = True,
) -> list[dict]:
    """The rows of ``study(sweep)`` on each mesh of ``cfgs`` (one Sweep, one compilation per
    mesh), coarsest first; each row names its mesh (MESH_KEYS)."""
    log = simulation.logger(comm, quiet=quiet)
    rows: list[dict] = []
    for cfg in cfgs:
        with Sweep(cfg, comm=comm, quiet=quiet) as sweep:
            info = sweep.mesh_info
            log(f"{info['nx']} x {info['ny']} mesh, {info['dofs']} unknowns")
            rows.extend(study(sweep))
    return rows


def adaptive_row(summary: dict[str, Any]) -> dict[str, Any]:
    """The last level of a ``warpweft run --adapt`` run (its summary.json) as a study row: the
    parameters, the level's figures of merit, ``cells``, ``dofs``, ``estimate``, ``levels`` and
    ``converged``."""
    prm = summary["parameters"]
    adapt = summary["adaptivity"]
    last = adapt["levels"][-1]
    keys = (
        "cells",
        "dofs",
        "estimate",
        "reaction_right_x",
        "friction_dissipation",
        "slip_area_fraction",
        "slip_area_points",
        "clear_slip_area_fraction",
        "max_slip",
        "slip_band_width_mm",
    )
    return {
        "theta": float(prm["material"]["theta"]),
        "eta": float(prm["contact"]["eta"]),
        "mu": float(prm["contact"]["mu"]),
        "eps": float(prm["contact"]["eps"]),
        **{k: last[k] for k in keys},
        "max_traction_ratio": summary["coulomb"]["max_traction_ratio"],
        "levels": len(adapt["levels"]),
        "converged": adapt["converged"],
    }


def onset_brackets(rows: Iterable[dict]) -> dict[str, dict[str, list[float]]]:
    """{"NXxNY": {θ: [an η that sticks, the next smaller η that slides]}} from the rows of
    several meshes (θ without a change from stick to slip in the range left out)."""
    rows = list(rows)
    out: dict[str, dict[str, list[float]]] = {}
    for mesh in dict.fromkeys((r["nx"], r["ny"]) for r in rows):
        on_mesh = [r for r in rows if (r["nx"], r["ny"]) == mesh]
        brackets = {}
        for theta in sorted({r["theta"] for r in on_mesh}):
            bracket = onset_bracket(on_mesh, theta)
            if bracket is not None:
                brackets[f"{theta:g}"] = list(bracket)
        out[f"{mesh[0]}x{mesh[1]}"] = brackets
    return out


# --- the gallery: every picture of the paper's cases and studies in one go ---------------------

THETAS = (0.0, 30.0, 45.0)
ETAS_QUICK = (0.2, 0.5, 1.0, 1.87, 3.0, 5.0, 10.0, 100.0, 1870.0)
EPSS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
CASES = {"paper": "paper", "slip": "paper-slip"}  # picture tag -> shipped case
FIGURES_FILE = plan.FIGURES_FILE  # the gallery's record


def gallery(
    out: str | Path,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    overrides: dict[str, Any] | None = None,
    thetas: Sequence[float] = THETAS,
    etas: Sequence[float] = ETAS_QUICK,
    epss: Sequence[float] = EPSS,
    quiet: bool = False,
) -> dict[str, Any]:
    """Solve paper and paper-slip for each θ and draw all the pictures into ``out``, with the
    η and ε studies; writes figures.json (colour ranges and figures of merit per picture).

    One model serves every solve: θ and η are fem.Constant, so nothing is re-meshed or
    recompiled.  paper and paper-slip differ in η (and their default θ) only (checked)."""
    cfgs = {tag: config.load(name).with_overrides(overrides or {}) for tag, name in CASES.items()}
    _check_same_but_eta(cfgs["paper"].data, cfgs["slip"].data)
    log = simulation.logger(comm, quiet=quiet)
    folder = results.OutputDir(out, comm, command="figures")
    record: dict[str, Any] = {"pictures": {}, "cases": {}}
    try:
        with Sweep(cfgs["paper"], comm=comm, quiet=quiet) as sweep:
            plate = cfgs["paper"]["plate"]
            log(f"warpweft figures: {plate['nx']} x {plate['ny']} mesh, {comm.size} rank(s)")
            for theta in thetas:
                for tag, cfg in cfgs.items():
                    row = sweep.solve(theta=theta, eta=cfg["contact"]["eta"])
                    name = f"theta{theta:g}_{tag}"
                    ranges = figures.render(
                        sweep.model, folder.tmp, tag=name, case=cfg.name, mesh=not record["cases"]
                    )
                    record["cases"][name] = row
                    record["pictures"].update(
                        {k: {"case": name, "range": list(v)} for k, v in ranges.items()}
                    )
            log("eta study")
            eta_rows = eta_study(sweep, thetas, etas)
            onsets = {}
            for theta in thetas:
                bracket = onset_bracket(eta_rows, theta)
                if bracket is not None:
                    onsets[theta] = sliding_onset(
                        sweep, theta, sticks=bracket[0], slides=bracket[1], steps=4
                    )
            figures.on_rank0(
                comm, figures.eta_study_plot, eta_rows, folder.tmp / "eta_study.png", onsets=onsets
            )
            log("eps study")
            eps_rows = eps_study(sweep, thetas, epss, eta=cfgs["slip"]["contact"]["eta"])
            figures.on_rank0(comm, figures.eps_study_plot, eps_rows, folder.tmp / "eps_study.png")
        record["eta_study"] = {"rows": eta_rows, "sliding_onset": onsets}
        record["eps_study"] = {"rows": eps_rows}
        record["pictures"]["mesh.png"] = {}
        record["pictures"]["eta_study.png"] = {}
        record["pictures"]["eps_study.png"] = {}
        folder.write_json(FIGURES_FILE, record)
        folder.commit()
    except BaseException:
        folder.discard()
        raise
    return record


def _check_same_but_eta(a: dict[str, Any], b: dict[str, Any]) -> None:
    import copy

    a, b = copy.deepcopy(a), copy.deepcopy(b)
    for d in (a, b):
        d["contact"].pop("eta")
        d["material"].pop("theta")  # set for each picture
        d.pop("case")
    if a != b:
        raise ValueError("the cases paper and paper-slip differ in more than eta and theta")
