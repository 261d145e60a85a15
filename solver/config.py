"""Configuration: the TOML case files, their schema, and the checks on every value.

A case is a TOML document (``solver/cases/*.toml`` ship with the package).  Every key is known
to the schema below: an unknown key is an error with the nearest valid key suggested, never
silently ignored.  Every problem raises :class:`InputError` with one line naming the key.
"""

from __future__ import annotations

import copy
import difflib
import errno
import json
import math
import os
import stat
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import known_cases  # noqa: F401 (the shipped cases; config.known_cases for callers)
from .materials import Layer, compliance, positive_definite, stiffness
from .plan import file_problem


class InputError(ValueError):
    """Bad input: the message is one line naming the key or file and what is allowed."""


# --- schema -----------------------------------------------------------------------------------
# Each leaf is (kind, default, check); kind is "float", "int", "str", "bool", "list", "table",
# or "int|auto" (the string "auto" or an integer that passes the check).

POS = "> 0"
NONNEG = ">= 0"
ANGLE = "in [-360, 360]"  # degrees: one turn either way
FRACTION = "in (0, 1]"
TOLERANCE = "in (0, 1)"  # relative

_LAYER = {
    "E1": ("float", None, POS),
    "E2": ("float", None, POS),
    "nu12": ("float", None, None),
    "G12": ("float", None, POS),
    "wavelength": ("float", 10.0, POS),
    "amplitude": ("float", 0.7, NONNEG),
    "fibre_poisson": ("float", 0.3, None),
    "kappa": ("float", None, POS),
}

SCHEMA: dict[str, Any] = {
    "case": {
        "name": ("str", "custom", None),
        "description": ("str", "", None),
    },
    "plate": {
        "length": ("float", 450.0, POS),
        "width": ("float", 250.0, POS),
        "nx": ("int", 34, ">= 1"),
        "ny": ("int", 19, ">= 1"),
        "cell": ("str", "quadrilateral", ("quadrilateral", "triangle")),
        "mesh_file": ("str", "", None),
    },
    "material": {
        "thickness": ("float", 0.7, POS),
        "theta": ("float", 0.0, ANGLE),
        "layer1": _LAYER,
        "layer2": _LAYER,
    },
    "contact": {
        "eta": ("float", 1870.0, POS),
        "mu": ("float", 0.3, NONNEG),
        "eps": ("float", 1e-5, POS),
        "friction": ("str", "regularised", ("regularised", "exact")),
        # where the friction law holds: "gauss" (the quadrature of the forms, DG0 pressure),
        # "vertex" (nodal, lumped, P1 pressure); "auto" is vertex for exact friction
        "friction_quadrature": ("str", "auto", ("auto", "gauss", "vertex")),
        "pressure": ("str", "outer", ("outer", "coupled")),
    },
    "loading": {
        "dirichlet": ("list", None, None),
        "traction": ("list", [], None),
    },
    "solver": {
        "outer_tol": ("float", 1e-5, TOLERANCE),
        "max_outer": ("int", 30, ">= 1"),
        "atol_factor": ("float", 1e-9, TOLERANCE),
        # the solver of the reduced problem: "auto" is primal-dual Newton where it applies
        # (regularised friction at the Gauss points, outer pressure loop), Newton elsewhere;
        # "substitution" is the paper's eq. (25) (see benchmarks/records/performance.md)
        "inner": ("str", "auto", ("auto", "primal-dual", "newton", "substitution")),
        # the linear solver inside Newton: "direct" (MUMPS), "iterative" (CG + GAMG on the
        # blocked layout), "auto" (by size, and direct where nested iteration's coarsest mesh
        # sticks everywhere); see solver/linear.py
        "linear": ("str", "auto", ("direct", "iterative", "auto")),
        # the variables the iterative path preconditions in: "u" (the displacements) or "wd",
        # (w, d) = ((u¹ + u²)/2, u¹ − u²) at each node (linear.WDSplit); benchmarks/wd_split.md
        "pc_variables": ("str", "u", ("u", "wd")),
        # nested iteration: first solve on this many coarser meshes (solver/sequencing.py);
        # "auto": a count by size on a static run's generated mesh, 0 elsewhere
        "grid_sequence": ("int|auto", "auto", ">= 0"),
        "petsc": ("table", {}, None),
    },
    "output": {
        "dir": ("str", "", None),
        "series": ("bool", False, None),
    },
    # Forming (solver/forming.py): finite strains and quasi-static load steps when steps >= 1.
    "forming": {
        "steps": ("int", 0, ">= 0"),  # 0: the static problem of the paper
        "min_step": ("float", 1e-3, FRACTION),  # smallest load-factor increment after cuts
        "locking_angle": ("float", 50.0, "in (0, 90]"),  # degrees: warn and mark cells above it
        "specimen": ("str", "plate", ("plate", "bias-extension")),
    },
    # Draping (solver/draping.py): the blank, centred on the punch axis, is formed over a
    # hemispherical punch through a die held by a blank holder when stroke > 0 (in forming.steps
    # load steps).  Lengths in mm, forces in N, the penalty in N/mm³, bending in N mm.
    "draping": {
        "stroke": ("float", 0.0, NONNEG),  # the punch travel; 0: no draping
        "punch_radius": ("float", 50.0, POS),
        "die_opening_radius": ("float", 52.0, POS),
        "die_entry_radius": ("float", 6.0, POS),
        "holder": ("str", "force", ("force", "gap")),  # pressed with a force, or at a gap
        "holder_force": ("float", 100.0, NONNEG),
        "holder_gap": ("float", 0.0, NONNEG),
        "penalty": ("float", 100.0, POS),  # normal contact stiffness per unit area
        "mu_tool": ("float", 0.2, NONNEG),  # blank-tool friction coefficient
        "eps_tool": ("float", 0.01, POS),  # its regularisation (the slip of the stick spring)
        "bending": ("float", 0.1, NONNEG),  # the bending stabilisation D (0: none)
        "viscosity": ("float", 0.01, NONNEG),  # the proximal term c, N/mm³ (0: none)
        "probe": ("float", 20.0, NONNEG),  # distance from the centre along the diagonal
        "fishnet_spacing": ("float", 1.0, POS),  # the kinematic net's yarn spacing
    },
}

_DIRICHLET = {"boundary": "str", "layers": "list", "value": "list"}
_TRACTION = {"boundary": "str", "layers": "list", "value": "list"}
BOUNDARIES = ("clamped", "loaded", "bottom", "top")

DEFAULT_DIRICHLET = [
    {"boundary": "clamped", "layers": [1, 2], "value": [0.0, 0.0]},
    {"boundary": "loaded", "layers": [1, 2], "value": [5.0, 0.0]},
]


@dataclass(frozen=True)
class Config:
    """A validated case: nested dictionaries of plain values, as in the TOML document."""

    data: dict[str, Any]
    source: str

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.data[section]

    @property
    def name(self) -> str:
        return self.data["case"]["name"]

    def with_overrides(self, overrides: dict[str, Any]) -> Config:
        """A copy with ``{"section.key": value}`` replaced, validated again."""
        data = copy.deepcopy(self.data)
        for dotted, value in overrides.items():
            node, spec = data, SCHEMA
            *parents, leaf = str(dotted).split(".")
            for key in parents:
                if not isinstance(spec, dict) or key not in spec or not isinstance(node[key], dict):
                    raise _unknown_dotted(str(dotted))
                node, spec = node[key], spec[key]
            open_table = isinstance(spec, tuple) and spec[0] == "table"  # solver.petsc.*
            if not open_table and not (isinstance(spec, dict) and leaf in spec):
                raise _unknown_dotted(str(dotted))
            if isinstance(spec, dict) and isinstance(spec[leaf], dict):
                keys = ", ".join(f"{dotted}.{k}" for k in list(spec[leaf])[:2])
                raise InputError(f"{dotted!r} is a table: set one of its keys ({keys}, ...)")
            node[leaf] = value
        return Config(validate(data, source=self.source), self.source)


# --- loading ----------------------------------------------------------------------------------


def shipped_name(text: str) -> bool:
    """A bare word (no folder, no ``.toml``) that names a shipped case."""
    return "/" not in text and not text.endswith(".toml") and text in known_cases()


def load(name_or_path: str) -> Config:
    """Load a shipped case by name, or a TOML file by path, and validate it."""
    path = Path(name_or_path)
    if shipped_name(name_or_path):  # a bare shipped name is that case, whatever is local
        text = (resources.files("solver") / "cases" / f"{name_or_path}.toml").read_text()
        return loads(text, source=f"case {name_or_path}")
    named = f"configuration file {name_or_path!r}"
    if name_or_path.endswith(".toml") or os.path.lexists(path):  # a symlink loop too
        problem = file_problem(path)
        if problem == "a folder":
            raise InputError(f"{named} is a folder, not a TOML file")
        if problem == "not found":
            raise InputError(f"{named} not found")
        if problem is not None:
            raise InputError(f"{named} is {problem}")
        try:
            text = read_text(path)
        except (OSError, UnicodeDecodeError) as err:
            raise InputError(f"{named} cannot be read: {err}") from None
        source = str(path)
    else:
        if name_or_path not in known_cases():
            raise InputError(
                f"unknown case {name_or_path!r}; known cases: {', '.join(known_cases())}"
                " (or give a FILE.toml)"
            )
        text = (resources.files("solver") / "cases" / f"{name_or_path}.toml").read_text()
        source = f"case {name_or_path}"
    return loads(text, source=source)


def read_text(path: str | Path) -> str:
    """The text of the regular file ``path``, opened without blocking (a named pipe put in
    its place after :func:`file_problem` raises OSError instead of waiting for a writer)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file")
        return f.read().decode()


def loads(text: str, *, source: str = "<string>") -> Config:
    """Parse and validate a TOML document."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: TOML syntax error: {err}") from None
    except RecursionError:
        raise InputError(f"{source}: TOML arrays or tables nested too deeply") from None
    return Config(validate(raw, source=source), source)


# --- validation -------------------------------------------------------------------------------


def toml_value(value: Any) -> str:
    """A value as TOML spells it (true, "text", [1, 2]), for messages about the user's file."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    if value is None:
        return '"free"'
    return repr(value)


def _unknown(key: str, where: str, allowed: list[str]) -> InputError:
    near = difflib.get_close_matches(str(key), allowed, n=1)
    hint = f"; did you mean {where + near[0]!r}?" if near else f"; allowed: {', '.join(allowed)}"
    return InputError(f"unknown key {where + str(key)!r}{hint}")


def dotted_keys(schema: dict[str, Any] = SCHEMA, where: str = "") -> list[str]:
    """Every key of the schema as ``section.key`` (``material.layer1.E1``, ...)."""
    out = []
    for key, spec in schema.items():
        if isinstance(spec, dict):
            out += dotted_keys(spec, f"{where}{key}.")
        else:
            out.append(f"{where}{key}")
    return out


def _unknown_dotted(dotted: str) -> InputError:
    near = difflib.get_close_matches(dotted, dotted_keys(), n=1, cutoff=0.6)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return InputError(f"unknown key {dotted!r}{hint}")


def _number(value: Any, key: str, kind: str) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{key} = {toml_value(value)}: must be a number")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # a Python int beyond the floats (the API, not TOML)
        finite = kind == "int"
    if not finite:
        raise InputError(f"{key} = {toml_value(value)}: must be a finite number")
    if kind == "int":
        if isinstance(value, float) and not value.is_integer():
            raise InputError(f"{key} = {toml_value(value)}: must be an integer")
        return int(value)
    return float(value)


def _check(value: Any, key: str, check: Any) -> None:
    if check is None:
        return
    if isinstance(check, tuple):
        if value not in check:
            raise InputError(
                f"{key} = {toml_value(value)}: must be one of {', '.join(map(toml_value, check))}"
            )
        return
    if check.startswith("in "):  # an interval: "in [a, b]", "in (a, b]", ...
        interval = check[3:]
        lo, hi = (float(b) for b in interval[1:-1].split(","))
        above = value >= lo if interval[0] == "[" else value > lo
        below = value <= hi if interval[-1] == "]" else value < hi
        if not (above and below):
            raise InputError(f"{key} = {toml_value(value)}: must be in {interval}")
        return
    op, bound = check.split()
    ok = {">": value > float(bound), ">=": value >= float(bound)}[op]
    if not ok:
        raise InputError(f"{key} = {toml_value(value)}: must be {check}")


def _leaf(value: Any, key: str, spec: tuple) -> Any:
    kind, _, check = spec
    if kind == "int|auto":  # "auto" or a count (solver.grid_sequence)
        if value == "auto":
            return value
        if isinstance(value, str) or isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f'{key} = {toml_value(value)}: must be "auto" or an integer {check}')
        kind = "int"
    if kind in ("float", "int"):
        value = _number(value, key, kind)
    elif kind == "str" and not isinstance(value, str):
        raise InputError(f"{key} = {toml_value(value)}: must be a string")
    elif kind == "bool" and not isinstance(value, bool):
        raise InputError(f"{key} = {toml_value(value)}: must be true or false")
    elif kind == "list" and not isinstance(value, list):
        raise InputError(f"{key}: must be an array of tables")
    elif kind == "table" and not isinstance(value, dict):
        raise InputError(f"{key}: must be a table")
    _check(value, key, check)
    return value


def _section(raw: Any, schema: dict[str, Any], where: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise InputError(f"[{where.rstrip('.')}] must be a table")
    for key in raw:
        if key not in schema:
            raise _unknown(key, where, list(schema))
    out: dict[str, Any] = {}
    for key, spec in schema.items():
        if isinstance(spec, dict):
            out[key] = _section(raw.get(key, {}), spec, f"{where}{key}.")
        elif raw.get(key) is not None:  # TOML has no null: None is an unset default
            out[key] = _leaf(raw[key], f"{where}{key}", spec)
        else:
            out[key] = copy.deepcopy(spec[1])
    return out


def _boundary_items(items: list, key: str, fields: dict[str, str]) -> list[dict[str, Any]]:
    out = []
    for i, item in enumerate(items):
        where = f"{key}[{i}]"
        if not isinstance(item, dict):
            raise InputError(f"{where}: must be a table with keys {', '.join(fields)}")
        for k in item:
            if k not in fields:
                raise _unknown(k, f"{where}.", list(fields))
        for k in fields:
            if k not in item:
                raise InputError(f"{where}: missing key {k!r}")
        boundary = item["boundary"]
        if boundary not in BOUNDARIES:
            raise InputError(
                f"{where}.boundary = {toml_value(boundary)}: must be one of {', '.join(BOUNDARIES)}"
            )
        layers = item["layers"]
        if (
            not isinstance(layers, list)
            or not layers
            or any(isinstance(a, bool) or not isinstance(a, int) or a not in (1, 2) for a in layers)
        ):
            raise InputError(
                f"{where}.layers = {toml_value(layers)}: must be a non-empty list of 1 and 2"
            )
        value = item["value"]
        if not isinstance(value, list) or len(value) != 2:
            raise InputError(f"{where}.value = {toml_value(value)}: must be [x, y]")
        comps = []
        for j, c in enumerate(value):
            if (c == "free" or c is None) and fields is _DIRICHLET:
                comps.append(None)
            else:
                comps.append(_number(c, f"{where}.value[{j}]", "float"))
        out.append({"boundary": boundary, "layers": sorted(set(layers)), "value": comps})
    return out


def validate(raw: dict[str, Any], *, source: str = "<string>") -> dict[str, Any]:
    """Check a parsed document against the schema and the physics; return it with defaults."""
    data = _section(raw, SCHEMA, "")
    for i, name in ((1, "layer1"), (2, "layer2")):
        layer = data["material"][name]
        for k in ("E1", "E2", "nu12", "G12"):
            if layer[k] is None:
                raise InputError(f"material.{name}.{k}: missing (an orthotropic layer needs it)")
        mat = layer_of(data, i)
        with np.errstate(all="ignore"):
            spd = positive_definite(compliance(mat))
        if not spd:
            raise InputError(
                f"material.{name}: the stiffness is not positive definite "
                f"(need nu12^2 < E1/E2 = {layer['E1'] / layer['E2']:.4g})"
            )
        try:
            kappa = mat.knockdown
        except ValueError as err:
            raise InputError(f"material.{name}: {err}") from None
        except ArithmeticError:  # OverflowError from absurd waviness data
            kappa = math.nan
        if not (math.isfinite(kappa) and kappa > 0):
            raise InputError(
                f"material.{name}: the waviness data (wavelength, amplitude, fibre_poisson) "
                "give no finite positive knock-down kappa"
            )
        _check_weave(layer, name, kappa)
        with np.errstate(all="ignore"):  # absurd moduli overflow: inf, not an error
            membrane = data["material"]["thickness"] * stiffness(mat)
        if not np.all(np.isfinite(membrane)):
            raise InputError(
                f"material.{name}: the membrane stiffness (E1, E2, G12 times "
                "material.thickness) overflows the floating-point range"
            )
    plate = data["plate"]
    eps = data["contact"]["eps"]
    size = max(plate["length"], plate["width"])
    if eps >= size:
        raise InputError(f"contact.eps = {toml_value(eps)}: must be smaller than the plate size")
    if eps < EPS_MIN_RELATIVE * size:
        raise InputError(
            f"contact.eps = {toml_value(eps)}: must be at least {EPS_MIN_RELATIVE:g} of the "
            f"plate size ({EPS_MIN_RELATIVE * size:.3g} mm); below that the slip |u1 - u2| is "
            "round-off of the displacements and eps^2 underflows"
        )
    _check_stick_stiffness(data)
    _check_steps(data["forming"])
    # which friction law, quadrature and pressure coupling compose is the model's to say
    # (solver.model.refusal), when a run builds it
    mesh = plate["mesh_file"]
    problem = file_problem(mesh) if mesh else None
    if problem == "a folder":
        raise InputError(f"plate.mesh_file = {toml_value(mesh)}: a folder, not a .msh file")
    if problem == "not found":
        raise InputError(f"plate.mesh_file = {toml_value(mesh)}: file not found")
    if problem is not None:
        raise InputError(f"plate.mesh_file = {toml_value(mesh)}: {problem}")
    drape = data["draping"]
    if drape["stroke"] > 0:
        _check_draping(drape, plate)
    loading = data["loading"]
    if loading["dirichlet"] is None:
        loading["dirichlet"] = copy.deepcopy(DEFAULT_DIRICHLET)
    loading["dirichlet"] = _boundary_items(loading["dirichlet"], "loading.dirichlet", _DIRICHLET)
    loading["traction"] = _boundary_items(loading["traction"], "loading.traction", _TRACTION)
    for key, value in data["solver"]["petsc"].items():
        if isinstance(value, bool | str):
            continue
        if isinstance(value, int | float) and math.isfinite(value):
            continue
        raise InputError(
            f"solver.petsc.{key} = {toml_value(value)}: must be a string, number or boolean"
        )
    return data


def _check_draping(drape: dict[str, Any], plate: dict[str, Any]) -> None:
    """The tools of a draping case must fit: punch < die opening < half the blank."""
    if drape["die_opening_radius"] <= drape["punch_radius"]:
        raise InputError(
            f"draping.die_opening_radius = {drape['die_opening_radius']!r}: must exceed "
            f"draping.punch_radius = {drape['punch_radius']!r} (the punch passes through it)"
        )
    outer = drape["die_opening_radius"] + drape["die_entry_radius"]
    if 2.0 * outer >= min(plate["length"], plate["width"]):
        raise InputError(
            f"draping: the die opening plus its entry radius ({outer:g} mm) must be smaller than "
            "half the blank (plate.length, plate.width), or the blank holder holds nothing"
        )
    if plate["mesh_file"]:
        raise InputError("draping needs the generated plate (plate.mesh_file must be empty)")


# ε below this fraction of the plate size is below the round-off of the displacements.
EPS_MIN_RELATIVE = 1e-12
# The stick stiffness μη/ε may exceed the layers' e E/h² by at most this factor: beyond it the
# elastic part of the Jacobian drops below its round-off (1/ε_mach ≈ 4.5e15) in stick zones.
STICK_RATIO_MAX = 1e14


def _check_weave(layer: dict[str, Any], name: str, kappa: float) -> None:
    """κ must be a knock-down, 0 < κ ≤ 1, from data inside eq. (3)'s small-slope expansion."""
    where = f"material.{name}"
    if layer["kappa"] is not None:
        if layer["kappa"] > 1.0:
            raise InputError(
                f"{where}.kappa = {toml_value(layer['kappa'])}: must be in (0, 1] "
                "(a knock-down of the straight-fibre stiffness)"
            )
        return
    if layer["amplitude"] >= layer["wavelength"]:
        raise InputError(
            f"{where}.amplitude = {toml_value(layer['amplitude'])}: must be smaller than the "
            f"wavelength ({toml_value(layer['wavelength'])} mm); eq. (3) is a small-slope "
            "expansion"
        )
    if not -1.0 < layer["fibre_poisson"] <= 0.5:
        raise InputError(
            f"{where}.fibre_poisson = {toml_value(layer['fibre_poisson'])}: must be in (-1, 0.5]"
        )
    if kappa > 1.0:
        raise InputError(
            f"{where}: the waviness data give kappa = {kappa:.6g} > 1, no knock-down "
            "(eq. 3 needs E/G12 > 2(1 + fibre_poisson)); set kappa directly"
        )


def _check_steps(forming: dict[str, Any]) -> None:
    """The nominal increment 1/steps of a stepped run must not be below forming.min_step (the
    smallest increment the step cuts may reach)."""
    steps, min_step = forming["steps"], forming["min_step"]
    if steps >= 1 and 1.0 / steps < min_step * (1 - 1e-12):
        most = math.floor(1.0 / min_step * (1 + 1e-12))
        raise InputError(
            f"forming.steps = {steps}: its increment 1/{steps} = {1.0 / steps:.3g} is below "
            f"forming.min_step = {min_step:g}; take at most {most} steps or lower "
            "forming.min_step"
        )


def _check_stick_stiffness(data: dict[str, Any]) -> None:
    """Refuse μ, η, ε whose stick stiffness μη/ε overflows or swamps the layers' stiffness."""
    contact, plate = data["contact"], data["plate"]
    with np.errstate(all="ignore"):  # numpy floats: an absurd plate gives inf, not an error
        h = np.float64(min(plate["length"] / plate["nx"], plate["width"] / plate["ny"]))
        stick = np.float64(contact["mu"]) * contact["eta"] / contact["eps"]
        layers = [layer_of(data, i) for i in (1, 2)]
        elastic = min(
            data["material"]["thickness"] * min(m.E1, m.E2) * m.knockdown / h**2 for m in layers
        )
        ratio = stick / elastic
    if not np.isfinite(stick) or not np.isfinite(ratio) or ratio > STICK_RATIO_MAX:
        raise InputError(
            f"contact.mu * contact.eta / contact.eps = {float(stick):.3g} MPa/mm, the stick "
            "stiffness, is "
            f"{float(ratio):.3g} times the layers' e E / h^2 (at most {STICK_RATIO_MAX:g}); "
            "the elastic part would be round-off: lower mu or eta, or raise eps"
        )


def layer_of(data: dict[str, Any], index: int) -> Layer:
    """The :class:`Layer` of layer ``index`` (1: weft, fibres along x1; 2: warp, along x2)."""
    return Layer(**data["material"][f"layer{index}"], fibre_axis=index - 1)
