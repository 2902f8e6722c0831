"""The figures the Validation page cites of a study's report: ``make demo``'s default study
(``docs/data/demo.json``) and ``make demo-architectures``' (``docs/data/architectures.json``).

``pstopt report`` writes ``report/numbers.json`` (the savings, the fuel of the paper's designs
and of the front under each engine-speed control, the dynamic verdicts, and over more than one
architecture family each family's best with its dynamic check per cycle); this keeps the
figures the page states: the front's fuel by name (``front-1`` for "front 1 (...)"), the best
design's fuel saving against the torque-converter machine and the dynamic agreement computed
from them, the savings, the families, and when the report was written:

    make demo && python tools/demo_numbers.py > docs/data/demo.json
    make demo-architectures && python tools/demo_numbers.py architectures \
        > docs/data/architectures.json

The page cites them with ``<!-- pstopt:bench-value data/demo.json:KEY -->``,
``<!-- pstopt:demo-fuel ... -->`` and ``<!-- pstopt:architecture-families -->``.
"""

from __future__ import annotations

import datetime
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The studies whose reports the docs cite: the command that writes each, the file it feeds
#: and whether the page cites its families (:func:`architecture_numbers`).
STUDIES = {
    "paper-wheel-loader": ("make demo", "demo.json", False),
    "architectures": ("make demo-architectures", "architectures.json", True),
}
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


def demo_numbers(numbers: dict, written_utc: str = "", study: str = "paper-wheel-loader") -> dict:
    """The figures the Validation page cites, from ``study``'s report's ``numbers.json``
    (written at ``written_utc``, ISO 8601)."""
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
    make, out, families = STUDIES[study]
    argument = "" if study == "paper-wheel-loader" else f" {study}"
    return {
        "command": f"{make} && python tools/demo_numbers.py{argument} > docs/data/{out}",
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
        **(architecture_numbers(numbers["architecture_study"]) if families else {}),
    }


def architecture_numbers(study: dict) -> dict:
    """The architectures study's figures: each family's best by family name (in the report's
    order, best first), each architecture's best, the front's families, and over every family's
    best and cycle the largest dynamic difference [-] and speed error [km/h], and whether each
    run followed its cycle within every limit."""
    families = {f["family"]: f for f in study["families"]}
    checks = [c for f in families.values() for c in f["dynamic"].values()]
    return {
        "architecture_study": {
            **study,
            "families": families,
            "pareto_families": " and ".join(study["pareto_families"]),
        },
        "architecture_dynamic_largest_difference": max(
            (abs(c["difference"]) for c in checks if c["completed"]), default=None
        ),
        "architecture_dynamic_largest_rms_kmh": max(c["tracking_rms_kmh"] for c in checks),
        "architecture_dynamic_all_feasible": all(c["feasible"] for c in checks),
    }


if __name__ == "__main__":
    study = sys.argv[1] if len(sys.argv) > 1 else "paper-wheel-loader"
    if study not in STUDIES:
        sys.exit(f"error: {study}: not a study the docs cite (one of {', '.join(STUDIES)})")
    path = ROOT / "results" / study / "report" / "numbers.json"
    if not path.is_file():
        sys.exit(f"error: {path}: no report numbers (run `{STUDIES[study][0]}` first)")
    written = datetime.datetime.fromtimestamp(path.stat().st_mtime, datetime.UTC)
    numbers = json.loads(path.read_text())
    print(json.dumps(demo_numbers(numbers, written.isoformat(timespec="seconds"), study), indent=1))
