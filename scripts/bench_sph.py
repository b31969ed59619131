"""Throughput of the SPH solver on PySPH's 2D Poiseuille flow, against PySPH in the same run.

    python scripts/bench_sph.py                                   # couplet only (PySPH if importable)
    python scripts/bench_sph.py --pysph-python /path/to/venv/bin/python --out runs/bench_sph.json

The problem is PySPH 1.0b2's `pysph.examples.poiseuille` (transport-velocity formulation, quintic
spline with h = dx): channel 0.4 x 1, dx = 1/60, 1440 fluid + 240 wall particles (5 layers per
wall), nu = 0.01, Re = 0.0125 (V_max = 1.25e-4, c0 = 10 V_max, body force 1e-5), dt = 3.4722e-3.
couplet runs the same particles with its number-density SPH (quintic, rc = 3 dx, Espanol-Revenga
friction, Morris walls), one rank. Throughput = 1680 * steps / time in particle-steps per second
(PySPH's own count of 2520 includes its periodic ghost copies; both use 1680 here).

couplet: the best of `--reps` repetitions of `--steps` steps after a warm-up. PySPH: it is run as
a separate program twice (`--tf` for `--pysph-steps` and 3x as many steps); the difference of its
reported "Run took" times over the difference of steps is its time per step, so its start-up and
compilation do not count. The machine is shared: quote the ratio from one run.
This script should be merged into scripts/bench_particles.py (the engine's benchmark).

    python scripts/bench_sph.py --coupling sph-couette-transient [--set run.t_end=0.05]

profiles a coupled case instead: one MPMD job as `couplet run` starts it, each program under probes
that time the per-step parts of the SPH system and of its LayerConstraint in the main thread's CPU time
(time.thread_time: the interface's progress thread and sleeps while waiting are not charged; a probe
costs about 1 us), printed as ms per step of that program (parts nest: `step` contains the others).

    python scripts/bench_sph.py --coupling sph-couette-transient --baseline e56ec41 --runs 3 --set run.t_end=0.05

compares this checkout with the commit REV instead (a temporary git worktree with its own venv,
scripts/compare_runs.py's old_checkout; `--old-dir DIR` keeps it, and its compiled kernels, for the
next call): each side's `couplet run` of the case, alternated old, new, old, new ... in one job after
an untimed run of each, with a probe (a sitecustomize on PYTHONPATH, so it needs nothing of either
side's code but SphSystem.step) that records each program's main-thread CPU time (time.thread_time)
from the start of its first step to the end of its last, exchanges and measurements included;
printed as ms per step, the median over the runs and the ratio new / old of the medians per domain.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DX = 1.0 / 60.0
NU = 0.01
VMAX = NU * 0.0125 / 1.0          # nu Re / (2 d), d = 0.5
C0 = 10.0 * VMAX
FX = VMAX * 2.0 * NU / 0.25       # V_max 2 nu / d^2
DT = min(0.25 * DX / (C0 + VMAX), 0.125 * DX * DX / NU, 0.25 * np.sqrt(DX / FX))


def couplet_run(steps: int, reps: int, form: str = "espanol") -> dict:
    from couplet.solvers.sph.analytic import poiseuille
    from couplet.solvers.sph.build import build
    from couplet.solvers.sph.config import Params, Problem

    pr = Problem(kind="poiseuille", box=(0.4, 1.0), rho0=1.0, eta=NU, c=C0, g=(FX, 0.0), viscous_form=form)
    setup = build(pr, Params(spacing=DX, wall_layers=5, dt=DT, problem=pr))
    s = setup.system
    t0 = time.perf_counter()
    s.start()
    for _ in range(20):
        s.step()
    warm = time.perf_counter() - t0
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(steps):
            s.step()
        best = min(best, time.perf_counter() - t)
    n = s.p.n
    rows = s.fluid_rows()
    y = s.physical(rows)[:, 1]
    err = s.p.v[rows, 0] - poiseuille(y, s.t, FX, 1.0, NU)
    return {"n": int(n), "n_fluid": int(len(rows)), "dt": DT, "steps": steps, "s_per_step": best / steps,
            "throughput": n * steps / best, "warmup_s": warm, "t": s.t,
            "l2_error_rel_vmax": float(np.sqrt(np.mean(err ** 2)) / VMAX)}


def pysph_run(python: str, steps: int) -> dict | None:
    """Seconds per step of PySPH's poiseuille example (difference of two runs)."""
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in (steps, 3 * steps):
            tf = k * DT * (1 - 1e-9)
            cmd = [python, "-m", "pysph.examples.poiseuille", "--tf", repr(tf), "--disable-output",
                   "-d", str(Path(tmp) / f"out{k}")]
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=3600)
            m = re.search(r"Run took:\s*([0-9.eE+-]+)", res.stdout + res.stderr)
            if res.returncode != 0 or not m:
                print(f"PySPH failed ({res.returncode}): {(res.stdout + res.stderr)[-400:]}", file=sys.stderr)
                return None
            times[k] = float(m.group(1))
    per = (times[3 * steps] - times[steps]) / (2 * steps)
    n = 1680
    return {"n": n, "steps": [steps, 3 * steps], "run_s": times, "s_per_step": per, "throughput": n / per}


PARTS = [("system", "SphSystem.step", "step"), ("engine", "ParticleSystem.pair", "pair loops (density + force)"),
         ("engine", "ParticleSystem.refresh", "engine refresh (ghosts, sort)"), ("system", "_kick", "kicks"),
         ("system", "morris_carrier", "Morris carrier"), ("hybrid", "LayerConstraint.classify", "classify"),
         ("hybrid", "LayerConstraint.impose", "impose velocity (incl. waits for frames)"),
         ("hybrid", "LayerConstraint.after_density", "density constraint"),
         ("hybrid", "LayerConstraint.after_drift", "flux, deletion, insertion"),
         ("hybrid", "LayerConstraint.exchange", "exchange"),
         ("uniface", "Uniface.fetch", "interface fetches (in the above)"),
         ("prepared", "PreparedRadial.__call__", "prepared sampler evaluation (in the above)"),
         ("prepared", "PreparedRadial.__init__", "prepared sampler build")]


def profiled_program(argv) -> None:
    """One program of a coupled case under probes (thread CPU time per part, the calling thread's
    own: waiting for a peer's frame sleeps and costs little); writes OUT/DOMAIN/profile.json."""
    import atexit
    from collections import defaultdict

    from couplet.solvers.common.driver import main as driver_main
    from couplet.solvers.particles import system as engine
    from couplet.interface import prepared, uniface
    from couplet.solvers.sph import config, hybrid, solver, system

    modules = {"system": system, "engine": engine, "hybrid": hybrid, "uniface": uniface, "prepared": prepared}
    spent, calls = defaultdict(float), defaultdict(int)
    for mod, path, label in PARTS:
        owner = modules[mod]
        *outer, name = path.split(".")
        for attr in outer:
            owner = getattr(owner, attr)
        fn = getattr(owner, name, None)
        if fn is None:
            continue

        def timed(*a, _fn=fn, _label=label, **k):
            t = time.thread_time()
            try:
                return _fn(*a, **k)
            finally:
                spent[_label] += time.thread_time() - t
                calls[_label] += 1
        setattr(owner, name, timed)
    domain, out = argv[argv.index("--domain") + 1], argv[argv.index("--out") + 1]

    def write():
        steps = max(calls["step"], 1)
        parts = {k: 1e3 * spent[k] / steps for _, _, k in PARTS if k in spent}
        Path(out, domain).mkdir(parents=True, exist_ok=True)
        Path(out, domain, "profile.json").write_text(json.dumps({"steps": steps, "ms_per_step": parts}, indent=1))
    atexit.register(write)
    driver_main(solver.run, config.Params, argv)


def coupling_profile(case_name: str, overrides: list[str]) -> dict:
    """ms per step of each program's parts in a real MPMD run of the case (as `couplet run`)."""
    from couplet.run.case import load_case
    from couplet.run.launch import mpiexec, write_resolved

    case = load_case(case_name, overrides)
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "case.json"
        write_resolved(case, config)
        cmd = [mpiexec()]
        for i, (name, dom) in enumerate(case.domains.items()):
            cmd += ([":"] if i else []) + ["-n", str(dom.ranks), sys.executable, __file__, "--program", str(config),
                                           "--domain", name, "--out", tmp]
        env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
        res = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if res.returncode != 0:
            raise RuntimeError(f"profiled run failed ({res.returncode}): {(res.stdout + res.stderr)[-2000:]}")
        out = {}
        for name in case.domains:
            prof = json.loads((Path(tmp) / name / "profile.json").read_text())
            prof["wall_s"] = json.loads((Path(tmp) / name / "result.json").read_text())["wall_s"]
            out[name] = prof
    return out


# A sitecustomize put on PYTHONPATH of both sides' programs: wraps SphSystem.step when its module
# loads, and writes the main thread's CPU time from the first step's start to the last step's end.
STEP_PROBE = r"""
import atexit, importlib.abc, json, os, sys, time

_T = {"first": None, "last": None, "steps": 0}


def _patch(module):
    cls = module.SphSystem
    step = cls.step

    def timed(self):
        t = time.thread_time()
        if _T["first"] is None:
            _T["first"] = t
        step(self)
        _T["last"] = time.thread_time()
        _T["steps"] += 1
    cls.step = timed


class _Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != "couplet.solvers.sph.system":
            return None
        for finder in sys.meta_path:
            spec = None if finder is self else getattr(finder, "find_spec", lambda *a: None)(name, path, target)
            if spec is not None:
                run = spec.loader.exec_module
                spec.loader.exec_module = lambda module: (run(module), _patch(module))
                return spec
        return None


def _write():
    argv = sys.argv
    if _T["steps"] == 0 or "--domain" not in argv or "--out" not in argv:
        return
    domain, out = argv[argv.index("--domain") + 1], argv[argv.index("--out") + 1]
    rank = os.environ.get("PMI_RANK", "0")           # the rank in the whole job
    with open(os.path.join(out, domain, f"step_probe.{rank}.json"), "w") as f:
        json.dump({"steps": _T["steps"], "cpu_s": _T["last"] - _T["first"]}, f)


sys.meta_path.insert(0, _Hook())
atexit.register(_write)
"""


def probe_run(couplet: str, cwd: Path, case: str, out: Path, overrides: list[str], probe_dir: Path) -> dict:
    """One `couplet run` of the case under the step probe: {domain: ms per step (its first rank)}."""
    cmd = [couplet, "run", str(cwd / "cases" / case), "--out", str(out)]
    for item in overrides:
        cmd += ["--set", item]
    env = dict(os.environ, PYTHONPATH=str(probe_dir))
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    found = {}
    for f in sorted(out.glob("*/step_probe.*.json"), key=lambda f: -int(f.name.split(".")[1])):
        found[f.parent.name] = json.loads(f.read_text())     # the domain's lowest job rank last
    if res.returncode != 0 or not found:
        raise RuntimeError(f"{couplet} run {case} failed ({res.returncode}): {(res.stdout + res.stderr)[-2000:]}")
    return {dom: 1e3 * v["cpu_s"] / v["steps"] for dom, v in found.items()}


def baseline_compare(case: str, overrides: list[str], ref: str, runs: int, old_dir: str | None) -> dict:
    """ms per step of each domain of `case`, this checkout against commit `ref`, alternated in one job."""
    here = Path(__file__).resolve().parent
    sys.path.insert(0, str(here))
    from compare_runs import ROOT, old_checkout, remove_checkout

    tmp = Path(tempfile.mkdtemp(prefix="bench-sph-"))
    where = Path(old_dir) if old_dir else tmp / "old"
    probe_dir = tmp / "probe"
    probe_dir.mkdir()
    (probe_dir / "sitecustomize.py").write_text(STEP_PROBE)
    sides = {"old": (old_checkout(ref, where), where), "new": (str(Path(sys.executable).parent / "couplet"), ROOT)}
    times = {"old": [], "new": []}
    load = [os.getloadavg()]
    try:
        for k in range(runs + 1):               # run 0 of each side: untimed (compiled kernels, file cache)
            for side, (couplet, cwd) in sides.items():
                got = probe_run(couplet, cwd, case, tmp / f"{side}-{k}", overrides, probe_dir)
                if k:
                    times[side].append(got)
                    print(f"run {k} {side}: " + ", ".join(f"{d} {v:.4f}" for d, v in got.items()) + " ms/step",
                          flush=True)
        load.append(os.getloadavg())
    finally:
        if not old_dir:
            remove_checkout(where)
        shutil.rmtree(tmp, ignore_errors=True)
    result = {"case": case, "overrides": overrides, "ref": ref, "runs": runs, "loadavg": load, "domains": {}}
    for dom in times["new"][0]:
        old = [t[dom] for t in times["old"]]
        new = [t[dom] for t in times["new"]]
        result["domains"][dom] = {"old_ms": old, "new_ms": new, "old_median": float(np.median(old)),
                                  "new_median": float(np.median(new)),
                                  "ratio": float(np.median(new) / np.median(old))}
    return result


def _pysph_python(arg: str | None) -> str | None:
    candidates = [arg] if arg else [sys.executable]
    for py in candidates:
        if py and subprocess.run([py, "-c", "import pysph"], capture_output=True).returncode == 0:
            return py
    return None


def main(argv=None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--program":
        return profiled_program(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--pysph-steps", type=int, default=300)
    ap.add_argument("--pysph-python", default=None, help="a Python with pysph installed (default: this one)")
    ap.add_argument("--no-pysph", action="store_true")
    ap.add_argument("--quick", action="store_true", help="fewer steps")
    ap.add_argument("--out", default=None)
    ap.add_argument("--coupling", metavar="CASE", default=None, help="profile a coupled SPH case instead")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--baseline", metavar="REV", default=None,
                    help="with --coupling: main-thread CPU per step against commit REV, alternated in one job")
    ap.add_argument("--runs", type=int, default=3, help="timed runs of each side with --baseline")
    ap.add_argument("--old-dir", default=None, help="with --baseline: keep REV's checkout here (reused)")
    args = ap.parse_args(argv)
    if args.baseline and not args.coupling:
        ap.error("--baseline REV compares a coupled case: name it with --coupling CASE")
    if args.coupling and args.baseline:
        result = baseline_compare(args.coupling, args.overrides, args.baseline, args.runs, args.old_dir)
        print(f"{args.coupling} {' '.join(args.overrides)}: main-thread CPU ms per step, {args.runs} runs "
              f"alternated; load average {result['loadavg'][0][0]:.2f} -> {result['loadavg'][-1][0]:.2f}")
        print(f"{'domain':<10} {args.baseline + ' (old)':>22} {'this checkout (new)':>22} {'new/old':>8}")
        for dom, r in result["domains"].items():
            print(f"{dom:<10} {r['old_median']:22.4f} {r['new_median']:22.4f} {r['ratio']:8.3f}"
                  f"   (old {', '.join(f'{v:.3f}' for v in r['old_ms'])}; new {', '.join(f'{v:.3f}' for v in r['new_ms'])})")
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(result, indent=1))
        return result
    if args.coupling:
        result = coupling_profile(args.coupling, args.overrides)
        for dom, prof in result.items():
            print(f"{dom}: ms per step ({prof['steps']} steps, thread CPU time; wall {prof['wall_s']:.2f} s)")
            for k, v in prof["ms_per_step"].items():
                print(f"  {k:<44} {v:8.4f}")
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(result, indent=1))
        return result
    if args.quick:
        args.steps, args.reps, args.pysph_steps = 100, 3, 100
    result = {"problem": "PySPH poiseuille 2D, dx = 1/60, 1680 particles", "reference_pysph_throughput": 2.9e5}
    result["couplet"] = couplet_run(args.steps, args.reps)
    result["couplet_morris"] = couplet_run(args.steps, args.reps, "morris")
    py = None if args.no_pysph else _pysph_python(args.pysph_python)
    result["pysph"] = pysph_run(py, args.pysph_steps) if py else None
    c = result["couplet"]
    lines = [f"{'code':<28} {'N':>6} {'ms/step':>9} {'particle-steps/s':>17}",
             f"{'couplet sph (espanol)':<28} {c['n']:>6} {1e3 * c['s_per_step']:>9.3f} {c['throughput']:>17.3e}",
             f"{'couplet sph (morris)':<28} {result['couplet_morris']['n']:>6} "
             f"{1e3 * result['couplet_morris']['s_per_step']:>9.3f} {result['couplet_morris']['throughput']:>17.3e}"]
    if result["pysph"]:
        p = result["pysph"]
        lines.append(f"{'PySPH 1.0b2 (TVF)':<28} {p['n']:>6} {1e3 * p['s_per_step']:>9.3f} {p['throughput']:>17.3e}")
        result["ratio_vs_pysph_same_run"] = c["throughput"] / p["throughput"]
        lines.append(f"ratio couplet / PySPH (same run): {result['ratio_vs_pysph_same_run']:.2f}")
    else:
        lines.append("PySPH not available: ratio against its reference 2.9e5 particle-steps/s: "
                     f"{c['throughput'] / 2.9e5:.2f}")
    result["ratio_vs_reference"] = c["throughput"] / 2.9e5
    print("\n".join(lines))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
