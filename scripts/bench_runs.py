"""End-to-end throughput of the particle cases: `couplet run` beside the kernel of the same system and LAMMPS.

    python scripts/bench_runs.py                         # every system; LAMMPS where `lammps` imports
    python scripts/bench_runs.py --only dpd-equilibrium lj-fluid --no-lammps
    python scripts/bench_particles.py --suite runs       # the same

For each system, one after the other:
- `couplet run CASE --set ...`: the case's own sampling, measurements and output (plots as the case
  sets them), and its `particle_steps_per_s` from result.json (the production phase with its
  sampling, output and coupling; start-up excluded), the solver's measure_share where it reports
  one, and the run's CPU seconds (all domains);
- the kernel: the same system's time step alone (the case's parameters, no measurements), in this
  process (DPD, MD and single-domain SPH);
- LAMMPS (the `lammps` package, never a dependency of couplet; skipped cleanly without it): DPD
  (pair dpd, fix nve, skin 0.5 at dt = 0.04) at the same N, and the LJ fluid (lj/cut, fcc start,
  fix nve, skin 0.3 checked every step) at the same density with the nearest fcc N = 4 n^3.
`--baseline PATH` also runs each `couplet run` with another checkout first on PYTHONPATH (PATH holds
its couplet package with interface/ and solvers/ inside, and cases/ beside it), right before this
checkout's, so a before/after pair sees the same machine.
The machine may be shared: read the ratios within a row, measured within seconds of each other.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

DPD24 = ["domains.dpd.params.box=[20.0, 20.0, 20.0]", "run.t_equil=0", "run.t_end=16"]
LJ32 = ["domains.md.params.box=[33.6, 33.6, 33.6]", "domains.md.params.rho=0.8442", "run.t_equil=0.5",
        "run.t_end=3.0", "domains.md.params.drift_steps=100"]
# (label, case, overrides, kernel, LAMMPS peer); shortened where the shipped run takes minutes
SYSTEMS = [
    ("dpd-equilibrium, shipped", "dpd-equilibrium", [], "dpd", "dpd"),
    ("dpd-equilibrium, N = 24,000, 400 steps", "dpd-equilibrium", DPD24, "dpd", "dpd"),
    ("dpd-poiseuille-periodic, t = 60", "dpd-poiseuille-periodic", ["run.t_end=60", "run.t_equil=6"], "dpd", None),
    ("lj-fluid, t = 12", "lj-fluid", ["run.t_end=12", "run.t_equil=2", "domains.md.params.drift_steps=200"], "md",
     "lj"),
    ("lj-fluid, N = 32,000 (LJ melt)", "lj-fluid", LJ32, "md", "lj"),
    ("polymer-melt, t = 40", "polymer-melt", ["run.t_end=40", "run.t_equil=20", "domains.md.params.drift_steps=200"],
     "md", None),
    ("sph-couette-transient-single", "sph-couette-transient-single", [], "sph", None),
    ("sph-cylinder-channel-single, t = 0.1", "sph-cylinder-channel-single", ["run.t_end=0.1"], "sph", None),
    ("sph-couette-transient (coupled)", "sph-couette-transient", [], None, None),
    ("sph-cylinder-channel (coupled), t = 0.1", "sph-cylinder-channel", ["run.t_end=0.1"], None, None),
    ("sph-perturbation (coupled)", "sph-perturbation", [], None, None),
    ("adress-tetrahedral-liquid, t = 14", "adress-tetrahedral-liquid", ["run.t_end=14"], None, None),
]


def couplet_run(case: str, overrides: list[str]) -> dict:
    """result.json figures of every domain of one `couplet run`."""
    from couplet.run.launch import run_case

    with tempfile.TemporaryDirectory() as tmp:
        s = run_case(case, out=tmp, quiet=True, overrides=overrides)
    if s["status"] != "ok":
        raise RuntimeError(f"couplet run {case} failed: {s['error']}")
    doms = {name: {"particle_steps_per_s": d["metrics"].get("particle_steps_per_s"),
                   "measure_share": d["metrics"].get("measure_share"), "n": d["metrics"].get("n_particles"),
                   "steps": d["steps"], "wall_s": d["wall_s"], "cpu_s": d.get("cpu_s")}
            for name, d in s["domains"].items()}
    return {"domains": doms, "cpu_s": s.get("cpu_s")}


def baseline_run(path: str, case: str, overrides: list[str]) -> dict:
    """The same `couplet run` with the checkout at `path` (a subprocess with PYTHONPATH = path)."""
    with tempfile.TemporaryDirectory() as tmp:
        sets = [a for o in overrides for a in ("--set", o)]
        cmd = [sys.executable, "-c", "import sys; from couplet.cli import main; sys.exit(main())", "run", case,
               *sets, "--out", tmp]
        subprocess.run(cmd, cwd=tmp, env=dict(os.environ, PYTHONPATH=path), capture_output=True, timeout=3600)
        s = json.loads((Path(tmp) / "summary.json").read_text())
    if s["status"] != "ok":
        raise RuntimeError(f"baseline couplet run {case} failed: {s['error']}")
    return {"domains": {name: {"particle_steps_per_s": d["metrics"].get("particle_steps_per_s"),
                               "cpu_s": d.get("cpu_s"), "wall_s": d["wall_s"]} for name, d in s["domains"].items()},
            "cpu_s": s.get("cpu_s")}


def _timed(advance, steps: int, reps: int = 3) -> float:
    """Best wall seconds of advance(steps), after advance(10) as a warm-up."""
    advance(10)
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        advance(steps)
        best = min(best, time.perf_counter() - t)
    return best


def _stepper(step):
    def advance(k):
        for _ in range(k):
            step()
    return advance


def kernel(kind: str, case: str, overrides: list[str], steps: int = 100) -> dict:
    """particle-steps/s of the case's system stepped alone (no sampling, no output), one rank."""
    from couplet.run.case import load_case

    c = load_case(case, overrides)
    p = next(iter(c.domains.values())).params
    if kind == "dpd":
        from couplet.solvers.dpd.simulation import DPDSimulation

        sim = DPDSimulation(dataclasses.replace(p, sample_every=10 ** 9), seed=1)
        n, advance = sim.n_total, _stepper(sim.step)
    elif kind == "md":
        from couplet.solvers.md.simulation import Simulation

        sim = Simulation(p, 1)
        sim.pushoff()
        thermostat = "langevin" if p.thermostat == "none" else p.thermostat
        n = sim.n

        def advance(k):           # one call: integrate() evaluates the forces once when it starts
            sim.integrate(k, thermostat, p.dt, energy_every=10 ** 9)
    else:
        from couplet.solvers.sph.build import build

        s = build(p.problem, p).system
        s.start()
        n, advance = s.p.n, _stepper(s.step)
    wall = _timed(advance, steps)
    return {"n": int(n), "particle_steps_per_s": n * steps / wall}


def lammps(kind: str, case: str, overrides: list[str], steps: int = 100) -> dict | None:
    """The LAMMPS peer of the same system (None without the lammps module)."""
    import bench_md
    import bench_particles

    from couplet.run.case import load_case

    if not bench_particles.lammps_available():
        return None
    p = next(iter(load_case(case, overrides).domains.values())).params
    if kind == "dpd":
        n = int(round(p.rho * np.prod(p.box)))
        r = bench_particles.lammps_run(n, p.dt, steps, 3)
        return {"n": n, "particle_steps_per_s": r["throughput"]}
    cells = int(round((p.rho * np.prod(p.box) / 4.0) ** (1.0 / 3.0)))
    bench_particles._preload_mpi()
    from lammps import lammps as LAMMPS

    script = bench_md.LJ_IN.replace("0.8442", f"{p.rho!r}").replace("1.44", f"{p.T!r}")
    script = script.format(n=cells, steps=100, neigh="delay 0 every 1 check yes")
    lmp = LAMMPS(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    for line in script.splitlines():
        lmp.command(line)                               # ends with a 100-step warm-up run
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        lmp.command(f"run {5 * steps} pre no post no")
        best = min(best, time.perf_counter() - t)
    lmp.close()
    return {"n": 4 * cells ** 3, "particle_steps_per_s": 4 * cells ** 3 * 5 * steps / best}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", default=None, help="cases to run (default: all)")
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--baseline", default=None, metavar="PATH", help="also run each case with this checkout")
    ap.add_argument("--out", default="runs/bench_runs.json")
    args = ap.parse_args(argv)
    rows = []
    for label, case, overrides, kern, peer in SYSTEMS:
        if args.only and case not in args.only:
            continue
        row = {"system": label, "case": case, "overrides": overrides}
        if args.baseline:
            row["baseline"] = baseline_run(args.baseline, case, overrides)
        row["run"] = couplet_run(case, overrides)
        if kern:
            row["kernel"] = kernel(kern, case, overrides)
        if peer and not args.no_lammps:
            row["lammps"] = lammps(peer, case, overrides)
        rows.append(row)
        print(_line(row), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1))
    print(f"-> {args.out}")
    return rows


def _line(row) -> str:
    parts = []
    for name, d in row["run"]["domains"].items():
        pss, share = d["particle_steps_per_s"], d["measure_share"]
        text = (f"{name} N = {int(d['n'])} " if d["n"] else f"{name} ") + \
            (f"couplet run {pss:.3g}" if pss else "couplet run: no particle_steps_per_s")
        if share is not None:
            text += f" (measurements + output {100 * share:.1f} %)"
        parts.append(text)
    if row.get("kernel"):
        parts.append(f"kernel {row['kernel']['particle_steps_per_s']:.3g}")
    lmp = row.get("lammps")
    if lmp:
        first = next(iter(row["run"]["domains"].values()))["particle_steps_per_s"]
        parts.append(f"LAMMPS (N = {lmp['n']}) {lmp['particle_steps_per_s']:.3g}"
                     + (f", couplet run x{first / lmp['particle_steps_per_s']:.2f}" if first else ""))
    elif "lammps" in row:
        parts.append("LAMMPS: not installed")
    cpu = row["run"]["cpu_s"]
    if "baseline" in row:
        base = row["baseline"]
        parts.append("baseline " + ", ".join(f"{d['particle_steps_per_s']:.3g}" for d in base["domains"].values()
                                             if d["particle_steps_per_s"]) + f" in {base['cpu_s']:.1f} CPU-s")
    return f"{row['system']:42s} " + "; ".join(parts) + (f"; {cpu:.1f} CPU-s" if cpu else "")


if __name__ == "__main__":
    main()
