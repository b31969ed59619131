"""The `couplet` command: run, check, report, sweep and replay."""
from __future__ import annotations

import argparse
import json
import sys

from couplet.interface.errors import ConfigError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="couplet", description="Concurrent multiscale simulation by domain decomposition")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a case as one mpiexec MPMD job")
    run.add_argument("case", nargs="?", default=None, help="case name or directory (default: heat-1d-split)")
    run.add_argument("--out", default=None, help="output folder (default: runs/NAME-<timestamp>)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a config value by its dotted key, e.g. run.t_end=0.2")
    run.add_argument("--strict", action="store_true",
                     help="exit 3 when a [metrics] check fails or a listed metric was not reported (named)")
    check = sub.add_parser("check", help="validate a case without running it")
    check.add_argument("case", nargs="?", default=None)
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    check.add_argument("--resolve", default=None, metavar="FILE",
                       help="also write the resolved case (what the programs read, e.g. RUN/case.json) to FILE")
    check.add_argument("--out", default="RUN", help="run folder named in the printed lines (default: RUN)")
    for sub_parser in (run, check):
        sub_parser.add_argument("--launcher", choices=["mpiexec", "srun"], default=None,
                                help="start the job with mpiexec (default) or Slurm's srun --multi-prog"
                                     " (env COUPLET_LAUNCHER)")
        sub_parser.add_argument("--mpiexec", default=None, metavar="PATH",
                                help="a system mpiexec instead of the mpich wheel's (env COUPLET_MPIEXEC)")
        sub_parser.add_argument("--hostfile", default=None, metavar="FILE",
                                help="hosts, one a line (env COUPLET_HOSTFILE)")
        sub_parser.add_argument("--hosts", default=None, metavar="H1,H2",
                                help="comma-separated hosts (env COUPLET_HOSTS)")
    report = sub.add_parser("report", help="write RUN/report.html: checks, cost per domain, figures")
    report.add_argument("run", help="the folder of a finished run (with summary.json)")
    replay = sub.add_parser("replay", help="re-run one domain of a recorded run (run.record = true) alone")
    replay.add_argument("run", help="the folder of a recorded run")
    replay.add_argument("--domain", required=True)
    replay.add_argument("--out", default=None, help="output folder (default: RUN/replay)")
    sweep = sub.add_parser("sweep", help="run a case for several values of one key; cost against error")
    sweep.add_argument("case")
    sweep.add_argument("--vary", required=True, metavar="KEY=v1,v2,...")
    sweep.add_argument("--out", default=None)
    sweep.add_argument("--metric", default=None, help="error metric for the plot (default: the first *error*/*diff*)")
    sweep.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "check":
            from pathlib import Path

            from couplet.run.case import load_case, solver_configs
            from couplet.run.launch import build_command, programs, write_resolved
            from couplet.run.launchers import job_script, multi_prog_text
            from couplet.solvers.common.ports import describe
            from couplet.solvers.common.units import describe_units

            case = load_case(args.case, args.overrides)
            launcher = _launcher(args)
            print(f"{case.file}: ok ({len(case.domains)} domains, {len(case.interfaces)} interfaces)")
            print("\n".join(describe(case, solver_configs(case)) + describe_units(case, solver_configs(case))))
            config, run_dir = Path(args.out) / "case.json", Path(args.out)
            if args.resolve:
                config = write_resolved(case, Path(args.resolve))
                run_dir = config.parent
                print(f"wrote {config}")
            if launcher.kind == "srun":
                ranks = sum(d.ranks for d in case.domains.values())
                print("# a Slurm batch script (sbatch) running the case in its allocation:")
                print(job_script(args.case or case.file, ranks, str(run_dir), case.name, launcher, args.overrides), end="")
                print(f"# in it, the launcher writes {run_dir}/multi-prog.conf and runs:")
                print(" ".join(build_command(case, config, run_dir, launcher)))
                print(multi_prog_text(programs(case, config, run_dir), list(case.domains)), end="")
            else:
                print(" ".join(build_command(case, config, run_dir, launcher)))
            return 0
        if args.command == "run":
            from couplet.run.launch import run_case

            summary = run_case(args.case, args.out, args.overrides, launcher=_launcher(args))
            _report(summary)
            code = {"ok": 0, "stopped": 0, "interrupted": 130}.get(summary["status"], 1)
            if code == 0 and args.strict:
                failing = strict_failures(summary)
                if failing:
                    print(f"couplet run --strict: {len(failing)} check(s) not met: {'; '.join(failing)}",
                          file=sys.stderr)
                    return 3
            return code
        if args.command == "report":
            from couplet.run.report import write_report

            print(f"wrote {write_report(args.run)}")
            return 0
        if args.command == "replay":
            from couplet.run.replay import replay

            result = replay(args.run, args.domain, args.out)
            for line in result["differences"]:
                print(f"  {line}", file=sys.stderr)
            verdict = "bit-identical to the recorded run" if result["identical"] else "DIFFERS from the recorded run"
            print(f"replay of {args.domain!r} -> {result['out']}: {verdict}"
                  f" ({len(result.get('datasets_compared', []))} datasets and the metrics compared)")
            return 0 if result["identical"] else 1
        if args.command == "sweep":
            from couplet.run.sweep import sweep, table

            result = sweep(args.case, args.vary, args.out, args.overrides, args.metric)
            print(table(result))
            print(f"wrote {result['out']}/sweep.json, sweep.png and sweep.html")
            return 0 if all(r["status"] == "ok" for r in result["rows"]) else 1
    except ConfigError as exc:
        print(f"couplet: config error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 2


def _launcher(args):
    from couplet.run.launchers import Launcher

    return Launcher.choose(args.launcher, args.mpiexec, args.hostfile, args.hosts)


def strict_failures(summary: dict) -> list[str]:
    """The [metrics] checks a run did not meet, named: failing values and metrics nobody reported
    (a check that does not apply to an overridden run, pass None, is neither)."""
    failing = [f"{k} = {c['value']!r} failed" for k, c in summary["checks"].items()
               if c["pass"] is False and c["value"] is not None]
    return failing + [f"{k} missing" for k, c in summary["checks"].items() if c["value"] is None]


def _report(summary: dict) -> None:
    print(f"case {summary['case']}: {summary['status']} in {summary['wall_s']:.2f} s -> {summary['out']}/summary.json")
    if summary.get("error"):
        print(f"error: {summary['error']}", file=sys.stderr)
    for name, dom in summary["domains"].items():
        if "steps" in dom:
            cpu = f", {dom['cpu_s']:.2f} CPU-s" if "cpu_s" in dom else ""
            print(f"  {name}: {dom['solver']} x{dom['ranks']}, {dom['steps']} steps, {dom['wall_s']:.2f} s"
                  f" (start-up {dom['startup_s']:.2f} s, coupling {dom['coupling_s']:.2f} s{cpu})")
    for warning in summary.get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)
    for key, value in summary["metrics"].items():
        check = summary["checks"].get(key)
        mark = "" if check is None else {True: "  [pass]", False: "  [FAIL]"}.get(check["pass"], "  [n/a: overridden]")
        print(f"  {key} = {json.dumps(value)}{mark}")
    for line in summary.get("check_errors", []):
        print(f"error: {line}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
