"""Forming: finite strains, the complete stretch, incremental friction and quasi-static loading.

The paper's conclusion (§6) names the three ingredients of forming; this module adds them to the
two-layer model of :mod:`solver.model`:

* **Strain.**  Each layer is a Saint-Venant–Kirchhoff membrane: the Green–Lagrange strain
  E(u) = ½(∇u + ∇uᵀ + ∇uᵀ∇u) replaces ε(u) in the same rotated orthotropic law, so the energy
  density is (e/2) σ'(E'):E' with E' = Rᵀ E R in the fibre frame (eqs. 1, 4, §5.3).
* **Pressure.**  p = η/2 (λ¹ + λ²) (eq. 10) with the complete stretch λ^α = |F^α a_α| (eq. 11)
  along the layer's own fibre direction, a₁ = R e₁ for layer 1 and a₂ = R e₂ for layer 2, with
  F^α = I + ∇u^α.  As in the core (§5.2) p is frozen as a DG0 field inside each Newton solve and
  updated by the fixed point p ← p(u) until it stops changing: the outer loop is run at every
  load step, so each accepted step satisfies p = p(u_{n+1}) to the tolerance ``outer_tol``.
  (Putting p(u) inside the Newton solve would not be a minimisation: the friction term of a
  potential μ∫p(u)ρ(Δū) would add a spurious μ ρ ∂p/∂u force.)
* **Friction is incremental.**  ρ_ε (21) is the Moreau envelope of |·|:
  μp ρ_ε(x) = min_y (μp/2ε)|x − y|² + μp|y|, a tangential spring of stiffness μp/ε in series
  with a Coulomb slider whose slip y is irreversible.  Along a loading path the slider keeps
  its slip ū_p, and load step n+1 minimises

      Π_{n+1}(u) = Σ_α (e/2) ∫ σ'(E'(u^α)):E'(u^α) dx − t_{n+1} ℓ(u)
                   + μ ∫ p ρ_ε(ū − ū_{p,n}) dx,                        (eq. 21, incremental)

  then updates ū_{p,n+1} = ū_{p,n} + max(0, 1 − ε/|x|) x with x = ū_{n+1} − ū_{p,n} (the
  return map of :func:`slip_return`).  With ε → 0 the spring is rigid, ū_p = ū, and the
  stationarity condition reads, with σ_T the tangential traction and Δū = ū_{n+1} − ū_n,
  |σ_T| < μp ⇒ Δū = 0 and |σ_T| = μp ⇒ Δū = −γ σ_T, γ ≥ 0: Coulomb's law (7)–(8) written for
  the slip *rate* and integrated by backward Euler.  From the natural state in one step it is
  exactly the paper's static problem (7)–(8), (21).  (ρ_ε applied to the increment of the total
  slip, ū − ū_n, would reset the spring at every step: a sticking zone under a steady
  traction τ < μp would creep by ετ/μp per step, and the answer would depend on the step
  count.)  The dissipation μ∫p|Δū_p| is summed over the steps.
* **Fibres follow the deformation.**  The yarn directions are F¹a₁ and F²a₂; the shear angle
  γ = π/2 − ∠(F¹a₁, F²a₂) is :func:`solver.kinematics.shear_angle` (the paper's φ), output per cell.
  Above ``forming.locking_angle`` the run warns and marks the cells.

Loading is quasi-static: the prescribed displacements (and tractions) are scaled by a load
factor t that rises from 0 to 1 in ``forming.steps`` equal increments; when Newton or the
pressure loop fails, the increment is halved and retried down to ``forming.min_step``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem, io
from mpi4py import MPI

from . import meshing, outputs
from .config import Config, InputError
from .friction import SLIDING, IncrementalFriction, slip_return  # noqa: F401
from .kinematics import (  # noqa: F401  (forming's equations, importable from here as before)
    FiniteStrain,
    finite_contact_pressure,
    green_lagrange,
    stretch,
    svk_energy_density,
)
from .loading import LoadFactor, Motion
from .meshing import Plate
from .model import (
    TwoLayerModel,
    coupling_from_config,
    friction_from_config,
    refusal,
    refuse_rigid_motions,
)
from .nonlinear import ConvergenceError, NewtonSolver, outer_loop

SERIES_FILE = "forming.xdmf"  # the time series, one time per load step


# --- the equations of forming, once each ------------------------------------------------------


def kinematic_shear_angle(*, length: float, width: float, displacement: float) -> float | None:
    """Pin-jointed-net shear angle (degrees) of the central zone of a bias-extension specimen.

    γ = π/2 − 2 arccos((D + d)/(√2 D)), D = H − W, for a specimen of length H and width W with
    yarns at ±45° pulled by d (Cao et al. 2008, Compos. Part A 39:1037, §3.1; Harrison et al.
    2004): the end triangles stay rigid, the central zone is in pure shear and carries all the
    extension along the centre line, where its length D = H − W grows to D + d = √2 D cos(α)
    with 2α the current angle between the yarns.  None beyond the kinematic limit
    d = (√2 − 1) D, where the yarns would be parallel.
    """
    D = length - width
    if D <= 0:
        raise ValueError("the bias-extension kinematics need length > width")
    c = (D + displacement) / (math.sqrt(2.0) * D)
    if c > 1.0:
        return None
    return math.degrees(math.pi / 2 - 2.0 * math.acos(c))


def central_zone_indicator(X, *, length: float, width: float) -> ufl.core.expr.Expr:
    """1 in the core of the bias-extension central zone A, 0 elsewhere (reference coordinates).

    Zone A holds the points whose two yarns (the lines at ±45° through them) run from the
    bottom to the top edge without meeting a clamped end: Y ≤ X, X + Y ≥ W, X − Y ≤ H − W,
    X + Y ≤ H.  Its core keeps the points at least W/4 (along x) inside these four lines, away
    from the smeared zone boundaries: for H = 2W the inner half of the diamond.
    """
    H, W = length, width
    m = 0.25 * W
    lines = (X[1] - X[0], W - X[0] - X[1], X[0] - X[1] - (H - W), X[0] + X[1] - H)
    inside = 1.0
    for g in lines:
        inside = inside * ufl.conditional(ufl.le(g, -m), 1.0, 0.0)
    return inside


# --- the model ------------------------------------------------------------------------------


class FormingModel(TwoLayerModel):
    """The two-layer model with finite strains, the complete stretch and incremental friction:
    :class:`kinematics.FiniteStrain`, :class:`friction.IncrementalFriction` and the loads of
    :class:`loading.LoadFactor`, composed by :class:`TwoLayerModel` (its forms, built once).

    ``path`` (optional) prescribes the boundary motion of both layers at load factor t on the
    Dirichlet boundaries of the configuration, instead of t times their values.
    """

    BLOCKED_LAYOUT = False  # its forms split u as the mixed space does

    def __init__(
        self, plate: Plate, cfg: Config, *, body_forces=None, path: Motion | None = None
    ) -> None:
        self.proportional = path is None  # the loads are t times their final values
        super().__init__(
            plate,
            cfg,
            body_forces=body_forces,
            kinematics=FiniteStrain(),
            friction_law=forming_friction(cfg),
            coupling=coupling_from_config(cfg),
            supports=LoadFactor(path=path),
        )
        law, supports = self.friction_law, self.supports
        self.u_old = fem.Function(self.V, name="u at the last accepted step")
        self.u_older = fem.Function(self.V)  # one step further back, for the predictor
        u1_old, u2_old = ufl.split(self.u_old)
        self.slip_increment = self.slip - (u1_old - u2_old)  # ū − ū_n, for the output
        self.Lq, self.slip_plastic = law.Lq, law.slip_plastic  # ū_p at the quadrature points
        self.slip_trial = law.slip_trial  # x = ū − ū_p,n
        self.plastic_update = law.plastic_update
        self.load, self.g, self.g_final = supports.load, supports.g, supports.g_final

    def set_load(self, t: float) -> None:
        """Boundary values and external loads at load factor t."""
        self.supports.set(t)

    def accept_step(self) -> None:
        """The solved state becomes the start of the next step: ū_p ← ū_p + Δū_p, u_n ← u."""
        self.friction_law.accept()
        self.u_older.x.array[:] = self.u_old.x.array
        self.u_old.x.array[:] = self.u.x.array


def forming_friction(cfg: Config):
    """The friction law of forming: regularised friction on the increment (incremental)."""
    law = friction_from_config(cfg)
    return IncrementalFriction(law.quadrature) if law.name == "regularised" else law


def check_supported(cfg: Config) -> None:
    """Forming composes finite strain, incremental friction and the pressure loop of §5.2."""
    reason = refusal(FiniteStrain(), forming_friction(cfg), coupling_from_config(cfg))
    if reason is not None:
        raise InputError(reason)
    if cfg["forming"]["specimen"] == "bias-extension":
        plate = cfg["plate"]
        if plate["mesh_file"] or plate["length"] <= plate["width"]:
            raise InputError(
                "forming.specimen = 'bias-extension' needs the generated plate with "
                "plate.length > plate.width"
            )
        if math.isnan(loaded_displacement(cfg)):
            raise InputError(
                "forming.specimen = 'bias-extension' needs a [[loading.dirichlet]] on 'loaded' "
                "with an x value (the pull d)"
            )


def build_model(
    cfg: Config,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    path: Motion | None = None,
    plate: Plate | None = None,
) -> FormingModel:
    """Mesh the plate of ``cfg`` (or take ``plate``) and set up its forming model."""
    check_supported(cfg)
    if plate is not None:
        return FormingModel(plate, cfg, path=path)
    mesh = meshing.from_config(cfg["plate"], comm=comm)
    return FormingModel(mesh, cfg, path=path)


def loaded_displacement(cfg: Config) -> float:
    """The final x displacement of the ``loaded`` boundary (the bias-extension pull d)."""
    for item in cfg["loading"]["dirichlet"]:
        if item["boundary"] == "loaded" and item["value"][0] is not None:
            return float(item["value"][0])
    return math.nan


# --- measurements -----------------------------------------------------------------------------


class Probes:
    """Global quantities of the current state, the same on every rank."""

    def __init__(self, model: FormingModel) -> None:
        m = model
        self.model = m
        self.comm = m.mesh.comm
        prm = m.params
        one = fem.Constant(m.mesh, default_scalar_type(1.0))
        self.area = self._sum(fem.form(one * m.dx))
        dp = slip_return(m.slip_trial, prm.eps)  # the irreversible slip of the step
        # sliding: where the step adds irreversible slip, more than round-off on |x| = ε
        sliding = ufl.conditional(ufl.gt(ufl.dot(dp, dp), (SLIDING * prm.eps) ** 2), 1.0, 0.0)
        self.sliding = fem.form(sliding * m.dx)
        self.dissipation = fem.form(prm.mu * m.p * ufl.sqrt(ufl.dot(dp, dp)) * m.dx)
        self.elastic = fem.form(m.elastic)
        self.gamma = fem.Function(m.Q, name="shear_angle")
        self.locked = fem.Function(m.Q, name="locked")
        self.n_owned = m.Q.dofmap.index_map.size_local
        self.n_cells = m.Q.dofmap.index_map.size_global
        plate = m.cfg["plate"]
        X = ufl.SpatialCoordinate(m.mesh)  # reference coordinates (the mesh does not move)
        inside = central_zone_indicator(X, length=plate["length"], width=plate["width"])
        self.centre_area = fem.form(inside * m.dx)
        self.centre_gamma = fem.form(inside * self.gamma * m.dx)
        self.bias = m.cfg["forming"]["specimen"] == "bias-extension"

    def _sum(self, form: fem.Form) -> float:
        return float(self.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))

    def measure(self, locking_angle: float) -> dict[str, Any]:
        """Slip, shear angle, locking, energy and force of the current (just solved) state."""
        m = self.model
        m.update_shear_angle(self.gamma)
        g = self.gamma.x.array
        self.locked.x.array[:] = (np.abs(g) > locking_angle).astype(float)
        owned = np.abs(g[: self.n_owned])
        out = {
            "slip_fraction": self._sum(self.sliding) / self.area,  # sliding during the step
            "dissipation_step": self._sum(self.dissipation),
            "max_shear_angle_deg": self.comm.allreduce(float(owned.max(initial=0.0)), op=MPI.MAX),
            "locked_cells": int(
                self.comm.allreduce(int(np.count_nonzero(owned > locking_angle)), op=MPI.SUM)
            ),
            "elastic_energy": self._sum(self.elastic),
            "force": outputs.reaction(m, "loaded"),
        }
        if self.bias:
            area = self._sum(self.centre_area)
            out["central_shear_angle_deg"] = abs(self._sum(self.centre_gamma) / area)
        return out


# --- the quasi-static driver ------------------------------------------------------------------


@dataclass
class FormingResult:
    """The accepted load steps (one dict each), the step cuts and the Newton iterations."""

    steps: list[dict[str, Any]] = field(default_factory=list)
    cuts: int = 0
    newton_iterations: int = 0
    converged: bool = False

    @property
    def history(self) -> list[dict[str, Any]]:
        return self.steps


def _set_atol(newton: NewtonSolver, atol: float) -> None:
    newton.atol = atol
    rtol, _, stol, max_it = newton.snes.getTolerances()
    newton.snes.setTolerances(atol=atol, rtol=rtol, stol=stol, max_it=max_it)


def solve(
    model: FormingModel,
    *,
    petsc_options: dict[str, Any] | None = None,
    log: Callable[[str], None] = print,
    on_step: Callable[[dict[str, Any]], None] | None = None,
    probes: Probes | None = None,
    resume: dict[str, Any] | None = None,
    on_accept: Callable[[dict[str, Any]], None] | None = None,
    progress: Callable[[dict[str, Any]], str] | None = None,
) -> FormingResult:
    """Raise the load factor from 0 to 1 in ``forming.steps`` increments, cutting on failure.

    ``progress(record)``, if given, writes the progress line of an accepted step (the draping
    model of :mod:`solver.draping` reports its own quantities); ``probes`` measures each step.

    Each step: the new boundary values, the predictor u = u_n + (Δt/Δt_prev)(u_n − u_{n−1})
    (for proportional loading; u_n along a ``path``), then the pressure loop of §5.2 (Newton
    on the frozen-p problem, p ← p(u)).  A failed step is undone and retried with half the
    increment; the increment grows back (doubling) up to 1/steps after each success.  Raises
    :class:`ConvergenceError` when it would fall below ``forming.min_step``.

    ``resume``: the driver's state after an accepted step (as given to ``on_accept``, called
    after every accepted step), with the model's fields already restored: continue from there.
    """
    cfg = model.cfg
    fcfg = cfg["forming"]
    options = {**cfg["solver"]["petsc"], **(petsc_options or {})}
    newton = NewtonSolver(model.residual, model.jacobian, model.u, model.bcs, options=options)
    probes = probes or Probes(model)
    result = FormingResult()
    d_final = loaded_displacement(cfg)
    geometry = cfg["plate"]
    locking = fcfg["locking_angle"]
    dt_nominal = 1.0 / fcfg["steps"]
    dt, dt_prev, t = dt_nominal, 0.0, 0.0
    u, u_old, u_older = model.u.x.array, model.u_old.x.array, model.u_older.x.array
    p_saved = model.p.x.array.copy()
    warned = False
    scale = 0.0
    if resume is not None:
        t, dt, dt_prev, scale = (resume[k] for k in ("t", "dt", "dt_prev", "scale"))
        warned = resume["warned"]
        result.steps = list(resume["steps"])
        result.cuts = resume["cuts"]
        result.newton_iterations = resume["newton_iterations"]
    try:
        while t < 1.0 - 1e-12:
            dt = min(dt, 1.0 - t)
            t0 = time.perf_counter()
            # The tolerance: atol_factor |F| at the last state lifted onto the new boundary
            # values, a measure of an increment's load (not of the predictor's quality); the
            # largest so far, so that a step that adds no load (a hold) has one too.
            model.set_load(t + dt)
            u[:] = u_old
            model.lift_boundary_values()
            scale = max(scale, newton.residual_norm())
            _set_atol(newton, cfg["solver"]["atol_factor"] * max(scale, 1e-300))
            if dt_prev > 0 and model.proportional:  # a path need not continue as it went
                u[:] = u_old + (dt / dt_prev) * (u_old - u_older)
                model.u.x.scatter_forward()
            try:
                outer = outer_loop(
                    model,
                    newton,
                    tol=cfg["solver"]["outer_tol"],
                    max_outer=cfg["solver"]["max_outer"],
                    log=lambda message: None,
                )
            except ConvergenceError as err:
                result.cuts += 1
                result.newton_iterations += sum(h["newton_iterations"] for h in err.history)
                u[:] = u_old
                model.u.x.scatter_forward()
                model.p.x.array[:] = p_saved
                step = len(result.steps) + 1
                if dt / 2 < fcfg["min_step"] * (1 - 1e-12):
                    raise ConvergenceError(
                        f"load step {step} (load factor {t + dt:.4g}) failed and its increment "
                        f"cannot be cut below forming.min_step = {fcfg['min_step']:g}: {err}",
                        [*result.steps, *err.history],
                    ) from None
                dt /= 2
                log(f"step {step:3d}: {err}; cutting the increment to {dt:.4g}")
                continue
            its = sum(outer.newton_iterations)
            result.newton_iterations += its
            t += dt
            record: dict[str, Any] = {
                "step": len(result.steps) + 1,
                "load_factor": t,
                "displacement": t * d_final,
                "increment": dt,
                "outer_iterations": len(outer.history),
                "newton_iterations": its,
                **probes.measure(locking),
            }
            if probes.bias:
                record["kinematic_shear_angle_deg"] = kinematic_shear_angle(
                    length=geometry["length"],
                    width=geometry["width"],
                    displacement=t * d_final,
                )
            record["time_s"] = time.perf_counter() - t0
            result.steps.append(record)
            model.accept_step()
            p_saved[:] = model.p.x.array
            dt_prev = dt
            log(
                progress(record)
                if progress is not None
                else f"step {record['step']:3d}: load {t:6.4f} (d = {record['displacement']:7.3f} "
                f"mm), newton {its:3d} its ({len(outer.history)} outer), "
                f"slip {100 * record['slip_fraction']:6.2f} %, max gamma "
                f"{record['max_shear_angle_deg']:6.2f} deg, F = {record['force']['x']:.5g} N"
            )
            if record["locked_cells"] and not warned:
                warned = True
                log(
                    f"warning: {record['locked_cells']} of {probes.n_cells} cells beyond the "
                    f"locking angle {locking:g} deg at step {record['step']} (field 'locked')"
                )
            if on_step is not None:
                on_step(record)
            dt = min(2.0 * dt, dt_nominal)
            if on_accept is not None:
                on_accept(
                    {
                        "t": t,
                        "dt": dt,
                        "dt_prev": dt_prev,
                        "scale": scale,
                        "warned": warned,
                        "steps": result.steps,
                        "cuts": result.cuts,
                        "newton_iterations": result.newton_iterations,
                    }
                )
    finally:
        newton.destroy()
    result.converged = True
    return result


# --- outputs ------------------------------------------------------------------------------------


class Series:
    """The XDMF time series for ParaView: one time value (the load factor) per load step."""

    def __init__(self, model: FormingModel, probes: Probes, path: Path) -> None:
        m = model
        self.xdmf = io.XDMFFile(m.mesh.comm, str(path), "w")
        self.xdmf.write_mesh(m.mesh)
        points = m.W.element.interpolation_points()
        self.vectors = [
            (fem.Function(m.W, name=name), fem.Expression(expr, points))
            for name, expr in (
                ("u1", m.u1),
                ("u2", m.u2),
                ("slip", m.slip),
                ("slip_increment", m.slip_increment),
            )
        ]
        self.p = fem.Function(m.P, name="p")
        self.model = m
        self.cells = [probes.gamma, probes.locked]

    def write(self, t: float) -> None:
        for f, e in self.vectors:
            f.interpolate(e)
            self.xdmf.write_function(f, t)
        self.p.x.array[:] = self.model.p.x.array
        for f in (self.p, *self.cells):
            self.xdmf.write_function(f, t)

    def close(self) -> None:
        self.xdmf.close()


def snapshot(model: FormingModel, gamma: fem.Function) -> dict[str, np.ndarray] | None:
    """The deformed cells (mean of the layers) and |γ| per cell, gathered on rank 0."""
    m = model
    comm = m.mesh.comm
    n = m.mesh.topology.index_map(m.mesh.topology.dim).size_local
    mean = fem.Function(m.W)
    mean.interpolate(fem.Expression(0.5 * (m.u1 + m.u2), m.W.element.interpolation_points()))
    cells = m.W.dofmap.list[:n]
    if m.mesh.topology.cell_name() == "quadrilateral":
        cells = cells[:, [0, 1, 3, 2]]  # tensor-product order -> around the cell
    xy = m.W.tabulate_dof_coordinates()[:, :2] + mean.x.array.reshape(-1, 2)
    polygons = xy[cells]
    values = np.abs(gamma.x.array[m.Q.dofmap.list[:n, 0]])
    gathered = comm.gather((polygons, values), root=0)
    if comm.rank != 0:
        return None
    return {
        "polygons": np.concatenate([g[0] for g in gathered]),
        "gamma": np.concatenate([g[1] for g in gathered]),
    }


def plot_force_displacement(steps: list[dict[str, Any]], path: Path, *, title: str) -> None:
    """force_displacement.png: the pull force against the end displacement."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = [0.0] + [s["displacement"] for s in steps]
    f = [0.0] + [s["force"]["x"] for s in steps]
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    ax.plot(d, f, "o-", ms=3)
    ax.set_xlabel("end displacement d [mm]")
    ax.set_ylabel("force [N]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_shear_maps(
    shots: list[tuple[dict[str, Any], dict[str, np.ndarray]]], path: Path, *, locking: float
) -> None:
    """shear_angle_maps.png: |γ| on the deformed specimen at several load steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    vmax = max(float(s["gamma"].max(initial=0.0)) for _, s in shots) or 1.0
    fig, axes = plt.subplots(
        len(shots), 1, figsize=(6.5, 2.1 * len(shots) + 0.6), layout="constrained", squeeze=False
    )
    for ax, (record, shot) in zip(axes[:, 0], shots, strict=True):
        pc = PolyCollection(
            shot["polygons"], array=shot["gamma"], cmap="viridis", edgecolors="face", linewidths=0.2
        )
        pc.set_clim(0.0, vmax)
        ax.add_collection(pc)
        locked = shot["gamma"] > locking
        if locked.any():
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
    fig.colorbar(pc, ax=axes[:, 0].tolist(), label="shear angle |γ| [deg]", shrink=0.8)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_central_angle(steps: list[dict[str, Any]], path: Path, *, title: str) -> None:
    """central_shear_angle.png: the central-zone shear angle against the kinematic prediction."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = [0.0] + [s["displacement"] for s in steps]
    fe = [0.0] + [s["central_shear_angle_deg"] for s in steps]
    kin = [0.0] + [s["kinematic_shear_angle_deg"] for s in steps]
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    ax.plot(d, fe, "o", ms=4, label="warpweft, central zone")
    ax.plot(d, [math.nan if k is None else k for k in kin], "-", label="pin-jointed net")
    ax.set_xlabel("end displacement d [mm]")
    ax.set_ylabel("shear angle [deg]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


FORCE_FIGURE = "force_displacement.png"
CENTRAL_FIGURE = "central_shear_angle.png"
MAPS_FIGURE = "shear_angle_maps.png"
MAP_FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # load factors of the shear-angle maps


def run(
    cfg: Config,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    quiet: bool = False,
    out: outputs.OutputDir | None = None,
    path: Motion | None = None,
    plate: Plate | None = None,
    restart: str | Path | None = None,
):
    """Solve the forming case ``cfg``; with ``out``, write the time series and the figures,
    and after every step the restart state (solver/restart.py) into ``out``'s folder.
    ``restart``: a run folder whose restart state to continue from.

    Returns a :class:`solver.simulation.Simulation` whose ``result`` is a
    :class:`FormingResult`; raises :class:`ConvergenceError` when a step cannot be cut further.
    """
    from .simulation import Simulation

    t_start = time.perf_counter()

    def log(message: str) -> None:
        if comm.rank == 0 and not quiet:
            print(message, flush=True)

    model = build_model(cfg, comm=comm, path=path, plate=plate)
    refuse_rigid_motions(model)
    dofs = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    fcfg = cfg["forming"]
    log(
        f"warpweft: forming case {cfg.name}, {dofs} unknowns on {comm.size} rank(s), "
        f"{fcfg['steps']} load steps, theta = {cfg['material']['theta']:g} deg, "
        f"eta = {cfg['contact']['eta']:g} MPa, mu = {cfg['contact']['mu']:g}"
    )
    probes = Probes(model)
    shots: list[tuple[dict[str, Any], dict[str, np.ndarray]]] = []
    pending = list(MAP_FRACTIONS)
    resume = None
    if restart is not None:
        from . import restart as restarts

        resume, shots = restarts.load(restart, model, cfg)
        t = resume["t"]
        pending = [f for f in MAP_FRACTIONS if t < f - 1e-9]
        log(f"restarting from step {len(resume['steps'])} (load factor {t:.4g}) of {restart}")
    series = Series(model, probes, out.tmp / SERIES_FILE) if out is not None else None

    def on_accept(state: dict[str, Any]) -> None:
        from . import restart as restarts

        restarts.save(out.path / outputs.RESTART_DIR, model, cfg, state, shots)
        restarts.stop_hook(len(state["steps"]))

    def on_step(record: dict[str, Any]) -> None:
        if series is not None:
            series.write(record["load_factor"])
        if out is not None and pending and record["load_factor"] >= pending[0] - 1e-9:
            while pending and record["load_factor"] >= pending[0] - 1e-9:
                pending.pop(0)
            shot = snapshot(model, probes.gamma)
            shots.append((record, shot))

    try:
        result = solve(
            model,
            petsc_options=petsc_options,
            log=log,
            on_step=on_step,
            probes=probes,
            resume=resume,
            on_accept=on_accept if out is not None else None,
        )
    except KeyboardInterrupt:
        folder = out.path if out is not None else None
        if folder is not None and comm.rank == 0 and (folder / outputs.RESTART_DIR).is_dir():
            print(
                f"warpweft: the last completed step is in {folder / outputs.RESTART_DIR}; "
                f"continue with --restart {folder}",
                file=sys.stderr,
                flush=True,
            )
        raise
    except ConvergenceError as err:
        err.model = model
        raise
    finally:
        if series is not None:
            series.close()
    last = result.steps[-1]
    summary: dict[str, Any] = {
        "converged": True,
        "kappa": [layer.knockdown for layer in model.layers],
        "dofs": dofs,
        "ranks": comm.size,
        **outputs.summarise(model),
        "outer_iterations": sum(s["outer_iterations"] for s in result.steps),
        "newton_iterations": result.newton_iterations,
        "step_cuts": result.cuts,
        "steps": result.steps,
        "force_displacement": [[s["displacement"], s["force"]["x"]] for s in result.steps],
        "max_shear_angle_deg": last["max_shear_angle_deg"],
        "locked_cells": last["locked_cells"],
        "friction_dissipation": sum(s["dissipation_step"] for s in result.steps),
    }
    if probes.bias:
        summary["central_shear_angle_deg"] = last["central_shear_angle_deg"]
        summary["kinematic_shear_angle_deg"] = last["kinematic_shear_angle_deg"]
    summary["parameters"] = cfg.data
    if restart is not None:
        summary["restarted_from"] = {"dir": str(restart), "step": len(resume["steps"])}
    summary["wall_time_s"] = comm.allreduce(time.perf_counter() - t_start, op=MPI.MAX)
    if out is not None and comm.rank == 0:
        title = f"{cfg.name}: {cfg['plate']['length']:g} x {cfg['plate']['width']:g} mm"
        plot_force_displacement(result.steps, out.tmp / FORCE_FIGURE, title=title)
        plot_shear_maps(shots, out.tmp / MAPS_FIGURE, locking=fcfg["locking_angle"])
        if probes.bias:
            plot_central_angle(result.steps, out.tmp / CENTRAL_FIGURE, title=title)
    if probes.bias:
        kin = summary["kinematic_shear_angle_deg"]
        log(
            f"central shear angle {summary['central_shear_angle_deg']:.2f} deg; pin-jointed net "
            + (f"{kin:.2f} deg" if kin is not None else "beyond its locking limit")
        )
    return Simulation(cfg=cfg, model=model, result=result, summary=summary)
