"""A real single-node SLURM for tests: Debian's munged, slurmctld and slurmd, started as
root with a configuration of their own in a temporary directory (their own ports, state,
spool, logs and munge socket), and stopped afterwards, jobs first.

``ProctrackType=proctrack/linuxproc`` and ``TaskPlugin=task/none``: no cgroups here."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

PACKAGES = ("munge", "slurmctld", "slurmd", "slurm-client")
DAEMONS = ("munged", "slurmctld", "slurmd", "sbatch")


def why_not() -> str | None:
    """Why this machine cannot run the test's SLURM, or None (installing it if root)."""
    if os.geteuid() != 0:
        return "the SLURM test starts munged, slurmctld and slurmd as root; not root here"
    if all(shutil.which(d) for d in DAEMONS):
        return None
    if shutil.which("apt-get") is None:
        return "SLURM is not installed and there is no apt-get to install it"
    subprocess.run(["apt-get", "update", "-qq"], check=False, capture_output=True)
    r = subprocess.run(["apt-get", "install", "-y", "-qq", *PACKAGES], capture_output=True,
                       text=True, env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"})
    if r.returncode != 0:  # a fact about this machine, stated: not a hidden failure
        return f"apt-get install {' '.join(PACKAGES)} failed: {r.stderr[-500:]}"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SlurmCluster:
    def __init__(self, root: Path):
        self.root = root
        self.conf = root / "slurm.conf"
        self.socket = root / "munge" / "munge.socket"
        self.env = {**os.environ, "SLURM_CONF": str(self.conf)}

    def _write_conf(self) -> None:
        host, r = socket.gethostname().split(".")[0], self.root
        self.conf.write_text("\n".join([
            "ClusterName=regrowtest", f"SlurmctldHost={host}(127.0.0.1)",
            "SlurmUser=root", "SlurmdUser=root",
            f"SlurmctldPort={_free_port()}", f"SlurmdPort={_free_port()}",
            "AuthType=auth/munge", f"AuthInfo=socket={self.socket}", "CredType=cred/munge",
            f"StateSaveLocation={r}/state", f"SlurmdSpoolDir={r}/spool",
            f"SlurmctldPidFile={r}/slurmctld.pid", f"SlurmdPidFile={r}/slurmd.pid",
            f"SlurmctldLogFile={r}/slurmctld.log", f"SlurmdLogFile={r}/slurmd.log",
            "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
            "ReturnToService=2", "SchedulerType=sched/backfill",
            "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core",
            "MpiDefault=none", "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none", "KillWait=30",
            f"NodeName={host} NodeAddr=127.0.0.1 CPUs={os.cpu_count() or 1} State=UNKNOWN",
            "PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP", ""]))

    def start(self, timeout: float = 60) -> SlurmCluster:
        for d in ("state", "spool", "munge"):
            (self.root / d).mkdir(parents=True, exist_ok=True)
        (self.root / "munge").chmod(0o700)
        m = self.root / "munge"
        subprocess.run(["munged", "--force", "-S", str(self.socket),
                        "--pid-file", str(m / "munged.pid"), "--log-file", str(m / "munged.log"),
                        "--seed-file", str(m / "seed")], check=True)
        self._write_conf()
        subprocess.run(["slurmctld", "-f", str(self.conf)], check=True, env=self.env)
        subprocess.run(["slurmd", "-f", str(self.conf)], check=True, env=self.env)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            r = self.run("sinfo", "--noheader", "--format=%t", check=False)
            if r.returncode == 0 and r.stdout.strip() in ("idle", "mix", "alloc"):
                return self
            time.sleep(0.5)
        raise RuntimeError(f"SLURM did not come up: {r.stdout} {r.stderr}\n"
                           f"{(self.root / 'slurmctld.log').read_text()[-2000:]}")

    def run(self, *cmd: str, check: bool = True) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, env=self.env, capture_output=True, text=True, check=check,
                              timeout=60)

    def job(self, job_id: str) -> dict[str, str]:
        """``scontrol show job`` as key=value pairs (completed jobs stay for MinJobAge)."""
        out = self.run("scontrol", "show", "job", "--oneliner", job_id).stdout
        return dict(f.split("=", 1) for f in out.split() if "=" in f)

    def stop(self) -> None:
        """Jobs killed first, then the daemons, whatever state the test left."""
        self.run("scancel", "--full", "--signal=KILL", "--user=root", check=False)
        deadline = time.monotonic() + 30
        while self.run("squeue", "--noheader", check=False).stdout.strip():
            if time.monotonic() > deadline:
                break
            time.sleep(0.5)
        for pid_file in ("slurmd.pid", "slurmctld.pid", "munge/munged.pid"):
            path = self.root / pid_file
            try:
                pid = int(path.read_text().split()[0])
                os.kill(pid, signal.SIGTERM)
            except (OSError, ValueError, IndexError):
                continue
            for _ in range(100):
                try:
                    os.kill(pid, 0)
                except OSError:
                    break
                time.sleep(0.1)
            else:
                os.kill(pid, signal.SIGKILL)
