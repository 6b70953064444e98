"""The SLURM path end to end on a one-node cluster on localhost (slurm-wlm and munge from Debian;
scripts/setup.sh installs them). Skipped, with the reason, only where the daemons cannot start."""
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_campaign import TINY

NEEDED = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo", "liggghts")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    missing = [c for c in NEEDED if shutil.which(c) is None and not Path(f"/usr/sbin/{c}").exists()]
    if missing:
        pytest.skip(f"not installed: {', '.join(missing)} (scripts/setup.sh installs slurm-wlm and munge)")
    if os.geteuid() != 0:
        pytest.skip("the local SLURM daemons need root")
    d = tmp_path_factory.mktemp("slurm")
    host = socket.gethostname()
    for sub in ("state", "spool"):
        (d / sub).mkdir()
    conf = d / "slurm.conf"
    conf.write_text("\n".join([
        "ClusterName=surfaceflow-test", f"SlurmctldHost={host}", "SlurmUser=root", "SlurmdUser=root",
        "AuthType=auth/munge", "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
        "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core", "ReturnToService=2", "MpiDefault=none",
        f"StateSaveLocation={d}/state", f"SlurmdSpoolDir={d}/spool", f"SlurmctldPidFile={d}/slurmctld.pid",
        f"SlurmdPidFile={d}/slurmd.pid", f"SlurmctldLogFile={d}/slurmctld.log", f"SlurmdLogFile={d}/slurmd.log",
        f"NodeName={host} CPUs=2 State=UNKNOWN",
        f"PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP", ""]))
    env = dict(os.environ, SLURM_CONF=str(conf))
    started = []

    def stop():
        for pid_file in started:
            try:
                os.kill(int(pid_file.read_text().strip()), 15)
            except (OSError, ValueError):
                pass

    # munged needs its socket directory; the Debian package's key is used as it is
    for folder in ("/run/munge", "/var/log/munge", "/var/lib/munge"):
        os.makedirs(folder, exist_ok=True)
        shutil.chown(folder, "munge", "munge")
    if subprocess.run(["pgrep", "-x", "munged"], capture_output=True).returncode != 0:
        subprocess.run(["/usr/sbin/munged", "--force"], capture_output=True)
    check = subprocess.run("munge -n | unmunge", shell=True, capture_output=True, text=True)
    if check.returncode != 0:
        pytest.skip(f"munged does not answer: {check.stderr.strip()[:200]}")
    try:
        for daemon in ("slurmctld", "slurmd"):
            out = subprocess.run([f"/usr/sbin/{daemon}", "-f", str(conf)], capture_output=True, text=True, env=env)
            if out.returncode != 0:
                pytest.skip(f"{daemon} did not start: {out.stderr.strip()[:200]}")
            started.append(d / f"{daemon}.pid")
        deadline = time.time() + 60
        info = ""
        while time.time() < deadline:
            info = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=env).stdout
            if "idle" in info:
                break
            time.sleep(1)
        else:
            pytest.skip(f"the SLURM node did not become idle: {info.strip()!r}")
    except BaseException:
        stop()
        raise
    yield env
    stop()


def test_a_campaign_through_a_slurm_job_array(cluster, tmp_path):
    env = cluster
    campaign_file = tmp_path / "tiny.toml"
    campaign_file.write_text(TINY.replace('combine = "grid"', 'combine = "zip"'))  # two cases
    out = tmp_path / "campaign"
    cmd = [sys.executable, "-m", "surfaceflow", "campaign", "slurm", str(campaign_file), "-o", str(out), "--submit"]
    sub = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert sub.returncode == 0, sub.stderr
    job = sub.stdout.strip().splitlines()[-1].split()[-1]
    deadline = time.time() + 240
    while time.time() < deadline:
        queue = subprocess.run(["squeue", "-h", "-j", job], capture_output=True, text=True, env=env).stdout
        if not queue.strip():
            break
        time.sleep(2)
    status = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "status", str(out)],
                            capture_output=True, text=True, env=env)
    tasks = "\n".join(p.read_text()[-500:] for p in sorted((out / "slurm").glob("task-*.out")))
    assert status.stdout.strip().splitlines()[-1] == "2 done", status.stdout + tasks
    again = subprocess.run(cmd[:-1], capture_output=True, text=True, env=env)
    assert "every case is done" in again.stdout
