"""summary.json follows the JSON Schema shipped in the package (solver/summary.schema.json)."""

from __future__ import annotations

import copy
import datetime

import jsonschema
import pytest

from solver import config, provenance, simulation
from solver.nonlinear import ConvergenceError

SMALL = {"plate.nx": 8, "plate.ny": 4}


@pytest.fixture(scope="module")
def static() -> dict:
    cfg = config.load("paper-slip").with_overrides({**SMALL, "material.theta": 30.0})
    return simulation.run(cfg, quiet=True).summary


@pytest.fixture(scope="module")
def forming() -> dict:
    cfg = config.load("bias-extension").with_overrides({**SMALL, "forming.steps": 3})
    return simulation.run(cfg, quiet=True).summary


def test_the_schema_is_a_valid_json_schema():
    jsonschema.Draft202012Validator.check_schema(provenance.schema())


@pytest.mark.parametrize("kind", ["static", "forming"])
def test_summaries_follow_the_schema(kind, request):
    summary = request.getfixturevalue(kind)
    provenance.check(summary)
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


@pytest.mark.parametrize(
    "damage",
    [
        lambda s: s.pop("reactions"),
        lambda s: s.pop("schema_version"),
        lambda s: s.__setitem__("created", "yesterday"),
        lambda s: s["versions"].pop("petsc4py"),
        lambda s: s["reactions"]["loaded"].pop("y"),
        lambda s: s.__setitem__("slip_area_fraction", 1.5),
    ],
)
def test_a_damaged_summary_fails_the_check(static, damage):
    summary = copy.deepcopy(static)
    damage(summary)
    with pytest.raises(jsonschema.ValidationError):
        provenance.check(summary)
