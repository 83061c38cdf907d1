#!/usr/bin/env python3
"""Compare two trials.jsonl files trial by trial (matched by key): every field both records
have must be equal, bit for bit for numbers (JSON floats parse exactly), except `seconds`.
Fields only one side has (added by a newer version) are listed, not compared — also inside the
per-epoch records (`epochs[].recall`, say). Exit 1 on any difference or on trials present on one
side only."""
import json
import sys


def load(path):
    with open(path) as f:
        return {r["key"]: r for r in (json.loads(line) for line in f if line.strip())}


def main(a_path, b_path):
    a, b = load(a_path), load(b_path)
    bad = 0
    for key in sorted(set(a) ^ set(b)):
        print(f"  trial {key} only in {'old' if key in a else 'new'}")
        bad += 1
    only = set()
    for key in sorted(set(a) & set(b)):
        ra, rb = a[key], b[key]
        only |= set(ra) ^ set(rb)
        for field in sorted((set(ra) & set(rb)) - {"seconds"}):
            if field == "epochs" and len(ra[field]) == len(rb[field]):
                for ea, eb in zip(ra[field], rb[field]):
                    only |= {f"epochs[].{k}" for k in set(ea) ^ set(eb)}
                shared = [
                    ({k: ea[k] for k in set(ea) & set(eb)}, {k: eb[k] for k in set(ea) & set(eb)})
                    for ea, eb in zip(ra[field], rb[field])
                ]
                if any(x != y for x, y in shared):
                    print(f"  trial {key}: `epochs` differ in a shared field")
                    bad += 1
                continue
            if ra[field] != rb[field]:
                print(f"  trial {key}: `{field}` differs: {str(ra[field])[:120]} vs {str(rb[field])[:120]}")
                bad += 1
    print(f"  {len(set(a) & set(b))} trials compared; fields on one side only: {sorted(only) or 'none'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
