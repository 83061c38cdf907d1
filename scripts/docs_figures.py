#!/usr/bin/env python3
"""Copy the figures the guide shows from the runs that drew them, so that they cannot drift.

Each line of FIGURES names a figure of a run's folder (`runs/<run>/figures/<file>`, written by
`usn run` / `usn report`) and the name it has under docs/src/figures/. A run that is not on
disk is skipped with a line saying which recipe makes it.

Usage:
    python3 scripts/docs_figures.py            # copy every figure whose run exists
    python3 scripts/docs_figures.py --check    # exit 1 if a copied figure differs from its run
Python 3 standard library only.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

# (run folder under runs/, figure in its figures/, name under docs/src/figures/)
FIGURES = [
    ("cartpole-bc", "box_symmetric.svg", "cartpole-bc-box-symmetric.svg"),
    ("cartpole-bc", "curves_symmetric.svg", "cartpole-bc-curves-symmetric.svg"),
    ("cartpole-gail", "learner_curves_symmetric.svg", "cartpole-gail-learner-curves-symmetric.svg"),
    ("lunarlander-selection-study", "box_symmetric.svg", "lunarlander-selection-box-symmetric.svg"),
    (
        "lunarlander-selection-study",
        "box_state-dependent.svg",
        "lunarlander-selection-box-state-dependent.svg",
    ),
]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of copying")
    parser.add_argument("--root", default=Path(__file__).resolve().parent.parent, type=Path)
    args = parser.parse_args()
    differ = 0
    for run, figure, name in FIGURES:
        source = args.root / "runs" / run / "figures" / figure
        target = args.root / "docs" / "src" / "figures" / name
        if not source.is_file():
            print(f"docs_figures: skipped {name}: run examples/recipes/{run}.toml first "
                  f"({source.relative_to(args.root)} is missing)")
            continue
        if args.check:
            if not target.is_file() or target.read_bytes() != source.read_bytes():
                print(f"docs_figures: {target.relative_to(args.root)} differs from "
                      f"{source.relative_to(args.root)}")
                differ += 1
        else:
            shutil.copyfile(source, target)
            print(f"docs_figures: {target.relative_to(args.root)} from {source.relative_to(args.root)}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
