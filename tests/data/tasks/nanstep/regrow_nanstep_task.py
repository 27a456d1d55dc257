"""A regrow task whose physics returns NaN: the norender task's point, whose step divides
by a speed that is zero at rest. tests/e2e/test_task_checks.py pip-installs it: its run
must fail before iteration 1, with the reason, not after hours."""

import numpy as np
from regrow_norender_task import Glide


class Blowup(Glide):
    name = "Blowup"

    def step(self, states, actions):
        nxt = super().step(states, actions)
        speed = np.linalg.norm(states[:, 2:], axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            nxt[:, 2:] = nxt[:, 2:] * (speed / speed)   # 0 / 0 at rest: NaN
        return nxt


def make(**kwargs):
    return Blowup(**kwargs)
