# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
# ---

# # Forming: the bias-extension test
#
# Koko's paper ends with its real goal, the forming (draping) of woven fabrics, and names the
# three ingredients it needs: the complete Saint-Venant–Kirchhoff strain, the complete stretch
# (11) in the pressure (10), and a quasi-static scheme.  `solver/forming.py` adds them to the
# two-layer model; this demo runs the standard test of fabric shear, the **bias-extension
# test** (Cao et al. 2008, *Characterization of mechanical behavior of woven fabrics:
# experimental methods and benchmark results*, Composites Part A 39:1037–1053).
#
# ## The model at finite strains
#
# Each layer α is a membrane with the Green–Lagrange strain
# $E(u^\alpha) = \tfrac12(\nabla u^\alpha + \nabla u^{\alpha T}
# + \nabla u^{\alpha T}\nabla u^\alpha)$ in the same rotated orthotropic law as the core ($E' = R^T E R$, $\sigma' = \kappa S^{-1}E'$).
# The contact pressure is $p = \tfrac{\eta}{2}(\lambda^1 + \lambda^2)$ (10) with the complete
# stretch $\lambda^\alpha = |F^\alpha a_\alpha|$ (11) along each layer's yarns, $a_1 = R e_1$,
# $a_2 = R e_2$; it is frozen as a DG0 field in each Newton solve and updated by the fixed
# point of §5.2 at every load step.
#
# **Friction in time.**  The regularisation $\rho_\varepsilon$ (21) is the Moreau envelope of
# $|\cdot|$: $\mu p\,\rho_\varepsilon(x) = \min_{y}\ \tfrac{\mu p}{2\varepsilon}|x - y|^2 +
# \mu p|y|$, a stiff tangential spring $\mu p/\varepsilon$ in series with a Coulomb slider.
# Over a loading path the slider's slip $\bar u_p$ is irreversible, so each load step minimises
#
# $$\Pi_{n+1}(u) = \sum_\alpha \frac e2\int_\Omega \sigma'(E'^\alpha):E'^\alpha\,dx
#   - t_{n+1}\,\ell(u) + \mu\int_\Omega p\,\rho_\varepsilon(\bar u - \bar u_{p,n})\,dx,$$
#
# then updates $\bar u_{p,n+1} = \bar u_{p,n} + \max(0, 1 - \varepsilon/|x|)\,x$ with
# $x = \bar u_{n+1} - \bar u_{p,n}$ (the return map).  As $\varepsilon \to 0$ the stationarity
# condition is Coulomb's law (7)–(8) for the slip increment, i.e. (7)–(8) for the slip rate
# integrated by backward Euler; from the natural state in one step it is the paper's problem.
# (Applying $\rho_\varepsilon$ to the increment $\bar u - \bar u_n$ of the *total* slip would
# reset the spring every step: a sticking zone under a steady traction $\tau < \mu p$ would
# creep by $\varepsilon\tau/\mu p$ per step, and the answer would depend on the step count.)
#
# **Shear angle.**  The yarns follow the deformation, along $F^1a_1$ and $F^2a_2$; the shear
# angle $\gamma = \pi/2 - \angle(F^1a_1, F^2a_2)$ is the paper's φ, computed per cell.
#
# ## The specimen and the kinematic prediction
#
# A rectangle $H \times W$ with $H/W = 2$ (200 × 100 mm; $H/W = 3$ below), yarns at ±45°
# ($\theta = 45°$: layer 1 along $R e_1$ at +45°, layer 2 along $R e_2$ at 135°, still
# orthogonal), clamped at $x = 0$ and pulled by $d$ at $x = H$.  If the yarns are inextensible
# and pinned at their crossovers (a pin-jointed net), the triangles at the clamps stay rigid,
# the zones beside them shear by γ/2, and the central zone, which holds all the points whose
# yarns reach both free edges, shears by
#
# $$\gamma = \frac\pi2 - 2\arccos\frac{D + d}{\sqrt2\,D}, \qquad D = H - W,$$
#
# because along the centre line it alone stretches, from $D$ to $D + d = \sqrt2\,D\cos\alpha$,
# with $2\alpha$ the current angle between the yarns (Cao et al. 2008, §3.1; also Harrison,
# Clifford & Long 2004, Compos. Sci. Technol. 64:1453).  It locks ($\gamma = 90°$) at
# $d = (\sqrt2 - 1)D$: 41.4 mm for the 200 × 100 mm specimen.
#
# The continuum follows the net when the yarns are much stiffer than the fabric in shear.
# The paper's glass composite has $E/G \approx 7$, not a fabric; the case `bias-extension`
# uses fabric-like data instead, $E = 10\,000$ MPa along the yarns, $G_{12} = 10$ MPa
# ($E/G = 1000$), $E_2 = 10$ MPa across the yarns of one layer, κ = 1 (measured fabric moduli
# include the crimp), $\eta = 1.87$ MPa and μ = 0.3 as in `paper-slip`.
#
# Run it with `python3 demos/bias_extension.py` (or `mpirun -n 2 ...`); `CI=1` uses a coarse
# mesh (so it ran for this page, when the site was built: the output and pictures below are
# that run's).  The same case from the command line: `./warpweft run bias-extension`.

# +
import argparse
import os
from pathlib import Path

from mpi4py import MPI

from solver import config, figures, forming, postprocess, results, simulation

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser()
parser.add_argument("--out", default="results/demos/bias_extension", help="output folder")
args, _ = parser.parse_known_args()
coarse = {"plate.nx": 16, "plate.ny": 8} if CI else {}


def say(*text) -> None:
    if comm.rank == 0:
        print(*text, flush=True)


show = figures.show_in_notebook  # pictures in the documentation's notebook


def run(cfg: config.Config, folder: Path) -> dict:
    """The case end to end, as `warpweft run` does it: time series, figures, summary.json."""
    out = results.OutputDir(folder, comm)
    sim = simulation.run(cfg, comm=comm, out=out)
    out.write_fields(postprocess.fields(sim.model), sim.model.mesh)
    out.write_json(results.SUMMARY_FILE, sim.summary)
    out.commit()
    return sim.summary


# -

# ## Length/width = 2: 200 × 100 mm, pulled by 30 mm in 30 steps
#
# One progress line per load step: the load, the Newton iterations (summed over the pressure
# loop), the fraction of the area that slides during the step, the largest shear angle and
# the pull force.  The last steps pass the locking angle of 40°: the run warns and marks the
# cells (field `locked` in `forming.xdmf`, red outlines in the maps).

# +
cfg2 = config.load("bias-extension").with_overrides(coarse)
s2 = run(cfg2, Path(args.out) / "ratio2")
say(f"{'d [mm]':>7} {'F [N]':>9} {'central [deg]':>13} {'kinematic [deg]':>15} {'slip':>6}")
for s in s2["steps"][4::5]:
    say(
        f"{s['displacement']:7.2f} {s['force']['x']:9.2f} {s['central_shear_angle_deg']:13.2f} "
        f"{s['kinematic_shear_angle_deg']:15.2f} {100 * s['slip_fraction']:5.1f}%"
    )
# -

# The run writes its pictures into `ratio2/`: the force against the displacement, the central
# shear angle against the kinematic one, and the maps of the shear angle.  Here they are those
# of the build's coarse 16 × 8 mesh (`CI`); the forming page of this site has those of
# `./warpweft run bias-extension` on the default 40 × 20 mesh.

pictures = ("force_displacement", "central_shear_angle", "shear_angle_maps")
show(*(Path(args.out) / "ratio2" / f"{name}.png" for name in pictures))

# The maps show the three zones of the test: the undeformed triangles at the clamps, the
# half-sheared zones along the free edges and the central diamond.  On the default 40 × 20
# mesh the central angle stays within 0.8° of the kinematic curve all the way to 43° (it is
# above it by up to 0.75° near d = 17 mm, below it by 0.5° at the end).  The layers stick
# until d ≈ 13 mm; from there a growing part of the specimen slides in each step (18 % of
# the area in the last one).  The force is the model's prediction for these data, not fitted
# to a fabric.

# ## Length/width = 3: 300 × 100 mm
#
# The central zone is longer (D = 200 mm) and the net locks later, at d = 82.8 mm; pulled by the
# same 15 % of its length (45 mm), the kinematic angle is smaller.

# +
cfg3 = cfg2.with_overrides(
    {
        "plate.length": 300.0,
        "plate.nx": 3 * cfg2["plate"]["ny"],
        "loading.dirichlet": [
            {"boundary": "clamped", "layers": [1, 2], "value": [0.0, 0.0]},
            {"boundary": "loaded", "layers": [1, 2], "value": [45.0, 0.0]},
        ],
    }
)
s3 = run(cfg3, Path(args.out) / "ratio3")
# -

# ## Summary

# +
for name, s, cfg in (("H/W = 2", s2, cfg2), ("H/W = 3", s3, cfg3)):
    d = forming.loaded_displacement(cfg)
    say(
        f"{name}: d = {d:g} mm, {len(s['steps'])} steps ({s['step_cuts']} cuts, "
        f"{s['newton_iterations']} Newton iterations): central "
        f"{s['central_shear_angle_deg']:.2f} deg, kinematic {s['kinematic_shear_angle_deg']:.2f} "
        f"deg, F = {s['force_displacement'][-1][1]:.0f} N, {s['locked_cells']} locked cells"
    )
say(f"results in {args.out}/ratio2 and ratio3 (summary.json, forming.xdmf, *.png)")
# -
