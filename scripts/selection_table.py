#!/usr/bin/env python3
"""The README's selection-study tables from a run folder (summary.csv, significance.csv, trials.jsonl):
mean return per method and rate, ▲/▼ where Tukey HSD against BC rejects at 0.05, and the last
epoch's selection precision / recall (means over seeds).  Usage: scripts/selection_table.py runs/<name>"""
import csv, sys, collections
d = sys.argv[1]
summ = list(csv.DictReader(open(f"{d}/summary.csv")))
sig = list(csv.DictReader(open(f"{d}/significance.csv")))
import json
recs = [json.loads(l) for l in open(f"{d}/trials.jsonl")]
last = collections.defaultdict(list)
for r in recs:
    if r["status"] == "ok" and r["epochs"]:
        last[(r["noise"], r["epsilon"], r["method"])].append(r["epochs"][-1])
def m(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs)/len(xs) if xs else None
pairs = {}
for s in sig:
    pairs[(s["noise"], float(s["epsilon"]), s["method_i"], s["method_j"])] = s
noises = list(dict.fromkeys(r["noise"] for r in summ))
methods = list(dict.fromkeys(r["method"] for r in summ))
for n in noises:
    rates = sorted({float(r["epsilon"]) for r in summ if r["noise"] == n})
    print(f"\n{n}: mean return (Tukey vs BC: ▲ significantly above, ▼ below) · last-epoch precision/recall\n")
    print("| " + n + " | " + " | ".join(f"ε = {e:g}" for e in rates) + " |")
    print("|---|" + "---|" * len(rates))
    for meth in methods:
        cells = []
        for e in rates:
            row = next(r for r in summ if r["noise"] == n and float(r["epsilon"]) == e and r["method"] == meth)
            mean = float(row["mean"])
            mark = ""
            if meth != "BC":
                s = pairs.get((n, e, "BC", meth))
                if s and s["reject"] == "true":
                    mark = " ▲" if float(s["mean_diff"]) < 0 else " ▼"
            ep = last[(n, e, meth)]
            pr = m([x.get("precision") for x in ep]); rc = m([x.get("recall") for x in ep])
            diag = ""
            if pr is not None or rc is not None:
                f = lambda v: "—" if v is None else f"{v:.2f}"
                diag = f" · {f(pr)}/{f(rc)}"
            cells.append(f"{mean:.0f}{mark}{diag}")
        print(f"| {meth} | " + " | ".join(cells) + " |")
