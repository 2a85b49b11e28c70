#!/usr/bin/env python3
"""Markdown tables of the studies in this folder, from pegq's JSON output.

    pegq reproduce --learners docs/studies/learners-table1.json --train-seeds 10 --episodes 10000 --json > learners.json
    pegq study --spec docs/studies/radii-table1.json --json > radii-table1.json
    python3 docs/studies/summarize.py learners.json radii-table1.json radii-table2.json

Only the standard library: the figures come from pegq's statistics (Wilson intervals, exact
McNemar p-values), nothing is recomputed here but sums, means and counts.
"""
import json
import statistics
import sys


def pct(rate):
    return f"{100 * rate['rate']:.2f}% [{100 * rate['ci95'][0]:.2f}, {100 * rate['ci95'][1]:.2f}]"


def seeds(stats, key):
    rates = [100 * s[key]["rate"] for s in stats.get("per_seed", [])]
    if len(rates) < 2:
        return "-"
    return f"{statistics.mean(rates):.2f} ± {statistics.stdev(rates):.2f}"


def label(method):
    return "M-1:" + method[3:] if method.startswith("m1:") else {"m1": "M-1", "m2": "M-2", "m3": "M-3"}.get(method, method)


def learners(tables):
    out = []
    for t in tables:
        cell = t["cells"][0]
        out.append(f"#### {t['table']['name']}\n")
        out.append("| method | captured [95% CI] | reached [95% CI] | per seed captured (mean ± sd) | per seed reached | training (per run) |")
        out.append("| --- | --- | --- | --- | --- | --- |")
        for method, stats in cell["methods"].items():
            runs = [r for r in cell.get("training", []) if r["method"] == method]
            cost = "-"
            if runs:
                secs = statistics.mean(r["seconds"] for r in runs)
                eps = statistics.mean(r["episodes"] for r in runs)
                conv = sum(r["converged"] for r in runs)
                cost = f"{eps:.0f} episodes, {secs:.2f} s, {conv}/{len(runs)} converged"
            out.append(f"| {label(method)} | {pct(stats['captured'])} | {pct(stats['reached'])} | "
                       f"{seeds(stats, 'captured')} | {seeds(stats, 'reached')} | {cost} |")
        paper = ", ".join(f"{m.upper().replace('M', 'M-')} {c:.2f}% / {r:.2f}%" for m, c, r in t["table"]["paper"])
        out.append(f"\nPaper (captured / reached): {paper}.\n")
        out.append("Each network learner against linear M-1, seed by seed (exact McNemar on the same games; "
                   "seeds with p < 0.05 in each direction, the largest p among the seeds, games where only one was):\n")
        out.append("| learner | outcome | fewer than linear | more than linear | not significant | largest p | only this | only linear |")
        out.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
        names = [m for m in cell["methods"] if m.startswith("m1:") and m != "m1:linear"]
        for name in names:
            for outcome in ["captured", "reached"]:
                tests = [p for p in cell["paired"] if p["outcome"] == outcome and {p["a"], p["b"]} == {"m1:linear", name}]
                # (this learner only, linear only) per seed
                counts = [(p["b_only"], p["a_only"], p["p_value"]) if p["a"] == "m1:linear" else (p["a_only"], p["b_only"], p["p_value"]) for p in tests]
                fewer = sum(1 for x, y, p in counts if p < 0.05 and x < y)
                more = sum(1 for x, y, p in counts if p < 0.05 and x > y)
                largest = max((p for _, _, p in counts), default=float("nan"))
                out.append(f"| {label(name)} | {outcome} | {fewer} | {more} | {len(counts) - fewer - more} | {largest:.2g} | "
                           f"{sum(c[0] for c in counts)} | {sum(c[1] for c in counts)} |")
        out.append("")
    return "\n".join(out)


def radii(study):
    out = [f"#### {study['spec']['name']}\n"]
    out.append("| training capture radius | training target radius | M-1 captured [95% CI] | M-1 reached | M-1 timeout | per seed captured (mean ± sd) | per seed reached |")
    out.append("| --- | --- | --- | --- | --- | --- | --- |")
    for cell in study["cells"]:
        s = cell["setting"]
        m1 = cell["methods"]["m1"]
        out.append(f"| {s['train.capture_radius']} | {s['train.target_radius']} | {pct(m1['captured'])} | {pct(m1['reached'])} | "
                   f"{pct(m1['timeout'])} | {seeds(m1, 'captured')} | {seeds(m1, 'reached')} |")
    m2 = study["cells"][0]["methods"].get("m2")
    if m2:
        out.append(f"\nM-2 on the same games (it does not learn): captured {pct(m2['captured'])}, reached {pct(m2['reached'])}.\n")
    return "\n".join(out)


def main(paths):
    for path in paths:
        data = json.load(open(path))
        print(learners(data) if isinstance(data, list) else radii(data))


if __name__ == "__main__":
    main(sys.argv[1:])
