#!/usr/bin/env python3
"""Check that every relative link and image in README.md and docs/ resolves.

Scans README.md, examples/recipes/README.md and every docs/**/*.md (the built book,
docs/book/, is skipped) for
Markdown links and images (`[text](target)`, `![alt](target)`, reference definitions
`[id]: target`), HTML `href`/`src` attributes and mdBook `{{#include path}}` directives,
outside fenced code blocks and inline code. A target is broken when:

- its file or folder does not exist (relative to the file that links it);
- it points outside the repository (a clone has nothing there, e.g. a sibling folder);
- it has an anchor (`file.md#part`, or `#part` in the same file) and that Markdown file has
  no heading (or explicit `id`) with that anchor. Anchors are computed as mdBook does for
  files under docs/ and as GitHub does for README.md.

It also fails when a chapter under docs/src/ is not listed in docs/src/SUMMARY.md (mdBook
would silently leave it out). Links with a scheme (`https:`, `mailto:` …) are not checked.

Usage: python3 scripts/check_links.py [--root DIR]. Exit status 1 lists every broken link
as `file:line: target: why`.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import unicodedata
from pathlib import Path
from urllib.parse import unquote

FENCE = re.compile(r"^\s{0,3}(```+|~~~+)")
INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1")
# [text](target) and ![alt](target); text may hold one level of brackets (e.g. `[`x`]`).
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^()\s]*(?:\([^()\s]*\)[^()\s]*)*)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)")
REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
HTML_ATTR = re.compile(r"""<(?:a|img|source)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']+)["']""", re.I)
INCLUDE = re.compile(r"\{\{#(?:include|rustdoc_include|playground)\s+([^}\s:]+)")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
EXPLICIT_ID = re.compile(r"\{#([^}\s]+)[^}]*\}\s*$")
HTML_ID = re.compile(r"""<[^>]*\b(?:id|name)\s*=\s*["']([^"']+)["']""", re.I)
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def heading_text(raw: str) -> str:
    """The text a heading renders to: no link targets, emphasis marks, code ticks or tags."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", raw)
    text = re.sub(r"<[^>]*>", "", text)
    text = text.replace("`", "").replace("*", "")
    for entity in ("&lt;", "&gt;", "&amp;", "&#39;", "&quot;"):
        text = text.replace(entity, "")
    return text.strip()


def mdbook_id(text: str) -> str:
    """mdBook 0.4's `normalize_id`: alphanumerics (ASCII lower-cased), `_`, `-`; spaces → `-`."""
    out = []
    for ch in text:
        if ch.isalnum() or ch in "_-":
            out.append(ch.lower() if ch.isascii() else ch)
        elif ch.isspace():
            out.append("-")
    return "".join(out)


def github_id(text: str) -> str:
    """GitHub's heading anchors: lower-cased; letters, marks, numbers, `_`, `-`; spaces → `-`."""
    out = []
    for ch in text.lower():
        cat = unicodedata.category(ch)
        if cat[0] in "LMN" or ch in "_-":
            out.append(ch)
        elif ch == " ":
            out.append("-")
    return "".join(out)


def lines_outside_code(path: Path):
    """(line number, line with inline code blanked) for every line outside fenced blocks."""
    fence = None
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        m = FENCE.match(line)
        if m:
            marker = m.group(1)[0] * 3
            if fence is None:
                fence = marker
                continue
            if marker == fence:
                fence = None
                continue
        if fence is not None:
            continue
        yield number, INLINE_CODE.sub(lambda c: " " * len(c.group(0)), line)


_anchor_cache: dict[Path, set[str]] = {}


def anchors_of(path: Path, github: bool) -> set[str]:
    key = path.resolve()
    if key in _anchor_cache:
        return _anchor_cache[key]
    ids: set[str] = set()
    seen: dict[str, int] = {}
    fence = None
    for line in path.read_text(encoding="utf-8").splitlines():
        m = FENCE.match(line)
        if m:
            marker = m.group(1)[0] * 3
            fence = marker if fence is None else (None if marker == fence else fence)
            continue
        if fence is not None:
            continue
        for hid in HTML_ID.findall(line):
            ids.add(hid)
        h = HEADING.match(line)
        if not h:
            continue
        raw = h.group(2)
        explicit = EXPLICIT_ID.search(raw)
        if explicit and not github:
            ids.add(explicit.group(1))
            continue
        base = (github_id if github else mdbook_id)(heading_text(raw))
        n = seen.get(base, 0)
        seen[base] = n + 1
        ids.add(base if n == 0 else f"{base}-{n}")
    _anchor_cache[key] = ids
    return ids


def targets(path: Path):
    for number, line in lines_outside_code(path):
        for m in LINK.finditer(line):
            yield number, m.group(1).strip("<>"), "link"
        m = REF_DEF.match(line)
        if m:
            yield number, m.group(1).strip("<>"), "link"
        for t in HTML_ATTR.findall(line):
            yield number, t, "link"
    # Includes may sit anywhere (mdBook expands them inside code blocks too).
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        for t in INCLUDE.findall(line):
            yield number, t, "include"


def check_file(path: Path, root: Path) -> list[str]:
    problems = []
    rel = path.relative_to(root)
    github = rel.parts[0] != "docs"  # README files render on GitHub, docs/ in mdBook
    for number, target, kind in targets(path):
        if not target or SCHEME.match(target):
            continue
        where = f"{rel}:{number}: {target}"
        file_part, _, anchor = target.partition("#")
        file_part = unquote(file_part)
        dest = path if file_part == "" else (path.parent / file_part)
        resolved = Path(os.path.normpath(dest.absolute()))
        try:
            resolved.relative_to(root)
        except ValueError:
            problems.append(f"{where}: points outside the repository")
            continue
        if not dest.exists():
            problems.append(f"{where}: no such file or folder")
            continue
        if kind == "include" or not anchor:
            continue
        if dest.is_file() and dest.suffix == ".md":
            dest_github = dest.resolve().relative_to(root).parts[0] != "docs"
            if unquote(anchor) not in anchors_of(dest, dest_github):
                problems.append(f"{where}: no heading with the anchor #{anchor}")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=Path(__file__).resolve().parent.parent, type=Path)
    args = parser.parse_args()
    root = args.root.resolve()
    files = [root / "README.md", root / "examples" / "recipes" / "README.md"]
    docs = root / "docs"
    book = docs / "book"
    files += sorted(p for p in docs.rglob("*.md") if book not in p.parents)
    problems = []
    for f in files:
        if f.exists():
            problems += check_file(f, root)
        else:
            problems.append(f"{f.relative_to(root)}: missing")
    summary = docs / "src" / "SUMMARY.md"
    if summary.exists():
        listed = set()
        for _, target, _ in targets(summary):
            listed.add((summary.parent / unquote(target.partition("#")[0])).resolve())
        for chapter in sorted((docs / "src").rglob("*.md")):
            if chapter != summary and chapter.resolve() not in listed:
                problems.append(f"{chapter.relative_to(root)}: not listed in docs/src/SUMMARY.md")
    if problems:
        print(f"{len(problems)} broken link(s):", file=sys.stderr)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
        return 1
    print(f"check_links: {len(files)} files, every relative link, image and include resolves")
    return 0


if __name__ == "__main__":
    sys.exit(main())
