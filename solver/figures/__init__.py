"""The pictures: the paper's figures (pyvista, and matplotlib for labelled contours and plots),
the studies' plots, forming's and draping's pictures, a static run's summary picture.

One module per subject; this package's namespace is the public API (``__all__``):

* :mod:`~solver.figures.xserver`: the private Xvfb that Debian's VTK needs off screen.
* :mod:`~solver.figures.style`: colours, round ticks and their labels, matplotlib set-up.
* :mod:`~solver.figures.gathered`: the solution gathered on rank 0, in canonical order.
* :mod:`~solver.figures.scene`: pyvista plotters, colour bars, plan views.
* :mod:`~solver.figures.plate`: the plate's pictures, the run summary.
* :mod:`~solver.figures.studies`: the η and ε studies.
* :mod:`~solver.figures.forming`, :mod:`~solver.figures.draping`: the stepped runs' pictures.
* :mod:`~solver.figures.fields`: one field on a plotter (``Result.plot``).

Every field picture returns the colour-bar range it used, ``{file name: (low, high)}``: the
field's minimum and maximum, as in summary.json.  The colour bars and contour lines are labelled
at round values (:func:`round_ticks`), not at fractions of that range.
"""

from __future__ import annotations

from .draping import (
    FORMED_FIGURES,
    MOULD_FIGURE,
    PUNCH_FORCE_FIGURE,
    TOOL_PRESSURE_FIGURE,
    contact_edges,
    draping_figures,
    formed_picture,
    hemisphere_tools,
    mould_picture,
    plot_punch_force,
    render_formed,
)
from .fields import FIELD_LABELS, add_field, field_label
from .forming import (
    CENTRAL_FIGURE,
    FORCE_FIGURE,
    MAPS_FIGURE,
    forming_figures,
    plot_central_angle,
    plot_force_displacement,
    plot_shear_maps,
)
from .gathered import Gathered, gather
from .plate import (
    RUN_SUMMARY_FIGURE,
    adapted_mesh_picture,
    case_pictures,
    deformed_picture,
    magnification,
    mesh_picture,
    pressure_contour_picture,
    pressure_surface_picture,
    render,
    render_run_summary,
    run_summary,
    shear_angle_picture,
    slip_picture,
)
from .scene import load_pyvista as _pv  # noqa: F401 - tests/test_api.py calls figures._pv()
from .studies import (
    band_law,
    eps_mesh_study_plot,
    eps_study_plot,
    eta_mesh_study_plot,
    eta_study_plot,
)
from .style import (
    LAYER_COLOURS,
    VTK_QUAD,
    VTK_TRIANGLE,
    Ranges,
    bar_ticks,
    finish,
    log_ticks,
    on_rank0,
    pyplot,
    recording,
    round_ticks,
    sci,
    symmetric_range,
)
from .xserver import display, offscreen, show_in_notebook

ADAPTED_MESH_FIGURE = "adapted_mesh.png"  # an adaptive run's last mesh (solver/adaptivity.py)
# The pictures that `warpweft run` may write: a later run into the same folder replaces them all,
# so that no picture of an earlier run is left beside the new results.
RUN_FIGURES = (
    FORCE_FIGURE,
    CENTRAL_FIGURE,
    MAPS_FIGURE,
    PUNCH_FORCE_FIGURE,
    *(name for name, _ in FORMED_FIGURES.values()),
    TOOL_PRESSURE_FIGURE,
    MOULD_FIGURE,
    ADAPTED_MESH_FIGURE,
    RUN_SUMMARY_FIGURE,
)

__all__ = [
    "ADAPTED_MESH_FIGURE",
    "CENTRAL_FIGURE",
    "FIELD_LABELS",
    "FORCE_FIGURE",
    "FORMED_FIGURES",
    "LAYER_COLOURS",
    "MAPS_FIGURE",
    "MOULD_FIGURE",
    "PUNCH_FORCE_FIGURE",
    "RUN_FIGURES",
    "RUN_SUMMARY_FIGURE",
    "TOOL_PRESSURE_FIGURE",
    "VTK_QUAD",
    "VTK_TRIANGLE",
    "Gathered",
    "Ranges",
    "adapted_mesh_picture",
    "add_field",
    "band_law",
    "bar_ticks",
    "case_pictures",
    "contact_edges",
    "deformed_picture",
    "display",
    "draping_figures",
    "eps_mesh_study_plot",
    "eps_study_plot",
    "eta_mesh_study_plot",
    "eta_study_plot",
    "field_label",
    "finish",
    "formed_picture",
    "forming_figures",
    "gather",
    "hemisphere_tools",
    "log_ticks",
    "magnification",
    "mesh_picture",
    "mould_picture",
    "offscreen",
    "show_in_notebook",
    "on_rank0",
    "plot_central_angle",
    "plot_force_displacement",
    "plot_punch_force",
    "plot_shear_maps",
    "pressure_contour_picture",
    "pressure_surface_picture",
    "pyplot",
    "recording",
    "render",
    "render_formed",
    "render_run_summary",
    "round_ticks",
    "run_summary",
    "sci",
    "shear_angle_picture",
    "slip_picture",
    "symmetric_range",
]
