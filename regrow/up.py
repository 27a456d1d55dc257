"""``regrow up``: one command from a fresh checkout to a running experiment.

Starts the server (SQLite in the chosen directory), local worker processes (one per core
by default), submits the experiment unless the directory's database already has it (so a
second ``regrow up`` resumes), prints the page's URL and one progress bar per variant
until every run has ended. Ctrl-C stops cleanly: the workers finish their iteration,
checkpoint and give their runs back; the server stops last.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from regrow.client import CliError, UserClient
from regrow.core.spec import ExperimentSpec
from regrow.core.wire import ACTIVE_STATES, RunState
from regrow.progress import variant_lines


def _port_answers(url: str) -> bool:
    try:
        httpx.get(url + "/api/v1/health", timeout=1.0)
        return True
    except httpx.HTTPError:
        return False


def _start_server(directory: Path, port: int) -> tuple[subprocess.Popen, str]:
    url = f"http://127.0.0.1:{port}"
    if _port_answers(url):
        raise CliError(f"something already answers on port {port}; stop it or pass --port")
    log = open(directory / "regrow-server.log", "ab")  # noqa: SIM115 - the child keeps it
    env = {"REGROW_HOST": "127.0.0.1", "REGROW_PORT": str(port),
           "REGROW_DATABASE_URL": f"sqlite:///{(directory / 'regrow.db').resolve()}",
           "REGROW_DATA_DIR": str((directory / "regrow-data").resolve())}
    # Its own session, as the workers': a terminal's Ctrl-C (SIGINT to the foreground
    # group) reaches only `regrow up`, which stops the workers first and the server last.
    proc = subprocess.Popen([sys.executable, "-m", "regrow.server"], env={**os.environ, **env},
                            stdout=log, stderr=subprocess.STDOUT, cwd=directory,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            tail = (directory / "regrow-server.log").read_text()[-1500:]
            raise CliError(f"the server exited at start:\n{tail}")
        try:
            if httpx.get(url + "/api/v1/health", timeout=1.0).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    proc.kill()
    raise CliError("the server did not answer within 60 s; see regrow-server.log")


def _find_or_submit(client: UserClient, spec: ExperimentSpec) -> tuple[dict, bool]:
    wanted = json.loads(spec.model_dump_json())
    for exp in client.experiments():
        if exp["name"] != spec.name:
            continue
        detail = client.experiment(exp["id"])
        if detail["spec"] == wanted:
            return detail, False
    return client.submit(wanted), True


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    """``sig`` to the child's whole process group (it leads one: ``start_new_session``)."""
    with contextlib.suppress(ProcessLookupError):  # the group has ended already
        os.killpg(proc.pid, sig)


def _stop(proc: subprocess.Popen | None, sig=signal.SIGTERM, timeout: float = 60) -> None:
    """Stop a child we started in its own session: ``sig`` to it, then, after ``timeout``,
    SIGKILL to its whole group, so no grandchild (a worker of ``--procs``) outlives it."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.send_signal(sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=timeout)
    _signal_group(proc, signal.SIGKILL)
    proc.wait()


def up(args: argparse.Namespace, spec: ExperimentSpec) -> int:
    directory = Path(args.dir).resolve()
    directory.mkdir(parents=True, exist_ok=True)
    server = workers = None
    interrupted = False

    def on_sigint(signum, frame):
        nonlocal interrupted
        if interrupted:  # a second Ctrl-C: no more waiting
            for p in (workers, server):
                if p is not None:
                    _signal_group(p, signal.SIGKILL)
            raise SystemExit(130)
        interrupted = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    previous_term = signal.signal(signal.SIGTERM, on_sigint)
    try:
        server, url = _start_server(directory, args.port)
        client = UserClient(url)
        exp, new = _find_or_submit(client, spec)
        runs = client.runs(exp["id"])
        left = [r for r in runs if r["state"] in ACTIVE_STATES]
        how = "submitted" if new else f"found in {directory / 'regrow.db'}, resuming"
        print(f"regrow: experiment {exp['id']} '{spec.name}' ({how}): "
              f"{len(runs)} runs, {len(left)} to do")
        print(f"regrow: the page is at {url}/#/experiments/{exp['id']}")
        if left:
            wlog = open(directory / "regrow-worker.log", "ab")  # noqa: SIM115
            workers = subprocess.Popen(
                [sys.executable, "-m", "regrow.worker", "--server", url,
                 "--procs", str(args.workers), "--log-dir", str(directory / "regrow-worker")],
                stdout=wlog, stderr=subprocess.STDOUT, cwd=directory,
                start_new_session=True)  # Ctrl-C reaches them through us, as SIGTERM
            print(f"regrow: {args.workers} local worker process(es); logs in "
                  f"{directory / 'regrow-worker.log'}; Ctrl-C stops and keeps the progress")
        shown = 0
        tty = sys.stdout.isatty()
        last_print = 0.0
        while not interrupted:
            runs = client.runs(exp["id"])
            lines = variant_lines(runs, [v.name for v in spec.variants])
            now = time.monotonic()
            if tty:
                if shown:
                    sys.stdout.write(f"\x1b[{shown}F")
                sys.stdout.write("\n".join(line + "\x1b[K" for line in lines) + "\n")
                sys.stdout.flush()
                shown = len(lines)
            elif now - last_print > 5:
                print("\n".join(lines), flush=True)
                last_print = now
            if not any(r["state"] in ACTIVE_STATES for r in runs):
                break
            if workers is not None and workers.poll() is not None:
                raise CliError("the workers stopped unexpectedly; see regrow-worker.log")
            time.sleep(1.0)
        if interrupted:
            print("\nregrow: stopping: workers finish their iteration and give their runs back")
            _stop(workers)
            _stop(server)
            print("regrow: stopped; run `regrow up` again in this directory to resume")
            return 130
        _stop(workers)
        counts = {}
        for r in runs:
            counts[r["state"]] = counts.get(r["state"], 0) + 1
        if not tty:  # a terminal shows the last block already, redrawn in place
            print("\n".join(variant_lines(runs, [v.name for v in spec.variants])))
        print(f"regrow: done: {', '.join(f'{n} {s}' for s, n in sorted(counts.items()))}")
        ok = counts.get(RunState.SUCCEEDED, 0) == len(runs)
        if not args.exit_when_done:
            print(f"regrow: the page stays up at {url}/#/experiments/{exp['id']}; Ctrl-C to stop")
            while not interrupted:
                time.sleep(0.5)
        return 0 if ok else 1
    finally:
        _stop(workers)
        _stop(server)
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
