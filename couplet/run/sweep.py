"""`couplet sweep`: run a case for each value of one key; cost (compute time after start-up) against error.

Writes OUT/sweep.json, sweep.png (log-log where the values allow) and sweep.html, whose rows link
to each run's report.html."""
from __future__ import annotations

import html
import json
from pathlib import Path

from .case import load_case, parse_override
from .launch import default_out, run_case
from .report import write_report


def pick_error_metric(metrics: dict) -> str | None:
    """The first metric whose name says it is an error or a difference."""
    for key in metrics:
        if any(w in key for w in ("error", "diff")):
            return key
    return next(iter(metrics), None)


def sweep(case_name, vary: str, out=None, overrides=None, metric: str | None = None, quiet=False) -> dict:
    key, values = vary.split("=", 1) if "=" in vary else (vary, "")
    values = [v for v in values.split(",") if v]
    if not values:
        raise ValueError(f"--vary {vary!r}: expected KEY=v1,v2,...")
    case = load_case(case_name, overrides)
    for v in values:   # validate every point before running any
        load_case(case_name, (overrides or []) + [f"{key}={v}"])
    out = Path(out) if out else default_out(case).with_name(default_out(case).name + "-sweep")
    rows = []
    for v in values:
        summary = run_case(case_name, out / f"{key}={v}", (overrides or []) + [f"{key}={v}"], quiet=quiet)
        write_report(summary["out"])
        rows.append({"value": parse_override(f"x={v}")[1], "status": summary["status"],
                     "wall_s": summary["wall_s"], "compute_s": compute_seconds(summary),
                     "metrics": summary["metrics"], "run": f"{key}={v}",
                     "steps": {d: e.get("steps") for d, e in summary["domains"].items()}})
    metric = metric or pick_error_metric(rows[0]["metrics"] if rows else {})
    result = {"case": case.name, "key": key, "metric": metric, "rows": rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(result, indent=1))
    _plot(result, out / "sweep.png")
    (out / "sweep.html").write_text(_page(result))
    result["out"] = str(out)
    return result


def compute_seconds(summary: dict) -> float | None:
    """The job's cost without start-up: the longest domain's wall time after its start-up."""
    times = [d["wall_s"] - d["startup_s"] for d in summary["domains"].values() if "wall_s" in d]
    return max(times) if times else None


def _page(result: dict) -> str:
    """sweep.html: the table (each point linking to its run's report.html) and the plot."""
    esc, metric = html.escape, result["metric"]
    rows = []
    for r in result["rows"]:
        cost = "—" if r["compute_s"] is None else f"{r['compute_s']:.3f}"
        rows.append(f'<tr><td><a href="{esc(r["run"])}/report.html">{esc(str(r["value"]))}</a></td>'
                    f'<td>{esc(r["status"])}</td><td>{cost}</td><td>{r["wall_s"]:.2f}</td>'
                    f'<td>{esc(str(r["metrics"].get(metric, "—")))}</td></tr>')
    rows = "".join(rows)
    return (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>{esc(result["case"])} sweep</title></head>'
            f'<body><h1>{esc(result["case"])}: sweep of {esc(result["key"])}</h1>'
            f'<table class="sweep"><tr><th>{esc(result["key"])}</th><th>status</th><th>compute s</th>'
            f'<th>wall s</th><th>{esc(metric or "")}</th></tr>{rows}</table>'
            f'<img src="sweep.png" alt="cost against error"></body></html>\n')


def table(result: dict) -> str:
    metric = result["metric"]
    lines = [f"{result['key']:>16} {'status':>8} {'compute_s':>10} {'wall_s':>9} {metric or '':>24}"]
    for row in result["rows"]:
        value, cost = row["metrics"].get(metric), row.get("compute_s")
        lines.append(f"{row['value']!s:>16} {row['status']:>8} {'' if cost is None else f'{cost:10.3f}':>10}"
                     f" {row['wall_s']:9.2f} {'' if value is None else f'{value:24.4e}'}")
    return "\n".join(lines)


def _plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric = result["metric"]
    pts = [(r["metrics"][metric], r["compute_s"], r["value"]) for r in result["rows"]
           if metric and isinstance(r["metrics"].get(metric), (int, float)) and r.get("compute_s") is not None]
    fig, ax = plt.subplots(figsize=(5, 4))
    if pts:
        err, cost, labels = zip(*pts)
        ax.plot(err, cost, "o-")
        for e, c, lab in pts:
            ax.annotate(f"{result['key'].split('.')[-1]}={lab}", (e, c), fontsize=7)
        if min(err) > 0:
            ax.set_xscale("log")
        if min(cost) > 0:
            ax.set_yscale("log")
    ax.set_xlabel(metric or "error")
    ax.set_ylabel("compute time after start-up [s]")
    ax.set_title(f"{result['case']}: cost against error")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
