#!/usr/bin/env python3
"""Write the README's results tables from the runs' own files, so that they cannot drift.

README.md marks each generated table with two HTML comments (invisible on GitHub):

    <!-- table:cartpole-bc noise=symmetric -->
    …generated lines…
    <!-- /table -->

`table:NAME` reads `runs/NAME/summary.csv` (the file `usn run` and `usn report` write; a
marker may name another folder with `run=DIR`, relative to the repository root) and writes,
for the noise entry `noise=LABEL` (default: the first in the file), one row per method and
one column per noise rate: `mean ± std` over seeds as summary.md rounds them (one decimal;
the mean alone for one seed, `—` for no finished trial). With `part=tell` the marker copies
instead that noise entry's table of the section "Can this table tell?" from the run's
`summary.md` (per ε: seeds, headroom, comparisons resolved, MDD and the verdict, as the report
computed them). Everything between the markers is replaced; nothing else in the README
changes.

Usage:
    python3 scripts/readme_table.py            # rewrite README.md from the runs
    python3 scripts/readme_table.py --check    # exit 1 (with a diff) if README.md differs
Options: --readme FILE (default README.md at the repository root), --root DIR.
Exit status 2 when a run's summary.csv is missing or unreadable (run the recipe first).
Python 3 standard library only.
"""

from __future__ import annotations

import argparse
import csv
import difflib
import math
import re
import sys
from pathlib import Path

MARKER = re.compile(r"^<!-- table:(?P<name>[A-Za-z0-9_.-]+)(?P<opts>(?:\s+[a-z]+=\S+)*)\s*-->\s*$")
END = "<!-- /table -->"


class Missing(Exception):
    pass


def cell(mean: float, std: float, n: int) -> str:
    if n == 0 or math.isnan(mean):
        return "—"
    if n == 1:
        return f"{mean:.1f}"
    return f"{mean:.1f} ± {std:.1f}"


def table(csv_path: Path, noise: str | None) -> list[str]:
    try:
        with csv_path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise Missing(f"{csv_path}: {e.strerror}; run the recipe first (usn run …)") from e
    need = {"noise", "epsilon", "method", "mean", "std", "n"}
    if not rows or not need <= set(rows[0]):
        raise Missing(f"{csv_path}: not a usn summary.csv (columns {sorted(need)})")
    noises = list(dict.fromkeys(r["noise"] for r in rows))
    label = noise or noises[0]
    if label not in noises:
        raise Missing(f"{csv_path}: no noise entry `{label}` (it has {', '.join(noises)})")
    rows = [r for r in rows if r["noise"] == label]
    rates = list(dict.fromkeys(r["epsilon"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    by = {(r["method"], r["epsilon"]): r for r in rows}
    out = [
        f"| {label} | " + " | ".join(f"ε = {e}" for e in rates) + " |",
        "|---|" + "---|" * len(rates),
    ]
    for m in methods:
        cells = []
        for e in rates:
            r = by.get((m, e))
            cells.append("—" if r is None else cell(float(r["mean"]), float(r["std"]), int(r["n"])))
        name = m.replace("|", "\\|")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out


def tell(md_path: Path, noise: str | None) -> list[str]:
    try:
        lines = md_path.read_text(encoding="utf-8").split("\n")
    except OSError as e:
        raise Missing(f"{md_path}: {e.strerror}; run the recipe first (usn run …)") from e
    try:
        start = next(i for i, l in enumerate(lines) if l.startswith("## Can this table tell?"))
    except StopIteration:
        raise Missing(f"{md_path}: no section \"Can this table tell?\" (report it with this usn)") from None
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    section = lines[start:end]
    heads = [i for i, l in enumerate(section) if l.startswith("### ")]
    if not heads:
        raise Missing(f"{md_path}: \"Can this table tell?\" has no noise entries")
    labels = [section[i][4:].strip() for i in heads]
    label = noise or labels[0]
    if label not in labels:
        raise Missing(f"{md_path}: no noise entry `{label}` in \"Can this table tell?\" (it has {', '.join(labels)})")
    i = heads[labels.index(label)] + 1
    while i < len(section) and not section[i].startswith("|"):
        i += 1
    out = []
    while i < len(section) and section[i].startswith("|"):
        out.append(section[i])
        i += 1
    if not out:
        raise Missing(f"{md_path}: no table for `{label}` in \"Can this table tell?\"")
    return out


def render(text: str, root: Path) -> str:
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        m = MARKER.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        opts = dict(o.split("=", 1) for o in m.group("opts").split())
        unknown = set(opts) - {"noise", "run", "part"}
        if unknown:
            raise Missing(f"marker `{lines[i]}`: unknown option(s) {sorted(unknown)}")
        try:
            end = lines.index(END, i + 1)
        except ValueError:
            raise Missing(f"marker `{lines[i]}` has no closing `{END}`") from None
        run = root / opts.get("run", f"runs/{m.group('name')}")
        out.append(lines[i])
        part = opts.get("part", "table")
        if part == "table":
            out += table(run / "summary.csv", opts.get("noise"))
        elif part == "tell":
            out += tell(run / "summary.md", opts.get("noise"))
        else:
            raise Missing(f"marker `{lines[i]}`: part must be `table` or `tell`, got `{part}`")
        out.append(END)
        i = end + 1
    return "\n".join(out)


def main() -> int:
    root_default = Path(__file__).resolve().parent.parent
    p = argparse.ArgumentParser(description="Write the README's results tables from the runs' summary.csv.")
    p.add_argument("--check", action="store_true", help="only compare; exit 1 if README.md differs")
    p.add_argument("--root", type=Path, default=root_default)
    p.add_argument("--readme", type=Path, default=None)
    a = p.parse_args()
    readme = a.readme or a.root / "README.md"
    old = readme.read_text(encoding="utf-8")
    try:
        new = render(old, a.root)
    except Missing as e:
        print(f"readme_table: {e}", file=sys.stderr)
        return 2
    if a.check:
        if new != old:
            sys.stdout.writelines(
                difflib.unified_diff(old.splitlines(True), new.splitlines(True), str(readme), "from the runs")
            )
            print(f"readme_table: {readme} differs from the runs; run scripts/readme_table.py", file=sys.stderr)
            return 1
        print(f"readme_table: {readme} matches the runs")
        return 0
    if new != old:
        readme.write_text(new, encoding="utf-8")
        print(f"readme_table: {readme} rewritten from the runs")
    else:
        print(f"readme_table: {readme} already matches the runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
