#!/usr/bin/env python3
"""Markdown tables of the studies in this folder, from pegq's JSON output.

    pegq reproduce --learners docs/studies/learners-table1.json --train-seeds 10 --episodes 10000 --json > learners.json
    pegq study --spec docs/studies/radii-table1.json --json > radii-table1.json
    python3 docs/studies/summarize.py learners.json radii-table1.json radii-table2.json

Only the standard library: the figures come from pegq's statistics (Wilson intervals pooled
over the seeds, the spread and t-interval over seeds, exact McNemar, sign and signed-rank
p-values), nothing is recomputed here but sums and counts.
"""
import json
import statistics
import sys


def pct(rate):
    return f"{100 * rate['rate']:.2f}% [{100 * rate['ci95'][0]:.2f}, {100 * rate['ci95'][1]:.2f}]"


def seeds(stats, key):
    """The mean over training seeds, its 95% t-interval and the seeds' sd, from pegq's spread."""
    spread = stats.get("spread", {}).get(key)
    if not spread or "ci95" not in spread:
        return "-"
    low, high = spread["ci95"]
    return f"{100 * spread['mean']:.2f}% [{100 * low:.2f}, {100 * high:.2f}], sd {100 * spread['sd']:.2f}"


def seed_tests(cell, first):
    """The tests over training seeds of a cell: `first` (the paper's learner) against each other
    learner, and every learner against M-2 and M-3, for captures and arrivals."""
    out = ["| a | b | outcome | seeds a higher / b higher / tied | mean difference a - b [95% t-interval] | "
           "sign p | signed-rank p | Holm (sign, signed-rank) |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for t in cell.get("seed_tests", []):
        if t["a"] != first and t["b"] != first and t["b"] not in ("m2", "m3"):
            continue
        low, high = t.get("difference_ci95") or (float("nan"), float("nan"))
        holm = f"{t['sign_p_holm']:.2g}, {t['wilcoxon_p_holm']:.2g}" if "sign_p_holm" in t else "-"
        out.append(f"| {label(t['a'])} | {label(t['b'])} | {t['outcome']} | {t['a_higher']} / {t['b_higher']} / {t['ties']} | "
                   f"{100 * t['mean_difference']:+.2f} [{100 * low:+.2f}, {100 * high:+.2f}] points | "
                   f"{t['sign_p']:.2g} | {t['wilcoxon_p']:.2g} | {holm} |")
    smallest = min((t["smallest_p"] for t in cell.get("seed_tests", [])), default=None)
    if smallest is not None:
        out.append(f"\nWith these seeds no two-sided p can fall below {smallest:.2g} (both tests are exact).\n")
    return out


def label(method):
    return "M-1:" + method[3:] if method.startswith("m1:") else {"m1": "M-1", "m2": "M-2", "m3": "M-3"}.get(method, method)


def learners(tables):
    out = []
    for t in tables:
        cell = t["cells"][0]
        out.append(f"#### {t['table']['name']}\n")
        out.append("| method | captured, pooled [95% CI] | reached, pooled [95% CI] | captured, mean over seeds [95% t-interval] | "
                   "reached, mean over seeds [95% t-interval] | training (per run) |")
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
        out.append("Tests over the training seeds (each learner's per-seed share against linear M-1's of "
                   "the same seed, and against M-2's and M-3's on the same games; Holm over the table's tests over seeds):\n")
        out.extend(seed_tests(cell, "m1:linear"))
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
    out.append("| training capture radius | training target radius | M-1 captured, pooled [95% CI] | M-1 reached, pooled | M-1 timeout, pooled | "
               "captured, mean over seeds [95% t-interval] | reached, mean over seeds [95% t-interval] | "
               "seeds capturing more / fewer than M-2 (sign p, signed-rank p) |")
    out.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for cell in study["cells"]:
        s = cell["setting"]
        m1 = cell["methods"]["m1"]
        against_m2 = next((t for t in cell.get("seed_tests", []) if (t["a"], t["b"], t["outcome"]) == ("m1", "m2", "captured")), None)
        versus = f"{against_m2['a_higher']} / {against_m2['b_higher']}, p {against_m2['sign_p']:.2g}, {against_m2['wilcoxon_p']:.2g}" if against_m2 else "-"
        out.append(f"| {s['train.capture_radius']} | {s['train.target_radius']} | {pct(m1['captured'])} | {pct(m1['reached'])} | "
                   f"{pct(m1['timeout'])} | {seeds(m1, 'captured')} | {seeds(m1, 'reached')} | {versus} |")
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
