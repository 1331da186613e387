#!/usr/bin/python3
"""Writes tests/data/stats/*.json: SciPy's Student-t quantiles and cdf, paired t-tests and
Wilcoxon signed-rank tests on fixed inputs, which tests/test_eval_statistics.cpp checks
eval/statistics.h against (the tests need no Python).

Run with Debian's Python and SciPy (python3-scipy, python3-numpy):
    /usr/bin/python3 scripts/make_stats_fixtures.py
Inputs are fixed numbers or drawn from numpy's seeded RandomState, and stored with the results.
"""
import json
import math
import os
import sys
import warnings

import numpy as np
import scipy
from scipy import stats

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data", "stats")


def number(x):
    """JSON cannot hold nan or inf: nan -> None, +-inf -> "inf" / "-inf"."""
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def t_distribution():
    ps = [0.5, 0.6, 0.75, 0.9, 0.95, 0.975, 0.99, 0.995, 0.9995, 0.999999,
          0.4, 0.25, 0.1, 0.05, 0.025, 1e-3, 1e-6, 1e-10]
    dofs = [1, 2, 3, 4, 5, 7, 9, 10, 30, 49, 100, 1000, 2.5, 0.7]
    ppf = [{"p": p, "dof": d, "value": number(stats.t.ppf(p, d))} for d in dofs for p in ps]
    ts = [0.0, 0.1, -0.1, 0.5, 1.0, -1.0, 2.0, 2.776, -2.776, 5.0, 10.0, -30.0, 100.0, 1e4]
    cdf = [{"t": t, "dof": d, "cdf": number(stats.t.cdf(t, d)), "sf": number(stats.t.sf(t, d))}
           for d in dofs for t in ts]
    betas = []
    for a, b in [(0.5, 0.5), (2.0, 0.5), (0.5, 3.0), (5.0, 7.0), (50.0, 0.5), (1.0, 1.0), (12.5, 40.0)]:
        for x in [0.0, 1e-8, 0.01, 0.2, 0.5, 0.77, 0.99, 1.0]:
            betas.append({"a": a, "b": b, "x": x, "value": number(scipy.special.betainc(a, b, x))})
    return {"scipy": scipy.__version__, "t_ppf": ppf, "t_cdf": cdf, "incomplete_beta": betas}


def paired_cases():
    rng = np.random.RandomState(33)
    cases = []

    def add(name, a, b):
        cases.append((name, [float(v) for v in a], [float(v) for v in b]))

    # Five folds of MaxF-like scores (fractions), as an ablation compares them.
    add("n5_maxf_mixed", [0.9544, 0.9612, 0.9588, 0.9630, 0.9571], [0.9500, 0.9623, 0.9541, 0.9602, 0.9577])
    add("n5_all_positive", [0.9626, 0.9640, 0.9611, 0.9655, 0.9632], [0.9491, 0.9500, 0.9488, 0.9520, 0.9460])
    add("n5_large_difference", [0.97, 0.98, 0.975, 0.982, 0.979], [0.61, 0.55, 0.64, 0.58, 0.60])
    add("n5_all_negative", [0.1, 0.2, 0.3, 0.4, 0.5], [0.6, 0.9, 0.5, 0.8, 0.75])
    add("n5_tie", [3.0, 5.0, 2.0, 9.0, 1.0], [1.0, 3.0, 5.0, 4.0, 0.5])       # |d| 2, 2, 3, 5, 0.5
    add("n5_tie_across_signs", [2.0, 0.0, 4.0, 5.0, 1.0], [1.0, 1.0, 2.0, 2.0, 3.0])  # d 1 -1 2 3 -2
    add("n5_one_zero", [0.95, 0.96, 0.97, 0.94, 0.955], [0.95, 0.94, 0.96, 0.93, 0.950])
    add("n5_centre", [1.0, 2.0, 3.0, 4.0, 5.0], [0.0, 4.0, 1.0, 2.0, 10.0])  # d 1 -2 2 2 -5
    add("n3_constant_difference", [1.5, 2.5, 3.5], [1.0, 2.0, 3.0])           # d 0.5 0.5 0.5
    add("n2", [0.9, 0.8], [0.85, 0.86])
    add("n4", [0.91, 0.93, 0.90, 0.95], [0.90, 0.91, 0.92, 0.90])
    add("n8_zeros_and_ties", [1, 2, 3, 4, 5, 6, 7, 8], [1, 2, 2, 5, 4, 4, 9, 5])  # d 0 0 1 -1 1 2 -2 3
    for n in [6, 10, 12, 20, 50]:
        a = rng.uniform(0.90, 0.97, n)
        add("n%d_random" % n, a, a + rng.normal(0.003, 0.01, n))
    a = rng.uniform(0.90, 0.97, 51)
    add("n51_random_approx", a, a + rng.normal(-0.002, 0.01, 51))
    a = rng.uniform(0, 1, 30)
    add("n30_large_difference", a + 0.5, a + rng.normal(0, 0.01, 30))

    out = []
    for name, a, b in cases:
        d = np.asarray(a) - np.asarray(b)
        n = len(a)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = stats.ttest_rel(a, b)
            try:
                w = stats.wilcoxon(a, b)
                wilcoxon = {"statistic": number(w.statistic), "pvalue": number(w.pvalue)}
            except ValueError:
                wilcoxon = {"statistic": None, "pvalue": None}
            ci = t.confidence_interval(0.95)
        out.append({
            "name": name, "a": a, "b": b,
            "mean_difference": number(np.mean(d)),
            "sd_difference": number(np.std(d, ddof=1)),
            "ci95": [number(ci.low), number(ci.high)],
            "ttest_rel": {"statistic": number(t.statistic), "pvalue": number(t.pvalue)},
            "wilcoxon": wilcoxon,
            "exact": bool(n <= 50 and not np.any(d == 0)),
        })
    wilcoxon_null = {str(n): [float(v) for v in stats._hypotests._get_wilcoxon_distr(n)] for n in [1, 2, 5, 10]}
    return {"scipy": scipy.__version__, "cases": out, "wilcoxon_null": wilcoxon_null}


def main():
    os.makedirs(OUT, exist_ok=True)
    for name, content in [("t_distribution.json", t_distribution()), ("paired_tests.json", paired_cases())]:
        path = os.path.join(OUT, name)
        with open(path + ".tmp", "w") as f:
            json.dump(content, f, indent=1)
            f.write("\n")
        os.replace(path + ".tmp", path)
        print("wrote", os.path.relpath(path))


if __name__ == "__main__":
    sys.exit(main())
