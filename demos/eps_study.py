# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
# ---

# # The regularisation: a study of ε
#
# Coulomb friction makes the problem a variational inequality (18): the friction functional
# $j(\mathbf u) = \mu \int_\Omega p\,|u^1 - u^2|\,dx$ is not differentiable where the layers
# stick.  The paper replaces $|x|$ by
#
# $$\rho_\varepsilon(x) = \begin{cases} |x| - \varepsilon/2 & |x| > \varepsilon,\\
# |x|^2/(2\varepsilon) & |x| \le \varepsilon, \end{cases} \qquad (21)$$
#
# whose gradient $x/\max(|x|, \varepsilon)$ is a stiff linear spring of stiffness
# $\mu p/\varepsilon$ below $\varepsilon$: a sticking point creeps by up to $\varepsilon$
# instead of not moving at all.  This demo shows how the answer depends on $\varepsilon$, from
# $10^{-3}$ down to $10^{-7}$ mm, on the stick/slip plate (`paper-slip`, $\eta = 1.87$ MPa)
# for $\theta = 0°, 30°, 45°$:
#
# * the slip zone $\{|\bar{\mathbf u}| \ge \varepsilon\}$, through its area fraction,
# * the dissipation $D = \int_\Omega \mu\,p\,|\bar{\mathbf u}|\,dx$,
# * the reaction $R_x$ of the pulled edge $\Gamma_1$.
#
# Run it with `python3 demos/eps_study.py`, `mpirun -n 2 python3 demos/eps_study.py` or
# `./warpweft demo eps_study [--np 2]`.  With `CI` set it uses a 12 × 6 mesh and few values (so
# it ran for this page, when the site was built: the output and the picture below are that
# run's).
# `--levels N` repeats the study on N meshes that halve h and draws every mesh's curves in one
# picture; `--thetas` and `--epss` (comma-separated) choose the values, and `--rows JSON` draws
# the rows of an earlier run's eps_study.json again instead of solving.  Beside the slip zone
# $|\bar{\mathbf u}| \ge \varepsilon$ (at the Gauss points of the friction integral) the
# rows hold the *clear* slip zone $|\bar{\mathbf u}| \ge 10\,\varepsilon$ and the width of
# the sliding band along $x = L/2$, the two slip measures that converge under refinement.

# +
import argparse
import json
import os
from pathlib import Path

from mpi4py import MPI

from solver import config, figures, results, studies

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser()
parser.add_argument("--out", default="results/demos/eps_study", help="output folder")
parser.add_argument("--levels", type=int, default=1, help="meshes, each halving h (default 1)")
parser.add_argument("--thetas", help="fibre angles in degrees, comma-separated")
parser.add_argument("--epss", help="values of eps in mm, comma-separated")
parser.add_argument("--rows", help="an earlier run's eps_study.json, drawn instead of solving")
args, _ = parser.parse_known_args()

if CI:
    cfg = config.load("paper-slip").with_overrides({"plate.nx": 12, "plate.ny": 6})
    THETAS, EPSS = (30.0,), (1e-3, 1e-5, 1e-7)
else:
    cfg = config.load("paper-slip")
    THETAS, EPSS = (0.0, 30.0, 45.0), (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
if args.thetas:
    THETAS = tuple(float(t) for t in args.thetas.split(","))
if args.epss:
    EPSS = tuple(float(e) for e in args.epss.split(","))


def say(*text) -> None:
    if comm.rank == 0:
        print(*text, flush=True)


show = figures.show_in_notebook  # pictures in the documentation's notebook


# -

# ## The sweep
#
# $\varepsilon$ is a `fem.Constant` of the forms: one compiled model serves all values.  The
# smaller $\varepsilon$, the sharper the kink of $\rho_\varepsilon$ and the more Newton steps
# are needed (about 150 at $10^{-7}$ on the paper's mesh, against 15 at $10^{-3}$).  When the
# line search on $|F|$ stalls, `studies.Sweep` repeats the solve with the energy $\Pi$ as
# the merit function, which for the convex reduced problem keeps decreasing.

# +
folder = results.OutputDir(args.out, comm)
if args.rows:  # drawn again
    rows = json.loads(Path(args.rows).read_text())["rows"]
    THETAS = tuple(dict.fromkeys(r["theta"] for r in rows))
else:
    rows = studies.on_meshes(
        studies.refined(cfg, args.levels),
        lambda sweep: studies.eps_study(sweep, THETAS, EPSS),
        comm=comm,
        quiet=False,
    )
# -

# ## The results

# +
meshes = list(dict.fromkeys((r["nx"], r["ny"]) for r in rows))  # coarsest first
coarse = [r for r in rows if (r["nx"], r["ny"]) == meshes[0]]
figures.on_rank0(comm, figures.eps_study_plot, coarse, folder.tmp / "eps_study.png")
written = ["eps_study.png", "eps_study.json"]
if len(meshes) > 1:
    figures.on_rank0(comm, figures.eps_mesh_study_plot, rows, folder.tmp / "eps_study_meshes.png")
    written.insert(1, "eps_study_meshes.png")
folder.write_json("eps_study.json", {"rows": rows})
folder.commit()
say(
    f"{'mesh':>9} {'theta':>5} {'eps [mm]':>9} {'slip (eps)':>10} {'slip (10 eps)':>13} "
    f"{'band [mm]':>9} {'dissipation [N mm]':>18} {'Rx [N]':>12}"
)
for r in rows:
    say(
        f"{r['nx']:>4} x {r['ny']:<3} {r['theta']:5g} {r['eps']:9.0e} "
        f"{100 * r['slip_area_fraction']:9.3f}% {100 * r['clear_slip_area_fraction']:12.3f}% "
        f"{r['slip_band_width_mm']:9.3f} {r['friction_dissipation']:18.6g} {r['reaction_x']:12.6f}"
    )
for mesh in meshes:
    for theta in THETAS:
        rs = sorted(
            (r for r in rows if r["theta"] == theta and (r["nx"], r["ny"]) == mesh),
            key=lambda r: -r["eps"],
        )
        for a, b in zip(rs, rs[1:], strict=False):
            say(
                f"{mesh[0]} x {mesh[1]}, theta = {theta:g}: eps {a['eps']:.0e} -> {b['eps']:.0e}: "
                f"Rx changes by {b['reaction_x'] - a['reaction_x']:+.3e} N, "
                f"D by {b['friction_dissipation'] - a['friction_dissipation']:+.3e} N mm"
            )
say(f"results in {Path(args.out)}/ ({', '.join(written)})")
# -

# The picture (of the 12 × 6 mesh when `CI` is set, as for this page when the site was built):

show(*(Path(args.out) / name for name in written if name.endswith(".png")))

# ## Reading the plot
#
# The regularised functional differs from $j$ by at most $\mu\,p\,\varepsilon/2$ per unit area,
# so the figures of merit should change by $O(\varepsilon)$.  On the paper's 34 × 19 mesh (run
# without `CI`; the numbers are from the rows of `warpweft figures`, in the gallery's
# figures.json) they do: at $\theta = 30°$ the dissipation changes by 2.3, 0.23, 0.022 and
# 0.0021 N·mm from one decade of $\varepsilon$ to the next (152.0 N·mm in the limit), and the
# reaction $R_x = 20830.77$ N by less than $10^{-6}$ of itself below $\varepsilon = 10^{-3}$.
# The slip zone grows as $\varepsilon$ shrinks, from 11.0 % ($30°$) and 10.8 % ($45°$) of the
# plate at $10^{-3}$ to 12.15 % at $10^{-7}$, because points with $0 < |\bar{\mathbf u}| < \varepsilon$ no
# longer count as sticking.  Where the plate sticks everywhere ($\theta = 0°$ at this $\eta$),
# the "dissipation" is the creep of the spring, proportional to $\varepsilon$
# (0.91 N·mm at $10^{-3}$, $9.3 \cdot 10^{-5}$ at $10^{-7}$), and vanishes with it.  The
# printed $\varepsilon = 10^{-5}$ mm gives the dissipation and the reaction to about four
# digits.
#
# The limit in $\varepsilon$ above is for the 34 × 19 mesh. The mesh error is much larger than
# the $\varepsilon$ error. With `--levels 3 --thetas 30,45 --epss 1e-3,3e-4,1e-4,3e-5,1e-5`
# (the gallery's `eps_meshes/`) each of 34 × 19, 68 × 38 and 136 × 76 converges in
# $\varepsilon$ the same way (the dissipation moves by 0.2, 0.7 and 0.4 N·mm from $10^{-4}$ to
# $10^{-5}$ at $30°$), but the 152.0 N·mm of 34 × 19 falls to 109.9 N·mm on 136 × 76 (108.8 on
# 272 × 152), and the slip zone shrinks to about 10 % of the plate (see the convergence page,
# "Findings restated").
