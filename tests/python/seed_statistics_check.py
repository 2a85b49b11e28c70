"""Recompute a study's statistics over training seeds with scipy, from its JSON (argv[1]).

For every cell: each learner's t-interval over seeds from its per-seed rates; every test over
seeds from the per-seed counts (the sign test by scipy's binomtest, the signed-rank test by
scipy's exact wilcoxon where there are no ties or zeros and by enumerating every sign pattern
over scipy's mid-ranks where there are), the smallest attainable p, and Holm's adjustment over
the study. Prints the number of tests checked; fails on the first difference.
"""

import itertools
import json
import sys

import numpy as np
from scipy import stats

TOLERANCE = 1e-9


def close(a, b, what):
    assert abs(a - b) <= TOLERANCE * max(1.0, abs(b)), f"{what}: server {a}, scipy {b}"


def t_interval(values):
    values = np.asarray(values, dtype=float)
    n = len(values)
    half = stats.t.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n)
    return values.mean() - half, values.mean() + half


def signed_rank_p(d):
    d = np.asarray([x for x in d if x != 0], dtype=float)
    if len(d) == 0:
        return 1.0
    if len(set(np.abs(d))) == len(d):
        return stats.wilcoxon(d, method="exact").pvalue
    ranks = stats.rankdata(np.abs(d))
    observed = ranks[d > 0].sum()
    sums = [sum(r for r, up in zip(ranks, signs) if up) for signs in itertools.product([0, 1], repeat=len(d))]
    lower = sum(s <= observed + 1e-9 for s in sums) / len(sums)
    upper = sum(s >= observed - 1e-9 for s in sums) / len(sums)
    return min(1.0, 2 * min(lower, upper))


def holm(p):
    order = np.argsort(p, kind="stable")
    adjusted, running = np.empty(len(p)), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def counts(cell, label, outcome):
    """Per-seed counts of a learner, or the one count of a method without seeds."""
    entry = cell["methods"][label]
    if "per_seed" in entry:
        return {s["train_seed"]: s[outcome]["count"] for s in entry["per_seed"]}
    return entry[outcome]["count"]


def main():
    study = json.load(open(sys.argv[1]))
    checked, all_tests = 0, []
    for cell in study["cells"]:
        for label, entry in cell["methods"].items():
            if "spread" not in entry:
                continue
            for outcome in ("captured", "reached", "timeout"):
                rates = [s[outcome]["rate"] for s in entry["per_seed"]]
                lo, hi = t_interval(rates)
                got = entry["spread"][outcome]["ci95"]
                close(got[0], lo, f"{label} {outcome} ci low")
                close(got[1], hi, f"{label} {outcome} ci high")
        for test in cell.get("seed_tests", []):
            a, b = counts(cell, test["a"], test["outcome"]), counts(cell, test["b"], test["outcome"])
            seeds = test["train_seeds"]
            d = [a[s] - (b[s] if isinstance(b, dict) else b) for s in seeds]
            episodes = cell["methods"][test["a"]]["per_seed"][0]["episodes"]
            nonzero = [x for x in d if x != 0]
            positive = sum(x > 0 for x in d)
            assert (test["a_higher"], test["b_higher"], test["ties"]) == (positive, len(nonzero) - positive, len(d) - len(nonzero)), test
            sign = stats.binomtest(positive, len(nonzero), 0.5).pvalue if nonzero else 1.0
            close(test["sign_p"], sign, f"sign p of {test}")
            close(test["wilcoxon_p"], signed_rank_p(d), f"Wilcoxon p of {test}")
            close(test["smallest_p"], min(1.0, 2 * 0.5 ** len(nonzero)), f"smallest p of {test}")
            rates = [x / episodes for x in d]
            close(test["mean_difference"], float(np.mean(rates)), f"mean difference of {test}")
            lo, hi = t_interval(rates)
            close(test["difference_ci95"][0], lo, f"difference ci of {test}")
            close(test["difference_ci95"][1], hi, f"difference ci of {test}")
            all_tests.append(test)
            checked += 1
    for key in ("sign", "wilcoxon"):
        adjusted = holm(np.array([t[f"{key}_p"] for t in all_tests]))
        for test, p in zip(all_tests, adjusted):
            close(test[f"{key}_p_holm"], p, f"Holm {key} p of {test}")
    print(checked)


main()
