"""How close does a trained policy come to its goals, and does it stop there?

For each run of an experiment, its last checkpoint's policy plays its own evaluation
pairs (the run's 200 uniform start-goal pairs) with the mean action for the horizon, not
stopping at a success, and this prints per run: the median distance to the goal at the
start, the median of each episode's closest approach, the median at the end, the share of
episodes that ever come within epsilon of the goal, and the share that succeed (within
epsilon and slower than the success speed, Eq. 1). A policy that reaches but does not
stop shows a small closest approach, a large final distance, and "within epsilon" far
above "success".

    python bench/reach_profile.py EXPERIMENT [--server URL]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from regrow.client import UserClient
from regrow.core.fast.passes import NumpyActor
from regrow.core.loop import Trainer
from regrow.core.play import policy_input


def profile(trainer: Trainer, horizon: int) -> tuple[float, ...]:
    env, policy = trainer.env, trainer.learner.policy
    goals, relative = trainer.eval_goals, trainer.config.policy.relative_goal
    states = trainer.eval_starts.copy()
    eps = getattr(env, "epsilon", 0.02)
    closest = np.full(len(states), np.inf)
    near = np.zeros(len(states), dtype=bool)
    success = np.zeros(len(states), dtype=bool)
    actor = NumpyActor(policy)  # the mean action, on inputs normalised as the run acts
    for _ in range(horizon):
        states = env.step(states, env.clip_actions(actor.mean(
            policy_input(env, states, goals, relative))))
        d = np.linalg.norm(env.goal_of(states) - goals, axis=1)
        closest = np.minimum(closest, d)
        near |= d < eps
        success |= env.is_success(states, goals)
    start = np.linalg.norm(env.goal_of(trainer.eval_starts) - goals, axis=1)
    return (float(np.median(start)), float(np.median(closest)), float(np.median(d)),
            float(near.mean()), float(success.mean()))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("experiment", type=int)
    p.add_argument("--server", default="http://127.0.0.1:8000")
    args = p.parse_args()
    torch.set_num_threads(1)
    client = UserClient(args.server)
    rows = []
    print("run  variant        seed  start  closest  final  within eps  success")
    for run in client.runs(args.experiment):
        blob = client.http.get(f"/runs/{run['id']}/checkpoint")
        if blob.status_code != 200:
            continue
        trainer = Trainer.from_checkpoint(blob.content)
        row = profile(trainer, trainer.horizon)
        trainer.close()
        rows.append(row)
        print(f"{run['id']:<4} {run['variant'][:14]:<14} {run['seed']:<5} {row[0]:.3f}  "
              f"{row[1]:.3f}    {row[2]:.3f}  {row[3]:.2f}        {row[4]:.2f}")
    if rows:
        m = np.mean(rows, axis=0)
        print(f"mean over {len(rows)} runs: start {m[0]:.3f}, closest {m[1]:.3f}, final "
              f"{m[2]:.3f}, within eps {m[3]:.2f}, success {m[4]:.2f} (medians per run, m)")


if __name__ == "__main__":
    main()
