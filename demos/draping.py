# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
# ---

# %% [markdown]
# # Draping: the two-layer frictional fabric formed over a hemisphere
#
# Koko's model is "a first step" towards the forming of woven fabrics over complex moulds.
# `solver/draping.py` takes the step: the same two layers, now membranes in space, are formed
# by a rigid hemispherical punch through a die, held by a blank holder, and checked against a
# kinematic draper, the pin-jointed net of `solver/fishnet.py`.
#
# ## Kinematics: a membrane in space on the flat plate
#
# The blank keeps the plate's flat reference configuration Ω ⊂ R² and its mesh; each layer's
# displacement $u^\alpha$ is a **3-vector** field on it.  The deformation gradient is
# $3\times 2$,
#
# $$F^\alpha = \begin{bmatrix} I_2 \\ 0 \end{bmatrix} + \nabla u^\alpha, \qquad
#   E^\alpha = \tfrac12\left(F^{\alpha T}F^\alpha - I_2\right),$$
#
# and the rotated orthotropic law of the layers is unchanged.  We build the spaces by hand.

# %%
import math

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from solver import config, draping, fishnet, forming, meshing, simulation

comm = MPI.COMM_WORLD
cfg = config.load("hemisphere").with_overrides(
    {"plate.nx": 11, "plate.ny": 11, "forming.steps": 4, "draping.stroke": 8.0}
)
# the hinge stabilisation integrates over interior facets, also those between ranks
plate = meshing.from_config(cfg["plate"], comm=comm, shared_facet=True)
cell = plate.mesh.topology.cell_name()
vec3 = basix.ufl.element("Lagrange", cell, 1, shape=(3,))  # u^α ∈ R³ on a 2D mesh
V = fem.functionspace(plate.mesh, basix.ufl.mixed_element([vec3, vec3]))
u = fem.Function(V)
u1, u2 = ufl.split(u)
print("the gradient of a layer is", ufl.shape(ufl.grad(u1)), "(3 x 2)")

# %% [markdown]
# The strain is the one of `forming`, which reads the in-plane rows of $\nabla u$ when $u$ has
# three components: $E = \tfrac12(\nabla_p u + \nabla_p u^T + \nabla u^T\nabla u)$.  The
# complete stretch $\lambda^\alpha = |F^\alpha a_\alpha|$ in the contact pressure
# $p = \tfrac\eta2(\lambda^1 + \lambda^2)$ (eqs. 10–11) is the same function too.

# %%
E1 = forming.green_lagrange(u1)
print("E is", ufl.shape(E1))

# %% [markdown]
# ## The tools, by signed distances
#
# A hemispherical punch of radius $R_p$ on a cylindrical shaft, whose pole rises to the stroke
# $s$; a die above the blank, a plane with a circular opening $R_d$ whose edge is rounded with
# the entry radius $r_d$; a blank holder below, a rigid ring like the die, closed onto the flange
# with the squeeze that presses the flat blank with a force, and then held there.
# Each is a signed distance $g(x)$, positive outside; normal contact is the penalty
# $\tfrac k2\langle -g(\bar x)\rangle^2$ on the mean surface $\bar x = X + (u^1 + u^2)/2$, and
# blank–tool friction the regularised $\mu_t p_t\,\partial\rho_\varepsilon(w_T)$ on the
# tangential motion relative to the tool during a step.  Here is the punch's $g$ on a line:

# %%
x = ufl.SpatialCoordinate(plate.mesh)
probe = ufl.as_vector([x[0] - 90.0, x[1] - 90.0, 0.0 * x[0]])
g = draping.punch_distance(probe, radius=50.0, top=10.0)
Q = fem.functionspace(plate.mesh, ("DG", 0))
gq = fem.Function(Q)
gq.interpolate(fem.Expression(g, Q.element.interpolation_points()))
print(
    "punch gap over the blank at a stroke of 10 mm: min", comm.allreduce(gq.x.array.min(), MPI.MIN)
)

# %% [markdown]
# ## Stabilisation and wrinkling
#
# A membrane has no bending stiffness: at the flat start the free part of the blank has no
# out-of-plane stiffness at all, and in compression it is a mechanism.  We add the hinge energy
# $\tfrac D2\sum_F\int_F (⟦\nabla u\,n_F⟧\cdot\langle n\rangle)^2/h_F\,ds$, a discrete
# $\tfrac D2\int\kappa^2$: zero for any flat or rigidly moved state, blind to in-plane strain,
# with its share of the energy reported at every step (and kept under 1 %).  Wrinkling is
# reported where a fibre direction is in compression.
#
# ## Forming
#
# `simulation.run` builds the model (`draping.DrapingModel`) and raises the punch in load steps
# with the stepping, step cutting and outer pressure loop of `simulation.solve_steps`, which
# serves every stepped run (`draping.Steps` says what each step measures).

# %%
sim = simulation.run(cfg, comm=comm, plate=plate)
d = sim.summary["draping"]

# %% [markdown]
# ## The kinematic check
#
# The pin-jointed net over the punch at full stroke, from its pole, with the generators in the
# planes of the yarns: at the probe on the diagonal it gives the shear angle that the fabric
# would take with inextensible yarns, no shear stiffness and no tool friction, *if the fabric
# lay on the punch there*.  At this demo's short stroke (8 mm) the contact cap reaches only a
# few mm from the pole, so the probe 20 mm out is off the punch and the two numbers are not
# comparable (measured at the probe point: 2.44° against 4.58°; averaged over the same disc at
# the same samples, 1.48° against 4.54°); docs/draping.md compares the whole maps on the punch
# at a deeper stroke.  Both are point values: `shear_angle_at_probe_deg` is γ of the blank at
# the probe point (the largest cell value, at the cells' centres, can be smaller).

# %%
R, s = cfg["draping"]["punch_radius"], cfg["draping"]["stroke"]
net = fishnet.drape(fishnet.Mould.sphere(R, (0.0, 0.0, s - R)), start=(0.0, 0.0, s), d=0.5, n=60)
q = cfg["draping"]["probe"] / math.sqrt(2.0)
if comm.rank == 0:
    print(
        f"probe: mechanics {d['shear_angle_at_probe_deg']:.2f} deg, "
        f"pin-jointed net {net.shear_at(q, q):.2f} deg"
    )
    print(
        f"max shear {d['max_shear_angle_deg']:.2f} deg, punch force "
        f"{d['punch_force_N'][-1]:.4g} N, stabilisation "
        f"{100 * d['stabilisation_energy_fraction']:.3f} % of the energy"
    )
    print(
        "fishnet max |gamma| within 40 mm of the pole:",
        float(np.nanmax(np.abs(net.shear()[20:100, 20:100]))),
    )
