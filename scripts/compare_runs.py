"""Run every case short on two checkouts and compare all their metrics.

    python scripts/compare_runs.py --ref e56ec41            # this checkout against commit e56ec41
    python scripts/compare_runs.py --ref main --cases lj-fluid,heat-1d-split

The old checkout is made as a git worktree of REF in a temporary folder, with a virtual environment that
sees this Python's packages and installs only couplet itself (no download). Both sides run
`couplet run CASE --set ...` with the same short overrides (SHORT below) and the same seeds; every number
in summary.json's metrics and in each domain's result.json metrics is compared: `identical` (bit for
bit), `round-off` (|difference| <= rtol * |value| + atol; atol covers numbers that are themselves round-off,
such as a mass-balance residual of 1e-19), or `DIFFERS`. Exit status 1 when anything differs,
a case fails on one side, or a metric exists on one side only.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_TWO_LAYER = ["run.t_end=72.0", "coupling.t_equil=20.0", "domains.dpd.params.box=[6.0, 6.0, 6.0]",
              "domains.fdm.params.channel.y0=3.0", "reference.profile.h=[3.0, 10.0]",
              "reference.profile.owned.dpd=[0.0, 3.0]", "reference.profile.owned.fdm=[3.0, 13.0]"]
_THREE = ["run.t_end=72.0", "coupling.t_equil=20.0", "domains.wall.params.box=[6.0, 5.0, 6.0]",
          "domains.mid.params.box=[6.0, 6.0, 6.0]", "domains.mid.units.origin=[2.0]",
          "domains.fdm.params.channel.y0=6.0", "domains.fdm.params.channel.L=6.0", "domains.fdm.params.channel.ny=24",
          "reference.profile.h=[12.0]", "reference.profile.owned.wall=[0.0, 3.0]",
          "reference.profile.owned.mid=[3.0, 7.0]", "reference.profile.owned.fdm=[6.0, 12.0]"]
_TRIPLE = ["run.t_end=72.0", "domains.md.params.coupling.t_equil=10.0", "domains.mid.params.coupling.t_equil=20.0",
           "domains.md.params.box=[6.0, 11.0, 6.0]", "domains.mid.params.box=[6.0, 6.0, 6.0]"]

# Short versions of every case: seconds each, same physics; what is not listed runs as shipped.
SHORT = {
    "dpd-couette-walls": ["run.t_end=20", "run.t_equil=4", "domains.dpd.params.box=[6.0, 8.0, 6.0]",
                          "domains.dpd.params.profile_bins=12"],
    "dpd-equilibrium": ["run.t_end=8", "run.t_equil=2", "domains.dpd.params.box=[6.0, 6.0, 6.0]",
                        "domains.dpd.params.rdf_samples=2"],
    "dpd-poiseuille-periodic": ["run.t_end=12", "run.t_equil=2", "domains.dpd.params.box=[6.0, 12.0, 6.0]",
                                "domains.dpd.params.profile_bins=24"],
    "lj-fluid": ["run.t_end=3.0", "run.t_equil=1.0", "domains.md.params.box=[8.0, 8.0, 8.0]"],
    "polymer-melt": ["run.t_end=2.0", "run.t_equil=1.0", "domains.md.params.box=[7.0, 7.0, 7.0]"],
    "heat-2d-split": ["run.t_end=0.005"],
    "sph-couette-transient-single": ["run.t_end=0.05"],
    "sph-couette-transient": ["run.t_end=0.05"],
    "sph-perturbation": ["run.t_end=0.05"],
    "sph-cylinder-channel": ["run.t_end=0.01"],
    "sph-cylinder-channel-single": ["run.t_end=0.01"],
    "hybrid-couette-dpd-fdm": ["run.t_end=72.0", "coupling.t_equil=20.0", "domains.dpd.params.box=[6.0, 6.0, 6.0]",
                               "domains.fdm.params.channel.y0=3.0", "domains.fdm.params.channel.L=10.0",
                               "domains.fdm.params.channel.ny=40", "domains.fdm.params.channel.windows=3"],
    "hybrid-poiseuille-dpd-fdm": ["run.t_end=72.0", "coupling.t_equil=20.0", "domains.dpd.params.box=[6.0, 6.0, 6.0]",
                                  "domains.fdm.params.channel.y0=3.0", "domains.fdm.params.channel.L=10.0",
                                  "domains.fdm.params.channel.ny=40", "domains.fdm.params.channel.windows=3"],
    # the multi-domain channels (tests/test_triple.py's reduced sizes, 10 intervals)
    "two-layer-couette-dpd-fdm": _TWO_LAYER,
    "two-layer-poiseuille-dpd-fdm": _TWO_LAYER,
    "three-domain-couette-dpd-dpd-fdm": _THREE,
    "three-domain-poiseuille-dpd-dpd-fdm": _THREE,
    "triple-decker-couette": _TRIPLE,
    "triple-decker-poiseuille": _TRIPLE,
}
# Keys that measure the machine, not the physics.
TIMING = ("wall", "startup", "coupling", "cpu", "_s", "per_s", "seconds", "time_per")


def numbers(run_dir: Path) -> dict[str, float]:
    """Every metric of a run: summary-level and per domain, flattened to 'domain.metric'."""
    found = {}
    summary = json.loads((run_dir / "summary.json").read_text())
    for key, value in (summary.get("metrics") or {}).items():
        found[f"summary.{key}"] = value
    for result in sorted(run_dir.glob("*/result.json")):
        for key, value in (json.loads(result.read_text()).get("metrics") or {}).items():
            found[f"{result.parent.name}.{key}"] = value
    found["status"] = summary.get("status")
    return {k: v for k, v in found.items() if not any(t in k for t in TIMING)}


def run_case(couplet: str, cwd: Path, case: str, out: Path, extra=()) -> dict | str:
    cmd = [couplet, "run", str(cwd / "cases" / case), "--out", str(out)]
    for item in [*SHORT.get(case, []), *extra]:
        cmd += ["--set", item]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if not (out / "summary.json").exists():
        return f"no summary.json (exit {proc.returncode}): {proc.stderr.strip()[-300:]}"
    return numbers(out)


def verdict(old, new, rtol: float, atol: float) -> str:
    if old == new:
        return "identical"
    try:
        a, b = float(old), float(new)
    except (TypeError, ValueError):
        return "DIFFERS"
    if math.isnan(a) and math.isnan(b):
        return "identical"
    return "round-off" if abs(a - b) <= rtol * max(abs(a), abs(b)) + atol else "DIFFERS"


def old_checkout(ref: str, where: Path) -> str:
    """A worktree of ref with its own couplet installed; returns its `couplet` command. A folder
    `where` that holds such a checkout of ref already is reused (with its compiled kernels)."""
    couplet = where / ".venv/bin/couplet"
    if couplet.exists():
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True)
        want = subprocess.run(["git", "-C", str(ROOT), "rev-parse", ref], capture_output=True, text=True)
        if head.returncode == 0 and head.stdout.strip() == want.stdout.strip():
            return str(couplet)
        raise SystemExit(f"{where} holds another checkout than {ref}: remove it or name another folder")
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), ref],
                   check=True, capture_output=True)
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(where / ".venv")], check=True)
    subprocess.run([str(where / ".venv/bin/pip"), "install", "-q", "--no-deps", "-e", str(where)],
                   check=True, capture_output=True)
    return str(couplet)


def remove_checkout(where: Path) -> None:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(where)], capture_output=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ref", required=True, help="git commit or branch of the old checkout")
    parser.add_argument("--cases", default="", help="comma-separated case names (default: every case)")
    parser.add_argument("--rtol", type=float, default=1e-10, help="relative difference called round-off")
    parser.add_argument("--atol", type=float, default=1e-15, help="absolute difference called round-off")
    parser.add_argument("--json", default="", help="also write the comparison to this file")
    parser.add_argument("--old-dir", default="", help="keep the old checkout (and its compiled kernels) here,"
                        " reused by the next call with the same --ref")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="an override for both sides, after the short ones (repeatable)")
    args = parser.parse_args(argv)

    cases = args.cases.split(",") if args.cases else sorted(p.parent.name for p in ROOT.glob("cases/*/case.toml"))
    new_couplet = shutil.which("couplet", path=str(Path(sys.executable).parent)) or "couplet"
    tmp = Path(tempfile.mkdtemp(prefix="compare-runs-"))
    where = Path(args.old_dir).resolve() if args.old_dir else tmp / "old"
    rows, bad = [], 0
    try:
        old_couplet = old_checkout(args.ref, where)
        for case in cases:
            if not (where / "cases" / case / "case.toml").exists():
                print(f"{case}: new case (not in {args.ref})")
                continue
            old = run_case(old_couplet, where, case, tmp / "runs-old" / case, args.set)
            new = run_case(new_couplet, ROOT, case, tmp / "runs-new" / case, args.set)
            if isinstance(old, str) or isinstance(new, str):
                bad += 1
                print(f"{case}: FAILED  old: {old if isinstance(old, str) else 'ok'}  "
                      f"new: {new if isinstance(new, str) else 'ok'}")
                continue
            for key in sorted(set(old) | set(new)):
                if key not in old or key not in new:
                    v = "only in new" if key not in old else "only in old"
                else:
                    v = verdict(old[key], new[key], args.rtol, args.atol)
                bad += v not in ("identical", "round-off")
                rows.append({"case": case, "metric": key, "old": old.get(key), "new": new.get(key), "verdict": v})
            worst = {r["verdict"] for r in rows if r["case"] == case}
            print(f"{case}: {len(old)} numbers, " + ", ".join(f"{sum(r['verdict'] == w for r in rows if r['case'] == case)} {w}"
                                                          for w in sorted(worst)))
            for r in rows:
                if r["case"] == case and r["verdict"] not in ("identical",):
                    print(f"    {r['metric']}: {r['old']!r} -> {r['new']!r}  [{r['verdict']}]")
    finally:
        if not args.old_dir:
            remove_checkout(where)
        shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    print(f"{len(rows)} numbers compared, {bad} problems")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
