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
from pathlib import Path
from typing import Any

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI

from . import figures, meshing, postprocess, results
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
)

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
    body_forces=None,
) -> FormingModel:
    """Mesh the plate of ``cfg`` (or take ``plate``) and set up its forming model."""
    check_supported(cfg)
    if plate is not None:
        return FormingModel(plate, cfg, body_forces=body_forces, path=path)
    mesh = meshing.from_config(cfg["plate"], comm=comm)
    return FormingModel(mesh, cfg, body_forces=body_forces, path=path)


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
        # sliding during the step: the friction law's test (it adds irreversible slip)
        self.sliding = fem.form(m.friction_law.step_sliding(m) * m.dx)
        self.dissipation = fem.form(m.friction_law.bound(m, m.p) * ufl.sqrt(ufl.dot(dp, dp)) * m.dx)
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
            "force": postprocess.reaction(m, "loaded"),
        }
        if self.bias:
            area = self._sum(self.centre_area)
            out["central_shear_angle_deg"] = abs(self._sum(self.centre_gamma) / area)
        return out


# --- the steps of a forming run (simulation.solve_steps drives them) ---------------------------


class Steps:
    """What a forming run measures, writes and reports at each load step, for
    :func:`solver.simulation.solve_steps` (its :class:`~solver.simulation.Steps` contract)."""

    series_file = results.STEP_SERIES_FILES["forming"]
    restartable = True

    def __init__(self, model: FormingModel) -> None:
        self.model = model
        self.cfg = cfg = model.cfg
        self.probes = Probes(model)
        self.n_cells = self.probes.n_cells
        self.locking = cfg["forming"]["locking_angle"]
        self.d_final = loaded_displacement(cfg)
        self.shots: list[tuple[dict[str, Any], dict[str, np.ndarray]]] = []
        self.pending = list(MAP_FRACTIONS)  # load factors still to take a shear map at
        m = model
        points = m.W.element.interpolation_points()
        self._vectors = [
            (fem.Function(m.W, name=name), fem.Expression(expr, points))
            for name, expr in (
                ("u1", m.u1),
                ("u2", m.u2),
                ("slip", m.slip),
                ("slip_increment", m.slip_increment),
            )
        ]
        self._p = fem.Function(m.P, name="p")

    def header(self, *, dofs: int, ranks: int) -> str:
        cfg = self.cfg
        return (
            f"warpweft: forming case {cfg.name}, {dofs} unknowns on {ranks} rank(s), "
            f"{cfg['forming']['steps']} load steps, theta = {cfg['material']['theta']:g} deg, "
            f"eta = {cfg['contact']['eta']:g} MPa, mu = {cfg['contact']['mu']:g}"
        )

    def displacement(self, t: float) -> float:
        """The pull at load factor t (NaN without a loaded x displacement)."""
        return t * self.d_final

    def measure(self, t: float) -> dict[str, Any]:
        out = self.probes.measure(self.locking)
        if self.probes.bias:
            geometry = self.cfg["plate"]
            out["kinematic_shear_angle_deg"] = kinematic_shear_angle(
                length=geometry["length"], width=geometry["width"], displacement=t * self.d_final
            )
        return out

    def progress(self, record: dict[str, Any]) -> str:
        return (
            f"step {record['step']:3d}: load {record['load_factor']:6.4f} "
            f"(d = {record['displacement']:7.3f} mm), newton {record['newton_iterations']:3d} its "
            f"({record['outer_iterations']} outer), slip {100 * record['slip_fraction']:6.2f} %, "
            f"max gamma {record['max_shear_angle_deg']:6.2f} deg, "
            f"F = {record['force']['x']:.5g} N"
        )

    def series_time(self, record: dict[str, Any]) -> float:
        return record["load_factor"]

    def series_fields(self) -> list[fem.Function]:
        """u1, u2, the slip and its increment in the step, p, γ and the locked cells."""
        for f, e in self._vectors:
            f.interpolate(e)
        self._p.x.array[:] = self.model.p.x.array
        return [*(f for f, _ in self._vectors), self._p, self.probes.gamma, self.probes.locked]

    def accepted(self, record: dict[str, Any], *, snapshots: bool) -> None:
        """Take the shear-angle maps' snapshot when the load passes one of MAP_FRACTIONS."""
        t = record["load_factor"]
        if snapshots and self.pending and t >= self.pending[0] - 1e-9:
            while self.pending and t >= self.pending[0] - 1e-9:
                self.pending.pop(0)
            self.shots.append((record, snapshot(self.model, self.probes.gamma)))

    def restore(self, shots: list, t: float) -> None:
        """Continue after a restart at load factor t with the snapshots taken so far."""
        self.shots = list(shots)
        self.pending = [f for f in MAP_FRACTIONS if t < f - 1e-9]

    def summary(self, result) -> dict[str, Any]:
        steps = result.steps
        last = steps[-1]
        out: dict[str, Any] = {
            **postprocess.summarise(self.model),
            "outer_iterations": sum(s["outer_iterations"] for s in steps),
            "newton_iterations": sum(result.newton_iterations),
            "step_cuts": result.cuts,
            "steps": steps,
            "force_displacement": [[s["displacement"], s["force"]["x"]] for s in steps],
            "max_shear_angle_deg": last["max_shear_angle_deg"],
            "locked_cells": last["locked_cells"],
            "friction_dissipation": sum(s["dissipation_step"] for s in steps),
        }
        if self.probes.bias:
            out["central_shear_angle_deg"] = last["central_shear_angle_deg"]
            out["kinematic_shear_angle_deg"] = last["kinematic_shear_angle_deg"]
        return out

    def report(self, summary: dict[str, Any]) -> str | None:
        if not self.probes.bias:
            return None
        kin = summary["kinematic_shear_angle_deg"]
        return (
            f"central shear angle {summary['central_shear_angle_deg']:.2f} deg; pin-jointed net "
            + (f"{kin:.2f} deg" if kin is not None else "beyond its locking limit")
        )

    def figures(self, result, folder: Path) -> None:
        """force_displacement.png, shear_angle_maps.png and (bias extension)
        central_shear_angle.png into ``folder``.  Collective: drawn on rank 0."""
        cfg = self.cfg
        comm = self.model.mesh.comm
        title = f"{cfg.name}: {cfg['plate']['length']:g} x {cfg['plate']['width']:g} mm"
        figures.on_rank0(
            comm,
            figures.forming_figures,
            result.steps,
            self.shots,
            folder,
            title=title,
            locking=self.locking,
            central=self.probes.bias,
        )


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


MAP_FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # load factors of the shear-angle maps
