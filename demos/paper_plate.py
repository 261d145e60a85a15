# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
# ---

# # Koko's plate: two frictional layers pulled along $x_1$
#
# This demo reproduces §5.3 of J. Koko, *Modeling of textile composites with warp/weft
# frictional contact* (Figures 3–12).  It illustrates how to:
#
# - write the two-layer energy of eqs. (14) and (21) in UFL, on a mixed space of two
#   displacement fields;
# - solve it with PETSc SNES, with the contact pressure of eq. (13) updated by the outer loop
#   of §5.2;
# - check the result against the package's driver `simulation.run`, and run the paper's cases
#   for θ = 0°, 30°, 45° with their pictures.
#
# Run it with `./warpweft demo paper_plate [--np 2]`, `python3 demos/paper_plate.py` or
# `mpirun -n 2 python3 demos/paper_plate.py` in the image.  With the environment variable `CI`
# set it uses a 12 × 6 mesh and θ = 45° only: so it ran for this page, when the site was built,
# and the output and pictures below are that run's (the gallery has the paper's 34 × 19 mesh).
#
# The modules used are first imported:

# +
import argparse
import math
import os
from pathlib import Path

import basix.ufl
import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI

from solver import config, figures, materials, meshing, nonlinear, postprocess, results, simulation
from solver.model import contact_pressure, rho_eps, strain

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser(description="Koko's plate, §5.3")
parser.add_argument("--out", default="results/demos/paper_plate", help="output folder")
args, _ = parser.parse_known_args()
SMALL = {"plate.nx": 12, "plate.ny": 6} if CI else {}


def say(*text) -> None:
    """Print on rank 0 only."""
    if comm.rank == 0:
        print(*text, flush=True)


show = figures.show_in_notebook  # pictures in the documentation's notebook


# -

# ## The data
#
# The shipped case `paper-slip` holds the paper's data (printed below): two glass-fibre layers
# of thickness $e$, orthotropic with moduli $E_1, E_2, G_{12}$ and Poisson ratio $\nu_{12}$, the
# fibres of layer 1 (weft) along $x_1$ and those of layer 2 (warp) along $x_2$, both rotated by
# θ; the friction coefficient $\mu$ and the regularisation $\varepsilon$.  Its pressure $\eta$
# reads the paper's printed 1870 as kPa: with the printed value (case `paper`) the layers stick
# everywhere, with this one sticking and sliding zones coexist.  We take θ = 30°, the case of
# Figure 7.

cfg = config.load("paper-slip").with_overrides({"material.theta": 30.0, **SMALL})
layers = [config.layer_of(cfg.data, a) for a in (1, 2)]
e, theta = cfg["material"]["thickness"], math.radians(cfg["material"]["theta"])
eta, mu, eps = (cfg["contact"][k] for k in ("eta", "mu", "eps"))
say(f"layer 1: {layers[0]}\nlayer 2: {layers[1]}")
say(
    f"e = {e} mm, theta = {cfg['material']['theta']:g} deg, eta = {eta} MPa, mu = {mu}, eps = {eps}"
)

# The fibres are wavy, and eq. (3) reduces each layer's stiffness by the Cox–Dadkhah factor
# $\kappa^\alpha = \{1 + (\pi d/l)^2 [E/G - 2(1+\nu)]\}^{-1}$, with $d/l$ the amplitude over the
# wavelength of the weave and $\nu$ the fibre's Poisson ratio (see the page on κ):

kappa = [
    materials.waviness_factor(
        E=layer.fibre_modulus,
        G=layer.G12,
        nu=layer.fibre_poisson,
        amplitude=layer.amplitude,
        wavelength=layer.wavelength,
    )
    for layer in layers
]
say(f"kappa = {kappa[0]:.6f} (weft), {kappa[1]:.6f} (warp)")

# ## The mesh and the spaces
#
# The plate $\Omega = (0, L) \times (0, W)$ is meshed by gmsh on rank 0 and distributed; its
# boundary facets carry the names of the geometry file: `clamped` ($\Gamma_0$, $x_1 = 0$) and
# `loaded` ($\Gamma_1$, $x_1 = L$).

plate = meshing.from_config(cfg["plate"], comm=comm)
msh = plate.mesh
n_cells = msh.topology.index_map(2).size_global
say(f"{n_cells} {msh.topology.cell_name()} cells, {msh.geometry.index_map().size_global} nodes")

# The unknown $\mathbf u = (u^1, u^2)$ lives in a mixed space of two vector $Q_1$ fields (P1 on
# triangles), one per layer.  The contact pressure $p$ is piecewise constant (DG0): it is frozen
# during a solve and updated between solves.

cell = msh.topology.cell_name()
vector = basix.ufl.element("Lagrange", cell, 1, shape=(2,))
V = fem.functionspace(msh, basix.ufl.mixed_element([vector, vector]))
P = fem.functionspace(msh, ("DG", 0))
u = fem.Function(V, name="u")
u1, u2 = ufl.split(u)
p = fem.Function(P, name="p")
p.x.array[:] = eta  # p(0) = η: the first step of §5.2

# ## The energy: eqs. (14) and (21)
#
# Each layer's law is written in its fibre frame: the strain $\varepsilon(u) = (\nabla u +
# \nabla u^T)/2$ (eq. 2) is rotated, $\varepsilon' = R^T \varepsilon R$, and the stress is
# $\sigma' = \kappa S^{-1} \varepsilon'$ with $S$ the plane-stress compliance of the layer.
# The energy density $\frac{e}{2}\sigma:\varepsilon = \frac{e}{2}\sigma':\varepsilon'$ summed
# over the layers is the elastic part, $\frac12 a(\mathbf u, \mathbf u)$ of eq. (14).  The
# parameters are `fem.Constant`s, so that a sweep over θ or η would not recompile the forms.

# +
c = lambda value: fem.Constant(msh, default_scalar_type(value))  # noqa: E731
R = materials.rotation(c(theta))
S = [
    fem.Constant(msh, np.asarray(materials.compliance(layer), dtype=default_scalar_type))
    for layer in layers
]


def elastic_density(w, a: int):
    """(e/2) σ' : ε' of layer a (0: weft, 1: warp), in the fibre frame (eqs. 1, 2, 4, 14)."""
    eps_f = materials.fibre_strain(strain(w), R)
    sigma_f = materials.stress_fibre(eps_f, S[a], c(kappa[a]))
    return 0.5 * c(e) * ufl.dot(sigma_f, materials.voigt(eps_f))


# -

# The friction is Coulomb's on the relative displacement $\bar{\mathbf u} = u^1 - u^2$, with
# the regularisation of eq. (21),
#
# $$\rho_\varepsilon(x) = \begin{cases} |x| - \varepsilon/2 & |x| > \varepsilon,\\
# |x|^2/(2\varepsilon) & |x| \le \varepsilon, \end{cases}$$
#
# so that, with $p$ frozen, $\mathbf u$ minimises the convex energy
#
# $$\Pi(\mathbf u) = \sum_{\alpha=1,2} \frac{e}{2}\int_\Omega \sigma^\alpha : \varepsilon(u^\alpha)
# \,dx + \mu \int_\Omega p\, \rho_\varepsilon(u^1 - u^2)\,dx .$$
#
# $\rho_\varepsilon$ is not a polynomial: the integrals use the degree-2 Gauss rule, as the
# package does.  `ufl.derivative` gives the residual (the regularised equation (23)) and the
# Jacobian.

dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 2})
energy = (elastic_density(u1, 0) + elastic_density(u2, 1)) * dx
energy += c(mu) * p * rho_eps(u1 - u2, c(eps)) * dx
v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
F = ufl.derivative(energy, u, v)
J = ufl.derivative(F, u, du)

# ## Boundary conditions
#
# Both layers are clamped on $\Gamma_0$ and pulled by $u^\alpha = 5\,\mathbf e_1$ mm on
# $\Gamma_1$; the edges $x_2 = 0$ and $x_2 = W$ are free.  The values come from the case's
# `[[loading.dirichlet]]` tables.

fdim = msh.topology.dim - 1
bcs = []
for item in cfg["loading"]["dirichlet"]:
    for layer in item["layers"]:
        for comp, value in enumerate(item["value"]):
            if value is None:  # "free"
                continue
            sub = V.sub(layer - 1).sub(comp)
            dofs = fem.locate_dofs_topological(sub, fdim, plate.facets(item["boundary"]))
            bcs.append(fem.dirichletbc(default_scalar_type(value), dofs, sub))
say("Dirichlet data:", cfg["loading"]["dirichlet"])

# ## Newton's method and the pressure update
#
# `nonlinear.NewtonSolver` is PETSc's SNES (`newtonls`, the `bt` line search, MUMPS) on
# $F(\mathbf u) = 0$, with an absolute tolerance $10^{-9}|F(\mathbf u_0)|$ scaled by the
# load.  Between solves the pressure of eq. (13),
#
# $$p(\mathbf u) = \frac{\eta}{2}\left(2 + \varepsilon'_{11}(u^1) + \varepsilon'_{22}(u^2)\right),$$
#
# with the strains in the fibre frame, is interpolated into DG0, until its relative change in
# $L^2$ is below $\varepsilon_p = 10^{-5}$ (§5.2).

# +
newton = nonlinear.NewtonSolver(fem.form(F), fem.form(J), u, bcs, options={"snes_max_it": 100})
pressure = fem.Expression(
    contact_pressure(u1, u2, eta=c(eta), R=R), P.element.interpolation_points()
)
p_new = fem.Function(P)
change = fem.form((p_new - p) ** 2 * dx)
size = fem.form(p_new**2 * dx)


def assemble(form) -> float:
    return comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


for bc in bcs:  # start Newton from u = 0 with the boundary values in place
    bc.set(u.x.array)
u.x.scatter_forward()
for k in range(1, cfg["solver"]["max_outer"] + 1):
    its, reason, fnorm = newton.solve()
    assert reason > 0, f"Newton failed: {nonlinear.reason_name(reason)}"
    p_new.interpolate(pressure)
    dp = math.sqrt(assemble(change) / assemble(size))
    p.x.array[:] = p_new.x.array
    say(f"outer step {k}: {its} Newton iterations, |F| = {fnorm:.2e}, |dp|/|p| = {dp:.2e}")
    if dp < cfg["solver"]["outer_tol"]:
        break
newton.destroy()
# -

# ## What the solution says
#
# The force on $\Gamma_1$ is the residual of the unconstrained problem tested with a field
# that is $\mathbf e_1$ on the loaded edge in both layers and 0 elsewhere; the sliding area is
# where $|u^1 - u^2| \ge \varepsilon$, at the same quadrature points as the friction.

# +
w = fem.Function(V)
for layer in (1, 2):
    sub = V.sub(layer - 1).sub(0)
    dofs = fem.locate_dofs_topological(sub, fdim, plate.facets("loaded"))
    fem.dirichletbc(default_scalar_type(1.0), dofs, sub).set(w.x.array)
w.x.scatter_forward()
Rx = assemble(fem.form(ufl.replace(F, {v: w})))
slip = u1 - u2
sliding = ufl.conditional(ufl.ge(ufl.dot(slip, slip), c(eps) ** 2), 1.0, 0.0)
area = assemble(fem.form(c(1.0) * dx))
slip_area = assemble(fem.form(sliding * dx)) / area
dissipation = assemble(fem.form(c(mu) * p * ufl.sqrt(ufl.dot(slip, slip)) * dx))
say(f"Rx = {Rx:.6f} N, sliding on {100 * slip_area:.2f} % of the plate")
say(f"friction dissipation mu * int p |u1 - u2| dx = {dissipation:.4f} N mm")
p_min = comm.allreduce(float(p.x.array.min()), op=MPI.MIN)
p_max = comm.allreduce(float(p.x.array.max()), op=MPI.MAX)
say(f"p from {p_min:.6g} to {p_max:.6g} MPa")
# -

# The package's driver builds the same forms (`solver.model.TwoLayerModel`) and solves them with
# its default inner solver, primal–dual Newton: the same residual and tolerance, so the same
# answer to the solver's tolerance, on the same mesh.  Its unknowns are laid out otherwise (one
# 4-component field, $(u^1_x, u^1_y, u^2_x, u^2_y)$ at each node, where the demo has a mixed
# space of two vector fields), so each layer's displacement is compared in the vector space
# `W` of the package's output.

# +
sim = simulation.run(cfg, comm=comm, plate=plate, quiet=True)
W = sim.model.W


def in_W(field) -> np.ndarray:
    """The values of ``field`` (one layer's displacement) interpolated into W."""
    w = fem.Function(W)
    w.interpolate(fem.Expression(field, W.element.interpolation_points()))
    return w.x.array


mine = np.concatenate([in_W(u1), in_W(u2)])
theirs = np.concatenate([in_W(sim.model.u1), in_W(sim.model.u2)])
diff = comm.allreduce(float(np.abs(theirs - mine).max()), op=MPI.MAX)
scale = comm.allreduce(float(np.abs(mine).max()), op=MPI.MAX)
s = sim.summary
say(
    f"simulation.run: Rx = {s['reaction_right']['x']:.6f} N, slip area {s['slip_area_fraction']:.4%}"
)
say(f"max |u - u_package| / max |u| = {diff / scale:.1e}")
assert abs(s["reaction_right"]["x"] - Rx) < 1e-6 * abs(Rx)
assert abs(s["slip_area_fraction"] - slip_area) < 1e-9
# -

# ## The paper's six cases and their pictures
#
# The rest uses the package end to end: for each fibre angle, the printed data (`paper`) and
# $\eta = 1.87$ MPa (`paper-slip`).  Each solution is written for ParaView (`fields.xdmf`:
# $u^1$, $u^2$, $\bar{\mathbf u}$, the slip indicator, $p$ and $\varphi$) with its
# `summary.json`, and drawn: the deformed layers, $p$ as a surface and as labelled contour
# lines, $|\bar{\mathbf u}|$ with the stick/slip boundary, and the shear angle $\varphi$.
# Under MPI the solution is gathered and drawn on rank 0.

# +
THETAS = (45.0,) if CI else (0.0, 30.0, 45.0)
CASES = {"paper": "paper", "slip": "paper-slip"}  # picture tag -> shipped case
rows = []
for theta_deg in THETAS:
    for tag, name in CASES.items():
        case = config.load(name).with_overrides({"material.theta": theta_deg, **SMALL})
        sim = simulation.run(case, comm=comm, quiet=True)
        folder = results.OutputDir(Path(args.out) / f"theta{theta_deg:g}_{tag}", comm)
        folder.write_fields(postprocess.fields(sim.model), sim.model.mesh)
        folder.write_json(results.SUMMARY_FILE, sim.summary)
        folder.commit()
        figures.render(
            sim.model, Path(args.out), tag=f"theta{theta_deg:g}_{tag}", case=name, mesh=not rows
        )
        rows.append((theta_deg, name, sim.summary))
# -

# The figures of merit (the reaction on $\Gamma_1$, where and how much the layers slide, the
# pressure's range, the dissipation and the shear angle between the yarns):

# +
say(
    f"{'theta':>5} {'case':>10} {'Rx [N]':>10} {'slip area':>9} {'max slip [mm]':>13} "
    f"{'p min':>9} {'p max':>9} {'dissip. [N mm]':>14} {'phi [deg]':>17}"
)
for theta_deg, name, s in rows:
    phi = s["shear_angle_deg"]
    say(
        f"{theta_deg:5g} {name:>10} {s['reaction_right']['x']:10.1f} "
        f"{100 * s['slip_area_fraction']:8.2f}% {s['max_slip']:13.3e} "
        f"{s['pressure']['min']:9.5g} {s['pressure']['max']:9.5g} "
        f"{s['friction_dissipation']:14.4g} {phi['min']:8.3f} {phi['max']:8.3f}"
    )
say(f"pictures and fields in {args.out}/")
# -

# The pictures of θ = 45° with $\eta = 1.87$ MPa: the two layers' deformed meshes over the
# undeformed plate, with the sliding zones filled, and the contact pressure $p$ as a surface and
# as contour lines.

kinds = ("deformed", "pressure_surface", "pressure_contour")
show(*(Path(args.out) / f"{kind}_theta45_slip.png" for kind in kinds))

# ## What the pictures show
#
# With the printed pressure the friction bound $\mu p \approx \mu\eta$ is far above any shear
# the 5 mm pull produces: the layers stick everywhere for the three angles (the largest slip
# in the table is below $\varepsilon$) and the two deformed meshes coincide.  The pull
# stretches the fibres, so $p$ lies a little above $\eta$, highest near the clamped and the
# loaded edges, as in the paper's Figures 5–6.
#
# With $\eta = 1.87$ MPa the layers slide at θ = 30° and 45° in bands along the free edges
# $x_2 = 0$ and $x_2 = W$ that widen into the corners; the interior sticks, and so do the edges
# $\Gamma_0$ and $\Gamma_1$ themselves, where both layers are held.  At θ = 0° the fibres are
# aligned with the load and the layers still stick.  The shear angle $\varphi$, which the
# paper's conclusion names as the limit on forming, is largest at the oblique angles, and
# sliding lowers its extremes a little.  The gallery of the documentation shows these pictures
# on the paper's 34 × 19 mesh, with the numbers of each in its `figures.json`.
