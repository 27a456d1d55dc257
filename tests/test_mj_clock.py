"""MuJoCo's cheap profiling clock (core/fast/mj_clock.py): installed by the engines, the
same physics bit for bit, and out of the way of a callback or an opt-out."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from regrow.core.envs import make_env
from regrow.core.fast.mj_clock import KEEP_TIMERS, cheap_clock, use_cheap_clock


@pytest.fixture
def default_clock():
    """MuJoCo's own clock for the test, and the cheap one back after it."""
    before = mujoco.get_mjcb_time()
    mujoco.set_mjcb_time(None)
    yield
    mujoco.set_mjcb_time(before)


def test_the_cheap_clock_reads_in_the_unit_interval():
    clock = cheap_clock()
    assert clock is not None
    readings = [clock() for _ in range(100)]
    assert all(0.0 <= r < 1.0 for r in readings)
    assert len(set(readings)) > 1      # a real function of libc, not a constant


@pytest.mark.parametrize("name", ["SparseReacher", "Maze"])
def test_the_physics_is_the_same_with_either_clock(default_clock, name):
    env = make_env(name)      # installs the cheap clock
    rng = np.random.default_rng(3)
    states = env.sample_uniform_states(20, rng)
    actions = rng.uniform(-1.0, 1.0, (20, 5, env.action_dim))

    def play() -> np.ndarray:
        s = states
        for t in range(5):
            s = env.step(s, actions[:, t])
        return s

    assert use_cheap_clock()
    cheap = play()
    mujoco.set_mjcb_time(None)
    own = play()
    assert np.array_equal(cheap, own)
    env.close()


def test_an_engine_installs_it_once_and_keeps_a_callback_set_before(default_clock):
    env = make_env("SparseReacher")
    installed = mujoco.get_mjcb_time()
    assert installed is not None
    make_env("SparseReacher").close()
    assert mujoco.get_mjcb_time() is installed       # idempotent

    mujoco.set_mjcb_time(None)
    mine = type(installed)(ctypes.cast(installed, ctypes.c_void_p).value)   # not regrow's
    mujoco.set_mjcb_time(mine)
    assert not use_cheap_clock()                       # someone else's clock: kept
    assert mujoco.get_mjcb_time() is mine
    env.close()


def test_the_opt_out_keeps_mujocos_timers():
    code = ("import mujoco; from regrow.core.envs import make_env; make_env('SparseReacher'); "
            "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint/>"
            "<geom size=\"0.1\"/></body></worldbody></mujoco>'); d = mujoco.MjData(m); "
            "[mujoco.mj_step(m, d) for _ in range(100)]; "
            "print(mujoco.get_mjcb_time() is None, d.timer[0].number, d.timer[0].duration)")
    for keep in ("1", ""):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={**os.environ, KEEP_TIMERS: keep}, check=True).stdout.split()
        unset, number, duration = out[0] == "True", int(out[1]), float(out[2])
        assert number == 100
        if keep:
            assert unset and duration > 0.0            # MuJoCo's clock: real durations
        else:
            assert not unset and duration < 100.0      # drand48 differences, each below 1
