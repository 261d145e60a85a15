"""What every picture shares: colours, fonts, round ticks and their labels, matplotlib set-up,
and drawing on rank 0 only.

The colour bars and contour lines are labelled at round values (:func:`round_ticks`), 1, 2 or 5
times a power of ten apart, written with the step's decimals; a field that is constant to
round-off gets one tick and says so (:func:`bar_ticks`).  Signed fields are drawn in a diverging
colour map centred on 0, over a symmetric range (:func:`symmetric_range`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

__all__ = [
    "FONT",
    "LAYER_COLOURS",
    "MARGIN",
    "SEQUENTIAL",
    "SIGNED",
    "SLIP_COLOUR",
    "STICK_COLOUR",
    "VTK_QUAD",
    "VTK_TRIANGLE",
    "WINDOW",
    "Ranges",
    "bar_format",
    "bar_ticks",
    "colour_bar",
    "colours",
    "describe_figure",
    "finish",
    "log_ticks",
    "near_constant",
    "on_rank0",
    "percent_axis",
    "pyplot",
    "record",
    "recording",
    "round_ticks",
    "sci",
    "symmetric_range",
]

VTK_TRIANGLE, VTK_QUAD = 5, 9
WINDOW = (1600, 1000)
MARGIN = 24  # pixels between the texts and the edge of the picture
FONT = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"  # has θ, η, ε, φ, ¹, ²
LAYER_COLOURS = ("#1f4e9c", "#c0392b")  # layer 1 (weft) blue, layer 2 (warp) red
STICK_COLOUR, SLIP_COLOUR = "#dcdcdc", "#f5a623"
SEQUENTIAL = "viridis"  # fields of one sign (pressure, |γ|)
SIGNED = "RdBu_r"  # signed fields (the shear angle): blue < 0 < red, white at 0
NEAR_CONSTANT = 1e-9  # a range below this times the field's size is round-off: one tick

Ranges = dict[str, tuple[float, float]]


# --- ticks ------------------------------------------------------------------------------------


def round_ticks(lo: float, hi: float, *, n: int = 6) -> tuple[np.ndarray, str]:
    """Ticks inside [lo, hi] at round values, and the printf format that writes them all.

    Args:
        lo, hi: the range.
        n: at most ``n`` + 1 ticks, 1, 2 or 5 times a power of ten apart.

    Returns:
        The ticks and a printf format with the step's decimals (scientific notation for very
        small or large values).
    """
    from matplotlib.ticker import MaxNLocator

    if not hi > lo:
        return np.array([lo]), "%.6g"
    ticks = MaxNLocator(nbins=n, steps=[1, 2, 5, 10]).tick_values(lo, hi)
    spacing = float(np.diff(ticks).min())
    power = int(np.floor(np.log10(spacing) + 1e-9))
    step = round(spacing / 10.0**power) * 10.0**power  # 1, 2 or 5 × 10^power, without round-off
    ticks = np.round(ticks / step) * step
    slack = 1e-9 * (hi - lo)
    ticks = ticks[(ticks >= lo - slack) & (ticks <= hi + slack)]
    ticks[ticks == 0] = 0.0  # no "-0"
    largest = float(np.abs(ticks).max())
    if largest == 0 or 1e-4 <= largest < 1e5:  # as many decimals as the step has
        return ticks, f"%.{max(0, -power)}f"
    return ticks, f"%.{max(0, int(np.floor(np.log10(largest) + 1e-9)) - power)}e"


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def sci(x: float, digits: int = 3, *, always: bool = False) -> str:
    """``x`` for a text, to ``digits`` significant digits: as a plain number between 10⁻³ and
    10⁵, else ``1.5×10⁻⁵`` (``10⁻⁵`` for a power of ten), with Unicode superscripts.

    Args:
        x: the number.
        digits: significant digits.
        always: scientific notation whatever the size (not 0).
    """
    if x == 0 or (1e-3 <= abs(x) < 1e5 and not always):
        return f"{float(f'{x:.{digits}g}'):g}"  # 1870, 0.07985: rounded, no exponent
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    power = "10" + str(int(exponent)).translate(_SUPERSCRIPT)
    if mantissa in ("1", "-1"):
        return power if mantissa == "1" else "−" + power
    return f"{mantissa}×{power}"


def near_constant(lo: float, hi: float) -> bool:
    """True if [lo, hi] is one value up to round-off (relative to the larger of |lo|, |hi|).

    Args:
        lo, hi: the field's minimum and maximum.
    """
    size = max(abs(lo), abs(hi))
    return not hi - lo > NEAR_CONSTANT * size


def bar_ticks(lo: float, hi: float, *, n: int = 6) -> tuple[np.ndarray, list[str], str]:
    """A colour bar's ticks, their labels and a note for its title.

    Args:
        lo, hi: the field's range.
        n: at most ``n`` + 1 ticks.

    Returns:
        (ticks, labels, note): round ticks (at least three, with more than ``n`` + 1 only if
        that is needed for three) and their texts, and ``""``, or for a field that is
        constant up to round-off one tick at its value and the note ``"constant"``.
    """
    ticks, fmt, note = bar_format(lo, hi, n=n)
    return ticks, [fmt % t for t in ticks], note


def bar_format(lo: float, hi: float, *, n: int = 6) -> tuple[np.ndarray, str, str]:
    """:func:`bar_ticks` with the printf format of the labels in place of the labels.

    Args:
        lo, hi: the field's range.
        n: at most ``n`` + 1 ticks.
    """
    if near_constant(lo, hi):
        return np.array([0.5 * (lo + hi)]), "%.6g", "constant"
    for m in range(n, 3 * n + 1):  # at least three ticks where the range allows
        ticks, fmt = round_ticks(lo, hi, n=m)
        if len(ticks) >= 3:
            break
    return ticks, fmt, ""


def symmetric_range(
    values: np.ndarray, limit: float | None = None, *, floor: float = 0.0
) -> tuple[float, float]:
    """(−m, m) for a signed field: m = ``limit`` if given, else max |values|, at least
    ``floor`` (1 if that is 0 too).

    Args:
        values: the field.
        limit: a fixed half range (for example ``shear_range`` in degrees).
        floor: the smallest half range (a field below it is round-off of 0).
    """
    if limit is not None:
        return -float(limit), float(limit)
    m = max(float(np.max(np.abs(values), initial=0.0)), floor)
    return (-m, m) if m > 0 else (-1.0, 1.0)


def log_ticks(ax, values, *, axis: str = "x", fmt: str = "%.3g") -> None:
    """Ticks of a log axis at exactly ``values`` (for example each mesh's h), written as plain
    numbers, and no minor tick labels (matplotlib's "6×10⁰" between decades).

    Args:
        ax: a matplotlib Axes.
        values: where the ticks go.
        axis: ``"x"`` or ``"y"``.
        fmt: the printf format of the labels.
    """
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    which = ax.xaxis if axis == "x" else ax.yaxis
    ticks = sorted({float(v) for v in values})
    which.set_major_locator(FixedLocator(ticks))
    which.set_minor_locator(NullLocator())
    which.set_minor_formatter(NullFormatter())
    (ax.set_xticks if axis == "x" else ax.set_yticks)(ticks, labels=[fmt % t for t in ticks])


def percent_axis(ax, *, axis: str = "y") -> None:
    """Write the axis's tick labels as "12 %" (the values already in per cent).

    Args:
        ax: a matplotlib Axes.
        axis: ``"x"`` or ``"y"``.
    """
    from matplotlib.ticker import FuncFormatter

    def label(v, _pos):
        return f"{v:.10g} %"

    (ax.xaxis if axis == "x" else ax.yaxis).set_major_formatter(FuncFormatter(label))


# --- what was drawn, for the tests -----------------------------------------------------------

_records: list[dict[str, Any]] | None = None


@contextlib.contextmanager
def recording() -> Iterator[list[dict[str, Any]]]:
    """Inside this block every picture written is also described in the list it yields: one
    dict per file, ``{"path", "kind", "axes", "colour_bars", "texts"}`` (see
    :func:`describe_figure`; pyvista pictures: :func:`solver.figures.scene.describe_plotter`)."""
    global _records
    saved, _records = _records, []
    try:
        yield _records
    finally:
        _records = saved


def record(description: dict[str, Any]) -> None:
    """Add a picture's description to the current :func:`recording` (if any)."""
    if _records is not None:
        _records.append(description)


def _shown(axis, *, minor: bool = False) -> list[str]:
    """The tick labels of ``axis`` that are drawn: inside the view, not empty."""
    lo, hi = sorted(axis.get_view_interval())
    slack = 1e-9 * max(abs(lo), abs(hi), 1e-300)
    locs = axis.get_minorticklocs() if minor else axis.get_majorticklocs()
    labels = axis.get_ticklabels(minor=minor)
    return [
        t.get_text()
        for v, t in zip(locs, labels, strict=False)
        if lo - slack <= v <= hi + slack and t.get_text() and t.get_visible()
    ]


def describe_figure(fig, path: Path) -> dict[str, Any]:
    """The texts of a drawn matplotlib Figure: per Axes its title, axis labels, tick labels,
    scales and legend entries; per colour bar its label and tick labels; the suptitle and the
    figure legends.

    Args:
        fig: the Figure (it is drawn, so that the tick labels exist).
        path: the file it goes to.
    """
    fig.canvas.draw()
    axes, bars = [], []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        bar = getattr(ax, "_colorbar", None)
        if bar is not None:
            vertical = bar.orientation == "vertical"
            long_axis = ax.yaxis if vertical else ax.xaxis
            bars.append(
                {
                    "label": ax.get_ylabel() if vertical else ax.get_xlabel(),
                    "ticks": _shown(long_axis),
                    "minor_ticks": _shown(long_axis, minor=True),
                    "cmap": bar.cmap.name,
                    "limits": tuple(float(v) for v in bar.mappable.get_clim()),
                }
            )
            continue
        legend = ax.get_legend()
        legends = [legend] if legend is not None else []
        legends += [a for a in ax.artists if a.__class__.__name__ == "Legend"]
        axes.append(
            {
                "title": ax.get_title(),
                "xlabel": ax.get_xlabel(),
                "ylabel": ax.get_ylabel(),
                "xscale": ax.get_xscale(),
                "yscale": ax.get_yscale(),
                "xticks": _shown(ax.xaxis),
                "yticks": _shown(ax.yaxis),
                "xticks_minor": _shown(ax.xaxis, minor=True),
                "yticks_minor": _shown(ax.yaxis, minor=True),
                "legend": [t.get_text() for lg in legends for t in lg.get_texts()],
                "texts": [t.get_text() for t in ax.texts],
            }
        )
    suptitle = fig._suptitle.get_text() if getattr(fig, "_suptitle", None) else ""
    return {
        "path": Path(path),
        "kind": "matplotlib",
        "axes": axes,
        "colour_bars": bars,
        "texts": [suptitle] if suptitle else [],
        "legend": [t.get_text() for lg in fig.legends for t in lg.get_texts()],
    }


# --- matplotlib -------------------------------------------------------------------------------


def pyplot():
    """matplotlib.pyplot on the Agg back end (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colours() -> Iterator[str]:
    """The line colours of the θ curves, in order."""
    yield from ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def colour_bar(fig, mappable, *, label: str, lo: float, hi: float, n: int = 6, **kwargs):
    """A matplotlib colour bar at round ticks, labelled with ``label`` (words and unit); a
    constant field says so in the label.

    Args:
        fig: the Figure.
        mappable: what the bar shows (a ScalarMappable, a collection, a contour set).
        label: the bar's label, with the unit, e.g. ``"slip |u¹ − u²| [mm]"``.
        lo, hi: the range of the ticks.
        n: at most ``n`` + 1 ticks.
        kwargs: for ``Figure.colorbar`` (``ax``, ``shrink``, ...).
    """
    bar = fig.colorbar(mappable, **kwargs)
    ticks, fmt, note = bar_format(lo, hi, n=n)
    labels = [fmt % t for t in ticks]
    if fmt.endswith("e") and not note:  # 2e-09, 4e-09: write 2, 4 and 10⁻⁹ in the unit
        power = int(np.floor(np.log10(np.abs(ticks).max()) + 1e-9))
        step = float(np.diff(ticks).min()) / 10.0**power if len(ticks) > 1 else 1.0
        decimals = max(0, -int(np.floor(np.log10(step) + 1e-9)))
        labels = [f"{t / 10.0**power:.{decimals}f}" for t in ticks]
        scale = "10" + str(power).translate(_SUPERSCRIPT)
        label = label.replace("[", f"[{scale} ", 1) if "[" in label else f"{label} (×{scale})"
    bar.set_ticks(ticks, labels=labels)
    bar.minorticks_off()
    bar.set_label(f"{label} ({note})" if note else label)
    return bar


def finish(fig, path: Path, *, rect=None, **savefig: Any) -> None:
    """Lay ``fig`` out (unless it has a layout engine), write it to ``path`` and close it.

    Args:
        fig: the Figure.
        path: the PNG to write (its folder is made).
        rect: the part of the figure for the axes (tight layout), leaving room for a legend.
        savefig: for ``Figure.savefig`` (``dpi``).
    """
    plt = pyplot()
    if fig.get_layout_engine() is None:
        fig.tight_layout(**({} if rect is None else {"rect": rect}))
    if _records is not None:
        record(describe_figure(fig, path))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, **savefig)
    plt.close(fig)


def on_rank0(comm: MPI.Comm, draw, *args, **kwargs) -> None:
    """Call ``draw(*args, **kwargs)`` on rank 0 only; an error there is raised on every rank.

    Args:
        comm: the communicator whose rank 0 draws.
        draw: the picture function.
    """
    error = None
    if comm.rank == 0:
        try:
            draw(*args, **kwargs)
        except Exception as err:
            error = repr(err)
    error = comm.bcast(error, root=0)
    if error is not None:
        raise RuntimeError(f"plotting failed on rank 0: {error}")
