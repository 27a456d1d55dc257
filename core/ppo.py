"""PPO (Schulman et al., 2017), the second learner: ``UpdatePolicy`` of Algorithm 1 by the
clipped surrogate, for ``"learner": "ppo"``.

The paper leaves the learner to the user ("the batch of samples used for the user-chosen
RL algorithm"); PPO is the on-policy one most would pick today. One update from the
batch that ``collect_rollouts`` made for TRPO (the same rollouts and GAE):

1. A standardised over the batch, log pi_old(a|x) from the policy that collected it;
2. ``epochs`` passes over the batch in a random order, each in ``minibatches`` minibatches;
   on each, one Adam step (``lr``, gradients clipped to ``max_grad_norm``) on

       L_clip(theta) = -mean[min(r A, clip(r, 1 - epsilon, 1 + epsilon) A)],
       r = pi_theta(a|x) / pi_old(a|x),   epsilon = ``clip_range``;

   with ``target_kl`` set, the passes stop at the first minibatch whose approximate
   KL(pi_old || pi_theta), mean[(r - 1) - log r], exceeds 1.5 x target_kl (before its
   step, as Stable-Baselines3);
3. the value network fitted exactly as TRPO's (``LearnerState.fit_value``).

No entropy bonus and a separate value network, as regrow's TRPO, so that a comparison of
the two learners changes the policy update only. The names follow Stable-Baselines3's
``PPO`` and Spinning Up's ``ppo``.
"""

from __future__ import annotations

import numpy as np
import torch

from regrow.core import records as M
from regrow.core.config import PPOConfig, ValueConfig
from regrow.core.fast.threads import one_thread
from regrow.core.learner import Batch, LearnerState
from regrow.core.policy import GaussianPolicy, ValueFunction, gaussian_entropy, gaussian_kl


def clipped_surrogate(log_prob: torch.Tensor, log_prob_old: torch.Tensor,
                      advantages: torch.Tensor, clip_range: float) -> torch.Tensor:
    """L_clip: the negated mean of min(r A, clip(r, 1 - eps, 1 + eps) A), to minimise."""
    ratio = torch.exp(log_prob - log_prob_old)
    clipped = torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)
    return -torch.min(ratio * advantages, clipped * advantages).mean()


def approx_kl(log_prob: torch.Tensor, log_prob_old: torch.Tensor) -> float:
    """mean[(r - 1) - log r], r = pi/pi_old: an unbiased, non-negative estimate of
    KL(pi_old || pi) from samples of pi_old (Schulman's "k3")."""
    log_ratio = log_prob - log_prob_old
    return float((torch.exp(log_ratio) - 1.0 - log_ratio).mean())


class PPO(LearnerState):
    """PPO's clipped update of the policy, plus TRPO's separately fitted value network."""

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, ppo: PPOConfig,
                 value_config: ValueConfig, generator: torch.Generator,
                 rows_rng: np.random.Generator | None = None):
        """``generator`` draws both the minibatch orders of the policy and the value fit."""
        super().__init__(policy, value, value_config, generator, rows_rng)
        self.ppo = ppo
        self.vf_optimizer = torch.optim.Adam(value.parameters(), lr=value_config.lr)
        self.pi_optimizer = torch.optim.Adam(policy.parameters(), lr=ppo.lr)

    def update_policy(self, batch: Batch) -> dict[str, float]:
        with one_thread():      # the same numbers whatever the caller's thread pools
            stats = self.policy_step(batch)
            stats[M.VALUE_LOSS] = self.fit_value(batch)
        return stats

    def policy_step(self, batch: Batch) -> dict[str, float]:
        """Steps 1 and 2."""
        cfg = self.ppo
        n = len(batch.obs)
        adv = batch.advantages
        adv = (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)
        with torch.no_grad():
            mean_old = self.policy(batch.obs)
            log_std_old = self.policy.log_std.detach().clone()
            log_prob_old = (batch.log_prob if batch.log_prob is not None
                            else self.policy.log_prob(batch.obs, batch.actions))
        size = -(-n // cfg.minibatches)
        steps, clipped, stopped = 0, 0.0, False
        for _ in range(cfg.epochs):
            order = torch.randperm(n, generator=self.generator)
            for start in range(0, n, size):
                idx = order[start:start + size]
                log_prob = self.policy.log_prob(batch.obs[idx], batch.actions[idx])
                if cfg.target_kl is not None and \
                        approx_kl(log_prob.detach(), log_prob_old[idx]) > 1.5 * cfg.target_kl:
                    stopped = True
                    break
                loss = clipped_surrogate(log_prob, log_prob_old[idx], adv[idx], cfg.clip_range)
                self.pi_optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                self.pi_optimizer.step()
                steps += 1
                ratio = torch.exp(log_prob.detach() - log_prob_old[idx])
                clipped += float(((ratio - 1.0).abs() > cfg.clip_range).float().mean())
            if stopped:
                break
        with torch.no_grad():
            kl = gaussian_kl(mean_old, log_std_old, self.policy(batch.obs),
                             self.policy.log_std).mean().item()
        return {
            M.PPO_KL: kl,
            M.PPO_CLIP_FRACTION: clipped / max(steps, 1),
            M.PPO_STEPS: float(steps),
            M.PPO_ENTROPY: gaussian_entropy(self.policy.log_std.detach()).item(),
        }

    def state_dict(self) -> dict:
        return {**super().state_dict(), "pi_optimizer": self.pi_optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.pi_optimizer.load_state_dict(state["pi_optimizer"])

    def close(self) -> None:
        """Nothing to free: PPO runs in the caller's process."""
