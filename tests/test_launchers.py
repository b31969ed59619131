"""Launchers beyond the laptop: a system mpiexec with hosts, Slurm's srun --multi-prog (content tests)."""
import shlex
import sys
from pathlib import Path

import pytest

from couplet.cli import main as couplet
from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.run.launch import build_command, programs
from couplet.run.launchers import Launcher, multi_prog_text

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = ROOT / "tests" / "mpi" / "programs"


def test_slurm_multi_prog_file_gives_each_domain_its_task_range():
    case = load_case(PROGRAMS, ["domains.a.ranks=3", "domains.b.ranks=1"])
    text = multi_prog_text(programs(case, Path("/r/case.json"), Path("/r")), list(case.domains))
    lines = [line for line in text.splitlines() if not line.startswith("#")]
    peer = str(PROGRAMS / "peer.py")
    assert [shlex.split(line) for line in lines] == [
        ["0-2", sys.executable, peer, "/r/case.json", "--domain", "a", "--out", "/r"],
        ["3", sys.executable, peer, "/r/case.json", "--domain", "b", "--out", "/r"]]


def test_srun_command_and_hosts(tmp_path):
    case = load_case(PROGRAMS, ["domains.a.ranks=2"])
    hostfile = tmp_path / "hosts"
    hostfile.write_text("node1\nnode2\n")
    cmd = build_command(case, Path("/r/case.json"), Path("/r"), Launcher.choose("srun", hostfile=str(hostfile)))
    assert cmd[1:] == ["--ntasks=3", f"--nodelist={hostfile}", "--multi-prog", "/r/multi-prog.conf"]
    cmd = build_command(case, Path("/r/case.json"), Path("/r"), Launcher.choose(hostfile=str(hostfile)))
    assert cmd[1:3] == ["-hostfile", str(hostfile)] and cmd.count(":") == 1 and cmd[3:5] == ["-n", "2"]


def test_the_environment_chooses_and_options_win(tmp_path):
    env = {"COUPLET_LAUNCHER": "srun", "COUPLET_HOSTS": "n1,n2"}
    assert Launcher.choose(env=env) == Launcher("srun", None, None, "n1,n2")
    assert Launcher.choose("mpiexec", mpiexec="/opt/mpi/bin/mpiexec", env=env).executable() == "/opt/mpi/bin/mpiexec"
    with pytest.raises(ConfigError, match=r"COUPLET_LAUNCHER = 'slurm': expected one of \['mpiexec', 'srun'\]"):
        Launcher.choose(env={"COUPLET_LAUNCHER": "slurm"})
    with pytest.raises(ConfigError, match=r"--hostfile = 'nowhere': no such file"):
        Launcher.choose(hostfile="nowhere", env={})


def test_check_with_srun_prints_the_job_script_lines(capsys):
    assert couplet(["check", "heat-1d-split", "--launcher", "srun", "--out", "runs/x", "--set", "run.t_end=0.01"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "#!/bin/bash" in out and "#SBATCH --ntasks=2" in out and "#SBATCH --job-name=heat-1d-split" in out
    assert "couplet run heat-1d-split --launcher srun --out runs/x --set run.t_end=0.01" in out
    srun = out[-4].split()   # then the multi-prog file: a comment and one line per domain
    assert srun[0].endswith("srun") and srun[1:] == ["--ntasks=2", "--multi-prog", "runs/x/multi-prog.conf"]
    assert out[-2].startswith("0 ") and out[-2].endswith("--domain left --out runs/x")
    assert out[-1].startswith("1 ") and out[-1].endswith("--domain right --out runs/x")


@pytest.mark.mpi
def test_the_wheels_mpiexec_with_hosts_localhost_runs_a_case(tmp_path):
    from couplet.run.launch import run_case

    summary = run_case(PROGRAMS, out=tmp_path, quiet=True, launcher=Launcher.choose(hosts="localhost", env={}))
    assert summary["status"] == "ok", summary["error"]
    assert summary["command"][1:3] == ["-hosts", "localhost"]
