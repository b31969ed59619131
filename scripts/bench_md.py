"""MD benchmarks against LAMMPS in the same run: the LJ melt and a Kremer-Grest polymer melt.

    python scripts/bench_md.py [--steps 500] [--repeats 3] [--skip-polymer] [--out bench_md.json]
    python scripts/bench_md.py --two-ranks [--steps 300] [--repeats 7]     # 2-rank parallel efficiency

LJ melt (LAMMPS `bench/in.lj`): fcc at rho = 0.8442, 32,000 atoms (20^3 cells), T0 = 1.44,
LJ cut at 2.5 (not shifted), dt = 0.005, NVE, one core. couplet runs its Verlet list (skin 0.3,
rebuilt when a particle moved more than skin/2, so it never misses a pair); LAMMPS runs in.lj as
published (skin 0.3, rebuilt every 20 steps without a check) and with `check yes` every step
(the like-for-like safe setting). Runs of the two codes alternate, `--repeats` times each, and the
medians are reported with their ratio (the machine is shared: quote ratios from one run).

Polymer melt: Kremer-Grest, bead density 0.85, chains of 10, kT = 1, WCA + FENE (k = 30,
R0 = 1.5), dt = 0.01, Langevin (gamma = 1) and the DPD thermostat; couplet pushes its random
walks apart, writes the configuration as a LAMMPS data file, and LAMMPS runs it with
`bond_style fene` (FENE plus the WCA of bonded pairs, hence `special_bonds fene`),
`pair_style lj/cut 1.1225`, skin 0.4 every 1 delay 0 check yes, `fix nve` + `fix langevin`.

Two ranks (`--two-ranks`): the same LJ melt in one `mpiexec -n 2` job, repetition after repetition
(so all variants see the same machine), as scripts/bench_particles.py measures DPD: the 2-rank run
of N; two independent one-rank runs of the halves at the same time; rank 0 alone with N while rank
1 naps (the baseline of the efficiency T1 / (2 T2)). Reported: the median of the per-repetition
efficiencies, the 2-rank step against the concurrent halves (the decomposition's own cost, on a
machine where two processes get less than twice one), and T1 / (2 T2) in CPU seconds with polling
excluded (the step as if each rank had a core of its own).

LAMMPS is the `lmp` binary on PATH (or the `lammps` Python module); `pip install "lammps"` brings
it. It is only a peer for this script, never a dependency of couplet. Prints a table and writes
JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

LAMMPS_REFERENCE = {"lj_melt": 2.76e6}   # LAMMPS (22 Jul 2025) lj/cut, 1 core, measured on this kind of machine

LJ_IN = """units lj
atom_style atomic
lattice fcc 0.8442
region box block 0 {n} 0 {n} 0 {n}
create_box 1 box
create_atoms 1 box
mass 1 1.0
velocity all create 1.44 87287 loop geom
pair_style lj/cut 2.5
pair_coeff 1 1 1.0 1.0 2.5
neighbor 0.3 bin
neigh_modify {neigh}
fix 1 all nve
thermo {steps}
run {steps}
"""

KG_SETUP = """units lj
atom_style bond
special_bonds fene
read_data {data}
mass 1 1.0
velocity all create 1.0 4928459 loop geom
pair_style lj/cut 1.122462048309373
pair_modify shift yes
pair_coeff 1 1 1.0 1.0 1.122462048309373
bond_style fene
bond_coeff 1 30.0 1.5 1.0 1.0
neighbor 0.4 bin
neigh_modify every 1 delay 0 check yes
fix 1 all nve
fix 2 all langevin 1.0 1.0 1.0 {seed}
timestep {dt}
"""   # the Kremer-Grest melt in LAMMPS: the throughput run and the reference run share it

CHAIN_IN = KG_SETUP + """thermo {steps}
run {steps}
"""


def lammps_command():
    exe = shutil.which("lmp") or shutil.which("lmp_serial") or shutil.which("lmp_mpi")
    if exe:
        return [exe]
    try:
        import lammps  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-c", "import sys, lammps; L = lammps.lammps(cmdargs=['-log', 'none']);"
            " L.file(sys.argv[1])"]


def run_lammps(cmd, script: str, workdir: Path) -> dict:
    """Run one LAMMPS input; atom-steps/s from its 'Loop time' line."""
    path = workdir / "in.bench"
    path.write_text(script)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    binary = cmd[0].endswith(("lmp", "lmp_serial", "lmp_mpi"))
    args = cmd + (["-in", str(path), "-log", "none"] if binary else [str(path)])   # Loop time is read from the screen
    done = subprocess.run(args, cwd=workdir, capture_output=True, text=True, env=env, timeout=1800)
    text = done.stdout + done.stderr
    m = re.search(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    if done.returncode != 0 or not m:
        raise RuntimeError(f"LAMMPS failed (exit {done.returncode}):\n{text[-2000:]}")
    loop, steps, atoms = float(m.group(1)), int(m.group(3)), int(m.group(4))
    builds = re.search(r"Neighbor list builds = (\d+)", text)
    return {"atom_steps_per_s": atoms * steps / loop, "seconds": loop, "steps": steps, "atoms": atoms,
            "neighbor_builds": int(builds.group(1)) if builds else None}


def lj_melt(n: int = 20, skin: float = 0.3, comm=None, half: bool = False):
    """The LJ melt of LAMMPS' bench/in.lj (fcc of n^3 cells) as a Simulation on comm's ranks;
    half: its first half along x (n/2 x n x n cells)."""
    from couplet.solvers.md.config import Params
    from couplet.solvers.md.simulation import Simulation

    rho = 0.8442
    length = n * (4.0 / rho) ** (1.0 / 3.0)
    box = (length / 2 if half else length, length, length)
    p = Params(box=box, rho=rho, T=1.44, rc=2.5, shift=False, dt=0.005, thermostat="none", skin=skin)
    sim = Simulation(p, seed=87287, comm=comm)
    assert sim.n == 4 * n ** 3 // (2 if half else 1)
    return sim


def couplet_lj(steps: int, n: int = 20, skin: float = 0.3) -> dict:
    sim = lj_melt(n, skin)
    assert sim.md.mode == "verlet"
    sim.integrate(10, "none", sim.p.dt)                  # compiled code loaded, lists allocated
    b0 = sim.md.builds()
    t0 = time.perf_counter()
    sim.integrate(steps, "none", sim.p.dt, energy_every=steps)       # energies at the end, as LAMMPS' thermo
    wall = time.perf_counter() - t0
    e = sim.sample("none")
    return {"atom_steps_per_s": sim.n * steps / wall, "seconds": wall, "steps": steps, "atoms": sim.n,
            "neighbor_builds": sim.md.builds() - b0, "final_kT": e["kT"]}


def polymer_melt(n_chains: int, length: int, skin: float = 0.4):
    """A pushed-off Kremer-Grest melt (Simulation) and its box."""
    from couplet.solvers.md.config import Params
    from couplet.solvers.md.simulation import Simulation

    side = (n_chains * length / 0.85) ** (1.0 / 3.0)
    p = Params(box=(side,) * 3, rho=0.85, potential="wca", chain_length=length, dt=0.01, thermostat="langevin",
               gamma=1.0, skin=skin, pushoff_steps=1000)
    sim = Simulation(p, seed=4)
    assert sim.n == n_chains * length
    sim.pushoff()
    return sim


def write_lammps_data(sim, path: Path) -> None:
    got = sim.md.gather("x")
    x = got["x"] - sim.box * np.floor(got["x"] / sim.box)
    n, length = sim.n, sim.p.chain_length
    bonds = [(a + 1, a + 2) for m in range(n // length) for a in range(m * length, (m + 1) * length - 1)]
    lo_hi = [f"0 {float(sim.box[d])!r} {a}lo {a}hi" for d, a in enumerate("xyz")]
    lines = ["couplet Kremer-Grest melt", "", f"{n} atoms", f"{len(bonds)} bonds", "1 atom types", "1 bond types", "",
             *lo_hi, "", "Atoms # bond", ""]
    lines += [f"{i + 1} {i // length + 1} 1 {x[i, 0]:.12f} {x[i, 1]:.12f} {x[i, 2]:.12f}" for i in range(n)]
    lines += ["", "Bonds", ""] + [f"{k + 1} 1 {a} {b}" for k, (a, b) in enumerate(bonds)]
    path.write_text("\n".join(lines) + "\n")


def couplet_melt(sim, steps: int, kind: str) -> dict:
    sim.integrate(10, kind, sim.p.dt)
    b0 = sim.md.builds()
    t0 = time.perf_counter()
    sim.integrate(steps, kind, sim.p.dt, energy_every=steps)
    wall = time.perf_counter() - t0
    return {"atom_steps_per_s": sim.n * steps / wall, "seconds": wall, "steps": steps, "atoms": sim.n,
            "neighbor_builds": sim.md.builds() - b0, "kT": sim.sample(kind)["kT"]}


MELT_REF_IN = KG_SETUP + """thermo 1000
run {equil}
reset_timestep 0
compute t all temp
variable t equal c_t
variable p equal press
fix av all ave/time 10 {nrep} {prod} v_t v_p file thermo_avg.txt
dump 1 all custom {every} melt.dump id mol x y z
dump_modify 1 sort id
run {prod}
"""


def melt_reference(n_chains: int, length: int, t_equil: float, t_prod: float, dt: float = 0.01, seed: int = 4) -> dict:
    """<R_ee^2>, <R_g^2> and the mean bond of the same Kremer-Grest melt run by LAMMPS (Langevin, gamma = 1),
    from couplet's pushed-off start; written into the polymer-melt case as its independent reference."""
    from couplet.solvers.md.observables import chain_conformations, unwrap_chains

    lmp = lammps_command()
    if lmp is None:
        raise SystemExit("--melt-reference needs LAMMPS (pip install lammps)")
    sim = polymer_melt(n_chains, length)
    work = Path(tempfile.mkdtemp(prefix="melt_ref_"))
    write_lammps_data(sim, work / "data.chain")
    equil, prod = int(round(t_equil / dt)), int(round(t_prod / dt))
    every = max(prod // 200, 1)
    t0 = time.perf_counter()
    run_lammps(lmp, MELT_REF_IN.format(data=work / "data.chain", seed=seed, dt=dt, equil=equil, prod=prod,
                                       every=every, nrep=prod // 10), work)
    ree2, rg2, bonds = [], [], []
    n = sim.n
    lines = (work / "melt.dump").read_text().split("ITEM: TIMESTEP")[1:]
    for frame in lines:
        rows = np.array([r.split() for r in frame.split("ITEM: ATOMS")[1].strip().splitlines()[1:]], float)
        rows = rows[np.argsort(rows[:, 0])]
        c = chain_conformations(unwrap_chains(rows[:, 2:5], n // length, length, sim.box))
        ree2.append(c["ree2"].mean())
        rg2.append(c["rg2"].mean())
        bonds.append(c["bonds"].mean())
    from couplet.solvers.particles.analysis import block_average

    avg = np.atleast_2d(np.loadtxt(work / "thermo_avg.txt"))
    out = {"lammps": " ".join(lmp), "beads": n, "chain_length": length, "t_equil": t_equil, "t_prod": t_prod, "dt": dt,
           "frames": len(ree2), "wall_s": time.perf_counter() - t0,
           "ree2": block_average(ree2, 5), "rg2": block_average(rg2, 5), "mean_bond": block_average(bonds, 5),
           "kT": float(np.mean(avg[:, 1])), "pressure": float(np.mean(avg[:, 2]))}
    shutil.rmtree(work, ignore_errors=True)
    return out


def timed_lj(sim, steps: int, comm=None) -> tuple[float, float]:
    """Wall seconds of `steps` NVE steps (energies on the last), between barriers on several ranks,
    and this rank's CPU seconds of them less those burnt polling for neighbours."""
    dec = sim.md.dec
    if comm is not None:
        comm.Barrier()
    w0, c0, t0 = dec.wait_cpu_s, time.process_time(), time.perf_counter()
    sim.integrate(steps, "none", sim.p.dt, energy_every=steps)
    cpu = time.process_time() - c0 - (dec.wait_cpu_s - w0)
    if comm is not None:
        comm.Barrier()
    return time.perf_counter() - t0, cpu


def two_ranks_worker(steps: int, repeats: int, skin: float) -> None:
    """Inside `mpiexec -n 2`, repetition after repetition: the 2-rank run of the LJ melt; two
    independent one-rank runs of its halves at the same time (what two processes get from the
    cores now); rank 0 alone with the whole melt while rank 1 naps."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    two, half = lj_melt(skin=skin, comm=comm), lj_melt(skin=skin, half=True)
    alone = lj_melt(skin=skin) if comm.rank == 0 else None
    for sim in (two, half, alone):
        if sim is not None:
            sim.integrate(10, "none", sim.p.dt)
    t_two, t_half, t_alone, c_two, c_alone = [], [], [], [], []
    for _ in range(repeats):
        wall, cpu = timed_lj(two, steps, comm)
        t_two.append(wall)
        c_two.append(comm.allreduce(cpu, op=MPI.MAX))        # the busier rank
        comm.Barrier()
        t_half.append(comm.allreduce(timed_lj(half, steps)[0], op=MPI.MAX))
        req = comm.Ibarrier()            # rank 1 naps meanwhile (a spinning wait would take a core)
        if alone is not None:
            wall, cpu = timed_lj(alone, steps)
            t_alone.append(wall)
            c_alone.append(cpu)
        while not req.Test():
            time.sleep(1e-3)
    two.md.dec.wait_sends()
    if comm.rank == 0:
        med = statistics.median
        eff = [a / (2 * b) for a, b in zip(t_alone, t_two)]
        out = {"system": "LJ melt rho=0.8442 rc=2.5 N=32000 dt=0.005 NVE", "steps": steps, "repeats": repeats,
               "mode_two": two.md.mode, "mode_one": alone.md.mode, "grid": [int(g) for g in two.md.dec.dims],
               "two_s": t_two, "half_s": t_half, "alone_s": t_alone, "two_busy_cpu_s": c_two, "alone_cpu_s": c_alone,
               "efficiencies": eff,
               "two_atom_steps_per_s": two.n * steps / med(t_two),
               "one_atom_steps_per_s": two.n * steps / med(t_alone),
               "efficiency_median": med(eff),
               "efficiency_of_medians": med(t_alone) / (2 * med(t_two)),
               # the decomposition alone (ghosts, messages, imbalance): the halves run at the same time
               "efficiency_vs_halves_median": med([h / b for h, b in zip(t_half, t_two)]),
               # the busier rank's CPU time of the work, polling excluded: each rank with a core of its own
               "efficiency_cpu_median": med([a / (2 * b) for a, b in zip(c_alone, c_two)])}
        print("RESULT " + json.dumps(out))


def two_ranks(steps: int, repeats: int, skin: float) -> dict:
    cmd = ["mpiexec", "-n", "2", sys.executable, __file__, "--worker", "--steps", str(steps), "--repeats",
           str(repeats), "--skin", str(skin)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"2-rank run failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")


def median_of(runs: list[dict]) -> float:
    return statistics.median(r["atom_steps_per_s"] for r in runs)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skin", type=float, default=0.3)
    ap.add_argument("--skip-polymer", action="store_true")
    ap.add_argument("--skip-lj", action="store_true")
    ap.add_argument("--melt-skin", type=float, default=0.4)
    ap.add_argument("--polymer-chains", type=int, default=1000)
    ap.add_argument("--out", default="runs/bench_md.json")
    ap.add_argument("--melt-reference", type=int, metavar="LENGTH", default=None,
                    help="only compute the LAMMPS reference of the polymer-melt case for chains of LENGTH beads")
    ap.add_argument("--melt-chains", type=int, default=287)
    ap.add_argument("--melt-time", type=float, nargs=2, default=(200.0, 400.0), metavar=("T_EQUIL", "T_PROD"))
    ap.add_argument("--two-ranks", action="store_true",
                    help="only the LJ melt's 2-rank parallel efficiency (one mpiexec job)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return two_ranks_worker(args.steps, args.repeats, args.skin)
    if args.two_ranks:
        res = two_ranks(args.steps, args.repeats, args.skin)
        print(f"LJ melt, {res['steps']} steps x {res['repeats']}, grid {res['grid']}: 1 rank ({res['mode_one']})"
              f" {res['one_atom_steps_per_s']:.3g}, 2 ranks ({res['mode_two']}) {res['two_atom_steps_per_s']:.3g}"
              f" atom-steps/s; efficiency median {res['efficiency_median']:.3f}"
              f" (per repetition: {', '.join(f'{e:.2f}' for e in res['efficiencies'])});"
              f" vs the halves at the same time {res['efficiency_vs_halves_median']:.3f};"
              f" CPU time (polling excluded) {res['efficiency_cpu_median']:.3f}")
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(res, indent=1))
        return res
    if args.melt_reference:
        ref = melt_reference(args.melt_chains, args.melt_reference, *args.melt_time)
        print(json.dumps(ref, indent=1))
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(ref, indent=1))
        return ref
    lmp = lammps_command()
    result = {"machine": {"cpus": os.cpu_count(), "load_avg": os.getloadavg()},
              "lammps": " ".join(lmp) if lmp else None, "reference": LAMMPS_REFERENCE, "benchmarks": {}}
    work = Path(tempfile.mkdtemp(prefix="bench_md_"))
    runs = {"couplet": [], "lammps": [], "lammps_check": []}
    for _ in range(0 if args.skip_lj else args.repeats):
        runs["couplet"].append(couplet_lj(args.steps, skin=args.skin))
        if lmp:
            for key, neigh in (("lammps", "delay 0 every 20 check no"), ("lammps_check", "delay 0 every 1 check yes")):
                runs[key].append(run_lammps(lmp, LJ_IN.format(n=20, steps=args.steps, neigh=neigh), work))
    lj = {"system": "LJ melt rho=0.8442 rc=2.5 N=32000 dt=0.005 NVE, 1 core", "runs": runs}
    if not args.skip_lj:
        report_lj(lj, runs, lmp, args)
        result["benchmarks"]["lj_melt"] = lj
    if not args.skip_polymer:
        report_polymer(result, lmp, args, work)
    shutil.rmtree(work, ignore_errors=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"-> {args.out}")
    return result


def report_lj(lj, runs, lmp, args) -> None:
    lj["couplet_median"] = median_of(runs["couplet"])
    if lmp:
        lj["lammps_median"] = median_of(runs["lammps"])
        lj["lammps_check_median"] = median_of(runs["lammps_check"])
        lj["ratio_vs_lammps"] = lj["couplet_median"] / lj["lammps_median"]
        lj["ratio_vs_lammps_check"] = lj["couplet_median"] / lj["lammps_check_median"]
        lj["pairwise_ratios"] = [a["atom_steps_per_s"] / b["atom_steps_per_s"]      # back-to-back runs
                                 for a, b in zip(runs["couplet"], runs["lammps"])]
    lj["ratio_vs_reference"] = lj["couplet_median"] / LAMMPS_REFERENCE["lj_melt"]
    print(f"LJ melt, 32000 atoms, {args.steps} steps, medians of {args.repeats} (atom-steps/s):")
    print(f"  couplet (Verlet, skin {args.skin}, checked)  {lj['couplet_median']:.3g}"
          f"  builds {[r['neighbor_builds'] for r in runs['couplet']]}")
    if lmp:
        print(f"  LAMMPS in.lj (every 20, no check)   {lj['lammps_median']:.3g}   ratio {lj['ratio_vs_lammps']:.2f}"
              f"  (back-to-back pairs: {', '.join(f'{r:.2f}' for r in lj['pairwise_ratios'])})")
        print(f"  LAMMPS check yes every 1            {lj['lammps_check_median']:.3g}   ratio"
              f" {lj['ratio_vs_lammps_check']:.2f}")
    print(f"  vs LAMMPS lj/cut measured earlier on this kind of machine, 2.76e6: {lj['ratio_vs_reference']:.2f}")


def report_polymer(result, lmp, args, work) -> None:
    sim = polymer_melt(args.polymer_chains, 10, args.melt_skin)
    data = work / "data.chain"
    write_lammps_data(sim, data)
    prun = {"couplet_langevin": [], "couplet_dpd": [], "lammps_langevin": []}
    for _ in range(args.repeats):
        prun["couplet_langevin"].append(couplet_melt(sim, args.steps, "langevin"))
        prun["couplet_dpd"].append(couplet_melt(sim, args.steps, "dpd"))
        if lmp:
            prun["lammps_langevin"].append(run_lammps(lmp, CHAIN_IN.format(data=data, steps=args.steps, seed=904297, dt=0.01), work))
    pm = {"system": f"Kremer-Grest melt, {sim.n} beads, chains of 10, rho=0.85, dt=0.01, 1 core", "runs": prun}
    for key, rr in prun.items():
        if rr:
            pm[key + "_median"] = median_of(rr)
    if lmp:
        pm["ratio_langevin_vs_lammps"] = pm["couplet_langevin_median"] / pm["lammps_langevin_median"]
    result["benchmarks"]["polymer_melt"] = pm
    print(f"Kremer-Grest melt, {sim.n} beads, {args.steps} steps (bead-steps/s):")
    print(f"  couplet Langevin {pm['couplet_langevin_median']:.3g}   DPD thermostat {pm['couplet_dpd_median']:.3g}")
    if lmp:
        print(f"  LAMMPS Langevin  {pm['lammps_langevin_median']:.3g}   ratio {pm['ratio_langevin_vs_lammps']:.2f}")


if __name__ == "__main__":
    main()
