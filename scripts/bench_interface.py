"""Interface benchmark: push and fetch cost per point between two programs under mpiexec.

    python scripts/bench_interface.py [--sizes 1000,10000,100000] [--steps 20] [--out runs/bench_interface.json]

A sender pushes N points of one scalar on a 3D lattice (spacing 1, 10 layers thick) and commits every
step; a receiver fetches at N points shifted by (0.25, 0.25, 0.25). Samplers as in the MUI
figures: nearest + exact, Gaussian (r = 2.5, ~65 neighbours) + exact, Gaussian + mean over 10 frames,
moving average (r = 2) + exact. The receiver waits with barrier(t) before each timed fetch, so fetch
time excludes waiting for the sender. Reported (medians over the steps): push and commit ns/point
(sender); fetch ns/point cold (a new sampler object each step, so the neighbour search and weights are
redone: what MUI pays on every fetch), warm (the same sampler and unmoved points: the cached
operator is reused) and moving (the same sampler at query points shifted anew every step, as particles
fetching at their own positions: the sampler prepared once on the frame's points); and ms per
coupling step. An untimed first pass takes the one-off costs of a
fresh process (loading compiled kernels, first touch of memory).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

# MUI (C++, commit b130c7a) measured on this kind of machine (2-core Xeon), 1+1 ranks, ns per point
MUI = {  # (N, sampler): (push, fetch)
    (10_000, "nearest+exact"): (22, 131), (10_000, "gaussian+exact"): (26, 879),
    (10_000, "gaussian+mean10"): (40, 12_300), (10_000, "moving_average+exact"): (23, 404),
    (100_000, "nearest+exact"): (32, 188), (100_000, "gaussian+exact"): (33, 1_176),
    (100_000, "gaussian+mean10"): (37, 9_276), (100_000, "moving_average+exact"): (39, 464),
}
SAMPLERS = ["nearest+exact", "gaussian+exact", "gaussian+mean10", "moving_average+exact"]


def lattice(n: int) -> np.ndarray:
    """n points of a unit-spacing slab 10 x 10 thick (n/100 long)."""
    g = np.stack(np.meshgrid(np.arange(n // 100), np.arange(10), np.arange(10), indexing="ij"), -1).reshape(-1, 3)
    return g.astype(float)


def samplers(name: str, dt: float):
    from couplet.interface import spatial, temporal

    sp = {"nearest": spatial.NearestNeighbor(1.0), "gaussian": spatial.Gaussian(2.5, 1.0),
          "moving_average": spatial.MovingAverage(2.0)}[name.split("+")[0]]
    tp = temporal.Mean(9.5 * dt, 0.0) if name.endswith("mean10") else temporal.Exact()
    return sp, tp


def program(role: str, sizes: list[int], steps: int, out: Path) -> None:
    from couplet.interface import create_unifaces, split_by_domain

    split_by_domain(role)
    link = create_unifaces(role, ["bench"], dim=3, timeout=300)["bench"]
    results, t = [], 0.0
    # an untimed first pass: a fresh process pays once for compiled-code loading and first-touch memory
    plan = [(max(sizes), name, 3, False) for name in SAMPLERS]
    plan += [(n, name, steps, True) for n in sizes for name in SAMPLERS]
    for n, name, n_steps, keep in plan:
        pts = lattice(n)
        query = pts + 0.25
        sp, tp = samplers(name, 1.0)
        push, commit, cold, warm, moving, step_ms = [], [], [], [], [], []
        rng = np.random.default_rng(0)
        for k in range(n_steps + 10):   # 10 frames before timing, for the mean window
            t += 1.0
            t0 = time.perf_counter()
            if role == "send":
                vals = np.sin(pts[:, 0] * 0.1 + t)
                a = time.perf_counter()
                link.push("f", pts, vals)
                b = time.perf_counter()
                link.commit(t)
                c = time.perf_counter()
                push.append(b - a)
                commit.append(c - b)
                link.barrier(t)   # the receiver's ack: keeps the two in lock-step
            else:
                link.barrier(t)
                if k >= 9:
                    a = time.perf_counter()
                    link.fetch("f", query, t, *samplers(name, 1.0))   # new sampler: no cached operator
                    b = time.perf_counter()
                    link.fetch("f", query, t, sp, tp)                 # same sampler, points unmoved
                    c = time.perf_counter()
                    moved = query + 0.05 * rng.standard_normal(query.shape)   # points that move every step
                    d = time.perf_counter()
                    link.fetch("f", moved, t, sp, tp)
                    e = time.perf_counter()
                    cold.append(b - a)
                    warm.append(c - b)
                    moving.append(e - d)
                link.forget(t - 12.0)
                link.commit(t)
            step_ms.append(1e3 * (time.perf_counter() - t0))
        row = {"N": len(pts), "sampler": name, "step_ms": float(np.median(step_ms[11:]))}
        if role == "send":
            row.update(push_ns=1e9 * float(np.median(push[10:])) / len(pts),
                       commit_ns=1e9 * float(np.median(commit[10:])) / len(pts))
        else:
            row.update(fetch_cold_ns=1e9 * float(np.median(cold[1:])) / len(pts),
                       fetch_warm_ns=1e9 * float(np.median(warm[1:])) / len(pts),
                       fetch_moving_ns=1e9 * float(np.median(moving[1:])) / len(pts))
        if keep:
            results.append(row)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{role}.json").write_text(json.dumps(results))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--out", default="runs/bench_interface.json")
    ap.add_argument("--role", choices=["send", "recv"], help=argparse.SUPPRESS)
    ap.add_argument("--work", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    if args.role:
        program(args.role, sizes, args.steps, Path(args.work))
        return
    from couplet.run.launch import mpiexec

    work = Path(args.out).with_suffix(".parts")
    me = [sys.executable, __file__, "--sizes", args.sizes, "--steps", str(args.steps), "--work", str(work)]
    cmd = [mpiexec(), "-n", "1", *me, "--role", "send", ":", "-n", "1", *me, "--role", "recv"]
    subprocess.run(cmd, check=True, timeout=3600)
    send = json.loads((work / "send.json").read_text())
    recv = json.loads((work / "recv.json").read_text())
    rows = []
    print(f"{'N':>7} {'sampler':>21} {'push':>7} {'commit':>7} {'fetch cold':>11} {'fetch warm':>11}"
          f" {'moving':>8} {'mov/warm':>8} {'step ms':>8} | {'MUI push':>8} {'MUI fetch':>9} {'fetch x MUI cold/warm':>22}")
    for s, r in zip(send, recv):
        row = {**s, **{k: v for k, v in r.items() if "fetch" in k}, "recv_step_ms": r["step_ms"]}
        row["moving_over_warm"] = row["fetch_moving_ns"] / row["fetch_warm_ns"]
        mui = MUI.get((row["N"], row["sampler"]))
        if mui:
            row["mui_push_ns"], row["mui_fetch_ns"] = mui
            row["push_ratio_vs_mui"] = (row["push_ns"] + row["commit_ns"]) / mui[0]
            row["fetch_speedup_vs_mui_cold"] = mui[1] / row["fetch_cold_ns"]
            row["fetch_speedup_vs_mui_warm"] = mui[1] / row["fetch_warm_ns"]
        rows.append(row)
        print(f"{row['N']:>7} {row['sampler']:>21} {row['push_ns']:7.1f} {row['commit_ns']:7.1f}"
              f" {row['fetch_cold_ns']:11.1f} {row['fetch_warm_ns']:11.1f} {row['fetch_moving_ns']:8.1f}"
              f" {row['moving_over_warm']:8.2f} {row['recv_step_ms']:8.2f} | "
              + (f"{mui[0]:8d} {mui[1]:9d} {row['fetch_speedup_vs_mui_cold']:12.1f}x /{row['fetch_speedup_vs_mui_warm']:6.1f}x"
                 if mui else ""))
    print("ns per point (medians); push + commit on the sender, fetch on the receiver;"
          " cold: a new sampler each fetch (search redone, as MUI), warm: cached operator,"
          " moving: query points moved every fetch (prepared sampler)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"rows": rows, "mui_reference": "MUI b130c7a, measured on a 2-core Xeon"}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
