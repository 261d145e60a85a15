"""Gather the defaults' measurements of issue #30 item 1 into benchmarks/defaults.json.

``python3 benchmarks/defaults_record.py LARGE.json SMALL.json [...]``: the ``warpweft bench``
result files (benchmarks/run.py) of the runs without solver settings (paper-default,
slip-default) beside the pinned paths, and benchmarks/defaults_bit_for_bit.json; writes each
file's command, the targets the issue states and whether each is met.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(paths: list[str]) -> int:
    out: dict = {"description": __doc__.splitlines()[0], "runs": [], "targets": {}}
    for path in paths:
        data = json.loads(Path(path).read_text())
        keep = ("run", "nx", "ny", "dofs", "solve_s", "setup_s", "newton_iterations")
        out["runs"].append(
            {
                "command": data.get("command"),
                "started": data.get("started"),
                "load_average_at_start": data["machine"]["load_average_at_start"],
                "results": [
                    {
                        **{k: r.get(k) for k in keep},
                        "linear_solver": (r.get("linear_solver") or {}).get("kind"),
                        "grid_sequence_used": (r.get("grid_sequence") or {}).get("used"),
                        **(
                            {"repeats_solve_s": r["repeats_solve_s"]}
                            if "repeats_solve_s" in r
                            else {}
                        ),
                    }
                    for r in data["results"]
                    if "error" not in r
                ],
                "targets": {k: v for k, v in data.get("targets", {}).items() if "default" in k},
            }
        )
        t = data.get("targets", {})
        for mesh, ratio in t.get("slip-default_over_floor", {}).items():
            if mesh == "816x456":
                out["targets"]["slip-default 816x456 <= 5x floor"] = {
                    "ratio": ratio,
                    "met": ratio <= 5,
                }
        for mesh, ratio in t.get("paper-default_over_floor", {}).items():
            if mesh == "816x456":
                out["targets"]["paper-default 816x456 <= 1.5x floor"] = {
                    "ratio": ratio,
                    "met": ratio <= 1.5,
                }
        for run in ("paper-default", "slip-default"):
            for mesh, v in t.get(f"{run}_over_faster_path", {}).items():
                if v["dofs"] < 100_000:
                    name = f"{run} {mesh} <= 1.1x the faster path ({Path(path).name})"
                    out["targets"][name] = {
                        "ratio": v["ratio"],
                        "faster": v["faster"],
                        "chose": v["chose"],
                        "met": v["ratio"] <= 1.1,
                    }
    bits = HERE / "defaults_bit_for_bit.json"
    if bits.is_file():
        b = json.loads(bits.read_text())
        out["bit_for_bit"] = {c: v["differ"] == 0 for c, v in b["cases"].items()}
    (HERE / "defaults.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out["targets"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
