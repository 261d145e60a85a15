"""warpweft: woven textile composites with warp/weft frictional contact, in FEniCSx.

Koko's two-layer model: orthotropic plane-stress weft and warp layers on one plate, coupled by
Coulomb friction under the explicit contact pressure p(u) of eq. (13).

The modules, one concept each: :mod:`solver.materials` (κ, the rotated stiffness),
:mod:`solver.mesh` (the plate), :mod:`solver.model` (energy, pressure, friction),
:mod:`solver.solvers` (SNES Newton, the pressure loop), :mod:`solver.outputs` (summary, fields),
:mod:`solver.config` (the TOML cases), :mod:`solver.simulation` (a case end to end) and
:mod:`solver.cli` (the command line).
"""

__version__ = "0.1.0"
