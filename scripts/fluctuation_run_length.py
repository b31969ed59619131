"""Statistical error of the fluctuation fits against run length, from one stored run's modes.h5.

    python scripts/fluctuation_run_length.py RUN/dpd/modes.h5 [--max-lag 30] [--blocks 20] [--json out.json]

Re-analyses the first 1/16, 1/8, ..., all of the stored samples (fluctuation_report.StoredSeries, the
same fits as the run) and prints, per length T, nu and c_T of the first wave vector with their block
errors and err * sqrt(T): constant when the error falls as 1/sqrt(T), so the run length a target
error needs is (err sqrt(T) / target)^2. Speed against error: one run's cost is linear in T.
"""
from __future__ import annotations

import argparse
import json

import h5py
import numpy as np

from couplet.solvers.particles import fluctuation_report as fr


def sweep(path, max_lag: float, blocks: int, fractions=(1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0)) -> list[dict]:
    series = fr.StoredSeries.read(path)
    with h5py.File(path, "r") as f:
        dt = float(f.attrs["dt_sample"])
    rows = []
    for frac in fractions:
        n = int(len(series) * frac)
        m = fr.analyse(series.head(n), dt, max_lag, blocks)["metrics"]
        T = n * dt
        rows.append({"T": T, "samples": n, "nu": m["nu_k1"], "nu_err": m["nu_k1_err"], "c_T": m["c_T_k1"],
                     "c_T_err": m["c_T_k1_err"], "nu_err_sqrtT": m["nu_k1_err"] * np.sqrt(T),
                     "c_T_err_sqrtT": m["c_T_k1_err"] * np.sqrt(T)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modes_h5")
    ap.add_argument("--max-lag", type=float, default=30.0)
    ap.add_argument("--blocks", type=int, default=20)
    ap.add_argument("--json")
    a = ap.parse_args()
    rows = sweep(a.modes_h5, a.max_lag, a.blocks)
    print(f"{'T':>9} {'nu':>8} {'err':>7} {'err*sqrtT':>9} {'c_T':>7} {'err':>7} {'err*sqrtT':>9}")
    for r in rows:
        print(f"{r['T']:9.1f} {r['nu']:8.4f} {r['nu_err']:7.4f} {r['nu_err_sqrtT']:9.3f} {r['c_T']:7.4f}"
              f" {r['c_T_err']:7.4f} {r['c_T_err_sqrtT']:9.3f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
