"""The worker's loop on an injected clock: idle backoff, and what ends it."""

import random

from regrow.worker.job import JobOptions
from regrow.worker.main import Worker


class EmptyQueue:
    def __init__(self):
        self.claims = 0

    def claim(self, worker):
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
