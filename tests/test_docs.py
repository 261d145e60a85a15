"""The documentation: the site builds with warnings as errors, in four kinds of pages, each
short, with its maths rendered offline; and what it (and the help strings, and the package
docstring) say about the code matches the code."""

from __future__ import annotations

import html
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT, cli

from solver import config

pytestmark = pytest.mark.serial_only
# the package's modules: its files and its subpackages
MODULES = sorted(
    [p.stem for p in (ROOT / "solver").glob("*.py") if not p.stem.startswith("_")]
    + [p.parent.name for p in (ROOT / "solver").glob("*/__init__.py")]
)
PAGES = sorted(p.stem for p in (ROOT / "docs").glob("*.md"))
KINDS = ("Tutorials", "How-to guides", "Reference", "Explanation")
MAX_WORDS = 2500


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """``warpweft docs --out DIR``, outside the checkout."""
    out = tmp_path_factory.mktemp("site") / "html"
    done = cli("docs", "--out", str(out), timeout=900)  # the demos run: about 2.5 minutes
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert f"documentation in {out}" in done.stdout
    return out


def test_site_has_every_page_demo_and_module(site: Path) -> None:
    for page in (ROOT / "docs").glob("*.md"):
        assert (site / f"{page.stem}.html").is_file(), page.name
    for demo in (ROOT / "demos").glob("*.py"):
        html = (site / "demos" / f"{demo.stem}.html").read_text()
        assert "highlight-ipython3" in html, demo.name  # its code cells, highlighted
    for module in MODULES:
        html = (site / "_generated" / f"solver.{module}.html").read_text()
        assert f"solver.{module}" in html
    # the gallery's pictures resolve from docs/ (each is copied into the site)
    gallery = (ROOT / "docs" / "gallery.md").read_text()
    pictures = re.findall(r"!\[[^]]*\]\(([^)]+\.png)\)", gallery)
    assert len(pictures) >= 30
    for picture in pictures:
        assert (ROOT / "docs" / picture).is_file(), picture
        assert (site / "_images" / Path(picture).name).is_file(), picture


NOT_EXECUTED = {"verification"}  # conf.py's nb_execution_excludepatterns


def test_demos_show_their_results(site: Path) -> None:
    """The demos ran when the site was built: each page shows its printed output (without the
    timed progress lines), paper_plate its pictures; the one that did not run says why; the
    build's scratch is gone, and the site folder holds only what its manifest lists."""
    from solver import ownership

    conf = (ROOT / "docs" / "conf.py").read_text()
    excluded = re.search(r"^nb_execution_excludepatterns = \[(.*?)\]", conf, re.M).group(1)
    assert set(re.findall(r'"demos/(\w+)\.py"', excluded)) == NOT_EXECUTED
    for demo in (ROOT / "demos").glob("[!_]*.py"):
        text = (site / "demos" / f"{demo.stem}.html").read_text()
        if demo.stem in NOT_EXECUTED:
            assert "cell_output" not in text, demo.name
            prose = " ".join(html.unescape(re.sub(r"<[^>]+>", " ", text)).split())
            assert "not run when the documentation is built" in prose, demo.name
            continue
        assert "cell_output" in text, demo.name
        assert "Traceback" not in text, demo.name
        text = html.unescape(text)  # and no clock: a build gives the same pages each time
        assert not re.search(r"newton +\d+: \|F\| = .*, \d+ s$", text, re.M), demo.name
        assert " elapsed, about " not in text and not re.search(r" s left\b", text), demo.name
    paper = (site / "demos" / "paper_plate.html").read_text()
    assert "pictures and fields in results/demos/paper_plate/" in paper
    images = re.findall(r'<img [^>]*src="\.\./_images/([^"]+\.png)"', paper)
    assert len(images) >= 3  # the deformed layers, the pressure as a surface and as contours
    for image in images:
        assert (site / "_images" / image).stat().st_size > 10_000, image
    assert not (site / ".demo-runs").exists() and not (site.parent / "jupyter_execute").exists()
    assert not ownership.foreign_entries(site, ownership.read_manifest(site))


def test_the_clock_is_cut_from_the_demos_output() -> None:
    """docs/_ext's filter knows the formats of the progress lines that tell the time."""
    import sys

    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import warpweft_docs

    from solver import sequencing, simulation

    step = "step   3: load 0.1000 (d =   3.000 mm), newton   3 its (2 outer), F = 264.49 N"
    assert warpweft_docs.without_clock(step + simulation.time_left(12.0, 0.1, 1.0)) == step
    assert warpweft_docs.without_clock(step + simulation.time_left(700.0, 0.1, 1.0)) == step
    record = {"nx": 34, "ny": 19, "dofs": 2800, "newton_iterations": [3, 2], "wall_time_s": 1.25}
    level = sequencing.level_line(record, 1, 3, left=12.0)
    assert warpweft_docs.without_clock(level) == level.split(" (")[0]
    heartbeat = "  newton  43: |F| = 1.596e-01 (atol 2.1e-02), |du| = 2.02e-01, krylov 1, 2 s"
    assert warpweft_docs.without_clock(f"{step}\n{heartbeat}\n{step}") == f"{step}\n{step}"


def test_cli_reference_is_the_parsers_help(site: Path) -> None:
    html = (site / "cli.html").read_text()
    for command in ("run", "figures", "demo", "bench", "docs", "test"):
        assert f"usage: warpweft {command}" in html, command


def test_gallery_is_in_the_docs_only() -> None:
    """One copy of the gallery: docs/gallery.md, not the README."""
    readme = (ROOT / "README.md").read_text()
    assert "## Gallery" not in readme
    assert readme.count("docs/gallery/") <= 2  # the front picture, and a link


def test_configuration_page_lists_every_key() -> None:
    page = (ROOT / "docs" / "configuration.md").read_text()

    def keys(schema: dict, prefix: str = ""):
        for key, spec in schema.items():
            if isinstance(spec, dict):
                yield from keys(spec, f"{prefix}{key}.")
            else:
                yield f"{prefix}{key}"

    missing = [key for key in keys(config.SCHEMA) if f"`{key}`" not in page]
    assert not missing, f"docs/configuration.md lacks {missing}"


def test_package_docstring_names_every_module() -> None:
    import solver

    named = set(re.findall(r":mod:`solver\.(\w+)`", solver.__doc__))
    assert named == set(MODULES)


def test_help_lists_the_cases_and_the_demos() -> None:
    from solver import cli as solver_cli

    run = cli("run", "--help")
    assert run.returncode == 0
    text = " ".join(run.stdout.split())
    for case in config.known_cases():
        assert case in text, case
    top = " ".join(cli("--help").stdout.split())
    for demo in solver_cli.demos():
        assert demo in top, demo


def test_docs_bad_output_folder_is_one_line() -> None:
    done = cli("docs", "--out", "/proc/warpweft-cannot-write")
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "cannot be written" in done.stderr or "system folder" in done.stderr


def toctrees() -> dict[str, list[str]]:
    """The index's toctrees: {caption: [entries]}."""
    index = (ROOT / "docs" / "index.md").read_text()
    trees = {}
    for body in re.findall(r"```\{toctree\}\n(.*?)```", index, re.S):
        caption = re.search(r"^:caption: (.+)$", body, re.M).group(1)
        trees[caption] = [
            line.strip() for line in body.splitlines() if line.strip() and not line.startswith(":")
        ]
    return trees


def test_every_page_is_of_one_kind() -> None:
    """Tutorials, how-to guides, reference, explanation: each page in exactly one of them."""
    trees = toctrees()
    assert set(KINDS) <= set(trees), trees.keys()
    listed = [page for kind in KINDS for page in trees[kind]]
    assert sorted(listed) == sorted(set(listed)), "a page in two kinds"
    assert sorted(listed) == [p for p in PAGES if p != "index"]


def prose_words(page: Path) -> int:
    """The words a reader reads on a built page: its article's text, code blocks left out."""
    text = page.read_text()
    article = re.search(r"<article\b.*?</article>", text, re.S)
    text = article.group(0) if article else text
    text = re.sub(r"<(script|style|pre)\b.*?</\1>", " ", text, flags=re.S)
    text = html.unescape(re.sub(r"<[^>]+>", " ", text))
    return sum(1 for word in text.split() if re.search(r"\w", word))


def test_every_page_is_short(site: Path) -> None:
    pages = [site / f"{p}.html" for p in PAGES]
    pages += [site / "demos" / f"{d.stem}.html" for d in (ROOT / "demos").glob("[!_]*.py")]
    counts = {page.relative_to(site).as_posix(): prose_words(page) for page in pages}
    assert min(counts.values()) > 0
    long = {name: n for name, n in counts.items() if n >= MAX_WORDS}
    assert not long, f"pages of {MAX_WORDS} words or more: {long}"


def test_pages_are_documentation_not_lab_notes() -> None:
    """The records live in benchmarks/records/, linked and not included; no scratch paths."""
    for name in PAGES:
        text = (ROOT / "docs" / f"{name}.md").read_text()
        assert "{include}" not in text, name
        assert ".scratch" not in text, name
        for phrase in ("earlier run", "run before it", "in this session", "the run before"):
            assert phrase not in text.lower(), (name, phrase)
    for record in ("convergence", "draping", "performance"):
        assert (ROOT / "benchmarks" / "records" / f"{record}.md").is_file(), record
        page = (ROOT / "docs" / f"{record}.md").read_text()
        assert f"](path:../benchmarks/records/{record}.md)" in page, record


def test_the_readme_is_a_front_door() -> None:
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"^\./warpweft .+$", readme, re.M)
    assert commands[:2] == [
        "./warpweft run paper      # Koko's plate (§5.3), solved; results in results/paper/",
        "./warpweft test           # the test suite, serially and on 2 MPI ranks",
    ]
    assert len(re.findall(r"!\[", readme)) == 1  # one picture
    finds = readme.split("## What it finds", 1)[1].split("\n## ", 1)[0]
    assert len([line for line in finds.strip().splitlines() if line.startswith("- ")]) == 3
    assert len(readme.split()) < 800


def test_maths_is_shipped_with_the_site(site: Path) -> None:
    """MathJax is the site's own copy (Debian's libjs-mathjax): no page loads anything from
    the network, every page's MathJax resolves inside the site, page titles hold no raw TeX."""
    mathjax = site / "_static" / "mathjax"
    for part in (
        "MathJax.js",
        "config/TeX-AMS_CHTML.js",
        "jax/input/TeX/config.js",
        "jax/output/CommonHTML/jax.js",
        "fonts/HTML-CSS/TeX/woff/MathJax_Main-Regular.woff",
    ):
        assert (mathjax / part).is_file(), part
    with_maths = 0
    for page in site.rglob("*.html"):
        text = page.read_text()
        remote = r'(src="(https?:)?//|<link[^>]*href="(https?:)?//)'
        assert not re.search(remote, text), page  # no script, style or font from the network
        assert "cdn.jsdelivr" not in text and "mathjax@" not in text, page
        for src in re.findall(r'<script[^>]*src="([^"]*mathjax[^"?]*)', text):
            with_maths += 1
            assert (page.parent / src).resolve().is_file(), (page, src)
        title = re.search(r"<title>(.*?)</title>", text, re.S).group(1)
        assert "\\(" not in title and "$" not in title, (page, title)
    assert with_maths >= 5  # the pages with equations (Sphinx loads MathJax where there are)
    assert "_static/mathjax/MathJax.js" in (site / "kappa.html").read_text()


@pytest.mark.skipif(not shutil.which("chromium"), reason="no headless Chromium here")
def test_maths_renders_offline_in_a_browser(site: Path, tmp_path: Path) -> None:
    """A page with equations, copied to another folder and opened from disk: MathJax typesets
    every formula (no raw \\( left in the rendered page)."""
    copy = tmp_path / "site"
    shutil.copytree(site, copy)
    cmd = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=8000"]
    done = subprocess.run(
        [*cmd, "--dump-dom", (copy / "kappa.html").as_uri()],
        capture_output=True, text=True, timeout=120,
    )
    dom = done.stdout
    assert "MJXc-display" in dom or "mjx-chtml" in dom
    body = re.sub(r"<script\b.*?</script>", "", dom.split("<body", 1)[1], flags=re.S)
    assert "\\(" not in body and "\\[" not in body


def test_summary_reference_lists_every_schema_key(site: Path) -> None:
    from solver import provenance

    page = (site / "summary.html").read_text()
    for key in provenance.schema()["properties"]:
        assert f">{key}<" in page, key


def test_the_paraview_snippet_names_the_readers_that_work() -> None:
    page = (ROOT / "docs" / "paraview.md").read_text()
    code = re.search(r"```python\n(.*?)```", page, re.S).group(1)
    compile(code, "paraview.md", "exec")  # valid Python (ParaView is not in the image)
    assert "Xdmf3ReaderS(" in code and "Xdmf3ReaderT(" in code and "XDMFReader(" not in code
    for output in ("fields.xdmf", "forming.xdmf", "fields_vector.bp"):
        assert output in code, output
    assert "ADIOS2" in page and "segmentation fault" in page
