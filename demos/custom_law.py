# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
# ---

# %% [markdown]
# # Your own friction law: a pressure-dependent coefficient
#
# Koko's friction (eq. 21) is the regularised Coulomb energy $\mu\, p\, \rho_\varepsilon(\bar u)$
# with a constant $\mu$.  Measured fabrics often show a coefficient that grows with the normal
# pressure.  This demo writes the law
#
# $$ \mu(p) = \mu_0 + \mu_1\, p, \qquad
#    \Pi_f = \int_\Omega \mu(p)\, p\, \rho_\varepsilon(u^1 - u^2)\,\mathrm{d}x, $$
#
# as a subclass of the shipped law that replaces its energy, and solves the stick/slip plate
# with it.  Between two updates of the pressure loop $p$ is a fixed DG0 field, so $\Pi_f$ is
# still an energy of $(u^1, u^2)$: the residual and the Jacobian are its UFL derivatives.
# Primal–dual Newton's Jacobian is eq. 21's own, so a law like this one is solved by Newton on
# its own derivative (the default `solver.inner = "auto"` chooses so).
#
# Run it with `python3 demos/custom_law.py`, under `mpirun -n 2`, or `./warpweft demo
# custom_law`; with `CI` set it uses a 16 × 8 mesh.

# %%
import argparse
import os

import ufl
from dolfinx import fem
from mpi4py import MPI

import solver
from solver import friction

comm = MPI.COMM_WORLD
CI = bool(os.environ.get("CI"))
parser = argparse.ArgumentParser(description="a pressure-dependent friction coefficient")
parser.add_argument("--out", default="results/demos/custom_law", help="output folder")
args, _ = parser.parse_known_args()
mesh = {"nx": 16, "ny": 8} if CI else {"nx": 34, "ny": 19}


def say(*text) -> None:
    if comm.rank == 0:
        print(*text, flush=True)


# %% [markdown]
# ## The law: the user code
#
# The shipped law asks its `coefficient(model, p)` for $\mu$ wherever it needs the Coulomb
# bound $\mu p$: in the energy, the friction force, the dissipation and the post-processing.
# So a law of one's own replaces that one method.  The coefficients are `fem.Constant`s, so
# that a sweep over them recompiles nothing.


# %%
class PressureDependentFriction(friction.RegularisedFriction):
    """mu(p) p rho_eps(u1 - u2), with mu(p) = mu0 + mu1 p."""

    def __init__(self, quadrature, *, mu0: float, mu1: float) -> None:
        super().__init__(quadrature)
        self.values = (mu0, mu1)

    def coefficient(self, model, p):
        if not hasattr(self, "mu0"):  # the mesh exists from here on
            self.mu0, self.mu1 = (fem.Constant(model.mesh, v) for v in self.values)
        return self.mu0 + self.mu1 * p


# %% [markdown]
# ## Solve with it
#
# With $\mu_1 = 0$ the law is eq. 21 with $\mu = \mu_0$, and gives the shipped law's answer
# (checked below); with $\mu_1 > 0$ the bound $\mu(p)\,p$ is higher, and the table shows what
# that does to the slip area, the reaction and the dissipation on this mesh.

# %%
mu = 0.3
shipped = solver.run("paper-slip", theta=30, comm=comm, **mesh)
rows = []
for mu1 in (0.0, 0.05, 0.1):
    law = PressureDependentFriction(friction.GaussQuadrature(), mu0=mu, mu1=mu1)
    result = solver.run("paper-slip", theta=30, comm=comm, friction_law=law, **mesh)
    rows.append((mu1, result))
say(f"{'mu1 [1/MPa]':>11} {'slip area':>9} {'Rx [N]':>10} {'dissipation [N mm]':>18}")
for mu1, result in rows:
    s = result.summary
    say(
        f"{mu1:11g} {100 * s['slip_area_fraction']:8.2f}% {s['reaction_right']['x']:10.2f} "
        f"{s['friction_dissipation']:18.4f}"
    )
same = rows[0][1].summary["reaction_right"]["x"], shipped.summary["reaction_right"]["x"]
say(f"mu1 = 0 against the shipped law: Rx {same[0]:.6f} N and {same[1]:.6f} N")
assert abs(same[0] - same[1]) <= 1e-8 * abs(same[1])

# %% [markdown]
# ## Its forms
#
# The friction energy of the last run, as UFL holds it: the coefficient $\mu_0 + \mu_1 p$
# multiplies eq. 21's integrand, and Newton's residual and Jacobian are its derivatives.

# %%
model = rows[-1][1].simulation.model
(integral,) = model.friction.integrals()
say(f"friction energy: {integral.integral_type()} integral of")
say(f"  {ufl.algorithms.expand_derivatives(integral.integrand())}"[:400] + " ...")
