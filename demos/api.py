# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
# ---

# %% [markdown]
# # The Python API: a fibre-angle sweep in a notebook
#
# The command line's `warpweft run paper-slip --theta 30` is, from Python,
# `solver.run("paper-slip", theta=30)`: it returns a `Result` with the summary (the dict that
# `summary.json` holds), the fields as DOLFINx Functions by name, `save` and `plot`.  This demo
# sweeps the fibre angle $\theta$ of the stick/slip case ($\eta = 1.87$ MPa), saves one result,
# loads it back and draws its slip.
#
# Run it with `python3 demos/api.py`, `mpirun -n 2 python3 demos/api.py` or
# `./warpweft demo api`.  With the environment variable `CI` set it uses a 12 × 6 mesh and two
# angles: so it ran for this page, when the site was built, and the output below is that run's.

# %%
import argparse
import os
from pathlib import Path

from mpi4py import MPI

import solver
from solver import figures

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser(description="The Python API: a fibre-angle sweep")
parser.add_argument("--out", default="results/demos/api", help="output folder")
args, _ = parser.parse_known_args()
out = Path(args.out)
mesh = {"nx": 12, "ny": 6} if CI else {"nx": 34, "ny": 19}
THETAS = (0.0, 45.0) if CI else (0.0, 15.0, 30.0, 45.0, 60.0)


def say(*text) -> None:
    if comm.rank == 0:
        print(*text, flush=True)


show = figures.show_in_notebook  # pictures in the documentation's notebook


# %% [markdown]
# ## A sweep
#
# Overrides are named like the command line's flags (`theta`, `eta`, `mu`, `eps`, `nx`, `ny`,
# `cell`, `friction`, `pressure`, `inner`, `steps`) or given as the TOML file's dotted keys,
# `solver.run("paper-slip", **{"contact.mu": 0.5})`.  A wrong name raises `solver.InputError`
# naming the nearest valid one, as the command line does.

# %%
results = {theta: solver.run("paper-slip", theta=theta, **mesh) for theta in THETAS}
say(f"{'theta':>5} {'slip area':>9} {'max slip [mm]':>13} {'Rx [N]':>10}")
for theta, result in results.items():
    s = result.summary
    say(
        f"{theta:5g} {100 * s['slip_area_fraction']:8.2f}% {s['max_slip']:13.3e} "
        f"{s['reactions']['loaded']['x']:10.1f}"
    )

# %% [markdown]
# ## The fields are DOLFINx Functions
#
# `result.fields` maps `u1`, `u2`, `slip`, `sliding`, `p`, `shear_angle` and `sigma_T` to
# Functions, ready for UFL: here the sliding area, $\int_\Omega \chi_{\rm slide}\,dx$, from the
# nodal indicator.

# %%
import ufl  # noqa: E402
from dolfinx import fem  # noqa: E402

last = results[THETAS[-1]]
sliding = last.fields["sliding"]
area = fem.assemble_scalar(fem.form(sliding * ufl.dx(domain=last.mesh)))
area = comm.allreduce(area, op=MPI.SUM)
say(f"theta = {THETAS[-1]:g}: the nodal sliding indicator covers {area:.1f} mm^2")

# %% [markdown]
# ## Save, load back, plot
#
# `save` writes the folder as `warpweft run --out` does (atomically: `summary.json`,
# `fields.xdmf`, the VTX files and the checkpoint `checkpoint.bp`), and `solver.load` reads
# it back, fields included, on any number of ranks.  `plot` returns a pyvista Plotter, or with
# `screenshot=` renders a PNG without touching the caller's `DISPLAY` or `pyvista.OFF_SCREEN`.

# %%
folder = last.save(out / f"theta{THETAS[-1]:g}")
again = solver.load(folder)
assert again.summary["max_slip"] == last.summary["max_slip"]
if comm.rank == 0:  # plot shows this rank's cells: the whole plate in a serial run
    again.plot("slip", screenshot=out / "slip.png", cmap="viridis")
say(f"results in {out}/ (theta{THETAS[-1]:g}/, slip.png)")
show(out / "slip.png")
