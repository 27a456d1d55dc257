"""PPO for continuous actions with a region-growing curriculum, in one file (CleanRL style).

CleanRL's ``ppo_continuous_action.py`` with three changes, marked ``# regrow``: the envs'
resets come from ``RegionGrowing`` through ``RegionGrowingResets``; every K-th iteration
calls ``curriculum.update()`` (lines 5-8 of Algorithm 1, Molchanov et al. 2018); and the
policy is evaluated on the fixed uniform pairs a regrow run of the same seed evaluates on.
Copy it and change what you like. ``--uniform`` trains the uniform baseline instead.

    python examples/cleanrl_ppo_region_growing.py --env PointRoom --iterations 40

Needs regrow (``pip install 'regrow[worker]'``: NumPy, Gymnasium, MuJoCo and torch).
Gymnasium 1.x vector envs step with ``autoreset_mode=NEXT_STEP`` by default: the step after
an episode's end is its reset, whose reward and done are not training data (``next_done``);
``--autoreset-mode SameStep`` resets within the step that ends the episode instead.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions.normal import Normal

import regrow  # noqa: F401  registers regrow/<task>-v0
from regrow.core.config import CurriculumConfig
from regrow.core.envs import make_env
from regrow.curriculum import (
    RegionGrowing,
    RegionGrowingResets,
    UniformStarts,
    evaluate,
    evaluation_pairs,
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="PointRoom", help="a regrow task with a Gymnasium id")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=40, help="PPO updates")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--num-steps", type=int, default=128, help="steps per env per rollout")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.0)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--uniform", action="store_true", help="the uniform baseline")
    p.add_argument("--sigma", default="adaptive", help="'adaptive' or a constant sigma")
    p.add_argument("--eval-every", type=int, default=10, help="iterations between evaluations")
    p.add_argument("--eval-pairs", type=int, default=100)
    p.add_argument("--autoreset-mode", default="NextStep", choices=["NextStep", "SameStep"],
                   help="the vector env's autoreset mode (Gymnasium 1.x)")
    return p.parse_args(argv)


def layer(i: int, o: int, std: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(),
                                    layer(64, 1, 1.0))
        self.actor_mean = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64),
                                        nn.Tanh(), layer(64, act_dim, 0.01))
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.critic(x)


def make_curriculum(args: argparse.Namespace):  # regrow
    task = make_env(args.env)
    if args.uniform:
        return task, UniformStarts(task, seed=args.seed)
    adaptive = args.sigma == "adaptive"
    sigma = CurriculumConfig().sigma_min if adaptive else float(args.sigma)
    return task, RegionGrowing(task, sigma=sigma, adaptive=adaptive, seed=args.seed)


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    torch.manual_seed(args.seed)
    task, curriculum = make_curriculum(args)                                # regrow
    env_id = f"regrow/{args.env}-v0"

    def make() -> gym.Env:
        env = gym.wrappers.RecordEpisodeStatistics(gym.make(env_id))
        env = RegionGrowingResets(env, curriculum)                          # regrow
        return gym.wrappers.FlattenObservation(env)

    same_step = args.autoreset_mode == "SameStep"
    envs = gym.vector.SyncVectorEnv([make for _ in range(args.num_envs)],
                                    autoreset_mode=gym.vector.AutoresetMode(args.autoreset_mode))
    obs_dim = int(np.prod(envs.single_observation_space.shape))
    act_dim = int(np.prod(envs.single_action_space.shape))
    agent = Agent(obs_dim, act_dim)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.lr, eps=1e-5)
    low, high = envs.single_action_space.low, envs.single_action_space.high
    n, T = args.num_envs, args.num_steps
    obs_buf = torch.zeros((T, n, obs_dim))
    act_buf = torch.zeros((T, n, act_dim))
    logp_buf, rew_buf, done_buf, val_buf = (torch.zeros((T, n)) for _ in range(4))
    valid_buf = torch.zeros((T, n))

    eval_env = gym.wrappers.FlattenObservation(gym.make(env_id))            # regrow
    starts, goals = evaluation_pairs(task, args.seed, args.eval_pairs)

    def policy(o: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            a, *_ = agent.act(torch.as_tensor(o, dtype=torch.float32)[None])
        return np.clip(a[0].numpy(), low, high)

    next_obs = torch.as_tensor(envs.reset(seed=args.seed)[0], dtype=torch.float32)
    next_done = torch.zeros(n)
    K = curriculum.config.K if isinstance(curriculum, RegionGrowing) else 0     # regrow
    log = []
    t0 = time.time()
    for iteration in range(1, args.iterations + 1):
        if K and iteration % K == 0:
            curriculum.update()                                             # regrow
        curriculum.begin_iteration()                                        # regrow
        for t in range(T):
            obs_buf[t], done_buf[t] = next_obs, next_done
            # NEXT_STEP: the step after a done only resets the env (its action is ignored);
            # SAME_STEP: the env reset within the done step, so every step is data
            valid_buf[t] = 1.0 if same_step else 1.0 - next_done
            with torch.no_grad():
                action, logp, _, value = agent.act(next_obs)
            act_buf[t], logp_buf[t], val_buf[t] = action, logp, value.flatten()
            o, r, term, trunc, _ = envs.step(np.clip(action.numpy(), low, high))
            done = np.logical_or(term, trunc)
            rew_buf[t] = torch.as_tensor(r, dtype=torch.float32)
            next_obs = torch.as_tensor(o, dtype=torch.float32)
            next_done = torch.as_tensor(done, dtype=torch.float32)
        with torch.no_grad():                      # GAE over the rollout
            next_value = agent.value(next_obs).flatten()
            adv = torch.zeros_like(rew_buf)
            last = torch.zeros(n)
            for t in reversed(range(T)):
                nonterminal = 1.0 - (next_done if t == T - 1 else done_buf[t + 1])
                nxt = next_value if t == T - 1 else val_buf[t + 1]
                delta = rew_buf[t] + args.gamma * nxt * nonterminal - val_buf[t]
                last = delta + args.gamma * args.gae_lambda * nonterminal * last
                adv[t] = last
            returns = adv + val_buf
        keep = valid_buf.reshape(-1) > 0           # drop the autoreset steps
        b_obs, b_act = obs_buf.reshape(-1, obs_dim)[keep], act_buf.reshape(-1, act_dim)[keep]
        b_logp, b_adv = logp_buf.reshape(-1)[keep], adv.reshape(-1)[keep]
        b_ret = returns.reshape(-1)[keep]
        for _ in range(args.epochs):
            for idx in torch.randperm(len(b_obs)).chunk(args.minibatches):
                _, logp, entropy, value = agent.act(b_obs[idx], b_act[idx])
                ratio = (logp - b_logp[idx]).exp()
                a = b_adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip, 1 + args.clip))
                v_loss = 0.5 * ((value.flatten() - b_ret[idx]) ** 2).mean()
                loss = pg.mean() - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()
        row = {"iteration": iteration, "env_steps": iteration * n * T,
               "episodes_finished": float(sum(envs.get_attr("episode_count"))),
               **{f"curriculum/{k}": v for k, v in curriculum.stats().items()}}
        if iteration % args.eval_every == 0 or iteration == args.iterations:        # regrow
            row["eval/success_rate"] = float(evaluate(eval_env, policy, starts, goals,
                                                      task.horizon).mean())
        log.append(row)
        shown = "  ".join(f"{k} {v:.3g}" for k, v in row.items()
                          if k in ("curriculum/sigma", "curriculum/region_size",
                                   "eval/success_rate"))
        print(f"iteration {iteration}  {time.time() - t0:.0f} s  {shown}", flush=True)
    envs.close()
    return log


if __name__ == "__main__":
    main()
