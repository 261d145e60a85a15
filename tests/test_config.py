"""The configuration (solver/config.py): dotted-key overrides, with the nearest valid key named
when one is wrong; and fuzzing of the loader: whatever the document, ``config.loads`` either
returns a validated Config or raises ``config.InputError`` with one line, never anything else.

The fuzz has three generators: structured documents (the schema's sections and keys mixed with
junk keys, values of every TOML type including nan, inf and huge numbers), random edits of a
shipped case, and arbitrary text.  Pure Python, in process; a few thousand documents in all."""

from __future__ import annotations

import copy
import json
import math
import random
import tomllib

import pytest
from conftest import ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solver import config
from solver.config import InputError


def test_overrides_set_nested_keys():
    cfg = config.load("paper").with_overrides(
        {"contact.eta": 1.0, "material.layer1.E1": 14000.0, "solver.petsc.ksp_type": "preonly"}
    )
    assert cfg["contact"]["eta"] == 1.0
    assert cfg["material"]["layer1"]["E1"] == 14000.0
    assert cfg["solver"]["petsc"] == {"ksp_type": "preonly"}


@pytest.mark.parametrize(
    ("key", "near"),
    [
        ("contactt.eta", "contact.eta"),
        ("contact.etaa", "contact.eta"),
        ("material.layer1.E11", "material.layer1.E1"),
        ("plate.nx.x", "plate.nx"),
    ],
)
def test_unknown_override_names_the_nearest_key(key, near):
    with pytest.raises(InputError) as err:
        config.load("paper").with_overrides({key: 1})
    message = str(err.value)
    assert message.startswith(f"unknown key {key!r}") and f"did you mean {near!r}?" in message
    assert "\n" not in message


def test_override_of_a_table_or_a_bad_value():
    with pytest.raises(InputError, match="'contact' is a table"):
        config.load("paper").with_overrides({"contact": 1})
    with pytest.raises(InputError, match=r"contact\.eta = -1\.0: must be > 0"):
        config.load("paper").with_overrides({"contact.eta": -1.0})


def test_the_solver_defaults_choose_by_size():
    """solver.linear and solver.grid_sequence default to "auto"; grid_sequence takes "auto" or a
    count, and refuses anything else in one line."""
    solver = config.load("paper")["solver"]
    assert (solver["linear"], solver["grid_sequence"]) == ("auto", "auto")
    assert (
        config.load("paper").with_overrides({"solver.grid_sequence": 3})["solver"]["grid_sequence"]
        == 3
    )
    doc = BASE.replace("[solver]\n", '[solver]\ngrid_sequence = "auto"\n', 1)
    assert config.loads(doc)["solver"]["grid_sequence"] == "auto"
    for bad, match in (
        ("fast", 'must be "auto" or an integer'),
        (-1, "must be >= 0"),
        (1.5, "must be an integer"),
        (True, 'must be "auto" or an integer'),
    ):
        with pytest.raises(InputError, match=f"solver.grid_sequence = .*{match}") as err:
            config.load("paper").with_overrides({"solver.grid_sequence": bad})
        assert "\n" not in str(err.value)


BASE = (ROOT / "solver" / "cases" / "paper-slip.toml").read_text()
pytestmark = pytest.mark.serial_only  # pure Python, nothing parallel: once is enough


def fast(n: int) -> settings:
    return settings(
        max_examples=n, deadline=None, database=None, suppress_health_check=list(HealthCheck)
    )


def _loads(text: str) -> None:
    """The property: success, or an InputError whose message is one non-empty line."""
    try:
        cfg = config.loads(text, source="fuzz.toml")
    except config.InputError as err:
        message = str(err)
        assert message and "\n" not in message.strip(), message
        return
    # a document that passes is a complete, checked configuration
    assert cfg["contact"]["eta"] > 0 and cfg["contact"]["mu"] >= 0
    assert cfg["plate"]["nx"] >= 1 and cfg["plate"]["ny"] >= 1
    for layer in (1, 2):
        assert config.layer_of(cfg.data, layer).knockdown > 0


# --- TOML text from Python values ----------------------------------------------------------------


def _quoted(text: str) -> str:
    """A TOML basic string: JSON's escapes are TOML's, except surrogates (dropped; astral
    characters stay unescaped) and DEL, which TOML wants escaped."""
    text = "".join(c for c in text if not 0xD800 <= ord(c) <= 0xDFFF)
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(key: str) -> str:
    return _quoted(key)  # a quoted key is valid TOML whatever it contains


class _Raw(str):
    """A literal emitted as is (a TOML date-time)."""


def _value(v) -> str:
    if isinstance(v, _Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _quoted(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    return str(v)  # a TOML date-time literal


def _document(sections: dict) -> str:
    """Top-level scalars first, then one [table] per section; sub-tables are inline tables."""
    top = [f"{_key(k)} = {_value(v)}" for k, v in sections.items() if not isinstance(v, dict)]
    rest = []
    for name, body in sections.items():
        if isinstance(body, dict):
            rest.append(f"[{_key(name)}]")
            rest += [f"{_key(k)} = {_value(v)}" for k, v in body.items()]
    return "\n".join(top + rest) + "\n"


# --- strategies ------------------------------------------------------------------------------

_numbers = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.0, -0.0, 1e-300, 1e300, 2**63, 0.5, 34, 19, 1.87, 0.3]),
)
_scalars = st.one_of(
    _numbers,
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["quadrilateral", "triangle", "regularised", "clamped", "loaded", "free"]),
    st.datetimes().map(lambda d: _Raw(d.isoformat())),
)


def _leaf_values():
    return st.one_of(
        _scalars,
        st.lists(_scalars, max_size=3),
        st.dictionaries(st.text(max_size=4), _scalars, max_size=2),
    )


def _boundary_item():
    return st.fixed_dictionaries(
        {},
        optional={
            "boundary": st.sampled_from([*config.BOUNDARIES, "left", 3]),
            "layers": st.lists(st.sampled_from([1, 2, 3, 1.0, True, "1"]), max_size=3),
            "value": st.lists(
                st.one_of(_numbers, st.just("free"), st.text(max_size=3)), max_size=3
            ),
            "junk": _scalars,
        },
    )


def _section(name: str, schema: dict):
    keys = list(schema)
    leaves = {}
    for key in keys:
        spec = schema[key]
        if isinstance(spec, dict):
            leaves[key] = _section(f"{name}.{key}", spec)
        elif key in ("dirichlet", "traction"):
            leaves[key] = st.lists(_boundary_item(), max_size=3)
        else:
            leaves[key] = _leaf_values()
    junk = st.dictionaries(
        st.one_of(
            st.sampled_from([k + "x" for k in keys] + [k.upper() for k in keys]),
            st.text(max_size=8),
        ),
        _leaf_values(),
        max_size=2,
    )
    return st.tuples(st.fixed_dictionaries({}, optional=leaves), junk).map(
        lambda t: {**t[0], **t[1]}
    )


_documents = st.tuples(
    st.fixed_dictionaries({}, optional={k: _section(k, v) for k, v in config.SCHEMA.items()}),
    st.dictionaries(st.text(max_size=8), _leaf_values(), max_size=2),
).map(lambda t: {**t[0], **t[1]})


def _paths(node: dict, prefix: tuple = ()) -> list[tuple]:
    out = []
    for key, value in node.items():
        out.append((*prefix, key))
        if isinstance(value, dict):
            out += _paths(value, (*prefix, key))
    return out


VALID = tomllib.loads(BASE)
PATHS = _paths(VALID) + [("loading", "dirichlet", 0, k) for k in ("boundary", "layers", "value")]
_junk_keys = st.one_of(
    st.sampled_from([p[-1] + "s" for p in PATHS if isinstance(p[-1], str)]), st.text(max_size=6)
)
_mutation = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(PATHS), _leaf_values()),
    st.tuples(st.just("delete"), st.sampled_from(PATHS), st.none()),
    st.tuples(st.just("junk"), st.sampled_from(PATHS), st.tuples(_junk_keys, _leaf_values())),
)


def _mutated(mutations: list) -> dict:
    doc = copy.deepcopy(VALID)
    for op, path, value in mutations:
        node = doc
        try:
            for key in path[:-1]:
                node = node[key]
            if op == "set":
                node[path[-1]] = value
            elif op == "delete":
                del node[path[-1]]
            elif isinstance(node, dict):
                node[value[0]] = value[1]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed the path
    return doc


@fast(1500)
@given(st.lists(_mutation, min_size=1, max_size=4))
def test_mutated_case(mutations: list) -> None:
    """paper-slip with a few leaves replaced by values of any type, removed, or junk added:
    every document reaches the checks of values and physics."""
    _loads(_document(_mutated(mutations)))


@fast(300)
@given(_documents)
def test_structured_documents(doc: dict) -> None:
    """Documents built from the schema's sections and keys, mixed with junk keys."""
    _loads(_document(doc))


@fast(1000)
@given(
    st.lists(
        st.tuples(st.integers(0, len(BASE)), st.integers(0, 6), st.text(max_size=6)),
        min_size=1,
        max_size=4,
    )
)
def test_edited_case(edits: list[tuple[int, int, str]]) -> None:
    """paper-slip.toml with random characters deleted and inserted."""
    text = BASE
    for at, cut, insert in edits:
        text = text[:at] + insert + text[at + cut :]
    _loads(text)


@fast(500)
@given(st.text(max_size=200))
def test_arbitrary_text(text: str) -> None:
    _loads(text)


@pytest.mark.parametrize(
    "text",
    [
        "a = " + "[" * 5000 + "]" * 5000,  # deeper than Python's recursion limit
        "[material.layer1]\nwavelength = 1e-200\namplitude = 1e200\n",  # overflow in kappa
        "[material.layer1]\nE1 = 1e308\nE2 = 1e-308\n",
        "[plate]\nnx = 1e300\n",
        "[[loading.dirichlet]]\nboundary = 'loaded'\nlayers = [1.0]\nvalue = [5, 0]\n",
        "[solver.petsc]\nsnes_max_it = nan\n",
        "[solver.petsc]\nsnes_max_it = 1979-05-27\n",
        "plate = 3\n",
        "[loading]\ndirichlet = 3\n",
        "\x00",
    ],
)
def test_known_hard_documents(text: str) -> None:
    """Documents that once escaped as OverflowError, RecursionError or a wrong type."""
    with pytest.raises(config.InputError):
        config.loads(text)


def test_random_overrides() -> None:
    """The command-line path: with_overrides of any number on every overridable key."""
    base = config.load("paper-slip")
    rng = random.Random(7)
    values = [0.0, -1.0, math.nan, math.inf, -math.inf, 1e300, 1e-300, 3.0, 10**40]
    keys = ["material.theta", "contact.eta", "contact.mu", "contact.eps", "plate.nx", "plate.ny"]
    for _ in range(300):
        key, value = rng.choice(keys), rng.choice(values)
        try:
            base.with_overrides({key: value})
        except config.InputError as err:
            assert key in str(err), (key, value, str(err))
