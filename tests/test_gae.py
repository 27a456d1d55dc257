"""GAE against the explicit sum A_t = sum_l (gamma lam)^l delta_{t+l} within an episode."""

import numpy as np
import pytest

from regrow.core.gae import gae


def explicit_gae(rewards, values, last_value, gamma, lam):
    """One episode by definition: delta_t then the discounted sum, no recursion."""
    T = len(rewards)
    v_next = list(values[1:]) + [last_value]
    delta = [rewards[t] + gamma * v_next[t] - values[t] for t in range(T)]
    return [sum((gamma * lam) ** (k - t) * delta[k] for k in range(t, T)) for t in range(T)]


@pytest.mark.parametrize("gamma", [0.9, 0.99, 1.0])
@pytest.mark.parametrize("lam", [0.0, 0.5, 0.95, 1.0])
def test_gae_two_episodes_in_one_column(gamma, lam):
    # Column 0: an episode of 3 steps ended by success (terminal), then one of 2 steps
    # cut by the horizon (bootstrap from V = 0.7 of its last state).
    # Column 1: one episode of 5 steps cut by the horizon, bootstrapped from V = -0.2.
    r = np.array([[-0.01, -0.01], [-0.01, -0.01], [0.99, -0.01], [-0.01, -0.01], [-0.01, 0.99]])
    v = np.array([[0.5, 0.1], [0.6, 0.2], [0.8, 0.3], [0.4, 0.5], [0.55, 0.6]])
    done = np.array([[0, 0], [0, 0], [1, 0], [0, 0], [1, 1]], dtype=bool)
    next_v = np.zeros_like(v)
    next_v[:-1] = np.where(done[:-1], 0.0, v[1:])
    next_v[2, 0] = 0.0    # success: no bootstrap
    next_v[4, 0] = 0.7    # horizon: V(s_T)
    next_v[4, 1] = -0.2   # horizon: V(s_T)
    adv, ret = gae(r, v, next_v, done, gamma=gamma, lam=lam)

    want0 = explicit_gae(r[:3, 0], v[:3, 0], 0.0, gamma, lam) + explicit_gae(
        r[3:, 0], v[3:, 0], 0.7, gamma, lam)
    want1 = explicit_gae(r[:, 1], v[:, 1], -0.2, gamma, lam)
    np.testing.assert_allclose(adv[:, 0], want0, rtol=1e-12)
    np.testing.assert_allclose(adv[:, 1], want1, rtol=1e-12)
    np.testing.assert_allclose(ret, adv + v)


def test_gae_lambda_one_is_discounted_return_minus_value():
    r = np.array([[1.0], [2.0], [3.0]])
    v = np.array([[0.5], [0.25], [0.125]])
    done = np.array([[0], [0], [1]], dtype=bool)
    next_v = np.array([[0.25], [0.125], [0.0]])
    adv, ret = gae(r, v, next_v, done, gamma=0.5, lam=1.0)
    # Returns: 1 + .5*2 + .25*3 = 2.75, 2 + .5*3 = 3.5, 3
    np.testing.assert_allclose(ret[:, 0], [2.75, 3.5, 3.0])
    np.testing.assert_allclose(adv[:, 0], [2.25, 3.25, 2.875])
