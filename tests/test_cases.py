"""The shipped cases end to end, through the command line: the README's main command, the
stick/slip finding, and serial against 2-rank runs.  These spawn processes: serial_only."""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, cli, mpirun

from solver import config

pytestmark = pytest.mark.serial_only

PAPER_KAPPA = 0.812248  # reported by Koko (§5.3)
EPS = config.load("paper")["contact"]["eps"]  # ε of eq. (21), the stick/slip threshold


def launcher(*args: str) -> subprocess.CompletedProcess:
    """``<repo>/warpweft ARGS``, the README's command (it runs the program directly where
    DOLFINx imports, as inside the container)."""
    return subprocess.run(
        [str(ROOT / "warpweft"), *args], capture_output=True, text=True, timeout=600, cwd=ROOT
    )


def summary_of(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def readme_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``./warpweft run paper`` and ``paper-slip`` at θ = 30° and 45°, on the paper's mesh."""
    runs = {}
    for key, args in (
        ("paper", ["paper"]),
        ("slip30", ["paper-slip", "--theta", "30"]),
        ("slip45", ["paper-slip", "--theta", "45"]),
    ):
        out = tmp_path_factory.mktemp(key)
        proc = launcher("run", *args, "--out", str(out))
        runs[key] = (proc, out)
    return runs


def test_readme_main_command(readme_runs: dict[str, Any]) -> None:
    proc, out = readme_runs["paper"]
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    assert s["converged"] is True
    assert [round(k, 6) for k in s["kappa"]] == [PAPER_KAPPA, PAPER_KAPPA]
    assert 1 <= s["outer_iterations"] <= 5
    steps = [int(m) for m in re.findall(r"^outer\s+(\d+):", proc.stdout, flags=re.MULTILINE)]
    assert steps == list(range(1, s["outer_iterations"] + 1))  # one progress line per step
    assert len(s["newton_iterations"]) == s["outer_iterations"]
    assert (out / "fields.xdmf").is_file()
    assert s["parameters"]["plate"]["nx"] == 34 and s["parameters"]["plate"]["ny"] == 19


def test_paper_data_stick_everywhere(readme_runs: dict[str, Any]) -> None:
    """With the printed η = 1870 MPa the layers stick: |u¹ − u²| stays far below ε."""
    _, out = readme_runs["paper"]
    s = summary_of(out)
    assert s["max_slip"] < 1e-2 * EPS
    assert s["slip_area_fraction"] == 0.0


@pytest.mark.parametrize("key", ["slip30", "slip45"])
def test_paper_slip_slides_on_a_visible_part(readme_runs: dict[str, Any], key: str) -> None:
    proc, out = readme_runs[key]
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    assert s["converged"] is True
    assert s["slip_area_fraction"] > 0.05
    assert s["slip_area_fraction"] < 1.0  # stick and slip coexist
    assert s["max_slip"] > 100 * EPS


# --- serial against 2 ranks ---------------------------------------------------------------------

# Not compared: wall-clock times, the rank count, and the final Newton residual of each outer
# step, which is round-off below the tolerance and so depends on the partition.
# timings (keys ending in _s), memory, creation time, rank count, and |F| at round-off
SKIP = re.compile(r"(^|\.)(ranks|\w*_s|residual|peak_memory_mb|created)$")
ROUND_OFF = 1e-13  # two figures both this close to 0 are zero (e.g. a misalignment of 1e-16)


def numeric_leaves(node: Any, path: str = "") -> dict[str, float]:
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list):
        items = ((str(i), v) for i, v in enumerate(node))
    else:
        if isinstance(node, bool) or not isinstance(node, int | float):
            return {}
        return {path: node}
    out: dict[str, float] = {}
    for key, value in items:
        out.update(numeric_leaves(value, f"{path}.{key}" if path else key))
    return out


def test_serial_and_two_ranks_agree(tmp_path: Path) -> None:
    args = ["run", "paper-slip", "--theta", "30", "--nx", "17", "--ny", "10"]
    serial = cli(*args, "--out", str(tmp_path / "serial"))
    assert serial.returncode == 0, serial.stderr
    parallel = mpirun(2, *args, "--out", str(tmp_path / "two"))
    assert parallel.returncode == 0, parallel.stderr
    a, b = summary_of(tmp_path / "serial"), summary_of(tmp_path / "two")
    assert (a["ranks"], b["ranks"]) == (1, 2)
    assert a["converged"] is True and b["converged"] is True
    assert a["slip_area_fraction"] > 0.05  # a sliding case: the nonlinear path is exercised
    leaves_a, leaves_b = numeric_leaves(a), numeric_leaves(b)
    assert leaves_a.keys() == leaves_b.keys()
    compared = [k for k in leaves_a if not SKIP.search(k)]
    assert len(compared) > 20
    bad = {
        k: (leaves_a[k], leaves_b[k])
        for k in compared
        if not (
            math.isclose(leaves_a[k], leaves_b[k], rel_tol=1e-8, abs_tol=0.0)
            or max(abs(leaves_a[k]), abs(leaves_b[k])) <= ROUND_OFF
        )
    }
    assert not bad, f"serial and 2-rank summaries differ: {bad}"
