"""Sphinx helpers of the warpweft documentation.

- ``{warpweft-schema}``: the keys of summary.json, a table generated from
  ``solver/summary.schema.json`` (key, type, required when, what).
- ``{warpweft-help} COMMAND``: the ``--help`` text of ``warpweft COMMAND`` (or of ``warpweft``
  with no argument), generated from :func:`solver.cli.parser`, so that the reference cannot
  drift from the code.
- :func:`read_demo` reads a demo (a jupytext script) as a Python notebook for myst-nb.
- :func:`plain_title`: a page title with inline maths (``\\(x_1\\)``) as plain text with
  Unicode sub- and superscripts, for the browser's ``<title>``, where MathJax cannot render.
- Docstrings are plain text with mathematical notation (``|ū| ≥ ε``): a bar is escaped before
  reStructuredText reads it, so that it is not taken for a substitution reference.
- :func:`drop_timed_lines`: the demos' printed output without the clock (the progress lines
  that tell the seconds a solve took, the time elapsed and left in others), so that a build
  gives the same pages each time.
"""

from __future__ import annotations

import argparse
import os
import re

from docutils import nodes
from docutils.parsers.rst import Directive


def help_text(command: str = "") -> str:
    """The --help of ``warpweft COMMAND``, formatted for an 88-column terminal."""
    from solver import cli

    os.environ["COLUMNS"] = "88"  # argparse wraps to the terminal width
    top = cli.parser()
    if not command:
        return top.format_help()
    for action in top._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            return action.choices[command].format_help()
    raise ValueError(f"warpweft has no command {command!r}")


def read_demo(text: str, **kwargs):
    """A jupytext script as a notebook, marked as Python (for the highlighting of its cells)."""
    import jupytext

    notebook = jupytext.reads(text, fmt="py")
    notebook.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    notebook.metadata["language_info"] = {"name": "python", "pygments_lexer": "ipython3"}
    return notebook


class WarpweftHelp(Directive):
    optional_arguments = 1

    def run(self) -> list[nodes.Node]:
        command = self.arguments[0] if self.arguments else ""
        try:
            text = help_text(command)
        except ValueError as err:
            raise self.error(str(err)) from None
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return [block]


def _type(spec: dict) -> str:
    if "const" in spec:
        return f"{spec['const']!r}"
    if "enum" in spec:
        return " / ".join(f"`{v}`" for v in spec["enum"])
    if "oneOf" in spec:
        return " or ".join(_type(s) for s in spec["oneOf"])
    kind = spec.get("type", "")
    kind = " or ".join(kind) if isinstance(kind, list) else kind
    if kind == "array" and isinstance(spec.get("items"), dict):
        return f"array of {_type(spec['items']) or 'values'}"
    return kind


def schema_rows(schema: dict, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """(key, type, required, description) for every declared key, blocks flattened with dots."""
    rows = []
    always = set(schema.get("required", []))
    then = schema.get("then", {})
    converged = set(then.get("required", []))
    plate = set(then.get("else", {}).get("required", []))  # a converged run on the plate
    drape = set(then.get("then", {}).get("required", []))  # a converged draping run
    failed = set(schema.get("else", {}).get("required", []))
    for key, spec in schema.get("properties", {}).items():
        name = f"{prefix}{key}"
        if prefix:
            need = "in its block" if key in always else "optional"
        elif key in always or (key in converged and key in failed):
            need = "always"
        elif key in converged:
            need = "converged"
        elif key in plate:
            need = "converged, plate"
        elif key in drape:
            need = "converged, draping"
        elif key in failed:
            need = "failed"
        else:
            need = "optional"
        rows.append((name, _type(spec), need, spec.get("description", "")))
        if "properties" in spec and key != "parameters":
            rows += schema_rows(spec, f"{name}.")
        elif isinstance(spec.get("items"), dict) and "properties" in spec["items"]:
            rows += schema_rows(spec["items"], f"{name}[].")
    return rows


class WarpweftSchema(Directive):
    def run(self) -> list[nodes.Node]:
        from solver import provenance

        rows = schema_rows(provenance.schema())
        table = nodes.table()
        group = nodes.tgroup(cols=4)
        table += group
        for width in (30, 20, 12, 38):
            group += nodes.colspec(colwidth=width)

        def row(cells, header=False):
            tr = nodes.row()
            for i, text in enumerate(cells):
                entry = nodes.entry()
                if i == 0 and not header:
                    entry += nodes.paragraph("", "", nodes.literal(text, text))
                else:
                    entry += nodes.paragraph(text, text.replace("`", ""))
                tr += entry
            return tr

        head = nodes.thead()
        head += row(("key", "type", "present", "what"), header=True)
        group += head
        body = nodes.tbody()
        for cells in rows:
            body += row(cells)
        group += body
        return [table]


_SUB = str.maketrans("0123456789+-=()aeoxhklmnpst", "₀₁₂₃₄₅₆₇₈₉₊₋₌₍₎ₐₑₒₓₕₖₗₘₙₚₛₜ")
_SUP = str.maketrans("0123456789+-=()nαβγδφ", "⁰¹²³⁴⁵⁶⁷⁸⁹⁺⁻⁼⁽⁾ⁿᵅᵝᵞᵟᵠ")
_GREEK = {
    "alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "varepsilon": "ε", "epsilon": "ε",
    "eta": "η", "theta": "θ", "kappa": "κ", "lambda": "λ", "mu": "μ", "nu": "ν", "pi": "π",
    "rho": "ρ", "sigma": "σ", "tau": "τ", "phi": "φ", "varphi": "φ", "psi": "ψ", "omega": "ω",
    "Gamma": "Γ", "Delta": "Δ", "Omega": "Ω",
}


def _plain_math(tex: str) -> str:
    text = re.sub(r"\\([A-Za-z]+)", lambda m: _GREEK.get(m.group(1), m.group(1)), tex)
    text = re.sub(r"_\{([^}]*)\}|_(\w)", lambda m: (m[1] or m[2]).translate(_SUB), text)
    text = re.sub(r"\^\{([^}]*)\}|\^(\w)", lambda m: (m[1] or m[2]).translate(_SUP), text)
    return text.replace("{", "").replace("}", "").replace(" ", "")


def plain_title(title: str) -> str:
    """``Koko's plate: pulled along \\(x_1\\)`` -> ``Koko's plate: pulled along x₁``."""
    return re.sub(r"\\\((.*?)\\\)", lambda m: _plain_math(m.group(1)), title)


def plain_page_title(app, pagename, templatename, context, doctree) -> None:
    if context.get("title"):
        context["title"] = plain_title(context["title"])


# The clock in the demos' printed output, which differs from build to build: Newton's progress
# lines inside a long solve (solver.nonlinear.progress_monitor, every 2 s: more or fewer of them
# on a busier machine) are dropped,
#   "  newton  43: |F| = 1.596e-01 (atol 2.1e-02), |du| = 2.02e-01, krylov 1, ..., 2 s"
TIMED = re.compile(r"^ +newton +\d+: \|F\| = .*, \d+ s$")
# and the times in the lines that report progress are cut out of them:
_DURATION = r"\d+(\.\d+)? (s|min|h)"
CLOCK = [
    # a load step's "; 12 s elapsed, about 30 s left" (solver.simulation.time_left)
    re.compile(rf"; {_DURATION} elapsed, about {_DURATION} left"),
    # a nested-iteration level's " (4.2 s, about 12 s left)" (solver.sequencing.level_line)
    re.compile(rf" \({_DURATION}(, about {_DURATION} left)?\)$"),
]


def without_clock(text: str) -> str:
    """``text`` without the lines and the parts of lines that tell the time (see TIMED)."""
    lines = [line for line in text.split("\n") if not TIMED.match(line)]
    for pattern in CLOCK:
        lines = [pattern.sub("", line) for line in lines]
    return "\n".join(lines)


def drop_timed_lines(app, doctree) -> None:
    """The demos' printed output (myst-nb's literal blocks of class ``output``) without the
    clock (:func:`without_clock`); a block that held nothing else is removed."""
    for block in list(doctree.findall(nodes.literal_block)):
        if "output" not in block["classes"]:
            continue
        before = block.astext()
        text = without_clock(before)
        if text == before:
            continue
        if not text.strip():
            block.parent.remove(block)
            continue
        block.rawsource = text
        block.children = []
        block += nodes.Text(text)


_BAR = re.compile(r"(?<!\\)\|")


def escape_bars(app, what, name, obj, options, lines: list[str]) -> None:
    """|x| is a norm in these docstrings, never a substitution: escape the bars."""
    for i, line in enumerate(lines):
        lines[i] = _BAR.sub(r"\\|", line)


def setup(app):
    app.add_directive("warpweft-help", WarpweftHelp)
    app.add_directive("warpweft-schema", WarpweftSchema)
    app.connect("html-page-context", plain_page_title)
    app.connect("autodoc-process-docstring", escape_bars)
    app.connect("doctree-read", drop_timed_lines)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
