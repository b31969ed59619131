"""`couplet report RUN`: the HTML page parsed back (checks, cost per domain, figures)."""
import json
from html.parser import HTMLParser

import numpy as np
import pytest

from couplet.cli import main as couplet
from couplet.interface.errors import ConfigError
from couplet.run.report import profiles, write_report
from couplet.solvers.common.output import write_fields
from couplet.solvers.common.rundir import RunDir


class Page(HTMLParser):
    """Tables as lists of rows of cell texts (by class), and the image sources."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self._table, self._cell = {}, [], None, None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "table":
            self._table = self.tables.setdefault(attrs["class"], [])
        elif tag == "tr" and self._table is not None:
            self._table.append([])
        elif tag in ("td", "th"):
            self._cell = ""
        elif tag == "img":
            self.images.append(attrs["src"])

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._table[-1].append(self._cell)
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


def test_report_lists_checks_cost_and_figures(tmp_path):
    summary = {"case": "demo", "status": "ok", "wall_s": 12.0, "error": None,
               "metrics": {"err": 0.01, "kT": 1.05, "extra": 3.0},
               "checks": {"err": {"max": 0.02, "value": 0.01, "pass": True},
                          "kT": {"reference": 1.0, "rtol": 0.01, "value": 1.05, "pass": False},
                          "gone": {"max": 1.0, "value": None, "pass": False}},
               "domains": {"a": {"solver": "dpd", "ranks": 2, "steps": 100, "wall_s": 10.0, "startup_s": 2.0,
                                 "coupling_s": 2.0},
                           "b": {"solver": "fdm", "ranks": 1}}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "profile.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    for name, (lo, hi) in {"a": (0.0, 0.6), "b": (0.4, 1.0)}.items():   # overlapping 1D profiles
        (tmp_path / name).mkdir(exist_ok=True)
        x = np.linspace(lo, hi, 13)
        write_fields(tmp_path / name, {"profile": ("x", x, {"u": np.sin(x), "u_analytic": np.sin(x)})})
    assert couplet(["report", str(tmp_path)]) == 0
    page = Page()
    page.feed((tmp_path / "report.html").read_text())
    assert page.tables["checks"] == [["metric", "value", "reference", "result"],
                                     ["err", "0.01", "max = 0.02", "pass"],
                                     ["kT", "1.05", "value = 1, rtol = 0.01", "FAIL"],
                                     ["gone", "—", "max = 1", "missing"]]
    assert page.tables["metrics"] == [["metric", "value"], ["extra", "3"]]
    cost = page.tables["cost"]
    assert cost[1] == ["a", "dpd", "2", "100", "10.00", "2.00", "2.00", "25 %"]   # 2 s of the 8 s after start-up
    assert cost[2][-1] == "no result"
    assert page.images == ["scene_profile.png", "a/profile.png", "figures/b_profile.png"]   # b drew none
    assert (tmp_path / "scene_profile.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(profiles(RunDir(tmp_path), ["a", "b"])["profile"]) == {"a", "b"}


def test_report_of_a_folder_without_summary_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="no summary here"):
        write_report(tmp_path)


@pytest.mark.mpi
def test_the_report_of_a_real_run_shows_every_metric_domain_and_figure(tmp_path):
    from couplet.run.launch import run_case

    summary = run_case("heat-1d-split", out=tmp_path, quiet=True, overrides=["run.t_end=0.01"])
    assert summary["status"] == "ok", summary["error"]
    page = Page()
    page.feed(write_report(tmp_path).read_text())
    shown = {row[0]: row[1] for name in ("checks", "metrics") for row in page.tables.get(name, [])[1:]}
    assert set(shown) == set(summary["metrics"]) | set(summary["checks"])
    for key, value in summary["metrics"].items():               # every value as measured (6 digits)
        assert shown[key] == (f"{value:.6g}" if isinstance(value, float) else str(value)), key
    assert [row[0] for row in page.tables["cost"][1:]] == list(summary["domains"])
    assert page.tables["audits"][1][:3] == ["split", "heat", str(summary["audits"]["split"]["heat"]["intervals"])]
    assert "scene_profile.png" in page.images                   # every domain's profile on one axis
    for domain in summary["domains"]:                           # and a figure of each domain
        assert f"figures/{domain}_profile.png" in page.images
    for src in page.images:                                     # every figure the page shows exists
        assert (tmp_path / src).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", src
