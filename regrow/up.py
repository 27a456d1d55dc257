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

from regrow import report
from regrow.client import CliError, UserClient
from regrow.core.spec import ExperimentSpec
from regrow.core.wire import ACTIVE_STATES, RunState
from regrow.progress import variant_lines
from regrow.worker.signals import handling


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


def _stop(proc: subprocess.Popen | None, sig: int | None = signal.SIGTERM,
          timeout: float = 60) -> None:
    """Stop a child we started in its own session: ``sig`` to it (None: it has been sent
    already), then, after ``timeout``, SIGKILL to its whole group, so no grandchild (a
    worker of ``--procs``) outlives it."""
    if proc is None:
        return
    if proc.poll() is None:
        if sig is not None:
            proc.send_signal(sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=timeout)
    _signal_group(proc, signal.SIGKILL)
    proc.wait()


def _start_workers(directory: Path, url: str, procs: int) -> subprocess.Popen:
    wlog = open(directory / "regrow-worker.log", "ab")  # noqa: SIM115 - the child keeps it
    workers = subprocess.Popen(
        [sys.executable, "-m", "regrow.worker", "--server", url,
         "--procs", str(procs), "--log-dir", str(directory / "regrow-worker")],
        stdout=wlog, stderr=subprocess.STDOUT, cwd=directory,
        start_new_session=True)  # Ctrl-C reaches them through us, as SIGTERM
    print(f"regrow: {procs} local worker process(es); logs in "
          f"{directory / 'regrow-worker.log'}; Ctrl-C stops and keeps the progress")
    return workers


class _Interrupts:
    """SIGINT and SIGTERM while ``up`` runs: the first sets ``seen`` (stop gracefully) and
    passes SIGTERM on to the workers at once (they may be mid-upload: they finish it,
    their iteration and their checkpoint, then give the run back), the server staying up
    for them; a second kills the children's groups and exits 130 at once."""

    def __init__(self) -> None:
        self.seen = False
        self.children: list[subprocess.Popen] = []
        self.workers: subprocess.Popen | None = None
        self.told_workers = False
        """SIGTERM has been passed on to the workers: stopping them must not send another
        (a second signal makes a worker exit at once)."""
        self._handling = handling(self._handle)

    def _handle(self, signum, frame) -> None:
        if self.seen:
            for p in self.children:
                _signal_group(p, signal.SIGKILL)
            raise SystemExit(130)
        self.seen = True
        if self.workers is not None and self.workers.poll() is None:
            self.workers.send_signal(signal.SIGTERM)
            self.told_workers = True

    @property
    def stop_signal(self) -> int | None:
        """What stopping the workers sends: SIGTERM, or nothing if it was passed on."""
        return None if self.told_workers else signal.SIGTERM

    def __enter__(self) -> _Interrupts:
        self._handling.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._handling.__exit__(*exc)


class _ProgressView:
    """The per-variant progress block: redrawn in place on a terminal, printed every 5 s
    into a log."""

    def __init__(self, variants: list[str]) -> None:
        self.variants = variants
        self.tty = sys.stdout.isatty()
        self.shown = 0
        self.last_print = 0.0

    def draw(self, runs: list[dict]) -> None:
        lines = variant_lines(runs, self.variants)
        if self.tty:
            if self.shown:
                sys.stdout.write(f"\x1b[{self.shown}F")
            sys.stdout.write("\n".join(line + "\x1b[K" for line in lines) + "\n")
            sys.stdout.flush()
            self.shown = len(lines)
        elif time.monotonic() - self.last_print > 5:
            print("\n".join(lines), flush=True)
            self.last_print = time.monotonic()

    def final(self, runs: list[dict]) -> None:
        if not self.tty:  # a terminal shows the last block already, redrawn in place
            print("\n".join(variant_lines(runs, self.variants)))


def _watch(client: UserClient, experiment_id: int, view: _ProgressView,
           workers: subprocess.Popen | None, interrupts: _Interrupts) -> list[dict]:
    """Poll the runs until none is active or the user interrupts; the last runs seen."""
    while True:
        runs = client.runs(experiment_id)
        view.draw(runs)
        if interrupts.seen or not any(r["state"] in ACTIVE_STATES for r in runs):
            return runs
        if workers is not None and workers.poll() is not None:
            raise CliError("the workers stopped unexpectedly; see regrow-worker.log")
        time.sleep(1.0)


def _print_outcome(client: UserClient, runs: list[dict]) -> None:
    """The experiment's outcome per variant (``report.outcome``); the runs' records
    stay on the server whatever happens here, so a failure to fetch them is only said."""
    try:
        text = report.outcome(client, runs)
    except (CliError, httpx.HTTPError) as e:
        print(f"regrow: could not fetch the runs' records for a summary: {e}")
        return
    if text is not None:
        print(f"regrow: {text}")


def _others_to_do(client: UserClient, experiment_id: int) -> int:
    """Runs still queued or running in the server's other experiments (submitted beside
    ``regrow up``'s own with ``regrow submit``)."""
    return sum(e["counts"]["queued"] + e["counts"]["running"]
               for e in client.experiments() if e["id"] != experiment_id)


def _serve_the_rest(client: UserClient, experiment_id: int,
                    workers: subprocess.Popen | None, interrupts: _Interrupts) -> None:
    """Keep the local workers on the server's other experiments until they are done too
    (or Ctrl-C): stopping them with ``regrow up``'s own experiment would leave those
    queued with nothing to run them."""
    left = _others_to_do(client, experiment_id)
    if not left or workers is None or workers.poll() is not None:
        return
    print(f"regrow: {left} runs of other experiments on this server are still to do; the "
          "workers go on with them (Ctrl-C stops and keeps the progress)")
    while not interrupts.seen and workers.poll() is None:
        time.sleep(2.0)
        if not _others_to_do(client, experiment_id):
            print("regrow: the server's other experiments are done too")
            return


def up(args: argparse.Namespace, spec: ExperimentSpec) -> int:
    directory = Path(args.dir).resolve()
    directory.mkdir(parents=True, exist_ok=True)
    server = workers = None
    with _Interrupts() as interrupts:
        try:
            server, url = _start_server(directory, args.port)
            interrupts.children.append(server)
            client = UserClient(url)
            exp, new = _find_or_submit(client, spec)
            runs = client.runs(exp["id"])
            left = [r for r in runs if r["state"] in ACTIVE_STATES]
            how = "submitted" if new else f"found in {directory / 'regrow.db'}, resuming"
            print(f"regrow: experiment {exp['id']} '{spec.name}' ({how}): "
                  f"{len(runs)} runs, {len(left)} to do")
            page = f"{url}/#/experiments/{exp['id']}"
            print(f"regrow: the page is at {page}")
            if left:
                workers = _start_workers(directory, url, args.workers)
                interrupts.children.insert(0, workers)
                interrupts.workers = workers
            view = _ProgressView([v.name for v in spec.variants])
            runs = _watch(client, exp["id"], view, workers, interrupts)
            if interrupts.seen:
                print("\nregrow: stopping: workers finish their iteration and give their runs "
                      "back")
                _stop(workers, interrupts.stop_signal)
                _stop(server)
                print("regrow: stopped; run `regrow up` again in this directory to resume")
                return 130
            counts: dict[str, int] = {}
            for r in runs:
                counts[r["state"]] = counts.get(r["state"], 0) + 1
            view.final(runs)
            print(f"regrow: done: {', '.join(f'{n} {s}' for s, n in sorted(counts.items()))}")
            _print_outcome(client, runs)
            _serve_the_rest(client, exp["id"], workers, interrupts)
            _stop(workers, interrupts.stop_signal)
            if not args.exit_when_done:
                print(f"regrow: `regrow report {exp['id']} --server {url}` writes its figures "
                      "and summary")
                print(f"regrow: the page stays up at {page}; Ctrl-C to stop")
                while not interrupts.seen:
                    time.sleep(0.5)
            return 0 if counts.get(RunState.SUCCEEDED, 0) == len(runs) else 1
        finally:
            _stop(workers, interrupts.stop_signal)
            _stop(server)
