"""Sphinx configuration of the warpweft documentation (Sphinx 8, MyST, myst-nb, furo).

Build it with ``./warpweft docs [--out DIR]`` (or ``sphinx-build -W docs docs/_build/html`` in
the image: the API reference imports the package, and the package imports DOLFINx).

The pages are the Markdown files of this folder; the demos are ``demos/*.py``, jupytext
scripts as DOLFINx writes its demos, copied into ``docs/demos/`` (generated, not committed),
read by myst-nb through jupytext and executed at every build, so that each page shows the
demo's printed output and pictures as today's code gives them:

- with ``CI=1``, the demos' small meshes (12 × 6 for the plate), so that all of them take
  about a minute and a half;
- each in a working folder of its own, where its results go, in a scratch folder inside the
  build's output folder (see :func:`demo_scratch`), removed at the end: never in the
  checkout, which is read-only to a run;
- deterministic: the clock in the demos' output is left out of the pages (``docs/_ext``):
  the lines of Newton's progress inside a long solve (one every 2 s, so more or fewer of them
  on a busier machine) and the time elapsed and left of the load steps;
- ``demos/verification.py`` is not executed: it takes about two minutes, and its tables time
  the solvers, which differs from build to build (its page says so).

MathJax is Debian's (libjs-mathjax, in docker/packages.txt), copied into the built site's
``_static/mathjax`` at the end of each build, so that the maths renders offline, from any
folder the site is copied to; no page loads anything from the network.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))  # the solver package of this checkout, for autodoc
sys.path.insert(0, str(HERE / "_ext"))

import solver  # noqa: E402


def copy_demos(source: Path = ROOT / "demos", target: Path = HERE / "demos") -> list[str]:
    """Copy demos/*.py into docs/demos/ (only what changed, so that rebuilds stay incremental);
    remove copies whose demo is gone.  A demo links the repository's pictures as
    ``../docs/...`` (from demos/); in the copy, one folder down in docs/, that is ``../...``.
    Returns the demo names."""
    target.mkdir(exist_ok=True)
    names = []
    for demo in sorted(source.glob("*.py")):
        if demo.name.startswith("_"):
            continue
        names.append(demo.stem)
        text = demo.read_text().replace("](../docs/", "](../")
        copy = target / demo.name
        if not copy.exists() or copy.read_text() != text:
            copy.write_text(text)
    for stale in target.glob("*.py"):
        if stale.stem not in names:
            stale.unlink()
    return names


DEMOS = copy_demos()

project = "warpweft"
author = "the warpweft authors"
copyright = "the warpweft authors"
release = version = solver.__version__

extensions = [
    "myst_nb",  # MyST Markdown pages and jupytext notebooks (it loads myst_parser itself)
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",  # the docstrings' Args: / Returns: sections (Google style)
    "sphinx.ext.mathjax",
    "sphinx_copybutton",
    "warpweft_docs",  # docs/_ext: the command-line help, generated from solver.cli
]

# .rst first: autosummary writes its generated pages with the first suffix, in reStructuredText
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".py": "myst-nb"}
nb_custom_formats = {".py": "warpweft_docs.read_demo"}
# the demos, executed at every build (see the module docstring)
nb_execution_mode = "force"
nb_execution_in_temp = True  # each in a temporary working folder: its results go there
nb_execution_timeout = 600  # seconds per cell
nb_execution_show_tb = True  # a failing demo's traceback in the build's log
nb_execution_excludepatterns = ["demos/verification.py"]  # timings in its tables, ~2 minutes
nb_merge_streams = True  # a cell's printed lines in one block
os.environ["CI"] = "1"  # the demos' small meshes, in the kernels that run them
exclude_patterns = ["_build", "_ext", "conf.py", "**/__pycache__", "**/.ipynb_checkpoints"]
root_doc = "index"

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

napoleon_google_docstring = True
napoleon_numpy_docstring = False

autosummary_generate = True
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_preserve_defaults = True

# MathJax 2 of Debian's libjs-mathjax, shipped with the site (see copy_mathjax); where it is not
# installed, Sphinx's default (a CDN) is left, and the docs test says so
MATHJAX = Path("/usr/share/javascript/mathjax")
MATHJAX_PARTS = (
    "MathJax.js", "config/TeX-AMS_CHTML.js", "extensions", "jax/input/TeX",
    "jax/output/CommonHTML", "jax/element", "fonts/HTML-CSS/TeX/woff",
)  # fmt: skip
if (MATHJAX / "MathJax.js").is_file():
    mathjax_path = "mathjax/MathJax.js?config=TeX-AMS_CHTML"  # relative: _static/mathjax/
    mathjax2_config = {
        "tex2jax": {"inlineMath": [["\\(", "\\)"]], "displayMath": [["\\[", "\\]"]]},
        "CommonHTML": {"linebreaks": {"automatic": False}},
        "menuSettings": {"zoom": "None"},
        "showMathMenu": False,
    }
    myst_update_mathjax = False  # myst-parser's override is a MathJax 3 configuration


def copy_mathjax(app, exception) -> None:
    """Copy the parts of MathJax that TeX-AMS_CHTML loads into the site's _static/mathjax
    (symbolic links resolved: Debian links the fonts from fonts-mathjax)."""
    if exception is not None or app.builder.format != "html" or "mathjax_path" not in globals():
        return
    target = Path(app.outdir) / "_static" / "mathjax"
    for part in MATHJAX_PARTS:
        source = MATHJAX / part
        if source.is_dir():
            shutil.copytree(source, target / part, dirs_exist_ok=True)
        elif source.is_file():
            (target / part).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / part)


def demo_scratch(app) -> None:
    """A scratch folder inside the build's output folder (warpweft's temporary one, which a
    run may write: the checkout is read-only to it, and in the container /tmp would not reach
    the host), removed at the end: the working folders of the executed demos (myst-nb makes each
    with ``tempfile``), where their results go, and myst-nb's output folder (the executed
    notebooks, their pictures until Sphinx copies them into ``_images``), which would otherwise
    be ``OUT/../jupyter_execute``: beside warpweft's temporary folder, listed by no manifest."""
    scratch = Path(app.outdir) / ".demo-runs"
    scratch.mkdir(parents=True, exist_ok=True)
    SCRATCH[:] = [scratch, tempfile.tempdir]
    tempfile.tempdir = str(scratch)
    # the kernels' IPython and Jupyter folders there too: the same fresh profile each build, and
    # no warning where the home folder is not writable (the container's)
    for name, sub in (("IPYTHONDIR", "ipython"), ("JUPYTER_RUNTIME_DIR", "jupyter")):
        os.environ[name] = str(scratch / sub)
    output = scratch / "jupyter_execute"
    app.env.mystnb_config = app.env.mystnb_config.copy(output_folder=str(output))


SCRATCH: list = []


def remove_demo_scratch(app, exception) -> None:
    if SCRATCH:
        scratch, tempfile.tempdir = SCRATCH
        shutil.rmtree(scratch, ignore_errors=True)
        SCRATCH.clear()


def setup(app):
    app.connect("builder-inited", demo_scratch, priority=900)  # after myst-nb's own
    app.connect("build-finished", copy_mathjax)
    app.connect("build-finished", remove_demo_scratch, priority=900)


html_theme = "furo"
html_title = f"warpweft {release}"
html_static_path: list[str] = []
html_last_updated_fmt = None
