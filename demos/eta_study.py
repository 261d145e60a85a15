# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
# ---

# # Where sliding starts: a study of the initial contact pressure η
#
# The paper prints $\eta = 1870$ MPa, at which its plate sticks everywhere; its Figures 7 and
# 10 show sliding zones, which appear for $\eta$ a thousand times smaller.  This demo follows
# the plate of §5.3 (clamped at $x_1 = 0$, pulled by 5 mm at $x_1 = L$) from high to low
# $\eta$, for the fibre angles $\theta = 0°, 30°, 45°$, and finds the $\eta^*(\theta)$ below
# which the layers start to slide.
#
# Run it with `python3 demos/eta_study.py`, `mpirun -n 2 python3 demos/eta_study.py` or
# `./warpweft demo eta_study [--np 2]`.  With `CI` set it uses a 12 × 6 mesh and few values (so
# it ran for this page, when the site was built: the output and the picture below are that
# run's).
# `--levels N` repeats the study on N meshes that halve h (34 × 19, 68 × 38, 136 × 76, …) and
# draws every mesh's curves in one picture: how much of the answer is the mesh's.  `--thetas`
# and `--etas` (comma-separated) choose the values.  `--adaptive SUMMARY ...` draws the last
# levels of `warpweft run paper-slip --adapt` runs (their summary.json) beside the meshes, and
# `--rows JSON` draws the rows of an earlier run's eta_study.json again instead of solving.
#
# ## What is measured
#
# Coulomb's law (7)–(8) lets a point slide when the interlayer shear reaches $\mu p$, and
# $p = \frac{\eta}{2}(2 + \varepsilon'_{11}(u^1) + \varepsilon'_{22}(u^2))$ (eq. 13) scales with
# $\eta$.  With the regularisation $\rho_\varepsilon$ (eq. 21) a point *slides* where
# $|u^1 - u^2| \ge \varepsilon$.  For each $\eta$ we report
#
# the slip-area fraction and the friction dissipation (N·mm)
#
# $$ s = \frac{|\{x \in \Omega : |\bar{\mathbf u}(x)| \ge \varepsilon\}|}{|\Omega|}, \qquad
# D = \int_\Omega \mu\, p\, |\bar{\mathbf u}|\,dx ,$$
#
# both counted at the Gauss points of the friction integral, and two measures that converge
# under refinement (see the convergence page): the *clear* slip area $s_{10}$, the same count
# with $|\bar{\mathbf u}| \ge 10\,\varepsilon$, which leaves out the stick-zone points that
# the Q1 penalty's oscillation puts just under $\varepsilon$ beside a front, and the width of
# the sliding band at the free edges along the mid-line $x = L/2$ (`slip_band_width_mm`).
#
# While everything sticks, $|\bar{\mathbf u}| < \varepsilon$ and $D = O(\mu\eta\varepsilon
# |\Omega|)$ is a regularisation artefact; once the plate slides, $D$ jumps by orders of
# magnitude.

# +
import argparse
import json
import os
from pathlib import Path

import numpy as np
from mpi4py import MPI

from solver import config, figures, results, studies

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser()
parser.add_argument("--out", default="results/demos/eta_study", help="output folder")
parser.add_argument("--levels", type=int, default=1, help="meshes, each halving h (default 1)")
parser.add_argument("--thetas", help="fibre angles in degrees, comma-separated")
parser.add_argument("--etas", help="values of eta in MPa, comma-separated")
parser.add_argument("--adaptive", nargs="*", default=[], help="summary.json of --adapt runs")
parser.add_argument("--rows", help="an earlier run's eta_study.json, drawn instead of solving")
args, _ = parser.parse_known_args()

if CI:
    cfg = config.load("paper").with_overrides({"plate.nx": 12, "plate.ny": 6})
    THETAS, ETAS, BISECTIONS = (0.0, 30.0), (0.3, 1.87, 1870.0), 2
else:
    cfg = config.load("paper")
    THETAS = (0.0, 30.0, 45.0)
    ETAS = tuple(np.round(np.geomspace(0.1, 100.0, 13), 4)) + (1870.0,)
    BISECTIONS = 6
if args.thetas:
    THETAS = tuple(float(t) for t in args.thetas.split(","))
if args.etas:
    ETAS = tuple(float(e) for e in args.etas.split(","))


def say(*text) -> None:
    if comm.rank == 0:
        print(*text, flush=True)


show = figures.show_in_notebook  # pictures in the documentation's notebook


# -

# ## The sweep
#
# One mesh and one compiled model serve every solve: $\theta$ and $\eta$ are `fem.Constant`s
# of the forms (`studies.Sweep`).  Every solve starts from $\mathbf u = 0$ and $p^1 = \eta$.

# +
folder = results.OutputDir(args.out, comm)
earlier = json.loads(Path(args.rows).read_text()) if args.rows else None
if earlier is None:
    sweep = studies.Sweep(cfg, comm=comm, quiet=False)
    rows = studies.eta_study(sweep, THETAS, ETAS)
else:  # drawn again: the rows of all meshes, and the onsets found on the first
    rows = earlier["rows"]
    onsets = {float(t): v for t, v in earlier["sliding_onset_MPa"].items()}
adaptive = [studies.adaptive_row(json.loads(Path(f).read_text())) for f in args.adaptive]
# -
#
# With `--levels N` the same rows are computed on the finer meshes too, one `Sweep` per mesh
# (`studies.on_meshes`); the onset is then bracketed on each mesh by the values of η, without
# bisection.

# +
finer = studies.refined(cfg, args.levels)[1:]
if finer and earlier is None:
    rows += studies.on_meshes(
        finer, lambda s: studies.eta_study(s, THETAS, ETAS), comm=comm, quiet=False
    )
# -

# ## The onset of sliding
#
# Between the smallest $\eta$ that sticks and the next one, which slides, a bisection in
# $\log\eta$ narrows $\eta^*(\theta)$ down.

# +
if earlier is None:
    onsets = {}
    for theta in THETAS:
        bracket = studies.onset_bracket(rows, theta)
        if bracket is None:
            say(f"theta = {theta:g} deg: no change from stick to slip in the range of eta")
            continue
        onsets[theta] = studies.sliding_onset(
            sweep, theta, sticks=bracket[0], slides=bracket[1], steps=BISECTIONS
        )
        say(
            f"theta = {theta:g} deg: sliding starts below eta* = {onsets[theta]:.4g} MPa "
            f"(between {bracket[1]:g} and {bracket[0]:g})"
        )
    sweep.close()
# -

# ## The plot

# +
meshes = list(dict.fromkeys((r["nx"], r["ny"]) for r in rows))  # coarsest first
coarse = [r for r in rows if (r["nx"], r["ny"]) == meshes[0]]
figures.on_rank0(comm, figures.eta_study_plot, coarse, folder.tmp / "eta_study.png", onsets=onsets)
written = ["eta_study.png", "eta_study.json"]
record = {"rows": rows, "sliding_onset_MPa": onsets}
if adaptive:
    record["adaptive"] = adaptive
    record["adaptive_runs"] = [str(f) for f in args.adaptive]
if len(meshes) > 1 or adaptive:
    figures.on_rank0(
        comm,
        figures.eta_mesh_study_plot,
        rows,
        folder.tmp / "eta_study_meshes.png",
        adaptive=adaptive,
    )
    record["onset_brackets_MPa"] = studies.onset_brackets(rows)
    record["band_law_mm_MPa"] = figures.band_law(rows)
    written.insert(1, "eta_study_meshes.png")
folder.write_json("eta_study.json", record)
folder.commit()
say(
    f"{'mesh':>9} {'theta':>5} {'eta [MPa]':>10} {'slip (eps)':>10} {'slip (10 eps)':>13} "
    f"{'band [mm]':>9} {'dissipation [N mm]':>18}"
)
for r in rows:
    say(
        f"{r['nx']:>4} x {r['ny']:<3} {r['theta']:5g} {r['eta']:10.4g} "
        f"{100 * r['slip_area_fraction']:9.3f}% {100 * r['clear_slip_area_fraction']:12.3f}% "
        f"{r['slip_band_width_mm']:9.3f} {r['friction_dissipation']:18.4g}"
    )
say(f"results in {Path(args.out)}/ ({', '.join(written)})")
# -

# The picture (of the 12 × 6 mesh when `CI` is set, as for this page when the site was built):

show(*(Path(args.out) / name for name in written if name.endswith(".png")))

# ## Reading the plot
#
# On the paper's 34 × 19 mesh (run without `CI`; the numbers here are from
# `--levels 3 --etas 0.3,0.5,1,1.87,3,5,10,30,1870`, whose rows are in the gallery's
# `eta_meshes/eta_study.json`) the layers stick everywhere down to $\eta^* \approx 0.80$ MPa at
# $\theta = 0°$, where the weft fibres carry the pull, and down to $\eta^* \approx 7.5$ MPa at
# $30°$ and $6.7$ MPa at $45°$, where the fibres shear the layers against each other.  Below
# $\eta^*$ the slip area grows as $\eta$ decreases, though not monotonically on this mesh (at
# $45°$: 15.6 % at 3 MPa, 12.2 % at 1.87 MPa, 22.9 % at 1 MPa), to 62 % ($30°$) and 66 %
# ($45°$) at 0.3 MPa.  The dissipation stays on its regularisation floor while the first slip
# zones are a few Gauss points (0.162 N·mm against 0.135 at 5 MPa, $\theta = 45°$) and then
# rises by three orders of magnitude.  The printed $\eta = 1870$ MPa lies more than two orders
# of magnitude above every $\eta^*$ of this mesh, which is why the `paper` case sticks on it and
# why the `paper-slip` case reads $\eta$ as 1.87 MPa.
#
# These are the answers of the 34 × 19 mesh, not of the plate.  With `--levels 3` the picture
# `eta_study_meshes.png` shows the same study on 68 × 38 and 136 × 76: where a mesh resolves the
# sliding band at the free edges, the meshes agree and the band is about
# $24\,\mathrm{mm\,MPa}/\eta$ wide at $30°$ and $45°$; each mesh stops seeing the band once it
# is thinner than about two elements, so the last η that slides rises with every halving of h
# (5, 10 and 30 MPa on the grid above), and there is no mesh-independent $\eta^*$.  At $0°$
# the layers slide in the four corners of the plate on the finer meshes.  The convergence page,
# "Findings restated", has the tables.
