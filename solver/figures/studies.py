"""The studies' plots (matplotlib): the η and ε studies on one mesh and on meshes that halve h.

Each figure has one legend, below the panels, for every mark it draws: the colours (θ, or the
meshes), the line styles (the ε and the 10 ε slip counts) and the other marks.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import style

__all__ = [
    "ETA_LABEL",
    "EPS_LABEL",
    "band_law",
    "eps_mesh_study_plot",
    "eps_study_plot",
    "eta_mesh_study_plot",
    "eta_study_plot",
]

ETA_LABEL = "initial contact pressure η [MPa]"
EPS_LABEL = "regularisation ε [mm]"
SLIP_AREA_LABEL = "slip area [% of the plate]"
DISSIPATION_LABEL = "frictional dissipation ∫ μ p |u¹ − u²| dx [N mm]"


def _log_axis(ax, axis: str = "x") -> None:
    """Legible log ticks: the decades if two or more are in view, else 1, 2 and 5 times them,
    else round linear values; plain numbers (0.1, 1, 10, 1000) if the view is between 10⁻³
    and 10⁴, else powers of ten (10⁻⁵, 2×10⁻⁵); no minor tick labels."""
    from matplotlib.ticker import Formatter, Locator, MaxNLocator, NullFormatter

    def view(axis_) -> tuple[float, float]:
        lo, hi = sorted(axis_.get_view_interval())
        return max(lo, 1e-300), max(hi, 1e-300)

    class Ticks(Locator):
        def __call__(self):
            lo, hi = view(self.axis)
            return self.tick_values(lo, hi)

        def tick_values(self, vmin, vmax):
            lo, hi = sorted((max(vmin, 1e-300), max(vmax, 1e-300)))
            k0, k1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi)))
            for subs in ((1.0,), (1.0, 2.0, 5.0)):
                ticks = [m * 10.0**k for k in range(k0, k1 + 1) for m in subs]
                inside = [t for t in ticks if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)]
                if len(inside) >= (2 if len(subs) == 1 else 3):
                    return np.array(ticks)
            return MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)

    class Labels(Formatter):
        def __call__(self, v, pos=None):
            if v <= 0:
                return ""
            lo, hi = view(self.axis)
            if 10.0**-3.5 <= lo and hi <= 10.0**4.5:
                return f"{v:g}"
            return style.sci(v, digits=2, always=True)

    which = ax.xaxis if axis == "x" else ax.yaxis
    which.set_major_locator(Ticks())
    which.set_major_formatter(Labels())
    which.set_minor_formatter(NullFormatter())


def _style_handles(*, clear: bool = True):
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="0.3", linestyle="-", marker="o", label="|u¹ − u²| ≥ ε")]
    if clear:
        handles.append(
            Line2D([], [], color="0.3", linestyle="--", marker="s", ms=4, label="|u¹ − u²| ≥ 10 ε")
        )
    return handles


def _figure_legend(fig, handles, *, ncol: int | None = None) -> None:
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=ncol or min(len(handles), 4),
        fontsize=9,
        frameon=False,
    )


def eta_study_plot(rows: Sequence[dict[str, Any]], path: Path, *, onsets=None) -> None:
    """Slip area (the ε and the 10 ε counts) and friction dissipation against η, one curve per
    θ, on the one mesh of the rows (named in the title).

    Args:
        rows: the study's rows (``theta``, ``eta``, ``slip_area_fraction``, ...).
        path: the PNG to write.
        onsets: {θ: η*}, drawn as dotted vertical lines.
    """
    from matplotlib.lines import Line2D

    plt = style.pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 6.0), dpi=130)
    handles = []
    clear = all("clear_slip_area_fraction" in r for r in rows)
    for theta, colour in zip(sorted({r["theta"] for r in rows}), style.colours(), strict=False):
        rs = sorted((r for r in rows if r["theta"] == theta), key=lambda r: r["eta"])
        eta = [r["eta"] for r in rs]
        a.semilogx(eta, [100 * r["slip_area_fraction"] for r in rs], "o-", color=colour)
        if clear:
            a.semilogx(
                eta, [100 * r["clear_slip_area_fraction"] for r in rs], "s--", color=colour, ms=4
            )
        b.loglog(eta, [max(r["friction_dissipation"], 1e-300) for r in rs], "o-", color=colour)
        handles.append(Line2D([], [], color=colour, linewidth=6, label=f"θ = {theta:g}°"))
        if onsets and onsets.get(theta):
            for ax in (a, b):
                ax.axvline(onsets[theta], color=colour, linestyle=":", linewidth=1.4)
    handles += _style_handles(clear=clear)
    if onsets:
        handles.append(
            Line2D([], [], color="0.3", linestyle=":", linewidth=1.4, label="onset of sliding η*")
        )
    a.set_ylabel(SLIP_AREA_LABEL)
    a.set_title(f"Where the layers slide, at {_point_set(rows)}", fontsize=11)
    b.set_ylabel(DISSIPATION_LABEL)
    b.set_title("Frictional dissipation", fontsize=11)
    for ax in (a, b):
        ax.set_xlabel(ETA_LABEL)
        ax.grid(True, which="both", alpha=0.3)
        _log_axis(ax, "x")
    _log_axis(b, "y")
    fig.suptitle(f"The η study{_on_mesh(rows)}")
    _figure_legend(fig, handles, ncol=len(handles))
    style.finish(fig, path, rect=(0, 0.07, 1, 1))


def eps_study_plot(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """Slip area (the ε and the 10 ε counts), dissipation and reaction against ε, one curve per
    θ, on the one mesh of the rows.  The reaction is shown as its relative change from the
    smallest ε, on log axes: its rate of convergence.

    Args:
        rows: the study's rows (``theta``, ``eps``, ``reaction_x``, ...).
        path: the PNG to write.
    """
    from matplotlib.lines import Line2D

    plt = style.pyplot()
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 5.8), dpi=130, sharex=True)
    handles = []
    clear = all("clear_slip_area_fraction" in r for r in rows)
    for theta, colour in zip(sorted({r["theta"] for r in rows}), style.colours(), strict=False):
        rs = sorted((r for r in rows if r["theta"] == theta), key=lambda r: r["eps"])
        eps = np.array([r["eps"] for r in rs])
        a.semilogx(eps, [100 * r["slip_area_fraction"] for r in rs], "o-", color=colour)
        if clear:
            a.semilogx(
                eps, [100 * r["clear_slip_area_fraction"] for r in rs], "s--", color=colour, ms=4
            )
        b.loglog(eps, [r["friction_dissipation"] for r in rs], "o-", color=colour)
        rx = np.array([r["reaction_x"] for r in rs])
        change = np.abs(rx[1:] - rx[0]) / abs(rx[0])
        if len(rs) > 1 and np.all(change > 0):
            c.loglog(eps[1:], 100 * change, "o-", color=colour)
        handles.append(Line2D([], [], color=colour, linewidth=6, label=f"θ = {theta:g}°"))
    handles += _style_handles(clear=clear)
    eps_min = min(r["eps"] for r in rows)
    a.set_ylabel(SLIP_AREA_LABEL)
    a.set_title(f"The slip zone, at {_point_set(rows)}", fontsize=11)
    b.set_ylabel(DISSIPATION_LABEL)
    b.set_title("The dissipation", fontsize=11)
    c.set_ylabel(f"change of the reaction Rₓ from ε = {style.sci(eps_min)} mm [%]")
    c.set_title("The reaction at x = L", fontsize=11)
    for ax in (a, b, c):
        ax.set_xlabel(EPS_LABEL)
        ax.grid(True, which="both", alpha=0.3)
        _log_axis(ax, "x")
    for ax in (b, c):
        _log_axis(ax, "y")
    fig.suptitle(f"The regularisation ρ_ε (eq. 21) as ε → 0{_on_mesh(rows)}")
    _figure_legend(fig, handles, ncol=len(handles))
    style.finish(fig, path, rect=(0, 0.07, 1, 1))


def _point_set(rows: Sequence[dict[str, Any]]) -> str:
    """Where the rows' slip areas are counted (their ``slip_area_points``)."""
    points = {r.get("slip_area_points", "quadrature") for r in rows}
    names = {"quadrature": "the Gauss points of the friction integral", "vertices": "the vertices"}
    return " and ".join(names.get(p, p) for p in sorted(points))


def _on_mesh(rows: Sequence[dict[str, Any]]) -> str:
    meshes = sorted({(r["nx"], r["ny"]) for r in rows if "nx" in r})
    return (
        "".join(f", on the {nx} × {ny} mesh" for nx, ny in meshes[:1]) if len(meshes) == 1 else ""
    )


# --- a study on several meshes: how much of its answer is the mesh's ---------------------------


def _meshes(rows: Sequence[dict[str, Any]]) -> list[tuple[int, int, float]]:
    """(nx, ny, h) of the rows' meshes, coarsest first."""
    return sorted({(r["nx"], r["ny"], r["h_mm"]) for r in rows}, key=lambda m: m[0])


def _mesh_colours(n: int) -> list:
    plt = style.pyplot()
    return [plt.cm.viridis(x) for x in np.linspace(0.85, 0.05, n)]  # finer meshes darker


def band_law(rows: Sequence[dict[str, Any]], *, resolved: float = 2.0) -> float | None:
    """c of the law band ≈ c/η, in mm MPa: the median of band × η over the finest mesh's rows
    whose band spans at least ``resolved`` elements (None if there are none).

    Args:
        rows: the rows of an η study on several meshes.
        resolved: the fewest elements across a band that counts.
    """
    meshes = _meshes(rows)
    if not meshes:
        return None
    nx, ny, h = meshes[-1]
    products = [
        r["slip_band_width_mm"] * r["eta"]
        for r in rows
        if (r["nx"], r["ny"]) == (nx, ny)
        and r["slip_band_width_mm"] >= resolved * h
        and r["clear_slip_area_fraction"] < 0.5  # a band, not the whole plate sliding
    ]
    return float(np.median(products)) if products else None


def _per_mesh(rows: Sequence[dict[str, Any]], theta: float, key: str):
    """(nx, ny, h, colour, the rows of that mesh at ``theta`` sorted by ``key``, their ``key``)
    for each mesh of a study, coarsest first."""
    meshes = _meshes(rows)
    for (nx, ny, h), colour in zip(meshes, _mesh_colours(len(meshes)), strict=True):
        rs = sorted(
            (r for r in rows if r["theta"] == theta and (r["nx"], r["ny"]) == (nx, ny)),
            key=lambda r: r[key],
        )
        yield nx, ny, h, colour, rs, np.array([r[key] for r in rs])


def _mesh_handles(rows: Sequence[dict[str, Any]]):
    from matplotlib.lines import Line2D

    meshes = _meshes(rows)
    return [
        Line2D([], [], color=colour, linewidth=6, label=f"{nx} × {ny}, h = {h:.3g} mm")
        for (nx, ny, h), colour in zip(meshes, _mesh_colours(len(meshes)), strict=True)
    ]


def _slip_and_dissipation(a, d, x, rs, colour) -> None:
    """One mesh's slip areas (≥ ε solid, ≥ 10 ε dashed) on ``a`` and dissipation on ``d``."""
    a.semilogx(x, [100 * r["slip_area_fraction"] for r in rs], "o-", color=colour, ms=4)
    a.semilogx(x, [100 * r["clear_slip_area_fraction"] for r in rs], "s--", color=colour, ms=4)
    diss = np.array([max(r["friction_dissipation"], 1e-300) for r in rs])
    d.loglog(x, diss, "o-", color=colour)


def _label_column(a, b, d, rows, theta: float, *, x: str) -> None:
    """Titles, labels and grids of one θ column of a mesh study: ``a`` the slip area, ``b`` the
    band at the free edges, ``d`` the dissipation, against ``x``."""
    a.set_title(f"θ = {theta:g}°: slip area, at {_point_set(rows)}", fontsize=10)
    b.set_title(f"θ = {theta:g}°: band at the free edges (x = L/2)", fontsize=10)
    d.set_title(f"θ = {theta:g}°: frictional dissipation", fontsize=10)
    a.set_ylabel(SLIP_AREA_LABEL)
    b.set_ylabel("width of the slip band [mm]")
    d.set_ylabel(DISSIPATION_LABEL)
    for ax in (a, b, d):
        ax.set_xlabel(x)
        ax.grid(True, which="both", alpha=0.3)
        _log_axis(ax, "x")


def eta_mesh_study_plot(
    rows: Sequence[dict[str, Any]], path: Path, *, adaptive: Sequence[dict[str, Any]] = ()
) -> None:
    """The η study on several meshes, one column per θ: the slip area (ε and 10 ε counts), the
    band at the free edges along x = L/2 with each mesh's h and the law c/η, the dissipation;
    one colour per mesh.

    Args:
        rows: the study's rows on every mesh (``nx``, ``ny``, ``h_mm``, ``slip_band_width_mm``).
        path: the PNG to write.
        adaptive: rows of adaptive runs (``studies.adaptive_row``), drawn as black stars.
    """
    from matplotlib.lines import Line2D

    plt = style.pyplot()
    thetas = sorted({r["theta"] for r in rows})
    fig, axes = plt.subplots(
        3, len(thetas), figsize=(5.4 * len(thetas), 13.6), dpi=110, squeeze=False
    )
    c = band_law(rows)
    stars = law = False
    most = max((r["dofs"] for r in adaptive), default=0)
    for j, theta in enumerate(thetas):
        a, b, d = axes[:, j]
        for _nx, _ny, h, colour, rs, eta in _per_mesh(rows, theta, "eta"):
            _slip_and_dissipation(a, d, eta, rs, colour)
            band = np.array([r["slip_band_width_mm"] for r in rs])
            some = band > 0
            b.loglog(eta[some], band[some], "o-", color=colour)
            b.axhline(h, color=colour, linestyle=":", linewidth=1.0)
        ad = sorted((r for r in adaptive if r["theta"] == theta), key=lambda r: r["eta"])
        if ad:
            stars = True
            x = [r["eta"] for r in ad]
            a.semilogx(x, [100 * r["clear_slip_area_fraction"] for r in ad], "k*", ms=9)
            bands = [(r["eta"], r["slip_band_width_mm"]) for r in ad if r["slip_band_width_mm"] > 0]
            if bands:
                b.loglog(*zip(*bands, strict=True), "k*", ms=10)
            d.loglog(x, [r["friction_dissipation"] for r in ad], "k*", ms=9)
        sliding = [
            r["eta"] for r in (*rows, *ad) if r["theta"] == theta and r["slip_band_width_mm"] > 0
        ]
        if c is not None and sliding:
            law = True
            etas = np.geomspace(min(sliding), 2.0 * max(sliding), 20)
            b.loglog(etas, c / etas, "k--", linewidth=1.0)
        if not sliding:
            b.text(
                0.5,
                0.5,
                "no band at x = L/2 on any mesh",
                transform=b.transAxes,
                ha="center",
                va="center",
            )
        _label_column(a, b, d, rows, theta, x=ETA_LABEL)
        _log_axis(b, "y")
        _log_axis(d, "y")
    handles = _mesh_handles(rows) + _style_handles()
    handles.append(
        Line2D([], [], color="0.3", linestyle=":", linewidth=1.0, label="one element, h (band)")
    )
    if stars:
        handles.append(
            Line2D(
                [],
                [],
                color="k",
                marker="*",
                ms=9,
                linestyle="",
                label=f"adaptive, ≤ {most} unknowns",
            )
        )
    if law:
        handles.append(Line2D([], [], color="k", linestyle="--", label=f"{c:.3g} mm MPa / η"))
    fig.suptitle("The η study on meshes that halve h")
    _figure_legend(fig, handles, ncol=4)
    style.finish(fig, path, rect=(0, 0.05, 1, 0.97))


def eps_mesh_study_plot(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """The ε study on several meshes, one column per θ: the slip area (ε and 10 ε counts), the
    dissipation and the band at the free edges against ε; one colour per mesh.

    Args:
        rows: the study's rows on every mesh.
        path: the PNG to write.
    """
    plt = style.pyplot()
    thetas = sorted({r["theta"] for r in rows})
    fig, axes = plt.subplots(
        3, len(thetas), figsize=(5.4 * len(thetas), 13.6), dpi=110, squeeze=False
    )
    for j, theta in enumerate(thetas):
        a, d, b = axes[:, j]
        for _nx, _ny, _h, colour, rs, eps in _per_mesh(rows, theta, "eps"):
            _slip_and_dissipation(a, d, eps, rs, colour)
            band = [r["slip_band_width_mm"] for r in rs]
            b.semilogx(eps, band, "o-", color=colour)
        _label_column(a, b, d, rows, theta, x=EPS_LABEL)
        _log_axis(d, "y")
    eta = sorted({r["eta"] for r in rows})
    fig.suptitle(f"The ε study on meshes that halve h (η = {', '.join(f'{e:g}' for e in eta)} MPa)")
    _figure_legend(fig, _mesh_handles(rows) + _style_handles(), ncol=3)
    style.finish(fig, path, rect=(0, 0.04, 1, 0.97))
