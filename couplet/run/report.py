"""`couplet report RUN`: one HTML page of a finished run, RUN/report.html.

From RUN/summary.json: the status and error, each `[metrics]` check with its value, its reference
(max / min / value with rtol, atol) and pass / FAIL (a listed metric nobody reported is missing),
the other metrics, the cost per domain (wall, start-up, coupling time and the coupling share of the
time after start-up) and, per domain, the PNG figures the domain wrote into RUN/<domain>/ (linked
by relative path, so the page works where the run folder is copied).
"""
from __future__ import annotations

import html
from pathlib import Path

from couplet.interface.errors import ConfigError
from couplet.solvers.common.rundir import RunDir

REFERENCE_KEYS = ("max", "min", "reference", "rtol", "atol")   # summary.json's names
STYLE = ("body{font-family:sans-serif;max-width:70em;margin:2em auto}table{border-collapse:collapse}"
         "td,th{border:1px solid #999;padding:.2em .6em;text-align:left}.pass{color:#070}.fail{color:#b00}"
         "img{max-width:32em;margin:.3em}")


def _number(value) -> str:
    return "—" if value is None else (f"{value:.6g}" if isinstance(value, float) else html.escape(str(value)))


def _table(head: list[str], rows: list[list[str]], cls: str) -> str:
    cells = "".join(f"<th>{h}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="{cls}"><tr>{cells}</tr>{body}</table>'


def render(run: RunDir, summary: dict) -> str:
    """The page as text."""
    esc = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{esc(summary['case'])}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>{esc(summary['case'])}: {esc(summary['status'])}</h1>",
             f"<p>wall time {summary['wall_s']:.2f} s; run folder {esc(str(run.path))}</p>"]
    if summary.get("error"):
        parts.append(f'<p class="fail">error: {esc(summary["error"])}</p>')
    rows = []
    for key, check in summary.get("checks", {}).items():
        ref = ", ".join(f"{'value' if k == 'reference' else k} = {_number(check[k])}" for k in REFERENCE_KEYS if k in check)
        verdict = ("missing" if check["value"] is None else "pass" if check["pass"] else "FAIL")
        cls = "pass" if verdict == "pass" else "fail"
        rows.append([esc(key), _number(check["value"]), ref, f'<span class="{cls}">{verdict}</span>'])
    parts += ["<h2>Checks</h2>", _table(["metric", "value", "reference", "result"], rows, "checks")]
    others = [[esc(k), _number(v)] for k, v in summary.get("metrics", {}).items() if k not in summary.get("checks", {})]
    if others:
        parts += ["<h2>Other metrics</h2>", _table(["metric", "value"], others, "metrics")]
    rows = []
    for name, dom in summary["domains"].items():
        if "wall_s" not in dom:
            rows.append([esc(name), esc(dom["solver"]), str(dom["ranks"]), "—", "—", "—", "—", "no result"])
            continue
        running = max(dom["wall_s"] - dom["startup_s"], 1e-12)
        share = 100 * min(dom["coupling_s"] / running, 1.0)
        rows.append([esc(name), esc(dom["solver"]), str(dom["ranks"]), str(dom["steps"]), f"{dom['wall_s']:.2f}",
                     f"{dom['startup_s']:.2f}", f"{dom['coupling_s']:.2f}", f"{share:.0f} %"])
    parts += ["<h2>Cost per domain</h2>",
              _table(["domain", "solver", "ranks", "steps", "wall s", "start-up s", "coupling s",
                      "coupling share (after start-up)"], rows, "cost")]
    parts.append("<h2>Figures</h2>")
    for name in summary["domains"]:
        pngs = sorted(run.domain(name).glob("*.png"))
        parts.append(f"<h3>{esc(name)}</h3>")
        parts.append("".join(f'<img src="{esc(p.relative_to(run.path).as_posix())}" alt="{esc(p.stem)}">'
                             for p in pngs) or "<p>no figures</p>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_report(run_dir: str | Path) -> Path:
    """Write RUN/report.html from RUN/summary.json; returns its path."""
    run = RunDir(run_dir)
    summary = run.read_json(run.summary_file)
    if summary is None:
        raise ConfigError(f"{run.summary_file}: no summary here; `couplet report` takes the folder of a finished run")
    out = run.path / "report.html"
    RunDir.write_text(out, render(run, summary))
    return out
