"""The worker's loop on an injected clock: idle backoff, and what ends it."""

import random

import pytest

from regrow.worker.job import JobOptions
from regrow.worker.main import Worker


class EmptyQueue:
    def __init__(self):
        self.claims = 0

    def claim(self, worker, skip_experiments=()):
        self.claims += 1
        return None


def test_an_empty_queue_is_polled_with_jittered_doubling_waits_up_to_idle_max():
    waits = []
    client = EmptyQueue()
    w = Worker(client, name="w", options=JobOptions(), idle_max=3.0, rng=random.Random(0))

    def wait(seconds):
        waits.append(seconds)
        if len(waits) == 6:
            w.stop.set()

    w.wait = wait
    assert w.loop() == [] and client.claims == 6
    caps = [0.5, 1.0, 2.0, 3.0, 3.0, 3.0]
    assert all(cap / 2 <= s <= cap for s, cap in zip(waits, caps, strict=True)), waits


def test_burst_stops_at_the_first_empty_answer_without_waiting():
    waits = []
    client = EmptyQueue()
    w = Worker(client, name="w", options=JobOptions(), burst=True, wait=waits.append)
    assert w.loop() == [] and client.claims == 1 and waits == []


@pytest.mark.slow
def test_one_sigterm_ends_a_worker_retrying_an_unreachable_server(tmp_path):
    """Nothing listens on the port; --retry-for would keep it retrying for 10 minutes."""
    import signal
    import subprocess
    import sys
    import time

    from live_server import REPO, free_port
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "regrow.worker", "--server",
                             f"http://127.0.0.1:{port}", "--retry-for", "600",
                             "--log-dir", str(tmp_path / "parts")], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        seen = ""
        while "retrying" not in seen and time.monotonic() < deadline:  # it is retrying
            seen += proc.stdout.readline()
        assert "retrying" in seen, seen
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 75  # ExitCode.RETRY: start it again later
        assert time.monotonic() - sent < 10, "the worker went on retrying after SIGTERM"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
