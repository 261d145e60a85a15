# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
# ---

# # Koko's plate: a woven glass-fibre plate pulled along $x_1$
#
# This demo reproduces §5.3 of J. Koko, *Modeling of textile composites with warp/weft
# frictional contact* (Figures 3–12), and runs it twice for each fibre angle
# $\theta = 0°, 30°, 45°$: with the printed data ($\eta = 1870$ MPa, case `paper`) and with
# $\eta = 1.87$ MPa (the printed value read as kPa, case `paper-slip`), at which sticking and
# sliding zones coexist.
#
# Run it with `python3 demos/paper_plate.py`, `mpirun -n 2 python3 demos/paper_plate.py` or
# `./warpweft demo paper_plate [--np 2]`.  With the environment variable `CI` set it uses a
# 12 × 6 mesh and θ = 45° only.
#
# ## The model
#
# The plate $\Omega = (0, L) \times (0, 250)$ mm is two continuous layers: layer 1 (weft,
# fibres along $x_1$) and layer 2 (warp, fibres along $x_2$), with in-plane displacements
# $u^1$ and $u^2$.  Each layer is orthotropic, its stiffness reduced by the Cox–Dadkhah
# knock-down $\kappa^\alpha$ for the fibre waviness (eqs. 3–4), and both are rotated by
# $\theta$.  The layers touch with the pressure
#
# $$p(\mathbf u) = \frac{\eta}{2}\left(2 + \varepsilon'_{11}(u^1) + \varepsilon'_{22}(u^2)\right)
# \qquad (13)$$
#
# (strains in the fibre frame), and rub with Coulomb friction of coefficient $\mu = 0.3$ on the
# relative displacement $\bar{\mathbf u} = u^1 - u^2$.  The friction term
# $\mu\int_\Omega p\,|\bar{\mathbf u}|\,dx$ is regularised with
#
# $$\rho_\varepsilon(x) = \begin{cases} |x| - \varepsilon/2 & |x| > \varepsilon,\\
# |x|^2/(2\varepsilon) & |x| \le \varepsilon, \end{cases} \qquad (21)$$
#
# so that, with $p$ frozen, the displacements minimise the convex energy
#
# $$\Pi(\mathbf u) = \sum_{\alpha=1,2} \frac{e}{2}\int_\Omega \sigma^\alpha : \varepsilon(u^\alpha)
# \,dx + \mu \int_\Omega p\, \rho_\varepsilon(u^1 - u^2)\,dx ,$$
#
# solved by Newton's method; the pressure is then updated, $p^{k+1} = p(\mathbf u^k)$, until
# it no longer changes (§5.2).  A point sticks where $|\bar{\mathbf u}| < \varepsilon$ and
# slides where $|\bar{\mathbf u}| \ge \varepsilon$.  The left edge $\Gamma_0$ is clamped and
# the right edge $\Gamma_1$ is pulled by $u^\alpha = 5\,\mathbf e_1$ mm.

# +
import argparse
import os
from pathlib import Path

from mpi4py import MPI

from solver import config, figures, outputs, simulation

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--out", default="results/demos/paper_plate", help="output folder")
args, _ = parser.parse_known_args()
mesh = {"plate.nx": 12, "plate.ny": 6} if CI else {}
THETAS = (45.0,) if CI else (0.0, 30.0, 45.0)
CASES = {"paper": "paper", "slip": "paper-slip"}  # picture tag -> shipped case


def say(*text) -> None:
    if comm.rank == 0:
        print(*text, flush=True)


# -

# ## Solving the six cases
#
# `simulation.run` meshes the plate with gmsh, builds the two-layer model and solves it.  Each
# solution is written for ParaView (`fields.xdmf`: $u^1$, $u^2$, $\bar{\mathbf u}$, the slip
# indicator, $p$ and $\varphi$) with its `summary.json`, and drawn: the deformed layers, $p$ as
# a surface and as labelled contour lines, $|\bar{\mathbf u}|$ with the stick/slip boundary,
# and the shear angle $\varphi$.  Under MPI the solution is gathered and drawn on rank 0.

# +
rows = []
for theta in THETAS:
    for tag, name in CASES.items():
        cfg = config.load(name).with_overrides({"material.theta": theta, **mesh})
        sim = simulation.run(cfg, comm=comm, quiet=True)
        folder = outputs.OutputDir(Path(args.out) / f"theta{theta:g}_{tag}", comm)
        folder.write_fields(outputs.fields(sim.model), sim.model.mesh)
        folder.write_json(outputs.SUMMARY_FILE, sim.summary)
        folder.commit()
        figures.render(
            sim.model, Path(args.out), tag=f"theta{theta:g}_{tag}", case=name, mesh=not rows
        )
        rows.append((theta, name, sim.summary))
# -

# ## The figures of merit

# +
say(
    f"{'theta':>5} {'case':>10} {'Rx [N]':>10} {'slip area':>9} {'max slip [mm]':>13} "
    f"{'p min':>9} {'p max':>9} {'dissip. [N mm]':>14} {'phi [deg]':>17}"
)
for theta, name, s in rows:
    phi = s["shear_angle_deg"]
    say(
        f"{theta:5g} {name:>10} {s['reaction_right']['x']:10.1f} "
        f"{100 * s['slip_area_fraction']:8.2f}% {s['max_slip']:13.3e} "
        f"{s['pressure']['min']:9.5g} {s['pressure']['max']:9.5g} "
        f"{s['friction_dissipation']:14.4g} {phi['min']:8.3f} {phi['max']:8.3f}"
    )
say(f"pictures and fields in {args.out}/")
# -

# ## What the pictures show
#
# The numbers below are those of the paper's 34 × 19 mesh (run without `CI`).
#
# With the printed pressure $\eta = 1870$ MPa the friction bound $\mu p \approx 560$ MPa is far
# above any shear the 5 mm pull produces: the layers stick everywhere for the three angles
# ($|\bar{\mathbf u}| < 10^{-7}$ mm $< \varepsilon$) and the two deformed meshes coincide.
# The pull stretches the fibres, so $p$ lies between 0.2 % and 0.8 % above $\eta$, highest
# near the clamped and the loaded edges, as in the paper's Figures 5–6.
#
# With $\eta = 1.87$ MPa the layers slide at $\theta = 30°$ and $45°$, on 12 % of the plate:
# in bands along the free edges $x_2 = 0$ and $x_2 = 250$ mm that widen into the corners,
# with a largest slip of 0.08 mm ($30°$) and 0.05 mm ($45°$).  The interior sticks, and so do
# the edges $\Gamma_0$ and $\Gamma_1$ themselves, where both layers are held.  At
# $\theta = 0°$ the fibres are aligned with the load and the layers still stick
# ($|\bar{\mathbf u}| \le 7 \cdot 10^{-6}$ mm).  The shear angle $\varphi$, which the
# paper's conclusion names as the limit on forming, stays below 0.21° at $\theta = 0°$ and
# reaches 1.2° at $30°$ and 1.1° at $45°$; sliding lowers these extremes a little (to 1.07°
# and 1.06°).
