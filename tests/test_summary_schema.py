"""summary.json follows the JSON Schema shipped in the package (solver/summary.schema.json):
every shipped case's summary (and those of --adapt and --grid-sequence) validates, every key it
holds is declared there, and a key the schema does not know is refused."""

from __future__ import annotations

import copy
import datetime
import math

import jsonschema
import pytest

from solver import adaptivity, config, provenance, simulation
from solver.nonlinear import ConvergenceError

SMALL = {"plate.nx": 8, "plate.ny": 4}
# each shipped case on a small mesh, with few load steps (the draping one as tests/test_draping)
CASE_OVERRIDES = {
    "hemisphere": {"plate.nx": 11, "plate.ny": 11, "forming.steps": 2, "draping.stroke": 4.0},
}


def _small(case: str) -> config.Config:
    cfg = config.load(case)
    overrides = dict(CASE_OVERRIDES.get(case, SMALL))
    if cfg["forming"]["steps"] >= 1:
        overrides.setdefault("forming.steps", min(3, cfg["forming"]["steps"]))
    return cfg.with_overrides(overrides)


@pytest.fixture(scope="module")
def static() -> dict:
    cfg = config.load("paper-slip").with_overrides({**SMALL, "material.theta": 30.0})
    return simulation.run(cfg, quiet=True).summary


@pytest.fixture(scope="module")
def forming() -> dict:
    cfg = config.load("bias-extension").with_overrides({**SMALL, "forming.steps": 3})
    return simulation.run(cfg, quiet=True).summary


@pytest.fixture(scope="module", params=config.known_cases())
def shipped(request) -> dict:
    """The summary of each case of solver/cases, small."""
    return simulation.run(_small(request.param), quiet=True).summary


def test_the_schema_is_a_valid_json_schema():
    jsonschema.Draft202012Validator.check_schema(provenance.schema())


def undeclared(value, schema: dict, path: str = "") -> list[str]:
    """The keys of ``value`` (recursively) that ``schema`` does not declare: in an object whose
    schema lists ``properties``, each key must be one of them (or match additionalProperties
    given as a schema, as the per-boundary ``reactions``)."""
    found: list[str] = []
    if isinstance(value, dict):
        props = schema.get("properties")
        extra = schema.get("additionalProperties")
        for key, item in value.items():
            if props is not None and key in props:
                found += undeclared(item, props[key], f"{path}.{key}")
            elif isinstance(extra, dict):
                found += undeclared(item, extra, f"{path}.{key}")
            elif props is not None and key not in props:
                found.append(f"{path}.{key}")
    elif isinstance(value, list) and isinstance(schema.get("items"), dict):
        for k, item in enumerate(value[:3]):
            found += undeclared(item, schema["items"], f"{path}[{k}]")
    return found


def test_every_shipped_case_s_summary_follows_the_schema(shipped):
    provenance.check(shipped)
    assert shipped["converged"] is True
    assert not undeclared(shipped, provenance.schema())


def test_adapted_and_sequenced_summaries_follow_the_schema():
    cfg = config.load("paper-slip").with_overrides({**SMALL, "material.theta": 30.0})
    adapted = adaptivity.run(cfg, quiet=True, tol=1e-6, max_dofs=400, max_levels=2).summary
    sequenced = simulation.run(
        cfg.with_overrides({"plate.nx": 16, "plate.ny": 8, "solver.grid_sequence": 1}), quiet=True
    ).summary
    for summary, block in ((adapted, "adaptivity"), (sequenced, "grid_sequence")):
        summary = provenance.stamp(summary)
        assert block in summary
        provenance.check(summary)
        assert not undeclared(summary, provenance.schema()), block


@pytest.mark.parametrize("kind", ["static", "forming"])
def test_summaries_follow_the_schema(kind, request):
    summary = request.getfixturevalue(kind)
    provenance.check(summary)
    assert not undeclared(summary, provenance.schema())
    assert list(summary)[:3] == ["schema_version", "versions", "created"]
    assert summary["schema_version"] == provenance.SCHEMA_VERSION
    assert set(summary["versions"]) == {
        "warpweft",
        "dolfinx",
        "petsc",
        "petsc4py",
        "gmsh",
        "python",
    }
    created = datetime.datetime.fromisoformat(summary["created"])
    assert created.utcoffset() == datetime.timedelta(0)
    age = datetime.datetime.now(datetime.UTC) - created
    assert datetime.timedelta(0) <= age < datetime.timedelta(hours=1)


def test_the_schema_declares_the_slip_measures(static):
    """The counts beside slip_area_fraction (docs/convergence.md) are declared, with ranges."""
    props = provenance.schema()["properties"]
    for key in ("clear_slip_area_fraction", "active_area_fraction", "slip_area_fraction"):
        assert props[key]["maximum"] == 1, key
        assert 0 <= static[key] <= 1, key
    assert static["clear_slip_threshold_mm"] == pytest.approx(10 * static["parameters"]["contact"]["eps"])
    assert not math.isnan(static["max_slip"])


def test_reactions_by_boundary_name(static):
    reactions = static["reactions"]
    assert set(reactions) == {"clamped", "loaded", "bottom", "top"}
    assert reactions["loaded"] == static["reaction_right"]
    assert reactions["clamped"] == static["reaction_left"]
    assert reactions["loaded"]["x"] > 0
    # equilibrium: the pull on Γ1 is held by Γ0 (bottom and top are free but for the corners)
    assert reactions["loaded"]["x"] == pytest.approx(-reactions["clamped"]["x"], rel=1e-6)


def test_the_failure_summary_follows_the_schema(comm):
    cfg = config.load("paper")
    err = ConvergenceError("Newton did not converge", [{"outer": 1, "reason": "DIVERGED_MAX_IT"}])
    summary = simulation.failure_summary(cfg, err, comm=comm)
    provenance.check(summary)
    assert summary["converged"] is False
    assert not undeclared(summary, provenance.schema())


@pytest.mark.parametrize(
    "damage",
    [
        lambda s: s.pop("reactions"),
        lambda s: s.pop("schema_version"),
        lambda s: s.__setitem__("created", "yesterday"),
        lambda s: s["versions"].pop("petsc4py"),
        lambda s: s["reactions"]["loaded"].pop("y"),
        lambda s: s.__setitem__("slip_area_fraction", 1.5),
        lambda s: s.__setitem__("clear_slip_area_fraction", -0.1),
        lambda s: s.__setitem__("an_unknown_key", 1.0),  # unknown top-level keys are refused
        lambda s: s["coulomb"].__setitem__("an_unknown_key", 1.0),
        lambda s: s["pressure_coupling"].__setitem__("used", "neither"),
    ],
)
def test_a_damaged_summary_fails_the_check(static, damage):
    summary = copy.deepcopy(static)
    damage(summary)
    with pytest.raises(jsonschema.ValidationError):
        provenance.check(summary)


def test_a_damaged_draping_block_fails_the_check(static):
    summary = copy.deepcopy(static)
    summary["draping"] = {"punch_stroke_mm": [1.0]}  # the rest of the block is missing
    with pytest.raises(jsonschema.ValidationError):
        provenance.check(summary)
