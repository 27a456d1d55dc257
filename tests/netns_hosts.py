"""Hosts for tests in network namespaces (as root): a server host joined to each worker
host by a veth pair, with addresses in 198.18.0.0/15 (RFC 2544's benchmarking range)
inside the namespaces only. There is no default route anywhere: nothing is sent outside.

    server host  veth rgs1 198.18.1.1/24 <-> rgw1 198.18.1.2/24  worker host 1
                 veth rgs2 198.18.2.1/24 <-> rgw2 198.18.2.2/24  worker host 2

The test process stays in the machine's own namespace and reaches the server through a
small proxy started in the server's namespace, over pipes (``netns_proxy.py``).
``remove`` kills whatever still runs in the namespaces and deletes them (with their veth
ends), whatever state a test left.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path

HERE = Path(__file__).resolve().parent


def why_not() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces and veth pairs need root; not root here"
    if shutil.which("ip") is None:
        return "no `ip` (iproute2) on this machine"
    return None


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


class Hosts:
    def __init__(self, workers: int = 2):
        tag = uuid.uuid4().hex[:6]
        self.server = f"rg-{tag}-s"
        self.workers = [f"rg-{tag}-w{k}" for k in range(1, workers + 1)]
        self.tag = tag

    def server_address(self, k: int) -> str:
        """The server's address as worker host k (1-based) sees it."""
        return f"198.18.{k}.1"

    def server_link(self, k: int) -> str:
        return f"rgs{k}{self.tag}"[:15]

    def create(self) -> Hosts:
        for ns in (self.server, *self.workers):
            ip("netns", "add", ns)
            ip("-n", ns, "link", "set", "lo", "up")
        for k, ns in enumerate(self.workers, start=1):
            s_end, w_end = self.server_link(k), f"rgw{k}{self.tag}"[:15]
            ip("link", "add", s_end, "netns", self.server, "type", "veth", "peer", "name",
               w_end, "netns", ns)
            ip("-n", self.server, "addr", "add", f"198.18.{k}.1/24", "dev", s_end)
            ip("-n", ns, "addr", "add", f"198.18.{k}.2/24", "dev", w_end)
            ip("-n", self.server, "link", "set", s_end, "up")
            ip("-n", ns, "link", "set", w_end, "up")
        return self

    def link(self, k: int, up: bool) -> None:
        """Cut (or restore) worker host k's only link, at the server's end."""
        ip("-n", self.server, "link", "set", self.server_link(k), "up" if up else "down")

    def popen(self, ns: str, cmd: list[str], **kw) -> subprocess.Popen:
        return subprocess.Popen(["ip", "netns", "exec", ns, *cmd], **kw)

    def remove(self) -> None:
        for ns in (self.server, *self.workers):
            pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True)
            for pid in pids.stdout.split():
                with contextlib.suppress(OSError, ValueError):
                    os.kill(int(pid), signal.SIGKILL)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


class ProxiedApi:
    """The server's API from the test's namespace: requests go over a pipe to
    ``netns_proxy.py`` in the server's namespace."""

    def __init__(self, hosts: Hosts, url: str, token: str):
        self.proc = hosts.popen(hosts.server, [sys.executable, str(HERE / "netns_proxy.py"),
                                               url, token],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def request(self, method: str, path: str, body: dict | None = None) -> tuple[int, bytes]:
        assert self.proc.stdin and self.proc.stdout
        self.proc.stdin.write(json.dumps({"method": method, "path": path, "json": body}) + "\n")
        self.proc.stdin.flush()
        out = json.loads(self.proc.stdout.readline())
        return out["status"], base64.b64decode(out.get("body", ""))

    def get(self, path: str):
        status, body = self.request("GET", path)
        return json.loads(body) if status == 200 else None

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
