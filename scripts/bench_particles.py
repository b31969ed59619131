"""Throughput of the particle engine on the standard DPD fluid, against LAMMPS in the same run.

    python scripts/bench_particles.py                 # N = 3000 and 24000, dt = 0.04 and 0.01, 1 and 2 ranks
    python scripts/bench_particles.py --quick         # fewer steps
    python scripts/bench_particles.py --no-lammps --out runs/bench.json
    python scripts/bench_particles.py --suite dpd md sph   # also the LJ and polymer melts (bench_md.py,
                                                           # against LAMMPS) and 2D SPH Poiseuille (bench_sph.py,
                                                           # against PySPH), each in the same run as its peer
    python scripts/bench_particles.py --suite runs         # every particle case end to end (`couplet run`)
                                                           # beside its kernel and LAMMPS (bench_runs.py)

The system: rho = 3, a = 25, gamma = 4.5, kT = 1, rc = 1, velocity-Verlet (LAMMPS: pair dpd,
fix nve, neighbor skin 0.5 at dt = 0.04 and 0.3 at dt = 0.01, its best on this machine). Each
timing is the best of `--reps` repetitions of `--steps` steps after a warm-up (the machine is
shared: the best repetition is the least disturbed); throughput = N * steps / time in
particle-steps per second. 2-rank runs go through one mpiexec job that measures, repetition after
repetition (so all see the same machine): the 2-rank run of N; rank 0 alone with N (the baseline of
the 2-rank efficiency T1 / (2 T2)); and two independent one-rank runs of N/2 at the same time, what
two processes get from the cores at that moment (on a shared machine, whose two cores may be
hyperthreads of one or busy with other jobs, less than twice one): the 2-rank step over theirs is
the efficiency of the decomposition itself (ghosts, messages, imbalance). The share of the step
spent on the counter-based random numbers is the time the pair loop loses against the same loop
with the random number replaced by a constant. For 2 ranks it also reports the share of the step
spent in the particle exchange (the ghost forces sent back included) and waiting, and the CPU-time
efficiency: one rank's CPU seconds per step over twice the busier rank's, polling excluded. LAMMPS
(the `lammps` package from PyPI) runs when it is importable; otherwise its rows are skipped. Prints
a table and writes JSON.

Beside each one-rank kernel figure it prints the end-to-end figure of the same system: `couplet run
cases/dpd-equilibrium` at that box and dt (t_equil = 0, `--e2e-steps` steps, the case's own
measurements and output), its `particle_steps_per_s` from result.json (the whole stepping phase:
sampling, g(r), profiles, progress output included; start-up and the final files excluded) and
the domain's CPU seconds. `--no-end-to-end` skips it.
"""
from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()


# ---------------------------------------------------------------- couplet
def make_sim(n, dt, comm=None, warm_steps=30):
    from couplet.solvers.dpd.config import Params
    from couplet.solvers.dpd.simulation import DPDSimulation

    L = (n / 3.0) ** (1.0 / 3.0)
    sim = DPDSimulation(Params(box=(L, L, L), dt=dt, sample_every=10**9), comm=comm, seed=1)
    for _ in range(warm_steps):
        sim.step()
    return sim


def timed_steps(sim, steps, comm=None):
    """(wall s, CPU s without polling, exchange s, wait s) of `steps` steps, between barriers."""
    dec = sim.dec
    if comm is not None:
        comm.Barrier()
    ex0, w0, wc0 = dec.exchange_s, dec.wait_s, dec.wait_cpu_s
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
    cpu = time.process_time() - c - (dec.wait_cpu_s - wc0)
    if comm is not None:
        comm.Barrier()
    return time.perf_counter() - t, cpu, dec.exchange_s - ex0, dec.wait_s - w0


def couplet_run(n, dt, steps, reps):
    """One rank: best of `reps` repetitions."""
    sim = make_sim(n, dt)
    runs = [timed_steps(sim, steps) for _ in range(reps)]
    best = min(r[0] for r in runs)
    return {"n": sim.n_total, "dt": dt, "s_per_step": best / steps, "throughput": sim.n_total * steps / best,
            "cpu_s_per_step": min(r[1] for r in runs) / steps}, sim


def couplet_two_ranks(comm, n, dt, steps, reps):
    """On two ranks, repetition after repetition so that all three see the same machine: the 2-rank run
    of N; two independent one-rank runs of N/2 at the same time (what two processes get from the
    cores now: on a shared machine less than twice one); rank 0 alone with N while rank 1 sleeps."""
    from mpi4py import MPI

    sim2, half = make_sim(n, dt, comm), make_sim(n // 2, dt)
    alone = make_sim(n, dt) if comm.rank == 0 else None
    best = {"two": (np.inf,), "half": np.inf, "alone": np.inf}
    cpu_two = np.inf
    for _ in range(reps):
        r = timed_steps(sim2, steps, comm)
        cpu_two = min(cpu_two, r[1])
        if r[0] < best["two"][0]:
            best["two"] = r
        comm.Barrier()
        el = timed_steps(half, steps)[0]
        best["half"] = min(best["half"], comm.allreduce(el, op=MPI.MAX))
        req = comm.Ibarrier()            # rank 1 naps meanwhile (a spinning wait would take a core)
        if alone is not None:
            best["alone"] = min(best["alone"], timed_steps(alone, steps)[0])
        while not req.Test():
            time.sleep(1e-3)
    sim2.dec.wait_sends()
    wall, _, ex, wait = best["two"]
    res = {"n": sim2.n_total, "dt": dt, "s_per_step": wall / steps, "throughput": sim2.n_total * steps / wall,
           # share of the step in the particle exchange (and waiting), slowest rank
           "exchange_share": comm.allreduce(ex, op=MPI.MAX) / wall,
           "wait_share": comm.allreduce(wait, op=MPI.MAX) / wall,
           # the busiest rank's CPU time of the work (polling excluded): the step with a core of its own
           "busy_s_per_step": comm.allreduce(cpu_two, op=MPI.MAX) / steps,
           "half_concurrent_s_per_step": best["half"] / steps}
    res["alone_s_per_step"] = comm.bcast(best["alone"] / steps if alone is not None else None, root=0)
    res["efficiency"] = res["alone_s_per_step"] / (2 * res["s_per_step"])
    res["efficiency_vs_halves"] = res["half_concurrent_s_per_step"] / res["s_per_step"]
    return res


def _mpi_max():
    from mpi4py import MPI

    return MPI.MAX


def rng_share(sim, reps=20):
    """Fraction of a step spent on the pair random numbers (N as in sim, one rank)."""
    from couplet.solvers.dpd import kernels as K
    from couplet.solvers.particles import pairs, rng

    loop_const = pairs.make_pair_loop(_dpd_pair_constant_xi, virial=False)
    s, p, P = sim.system, sim.system.p, sim.params
    par = (rng.step_key(1, 5), sim.a_t, sim.g_t, sim.s_dt, 1.0 / P.rc, 1.0, P.rc)
    args = pairs.pair_loop_args(s.grid, s.cell_start)

    def timed(loop):
        best = np.inf
        for _ in range(reps):
            f = np.zeros_like(p.f)
            acc = np.zeros(pairs.N_ACC)
            t = time.perf_counter()
            loop(*args, p.x, p.wlocal, P.rc ** 2, (p.vt, p.id, p.type), par, f, acc, np.zeros((1, 6)))
            best = min(best, time.perf_counter() - t)
        return best

    timed(loop_const)
    t_rng, t_const = [], []
    for _ in range(3):                    # interleaved, so both see the same machine load
        t_rng.append(timed(K.dpd_loop_fast))
        t_const.append(timed(loop_const))
    step = np.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(10):
            sim.step()
        step = min(step, (time.perf_counter() - t) / 10)
    return {"pair_loop_s": min(t_rng), "pair_loop_constant_xi_s": min(t_const), "step_s": step,
            "rng_share": max(min(t_rng) - min(t_const), 0.0) / step}


def _make_constant_pair():
    """The DPD pair function with the counter-based random number replaced by a constant."""
    from numba import njit

    from couplet.solvers.dpd.kernels import make_dpd_pair

    @njit(inline="always")
    def constant_uniform(key, id_i, id_j):
        return 0.5

    return make_dpd_pair(constant_uniform)


_dpd_pair_constant_xi = None


# ---------------------------------------------------------------- couplet run, end to end
def end_to_end(n, dt, steps):
    """`couplet run cases/dpd-equilibrium` of the same system: result.json's figures."""
    import tempfile

    from couplet.run.launch import run_case

    L = (n / 3.0) ** (1.0 / 3.0)
    with tempfile.TemporaryDirectory() as tmp:
        s = run_case("dpd-equilibrium", out=tmp, quiet=True, overrides=[
            f"domains.dpd.params.box=[{L!r}, {L!r}, {L!r}]", f"domains.dpd.params.dt={dt!r}",
            "run.t_equil=0", f"run.t_end={steps * dt!r}"])
    if s["status"] != "ok":
        raise RuntimeError(f"couplet run failed: {s['error']}")
    dom = s["domains"]["dpd"]
    return {"throughput": dom["metrics"]["particle_steps_per_s"], "steps": dom["steps"], "wall_s": dom["wall_s"],
            "cpu_s": dom["cpu_s"], "warnings": s["warnings"]}


# ---------------------------------------------------------------- LAMMPS
def lammps_available() -> bool:
    """Whether the `lammps` module imports and starts (its library and the MPI it links load)."""
    try:
        _preload_mpi()
        from lammps import lammps

        lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"]).close()
        return True
    except Exception:
        return False


def _preload_mpi():
    """The PyPI LAMMPS wheel links libmpi.so.12: load the one the mpich wheel installed (in this
    environment or the Python it was made from)."""
    for prefix in (sys.prefix, sys.base_prefix):
        for path in glob.glob(os.path.join(prefix, "lib", "libmpi.so.12*")):
            ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            return


def lammps_run(n, dt, steps, reps, comm=None):
    _preload_mpi()
    from lammps import lammps

    skin = 0.5 if dt >= 0.02 else 0.3
    L = (n / 3.0) ** (1.0 / 3.0)
    args = ["-log", "none", "-screen", "none", "-nocite"]
    lmp = lammps(cmdargs=args, comm=comm) if comm is not None else lammps(cmdargs=args)
    for line in ["units lj", "atom_style atomic", "comm_modify vel yes", f"region box block 0 {L} 0 {L} 0 {L}",
                 "create_box 1 box", f"create_atoms 1 random {n} 12345 box", "mass 1 1.0",
                 "velocity all create 1.0 4928 mom yes dist gaussian", "pair_style dpd 1.0 1.0 34387",
                 "pair_coeff 1 1 25.0 4.5 1.0", f"neighbor {skin} bin", "neigh_modify every 1 delay 0 check yes",
                 f"timestep {dt}", "fix 1 all nve", "thermo 0", "run 100"]:
        lmp.command(line)
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        lmp.command(f"run {steps} pre no post no")
        best = min(best, time.perf_counter() - t)
    kT, p = lmp.get_thermo("temp"), lmp.get_thermo("press")
    lmp.close()
    return {"n": n, "dt": dt, "skin": skin, "s_per_step": best / steps, "throughput": n * steps / best,
            "kT_last": kT, "p_last": p}


# ---------------------------------------------------------------- 2 ranks
def two_ranks(code, n, dt, steps, reps, timeout=900):
    cmd = ["mpiexec", "-n", "2", sys.executable, str(HERE), "--worker", code, str(n), str(dt), str(steps), str(reps)]
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"2-rank {code} run failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")


def worker(code, n, dt, steps, reps):
    if code == "lammps":
        _preload_mpi()
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    try:
        if code == "couplet":
            res = couplet_two_ranks(comm, n, dt, steps, reps)
        else:
            res = lammps_run(n, dt, steps, reps, comm)
        if comm.rank == 0:
            print("RESULT " + json.dumps(res), flush=True)
    except BaseException:
        import traceback

        traceback.print_exc()
        comm.Abort(1)


# ---------------------------------------------------------------- main
def main(argv=None):
    """Dispatch the suites: dpd (here), md (bench_md.py: LJ melt, Kremer-Grest melt), sph (bench_sph.py),
    runs (bench_runs.py: every particle case through `couplet run`, its kernel and LAMMPS)."""
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--suite", nargs="+", choices=["dpd", "md", "sph", "runs"], default=["dpd"])
    args, rest = ap.parse_known_args(argv)
    for suite in args.suite:
        if suite == "dpd":
            dpd_main(rest)
        else:
            import importlib

            sys.path.insert(0, str(Path(__file__).parent))
            module = importlib.import_module(f"bench_{suite}")
            print(f"\n== {module.__doc__.splitlines()[0]}")
            module.main(["--out", f"runs/bench_{suite}.json"])


def dpd_main(argv=None):
    global _dpd_pair_constant_xi
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3000, 24000])
    ap.add_argument("--dts", type=float, nargs="+", default=[0.04, 0.01])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=None, help="steps per repetition (default: about 0.3 s of work)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer, shorter repetitions")
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--no-end-to-end", action="store_true", help="skip the `couplet run` figures")
    ap.add_argument("--e2e-steps", type=int, default=400, help="steps of each `couplet run` (default 400)")
    ap.add_argument("--out", default="runs/bench_particles.json")
    ap.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        code, n, dt, steps, reps = args.worker
        return worker(code, int(n), float(dt), int(steps), int(reps))
    reps = 2 if args.quick else args.reps
    have_lammps = not args.no_lammps and lammps_available()
    rows = []

    def steps_for(n, code):
        if args.steps:
            return args.steps
        per = 2.5e-7 if code == "couplet" else 1e-6       # rough seconds per particle-step
        return int(max(20, min(500, (0.15 if args.quick else 0.4) / (per * n))))

    for n in args.sizes:
        for dt in args.dts:
            entry = {"n": n, "dt": dt}
            for r in args.ranks:
                st = steps_for(n, "couplet")
                res = couplet_run(n, dt, st, reps)[0] if r == 1 else two_ranks("couplet", n, dt, st, reps)
                entry[f"couplet_{r}"] = res
                if have_lammps:
                    st = steps_for(n, "lammps")
                    res = lammps_run(n, dt, st, reps) if r == 1 else two_ranks("lammps", n, dt, st, reps)
                    entry[f"lammps_{r}"] = res
            if not args.no_end_to_end:
                entry["couplet_run"] = end_to_end(n, dt, args.e2e_steps)
            rows.append(entry)
            _print_row(entry, args.ranks, have_lammps)
    # random-number share, largest size, dt = 0.04, one rank
    _dpd_pair_constant_xi = _make_constant_pair()
    n_big = max(args.sizes)
    _, sim = couplet_run(n_big, 0.04, 10, 1)
    share = rng_share(sim, reps=5 if args.quick else 15)
    share["n"] = sim.n_total
    print(f"\nrandom numbers: {100 * share['rng_share']:.1f} % of a step (N = {sim.n_total}, dt = 0.04;"
          f" pair loop {1e3 * share['pair_loop_s']:.2f} ms, with a constant instead"
          f" {1e3 * share['pair_loop_constant_xi_s']:.2f} ms, step {1e3 * share['step_s']:.2f} ms)")
    summary = _summary(rows, args.ranks, have_lammps)
    for line in summary["lines"]:
        print(line)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "rng": share, "summary": summary, "lammps": have_lammps,
                               "machine": _machine()}, indent=1))
    print(f"\nwritten {out}")


def _print_row(entry, ranks, have_lammps):
    parts = [f"N = {entry['n']:6d} dt = {entry['dt']:.2f}:"]
    for r in ranks:
        c = entry[f"couplet_{r}"]
        extra = f", exchange {100 * c['exchange_share']:.0f} %" if "exchange_share" in c else ""
        parts.append(f"couplet {r} rank {c['throughput'] / 1e6:6.2f}e6 ({1e3 * c['s_per_step']:.2f} ms/step{extra})")
        if have_lammps:
            lmp = entry[f"lammps_{r}"]
            parts.append(f"LAMMPS {lmp['throughput'] / 1e6:5.2f}e6 (x{c['throughput'] / lmp['throughput']:.2f})")
    if "couplet_run" in entry:
        e2e = entry["couplet_run"]
        vs = f" (x{e2e['throughput'] / entry['lammps_1']['throughput']:.2f} LAMMPS)" if "lammps_1" in entry else ""
        parts.append(f"couplet run {e2e['throughput'] / 1e6:5.2f}e6{vs}, {e2e['cpu_s']:.1f} CPU-s"
                     f" for {e2e['steps']} steps")
    print("  ".join(parts), flush=True)


def _summary(rows, ranks, have_lammps):
    out, lines = {}, ["", "summary (particle-steps/s; ratios measured in this run):"]
    for e in rows:
        key = f"N{e['n']}_dt{e['dt']}"
        c1 = e.get("couplet_1", {}).get("throughput")
        rec = {"couplet_1": c1}
        if "couplet_run" in e:
            rec["couplet_run"] = e["couplet_run"]["throughput"]
            if have_lammps and "lammps_1" in e:
                rec["couplet_run_vs_lammps_1"] = rec["couplet_run"] / e["lammps_1"]["throughput"]
        if 2 in ranks and c1:
            two = e["couplet_2"]
            rec.update(couplet_2=two["throughput"], efficiency_2=two["efficiency"],
                       efficiency_2_vs_halves=two["efficiency_vs_halves"],
                       efficiency_2_cpu=e["couplet_1"]["cpu_s_per_step"] / (2 * two["busy_s_per_step"]))
        if have_lammps and c1:
            rec["vs_lammps_1"] = c1 / e["lammps_1"]["throughput"]
            if 2 in ranks:
                rec["vs_lammps_2"] = e["couplet_2"]["throughput"] / e["lammps_2"]["throughput"]
        out[key] = rec
        text = f"  {key:16s} 1 rank {c1 / 1e6:6.2f}e6"
        if "efficiency_2" in rec:
            text += (f"  2 ranks {rec['couplet_2'] / 1e6:6.2f}e6 (efficiency {100 * rec['efficiency_2']:.0f} %;"
                     f" {100 * rec['efficiency_2_vs_halves']:.0f} % of two independent N/2 runs at the same time;"
                     f" CPU time {100 * rec['efficiency_2_cpu']:.0f} %)")
        if "vs_lammps_1" in rec:
            text += f"  vs LAMMPS: 1 rank x{rec['vs_lammps_1']:.2f}"
            if "vs_lammps_2" in rec:
                text += f", 2 ranks x{rec['vs_lammps_2']:.2f}"
        if "couplet_run" in rec:
            text += f"  couplet run (end to end) {rec['couplet_run'] / 1e6:6.2f}e6"
            if "couplet_run_vs_lammps_1" in rec:
                text += f" x{rec['couplet_run_vs_lammps_1']:.2f} LAMMPS"
        lines.append(text)
    return {"cases": out, "lines": lines}


def _machine():
    import platform

    cpu = ""
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except Exception:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "load_avg": os.getloadavg() if hasattr(os, "getloadavg") else None}


if __name__ == "__main__":
    main()
