"""The default study's figures the Validation page cites, from the report ``make demo`` writes.

``pstopt report`` writes ``report/numbers.json`` (the savings, the fuel of the paper's designs
and of the front under each engine-speed control, the dynamic verdicts); this keeps the
figures the page states: the front's fuel by name (``front-1`` for "front 1 (...)"), the best
design's fuel saving against the torque-converter machine and the dynamic agreement computed
from them, the savings, and when the report was written:

    make demo && python tools/demo_numbers.py > docs/data/demo.json

(an optional argument names another ``numbers.json``). The page cites them with
``<!-- pstopt:bench-value data/demo.json:KEY -->`` and ``<!-- pstopt:demo-fuel ... -->``.
"""

from __future__ import annotations

import datetime
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NUMBERS = ROOT / "results" / "paper-wheel-loader" / "report" / "numbers.json"
#: The report's top-level figures kept as they are.
KEPT = (
    "pareto_rows",
    "best_pst_energy_kj",
    "paper_pst_energy_kj",
    "paper_hst_energy_kj",
    "best_pst_saving_vs_paper_pst",
    "best_pst_saving_vs_paper_hst",
)


def design_key(label: str) -> str:
    """``front-1`` for the report's "front 1 (...)" or "front #1 (...)"; a design's name as it is."""
    front = re.match(r"front #?(\d+)", label)
    return f"front-{front.group(1)}" if front else label


def _percent(text: str) -> float:
    """A share from the report's "+0.29 %". [-]"""
    return float(text.replace("%", "").strip()) / 100.0


def demo_numbers(numbers: dict, written_utc: str = "") -> dict:
    """The figures the Validation page cites, from a report's ``numbers.json`` (written at
    ``written_utc``, ISO 8601)."""
    fuel: dict = {}
    for row in numbers["fuel"]:
        entry = fuel.setdefault(design_key(row["design"]), {"label": row["design"]})
        entry[row["control"]] = {
            "fuel_l": row["fuel_l"],
            "fuel_l_per_h": row["fuel_l_per_h"],
            "feasible": row["feasible"],
        }
    converter = fuel["paper-tc"]["converter"]["fuel_l"]
    best = fuel["front-1"]
    # the paper's designs' and paper-tc's own figures are other pages' (control, converter)
    fuel = {key: entry for key, entry in fuel.items() if key.startswith("front-")}
    dynamic = {
        design_key(row["design"]): {
            "quasistatic_kj": float(row["quasi-static E_CE [kJ]"]),
            "dynamic_kj": float(row["dynamic E_CE [kJ]"]),
            "difference": _percent(row["difference"]),
            "saving_vs_paper_pst": _percent(row["dynamic saving vs paper-pst"]),
            "verdict": row["dynamic verdict"],
        }
        for row in numbers["dynamic"]
    }
    fronts = [v for k, v in dynamic.items() if k.startswith("front-")]
    return {
        "command": "make demo && python tools/demo_numbers.py > docs/data/demo.json",
        "report_written_utc": written_utc,
        # the checkout's commit when extracted: the report's own where `make demo` ran on it
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
        ).stdout.strip(),
        **{key: numbers[key] for key in KEPT},
        "fuel": fuel,
        "best_pst_fuel_saving_vs_paper_tc": {
            control: 1.0 - best[control]["fuel_l"] / converter
            for control in ("paper", "best-speed", "dp")
        },
        "dynamic": dynamic,
        "dynamic_front_designs": len(fronts),
        "dynamic_front_largest_difference": max(abs(v["difference"]) for v in fronts),
    }


if __name__ == "__main__":
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else NUMBERS
    if not path.is_file():
        sys.exit(f"error: {path}: no report numbers (run `make demo` first)")
    written = datetime.datetime.fromtimestamp(path.stat().st_mtime, datetime.UTC)
    numbers = json.loads(path.read_text())
    print(json.dumps(demo_numbers(numbers, written.isoformat(timespec="seconds")), indent=1))
