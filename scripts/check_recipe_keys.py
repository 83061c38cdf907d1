#!/usr/bin/env python3
"""Check that every recipe key a plugin accepts is documented in the recipe reference.

Each entry of PLUGINS names a Rust struct that a recipe table deserialises into (the
sections' `Raw*` structs and each plugin's `params` struct) and the section of
docs/src/recipes.md that documents it: the heading, up to the next heading of the same or a
higher level. Every field of the struct (its serde name: `rename` is honoured; `flatten`ed
and `skip`ped fields are not keys) must appear in that section as `` `key` `` (in a table
row or the text). A field added to a struct without a line in the reference fails CI.

Usage: python3 scripts/check_recipe_keys.py [--root DIR]. Exit status 1 lists each
undocumented key as `struct (file) → section: key`. Python 3 standard library only.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

REFERENCE = "docs/src/recipes.md"

# (Rust file, struct, heading in docs/src/recipes.md that documents its keys)
PLUGINS = [
    ("framework/experiment/src/recipe/raw.rs", "RawExperiment", "## `[experiment]`"),
    ("framework/experiment/src/recipe/raw.rs", "RawEnv", "## `[env]`"),
    ("framework/experiment/src/recipe/raw.rs", "RawExpert", "## `[expert]`"),
    ("framework/experiment/src/recipe/raw.rs", "RawDemonstrations", "## `[demonstrations]`"),
    ("framework/experiment/src/recipe/raw.rs", "RawNoise", "## `[[noise]]` (1 to 100 entries)"),
    ("framework/experiment/src/recipe/raw.rs", "RawMethod", "## `[[methods]]` (1 to 100 entries)"),
    ("framework/experiment/src/recipe/raw.rs", "RawEvaluation", "## `[evaluation]`"),
    ("framework/experiment/src/recipe/raw.rs", "RawStudy", "## `[study]` (optional; used by `usn study`)"),
    ("framework/core/src/expert/dqn.rs", None, "## `[expert]`"),
    ("framework/core/src/noise/state_dependent.rs", "StateDependent", "## `[[noise]]` (1 to 100 entries)"),
    ("framework/core/src/noise/inverse_dynamics.rs", None, "## `[[noise]]` (1 to 100 entries)"),
    ("framework/core/src/uncertainty/scope.rs", None, "## `[[methods]]` (1 to 100 entries)"),
    ("framework/core/src/uncertainty/mc_dropout.rs", None, "## `[[methods]]` (1 to 100 entries)"),
    ("framework/core/src/dataset/npy.rs", None, "## `[demonstrations]`"),
    ("plugins/driving/src/lib.rs", None, "## `[demonstrations]`"),
    ("plugins/driving/src/carla.rs", None, "## `[demonstrations]`"),
    ("plugins/gym/src/minari.rs", None, "## `[demonstrations]`"),
    ("plugins/bc/src/lib.rs", None, "### BC `params`"),
    ("plugins/bcq/src/params.rs", "BcqParams", "### BCQ `params` (`learner = \"bcq\"`, and UWAC's first part)"),
    ("plugins/bcq/src/params.rs", "UwacParams", "### UWAC `params` (`learner = \"uwac\"`)"),
    ("plugins/gail/src/params.rs", None, "### GAIL `params` (`learner = \"gail\"`, and `ril-co`, `sail-soft`)"),
    ("plugins/cil/src/params.rs", None, "### CIL `params` (`learner = \"cil\"`)"),
]

STRUCT = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?struct\s+(\w+)")
FIELD = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?(r#)?([a-z_][a-z0-9_]*)\s*:(?!:)\s*(.*)")
RENAME = re.compile(r'rename\s*=\s*"([^"]+)"')


def structs(path: Path) -> dict[str, tuple[bool, list[str]]]:
    """struct name → (has deny_unknown_fields, its serde keys), for the file's structs."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out: dict[str, tuple[bool, list[str]]] = {}
    i = 0
    while i < len(lines):
        m = STRUCT.match(lines[i])
        if not m or "{" not in lines[i] or lines[i].rstrip().endswith("}"):
            i += 1
            continue
        attrs = []
        j = i - 1
        while j >= 0 and (lines[j].strip().startswith(("#[", "///", "//")) or lines[j].strip() == ""):
            if lines[j].strip() == "":
                break
            attrs.append(lines[j])
            j -= 1
        deny = any("deny_unknown_fields" in a for a in attrs)
        # The recipe sections' Raw* structs are read by hand, not by serde: their keys are the
        # fields that hold a value with its span; the others (`span`, `broken`) are bookkeeping.
        serde = any("Deserialize" in a for a in attrs)
        keys: list[str] = []
        depth = lines[i].count("{") - lines[i].count("}")
        pending: list[str] = []
        i += 1
        while i < len(lines) and depth > 0:
            line = lines[i]
            stripped = line.strip()
            if depth == 1 and stripped.startswith("#["):
                pending.append(stripped)
            elif depth == 1 and not stripped.startswith("//"):
                f = FIELD.match(line)
                if f:
                    attr = " ".join(pending)
                    is_key = serde or f.group(3).startswith(("Option<Spanned", "Spanned"))
                    if is_key and "flatten" not in attr and not re.search(r"\bskip\b", attr):
                        r = RENAME.search(attr)
                        keys.append(r.group(1) if r else f.group(2))
                    pending = []
            depth += line.count("{") - line.count("}")
            i += 1
        out[m.group(1)] = (deny, keys)
    return out


def section(text: str, heading: str) -> str | None:
    lines = text.splitlines()
    level = len(heading) - len(heading.lstrip("#"))
    for i, line in enumerate(lines):
        if line.strip() == heading:
            body = []
            for nxt in lines[i + 1:]:
                h = re.match(r"^(#{1,6})\s", nxt)
                if h and len(h.group(1)) <= level:
                    break
                body.append(nxt)
            return "\n".join(body)
    return None


def main() -> int:
    p = argparse.ArgumentParser(description="Check that every recipe key is documented.")
    p.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent)
    root = p.parse_args().root
    reference = (root / REFERENCE).read_text(encoding="utf-8")
    problems, checked = [], 0
    for file, name, heading in PLUGINS:
        path = root / file
        if not path.exists():
            problems.append(f"{file}: missing (update PLUGINS in scripts/check_recipe_keys.py)")
            continue
        found = structs(path)
        if name is None:
            candidates = [n for n, (deny, _) in found.items() if deny]
            if len(candidates) != 1:
                problems.append(f"{file}: expected one struct with deny_unknown_fields, found {candidates}; name it in PLUGINS")
                continue
            name = candidates[0]
        if name not in found:
            problems.append(f"{file}: no struct {name} (update PLUGINS in scripts/check_recipe_keys.py)")
            continue
        body = section(reference, heading)
        if body is None:
            problems.append(f"{REFERENCE}: no heading `{heading}` (documents {name} of {file})")
            continue
        for key in found[name][1]:
            checked += 1
            if f"`{key}`" not in body and f"`{key} " not in body and f"`{key}=" not in body:
                problems.append(f"{name} ({file}) → {heading}: `{key}` is not documented")
    if problems:
        print(f"{len(problems)} problem(s) with the recipe reference:", file=sys.stderr)
        for pr in problems:
            print(f"  {pr}", file=sys.stderr)
        return 1
    print(f"check_recipe_keys: {checked} keys of {len(PLUGINS)} structs, each documented in {REFERENCE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
