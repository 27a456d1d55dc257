"""Lane processes: the learner's rollout groups 1..k-1 played in processes of their own.

With k thread lanes ``collect_rollouts`` plays k groups of instances side by side, each
with the policy in its loop. On threads of one process, the groups' Python (the policy's
forward pass, the success test, the bookkeeping) runs one thread at a time, and handing
the interpreter's lock back and forth between two such streams slows both. Measured in
the training loop (SparseReacher, the defaults, 2 lanes of 50 instances): a
group took 61 ms per iteration on its thread (37 ms inside MuJoCo, 24 ms of Python),
against 43-45 ms (31-32 and 11-12) when the two groups played one after the other
(``docs/environments.md``, "Threads").

``LaneProcesses(name, kwargs, k)`` plays group 0 on the calling thread and group j >= 1 in
helper process j (``core/fast/child.py``), started on first use and kept for the run. A process
builds the environment from the run's (name, kwargs) with one lane of its own: the same
model and the same C code as lane j of the caller's environment. It gets the group's
actor (``NumpyActor``), its pair source (``PairSource``, data), its share of the batch and
the seeds of its random streams, and plays exactly what the thread would have: the
batches are the threads' bit for bit (``tests/test_lanes.py``). It sends the group back
in a few whole arrays (``Played.packed``: pickling the per-step lists took 1.6 ms an
iteration). Its physics' counters (steps, seconds) are added to lane j of the caller's
engine, where a thread's would be.

The evaluation goes the same way (``LaneProcesses.evaluate``): its rows with sampled
actions in process 1, its rows with the mean action on the caller's thread, at once. A
row's outcome does not depend on the rows beside it (``evaluate_policy``), so the result
is that of the one call on all rows.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np
import torch

from regrow.core.envs import BatchedEnv, make_env
from regrow.core.fast import child
from regrow.core.fast.child import Child
from regrow.core.fast.passes import NumpyActor
from regrow.core.play import Played, evaluate_actor, play_seeded
from regrow.core.sampler import PairSource


def counters(env: BatchedEnv) -> tuple[int, int, float]:
    """(MuJoCo steps, env steps, seconds in MuJoCo) of a MuJoCo environment's engine;
    zeros for one without an engine."""
    engine = getattr(env, "engine", None)
    if engine is None:
        return 0, 0, 0.0
    return engine.steps, engine.env_steps, engine.seconds


def play_group(env: BatchedEnv, actor: NumpyActor, source: PairSource, seeds: tuple[int, int],
               args: dict[str, Any]) -> Played:
    """``play_seeded`` of one group on ``env``, drawing its pairs from ``source`` there."""
    return play_seeded(env, actor, functools.partial(source, env), seeds, args)


def add_counts(env: BatchedEnv, j: int, counts: tuple[int, int, float]) -> None:
    """Count on lane j of ``env`` what a lane process's engine did (``counters``)."""
    engine = getattr(env.lane(j), "engine", None)
    if engine is not None:
        engine.add_counts(*counts)


class LaneProcesses:
    """Groups 1..k-1 of the learner's rollouts in helper processes (module docstring)."""

    def __init__(self, name: str, kwargs: dict[str, Any], lanes: int):
        self.name = name
        self.kwargs = dict(kwargs)
        self.lanes = lanes
        self._children: list[Child] = []

    def _child(self, j: int) -> Child:
        while len(self._children) < j:
            spec = json.dumps([self.name, self.kwargs])
            self._children.append(Child(
                f"from regrow.core.fast.lanes import serve; serve({{fd}}, {spec!r})",
                f"rollout lane {len(self._children) + 1}"))
        return self._children[j - 1]

    def play(self, env: BatchedEnv, actor: NumpyActor, source: PairSource,
             groups: list[tuple[tuple[int, int], dict[str, Any]]]) -> list[Played]:
        """Group j = (seeds, play's arguments) on lane j of ``env``: group 0 here, the
        others in their processes at the same time; results in group order."""
        if len(groups) > self.lanes:
            raise ValueError(f"{len(groups)} groups for {self.lanes} lanes")
        for j, (seeds, args) in enumerate(groups[1:], start=1):
            self._child(j).send(("play", actor, source, seeds, args))
        replies: list[Any] = []
        try:
            first = play_group(env.lane(0), actor, source, *groups[0])
        finally:   # every reply is read, so the next iteration's are its own
            for j in range(1, len(groups)):
                try:
                    replies.append(self._child(j).recv())
                except child.ChildEnded as e:
                    replies.append(e)
        out = [first]
        for j, reply in enumerate(replies, start=1):
            if isinstance(reply, BaseException):
                raise reply
            packed, counts = reply
            add_counts(env, j, counts)
            out.append(Played.unpack(packed))
        return out

    def evaluate(self, env: BatchedEnv, actor: NumpyActor, starts: np.ndarray,
                 goals: np.ndarray, mean_action: np.ndarray, *, horizon: int, seed: int,
                 relative_goal: bool = False) -> np.ndarray:
        """``evaluate_actor`` with the sampled-action rows in lane process 1 (their noise
        from a generator seeded with ``seed``) and the mean-action rows here, on lane 0, at
        the same time: each row's outcome is the one it has in a call of its own kind
        (``evaluate_policy``), so the result is that of one call on all the rows."""
        sampled = np.flatnonzero(~mean_action)
        mean = np.flatnonzero(mean_action)
        kw: dict[str, Any] = dict(horizon=horizon, relative_goal=relative_goal)
        reached = np.zeros(len(starts), dtype=bool)
        self._child(1).send(("evaluate", actor, starts[sampled], goals[sampled], seed, kw))
        try:
            reached[mean] = evaluate_actor(env.lane(0), actor, starts[mean], goals[mean],
                                           deterministic=True, generator=torch.Generator(),
                                           **kw)
        finally:   # the reply is read, so the next call's is its own
            reply = self._child(1).recv()
        out, counts = reply
        add_counts(env, 1, counts)
        reached[sampled] = out
        return reached

    def close(self) -> None:
        for c in self._children:
            c.close()
        self._children = []


def serve(fd: int, spec: str) -> None:
    """A lane's process: the environment (name, kwargs) on one lane, a group per message."""
    name, kwargs = json.loads(spec)
    env = make_env(name, **{**kwargs, "nthread": 1})

    def handle(message: tuple) -> tuple:
        kind, actor, *rest = message
        before = counters(env)
        out: tuple | np.ndarray
        if kind == "play":
            source, seeds, args = rest
            out = play_group(env, actor, source, seeds, args).packed()
        else:   # "evaluate": rows with sampled actions
            starts, goals, seed, kw = rest
            out = evaluate_actor(env, actor, starts, goals, deterministic=False,
                                 generator=torch.Generator().manual_seed(seed), **kw)
        after = counters(env)
        return out, tuple(b - a for a, b in zip(before, after, strict=True))

    child.serve(fd, handle)
