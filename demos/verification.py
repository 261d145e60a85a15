# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Verification: the Coulomb law, exact friction, the coupled pressure, and analytic checks
#
# Koko solves a regularised problem (eq. 23) and never checks how far it is from the
# variational inequality (18) it set out to solve.  This demo does, in six parts; each prints
# a markdown table (run it with `./warpweft demo verification [--np 2]`, about two minutes on
# two cores).  The closed forms of parts 4 and 5 are in `solver/reference.py`; the tests
# `tests/test_postprocess.py`, `test_friction.py` and `test_reference.py` assert the
# same properties on smaller meshes.
#
# Unlike the other demos, this one is not run when the documentation is built, so this page
# shows its code without its output: it takes about two minutes, and several of its tables
# time the solvers, which would change the page at every build.  Run it to see the tables.

# +
from __future__ import annotations

import math
import time

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from solver import config, nonlinear, postprocess, simulation
from solver.model import TwoLayerModel
from solver.reference import (
    PULL_OUT_DISPLACEMENT,
    PULL_OUT_LENGTH,
    manufactured_errors,
    pull_out_case,
    shear_lag,
)

comm = MPI.COMM_WORLD


def say(text: str = "") -> None:
    if comm.rank == 0:
        print(text, flush=True)


def l2(form: fem.Form) -> float:
    return math.sqrt(comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))


def both_layers_distance(a: TwoLayerModel, b: TwoLayerModel) -> tuple[fem.Form, fem.Form]:
    """‖u_a − u_b‖² and ‖u_b‖² over both layers (the models share one mesh)."""
    d = ufl.dot(a.u1 - b.u1, a.u1 - b.u1) + ufl.dot(a.u2 - b.u2, a.u2 - b.u2)
    n = ufl.dot(b.u1, b.u1) + ufl.dot(b.u2, b.u2)
    return fem.form(d * a.dx), fem.form(n * a.dx)


# -

# ## 1. The a-posteriori Coulomb check (eqs. 7–8)
#
# σ_T is the friction force per unit area **on layer 1**.  The friction term of the residual
# is `+μ p ∂ρ_ε(ū)·v̄` (the derivative of the dissipation), i.e. the force on layer 1 is
# `σ_T = −μ p ∂ρ_ε(ū)` and on layer 2 `+μ p ∂ρ_ε(ū)`; for exact friction `σ_T = −λ`.  With
# this sign, eq. (8) reads ū = −γ σ_T with γ > 0, and the misalignment
# 1 − (−σ_T·ū)/(|σ_T||ū|) is zero where the layers slide.  The ratio |σ_T|/(μ p(u)) uses the
# pressure p(u) of eq. (13) at the final u, while σ_T carries the pressure of the last solve:
# the two differ by the last pressure change (< ε_p).  For the regularised law the ratio is
# ≤ 1 by construction of ∂ρ_ε (it checks the sign and p > 0); for exact friction λ is an
# unknown and the bound is a genuine check of the solver.  Everything is evaluated at the
# quadrature points of the friction integral (the vertices for the nodal rule), and the
# fractions are areas under that rule: the degree-2 Gauss rule counts a point inside an
# element next to a sliding vertex as sliding, the vertex rule gives that vertex only its dual
# cell, so on the paper's mesh the two slip fractions differ by about one element layer.
# At vertices where both layers are prescribed (the clamped and the loaded edges here), λ = 0:
# ū is given there and the friction force cannot be told from the support reaction.

# +
say("| case | friction | points | max traction ratio | stick | slip | misalignment | max ū stick |")
say("| --- | --- | --- | --- | --- | --- | --- | --- |")
for case, theta in (("paper", 0.0), ("paper-slip", 30.0)):
    for friction in ("regularised", "exact"):
        cfg = config.load(case).with_overrides(
            {"material.theta": theta, "contact.friction": friction}
        )
        c = simulation.run(cfg, quiet=True).summary["coulomb"]
        say(
            f"| {case} θ={theta:g} | {friction} | {c['points']} | {c['max_traction_ratio']:.8f} | "
            f"{c['stick_fraction']:.4f} | {c['slip_fraction']:.4f} | "
            f"{c['slip_misalignment']:.1e} | {c['max_stick_slip']:.1e} |"
        )
# -

# ## 2. Exact friction, and the regularised solutions as ε → 0
#
# `--friction exact` solves (18) with p frozen at each outer step, without ρ_ε.  The unknowns
# are (u¹, u², λ), λ ∈ vector P1 the friction force on layer 2, and the friction law is the
# Alart–Curnier complementarity λ = P_{B(μp)}(λ + r ū), P the projection onto the disc of
# radius μp, r = e E κ / h² (a layer's stiffness per unit area).  Both friction integrals use
# the vertex (lumped) rule with a P1 pressure (the lumped projection of p(u)), so the law holds
# node by node: at a stick vertex the equation is r ū_i w_i = 0, and ū = 0 to solver tolerance.
# SNES Newton is semismooth Newton here (UFL differentiates the conditional of P).
#
# PETSc's SNES VI handles box constraints l ≤ x ≤ u only; the isotropic Coulomb disc is not a
# box (it would need a second-order-cone or a polygonal, anisotropic, friction law), which is
# why the Alart–Curnier formulation is used.
#
# To measure ‖u_ε − u‖ the regularised problem is solved with the same nodal rule
# (`contact.friction_quadrature = "vertex"`), on the same mesh, both with tight tolerances
# (ε_p = 1e-12, |F| < 1e-12 |F₀|) so that the error is ε's.  Each regularised solve starts
# from the exact solution: with p frozen the problem is strictly convex, so the start does not
# change the answer, and from the plate at rest Newton with the |F| line search stalls for
# ε ≤ 1e-6 on this mesh (it needs 9, 37, 61, 102 iterations for ε = 1e-2 … 1e-5 by
# continuation, and fails at 1e-6), while the semismooth Newton of exact friction needs 5.

# +
TIGHT = {"solver.outer_tol": 1e-12, "solver.atol_factor": 1e-12}
base = config.load("paper-slip").with_overrides({"material.theta": 30.0, **TIGHT})
plate = simulation.build_model(base).plate
t0 = time.perf_counter()
exact = simulation.run(base.with_overrides({"contact.friction": "exact"}), plate=plate, quiet=True)
t_exact = time.perf_counter() - t0
reg = TwoLayerModel(plate, base.with_overrides({"contact.friction_quadrature": "vertex"}))
newton = nonlinear.NewtonSolver(
    reg.residual, reg.jacobian, reg.u, reg.bcs, atol_factor=1e-12, options={"snes_max_it": 1000}
)
dist, size = both_layers_distance(reg, exact.model)
size_u = l2(size)
s = exact.summary
say(f"exact: Newton {s['newton_iterations']} per outer step, {t_exact:.1f} s")
say("| ε (mm) | Newton its | slip fraction | dissipation (N mm) | Rx (N) | ‖u_ε − u‖/‖u‖ | rate |")
say("| --- | --- | --- | --- | --- | --- | --- |")
previous = None
for k in range(2, 9):
    eps = 10.0**-k
    reg.params.eps.value = eps
    # start from the exact solution: the problem with p frozen is convex
    reg.set_layers(exact.model.u1, exact.model.u2)
    reg.p.interpolate(exact.model.p)
    r = nonlinear.outer_loop(reg, newton, tol=1e-12, max_outer=30, log=lambda _: None)
    sr = postprocess.summarise(reg)
    err = l2(dist) / size_u
    rate = "" if previous is None else f"{math.log10(previous / err):.2f}"
    previous = err
    say(
        f"| {eps:.0e} | {sum(r.newton_iterations)} | {sr['coulomb']['slip_fraction']:.4f} | "
        f"{sr['friction_dissipation']:.6f} | {sr['reaction_right']['x']:.4f} | {err:.3e} | {rate} |"
    )
say(
    f"| exact | {sum(s['newton_iterations'])} | {s['coulomb']['slip_fraction']:.4f} | "
    f"{s['friction_dissipation']:.6f} | {s['reaction_right']['x']:.4f} | 0 | |"
)
newton.destroy()
# -

# The observed rate is one: at a stick point with |σ_T| < μp the regularised law lets the
# layers slip by ε|σ_T|/(μp), at a slip point it coincides with the exact one, so
# ‖u_ε − u‖ = O(ε) as long as no point sits exactly on the stick/slip boundary.

# ## 3. The coupled pressure: `--pressure coupled`
#
# The outer loop of §5.2 freezes p, solves, updates p = Π p(u) (Π: DG0 interpolation, or the
# lumped P1 projection for the nodal rule), and repeats.  `--pressure coupled` makes p an
# unknown of the same space with the equation ∫ (p − p(u)) q dx = 0 (the same Π), and the
# friction term μ p ∂ρ_ε(ū)·v̄; Newton uses the full, non-symmetric Jacobian, which contains
# μ ∂ρ_ε(ū)·v̄ δp with δp = Π p'(u)δu.  (It is *not* the derivative of an energy with p(u)
# inside: that would add μ ρ_ε(ū) p'(u)·v.)  The discrete problems are identical, so the two
# solutions differ by the outer loop's tolerance.
#
# Non-convexity: Φ(u, v) = ∫ p(u)|v̄| makes (18) a quasi-variational inequality; the residual
# derives from no energy and its Jacobian is non-symmetric and may be indefinite, so Newton is
# only locally convergent, the line search has no energy to descend, and uniqueness is not
# guaranteed for large μη.  When the coupled Newton fails, `simulation.run` logs the failure,
# falls back to the outer loop on the same mesh, and records it in summary.json under
# `pressure_coupling` (`used: "outer"`, `coupled_failure`).

# +
say(
    "| case | pressure | outer steps | Newton its | Newton time (s) | Rx (N) "
    "| ‖u − u_outer‖/‖u_outer‖ |"
)
say("| --- | --- | --- | --- | --- | --- | --- |")
for case, theta in (("paper", 0.0), ("paper-slip", 30.0)):
    cfg = config.load(case).with_overrides({"material.theta": theta})
    plate = simulation.build_model(cfg).plate
    sims = {}
    for pressure in ("outer", "coupled"):
        sims[pressure] = simulation.run(
            cfg.with_overrides({"contact.pressure": pressure}), plate=plate, quiet=True
        )
    dist, size = both_layers_distance(sims["coupled"].model, sims["outer"].model)
    for pressure, sim in sims.items():
        sm = sim.summary
        d = 0.0 if pressure == "outer" else l2(dist) / l2(size)
        seconds = sum(h["time_s"] for h in sm["history"])  # the solves, not the compilation
        say(
            f"| {case} θ={theta:g} | {sm['pressure_coupling']['used']} "
            f"| {sm['outer_iterations']} | {sum(sm['newton_iterations'])} | {seconds:.2f} "
            f"| {sm['reaction_right']['x']:.6f} | {d:.1e} |"
        )
say(f"(ε_p = {cfg['solver']['outer_tol']:g})")
# -

# The outer loop's reduced solves use the default inner solver (`solver.inner = "auto"`,
# primal–dual Newton for the Gauss-point regularised law), which crosses the kink of ρ_ε in a
# few iterations; the coupled Newton is plain Newton on the full system and needs many more
# where the layers slide.  Coupling the pressure removes the outer loop, not the cost of the
# friction kink: on these cases the outer loop is the faster of the two.

# ## 4. Manufactured solutions
#
# `solver/reference.py` manufactures a smooth, sliding (|ū| ≥ 0.015 mm ≫ ε) solution for the full
# operator: rotated orthotropic layers (θ = 30°), p(u) of eq. (13) through the outer loop, and
# f¹ = −div(eσ¹) + μp ū/|ū|, f² = −div(eσ²) − μp ū/|ū|, with u = g on the whole boundary
# (`model_options={"boundary_values": (g¹, g²)}`, `body_forces=(f¹, f²)`).

# +
say("| cell | n | ‖e‖_L² | rate | \\|e\\|_H¹ | rate |")
say("| --- | --- | --- | --- | --- | --- |")
for cell in ("quadrilateral", "triangle"):
    previous = None
    for n in (4, 8, 16, 32):
        h, e0, e1, _ = manufactured_errors(cell, n)
        rates = (
            ("", "")
            if previous is None
            else (f"{math.log2(previous[0] / e0):.2f}", f"{math.log2(previous[1] / e1):.2f}")
        )
        previous = (e0, e1)
        say(f"| {cell} | {n} | {e0:.3e} | {rates[0]} | {e1:.3e} | {rates[1]} |")
# -

# ## 5. The shear-lag (pull-out) benchmark
#
# Take ν12 = 0, θ = 0 and look for u^α = (u_α(x), 0).  Then ε_yy = γ_xy = 0, so σ_yy = σ_xy = 0:
# the free top and bottom edges hold, the y-equations are satisfied, and ū = (ū_x, 0) so the
# friction acts along x.  The plate is two bars of axial stiffness per unit width
# k_α = e κ_α E_x^α coupled by the friction stress τ = μp, p = η frozen (§5.1's reduced problem).
# Both layers are clamped at x = 0 (u = 0); layer 1 is pulled to u₁(L) = U with u_y free there
# (σ_xy = 0, consistent with the 1D field); layer 2 is free at x = L.
#
# Layer 2 is unloaded at x = L, so the layers slide on (a, L) with ū > 0 and stick on (0, a).
# With N_α = k_α u_α' and the friction −τ on layer 1, +τ on layer 2 where they slide:
#
# * slide: N₁' = τ, N₂' = −τ, N₂(L) = 0, so N₂ = τ(L − x) and N₁ = N₁(a) + τ(x − a);
# * stick: u₁ = u₂ = c x (both clamped at 0); there N₁'' = N₂'' = 0 and the friction force
#   q = 0 satisfies |q| ≤ τ; continuity of N₂ at a gives k₂ c = τ ℓ, ℓ = L − a.
#
# Integrating from a, with ξ = (x − a)₊:
#
#     u₁ = c x + τ ξ²/(2k₁),   u₂ = c x − c ξ + τ(ℓ ξ − ξ²/2)/k₂,   ū = τ ξ² (1/k₁ + 1/k₂)/2 ≥ 0,
#
# and u₁(L) = U gives (τ/2k₁) ℓ² + (τL/k₂) ℓ − U = 0, i.e.
#
#     ℓ = (k₁/τ) [ √((τL/k₂)² + 2τU/k₁) − τL/k₂ ],
#
# valid while ℓ < L.  The pull force is (k₁ + k₂) c.  The discrete slip length is the sliding
# area of the friction quadrature divided by the width (`coulomb.slip_fraction · L`).

# +
L, U = PULL_OUT_LENGTH, PULL_OUT_DISPLACEMENT
say("| friction | cell | nx | h (mm) | ℓ (mm) | ℓ_h (mm) | max\\|u − u_h\\| (mm) | Newton its |")
say("| --- | --- | --- | --- | --- | --- | --- | --- |")
for friction in ("exact", "regularised"):
    for cell in ("quadrilateral", "triangle"):
        for nx in (45, 90, 180):
            cfg = pull_out_case(cell, friction).with_overrides({"plate.nx": nx})
            m = simulation.build_model(cfg)
            # the production inner solver: semismooth Newton for exact friction, primal–dual
            # Newton for the regularised one (plain Newton is slow and fragile at the kink of ρ_ε)
            tight = cfg.with_overrides({"solver.atol_factor": 1e-10})
            nw = simulation.inner_solver(m, tight, options={})
            m.lift_boundary_values()
            its, reason, _ = nw.solve()
            nw.destroy()
            assert reason > 0, nonlinear.reason_name(reason)
            k1, k2 = (cfg["material"]["thickness"] * ly.knockdown * ly.E1 for ly in m.layers)
            tau = cfg["contact"]["mu"] * cfg["contact"]["eta"]
            ell, u1, u2 = shear_lag(k1=k1, k2=k2, tau=tau, length=L, pull=U)
            x = m.W.tabulate_dof_coordinates()[:, 0]
            n = m.W.dofmap.index_map.size_local
            err = 0.0
            for a, ue in ((1, u1), (2, u2)):
                d = m.layer_displacement(a, "u").x.array.reshape(-1, 2)[:n]
                err = max(err, float(np.abs(d[:, 0] - ue(x[:n])).max()))
                err = max(err, float(np.abs(d[:, 1]).max()))  # u_y = 0
            err = comm.allreduce(err, op=MPI.MAX)
            ell_h = postprocess.coulomb(m)["slip_fraction"] * L
            say(
                f"| {friction} | {cell} | {nx} | {L / nx:.2f} | {ell:.3f} | {ell_h:.3f} "
                f"| {err:.2e} | {its} |"
            )
# -

# ## 6. Alart–Curnier against PETSc's SNES VI, where both apply
#
# SNES VI solves mixed complementarity problems with bounds l ≤ x ≤ u on the unknowns.  Coulomb
# friction fits only with a box for λ: |λ_x| ≤ μp, |λ_y| ≤ μp, a square, anisotropic law, not
# the disc of eqs. (7)–(8).  On the pull-out problem ū_y = λ_y = 0, so the square and the disc
# give the same solution and the two methods can be compared.  The VI unknowns are the same
# (u¹, u², λ), with F_u the equilibrium (+λ·v̄) and F_λ = −ū (vertex rule), λ bounded by ±μη
# and u unbounded.  (The unbounded side must be PETSc.INFINITY: with ±1e20 the semismooth
# Fischer–Burmeister function of vinewtonssls loses F_u to round-off and "converges" to a
# point that is not in equilibrium.)  vinewtonrsls (reduced space) failed on this saddle point
# problem in every variant tried (basic and bt line searches).

# +
from petsc4py import PETSc  # noqa: E402


def pull_out_vi(cell: str, nx: int, plate) -> tuple[TwoLayerModel, int, int, float]:
    """The pull-out problem with square Tresca friction by SNES vinewtonssls, on ``plate`` (the
    Alart–Curnier run's, so that the two solutions compare dof by dof on any number of ranks)."""
    cfg = pull_out_case(cell, "exact").with_overrides({"plate.nx": nx})
    m = simulation.build_model(cfg, plate=plate)
    v = ufl.split(ufl.TestFunction(m.V))
    lam = ufl.split(m.u)[2]
    F = (
        ufl.derivative(m.elastic - m.external, m.u, ufl.TestFunction(m.V))
        + (ufl.dot(lam, v[0] - v[1]) - ufl.dot(m.slip, v[2])) * m.dx_friction
    )
    nw = nonlinear.NewtonSolver(
        fem.form(F),
        fem.form(ufl.derivative(F, m.u)),
        m.u,
        m.bcs,
        atol_factor=1e-10,
        options={"snes_type": "vinewtonssls", "snes_linesearch_type": "basic", "snes_max_it": 200},
    )
    lower, upper = nw.x.duplicate(), nw.x.duplicate()
    lower.set(PETSc.NINFINITY)
    upper.set(PETSc.INFINITY)
    _, dofs = m.V.sub(2).collapse()
    owned = m.V.dofmap.index_map.size_local * m.V.dofmap.index_map_bs
    dofs = np.asarray(dofs)[np.asarray(dofs) < owned]
    tau = cfg["contact"]["mu"] * cfg["contact"]["eta"]
    lower.array[dofs], upper.array[dofs] = -tau, tau
    nw.snes.setVariableBounds(lower, upper)
    m.lift_boundary_values()
    t0 = time.perf_counter()
    its, reason, _ = nw.solve()
    seconds = time.perf_counter() - t0
    nw.destroy()
    return m, its, reason, seconds


say(
    "| cell | nx | Alart–Curnier its | time (s) | SNES VI (ssls) its | time (s) "
    "| max\\|u_AL − u_VI\\| |"
)
say("| --- | --- | --- | --- | --- | --- | --- |")
for cell in ("quadrilateral", "triangle"):
    for nx in (45, 90, 180):
        cfg = pull_out_case(cell, "exact").with_overrides({"plate.nx": nx})
        al = simulation.build_model(cfg)
        nw = nonlinear.NewtonSolver(al.residual, al.jacobian, al.u, al.bcs, atol_factor=1e-10)
        al.lift_boundary_values()
        t0 = time.perf_counter()
        al_its, al_reason, _ = nw.solve()
        al_time = time.perf_counter() - t0
        nw.destroy()
        vi, vi_its, vi_reason, vi_time = pull_out_vi(cell, nx, al.plate)
        gap = max(
            float(
                np.abs(
                    al.layer_displacement(a, "u").x.array - vi.layer_displacement(a, "u").x.array
                ).max()
            )
            for a in (1, 2)
        )
        gap = comm.allreduce(gap, op=MPI.MAX)
        vi_text = f"{vi_its}" if vi_reason > 0 else f"failed ({nonlinear.reason_name(vi_reason)})"
        say(f"| {cell} | {nx} | {al_its} | {al_time:.3f} | {vi_text} | {vi_time:.3f} | {gap:.1e} |")
# -

# On this problem SNES VI needs more iterations than the semismooth Newton of the Alart–Curnier
# function (and as much or more time), for the same solution on quadrilaterals.  On triangles
# the mesh is not symmetric in y, ū_y is small but not zero, and the square law differs from
# the disc by the last column.  SNES VI cannot express the isotropic disc of the paper's
# Coulomb law in 2D; hence `--friction exact` is Alart–Curnier.
