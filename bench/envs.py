"""Batched environment throughput, measured beside its references in the same run.

For SparseReacher and Maze: env steps per second of the batched engine at batch
1, 16, 64 and 256, with random actions and with the policy network in the loop
(one batched forward per step, 1 torch thread); SparseReacher also with 2 MuJoCo
threads, which, as in the training loop's ``collect_rollouts``, step 2 groups of 32
instances side by side, each on its own thread with the policy in its loop.
References, interleaved with the measurements: the single-thread raw
``mj_step`` rate of the same model (per env step: frame skip 2 for the Reacher,
the measured MuJoCo steps per env step for the Maze) and ``gym.make("Reacher-v5")``.
The Reacher's model is the one SparseReacher simulates (``physics_model``: reacher.xml
without its target and geoms, no collision detection, the same motion bit for bit);
raw ``mj_step`` of reacher.xml unchanged is printed beside it, for what that saves.
Every reference steps under the same MuJoCo profiling clock as the candidates (regrow's
cheap one, ``core/fast/mj_clock.py``, installed by the first engine, which is made before
any reference runs), so no ratio counts the clock's saving.

The table gives medians over ``--repeats`` rounds. The targets' ratios are paired:
reference and candidate run in alternating short blocks (``--block`` seconds) and
the ratio is the median of the ratios of adjacent blocks. This shared machine's
speed drifts by up to 1.5x over seconds (raw ``mj_step`` measured 40k-60k steps/s
within one run), which unpaired medians taken seconds apart do not cancel.

Targets (issues 3 and 14): SparseReacher at batch 64 with the policy >= 0.8x raw and
>= 1.5x Reacher-v5; with 2 threads >= 1.3x raw; batch 256 with the policy at least
the rate of batch 64, on a quiet machine and with the other core busy; Maze at
batch 64 with the policy >= 3,000 env steps/s per core and >= 0.8x raw, raw being
``reference_step`` (plain ``mj_step``, one instance at a time) over the same states
and actions, so the same pushes and settle steps; ``gym.make_vec`` of SparseReacher with
64 environments (regrow's native VectorEnv, autoreset included) >= 0.8x raw, printed
beside Gymnasium's ``sync`` vectorisation; the generic ``MujocoTask`` (issue 39) on
Gymnasium-Robotics' PointMaze_Medium model stepping at batch 64 >= 0.8x raw ``mj_step``
of that model over the same states and actions, with its warm start carried (the
default) and without (``warmstart=False``), the policy's ratio printed beside them, and
AntMaze_UMaze's rate beside it.

    python bench/envs.py [--seconds 1.0] [--repeats 3] [--block 0.25] [--pairs 15]
    python bench/envs.py --only robotics
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from functools import partial

import gymnasium as gym
import mujoco
import numpy as np
import torch

from regrow.core.envs import make_env
from regrow.core.envs.base import lane_sizes
from regrow.core.envs.maze import reference_step
from regrow.core.envs.mj_batch import WARM_IN
from regrow.core.envs.sparse_reacher import REACHER_XML
from regrow.core.fast.passes import NumpyActor
from regrow.core.fast.threads import use_one_thread
from regrow.core.play import policy_input, run_in_lanes
from regrow.core.policy import GaussianPolicy

BATCHES = (1, 16, 64, 256)


def rate(fn, seconds: float) -> float:
    """Calls of fn per second (fn returns how many env steps it did)."""
    n, t0 = 0, time.perf_counter()
    while (dt := time.perf_counter() - t0) < seconds:
        n += fn()
    return n / dt


def raw_mj_step(model: mujoco.MjModel, mj_steps_per_env_step: float, seconds: float) -> float:
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1, 1, size=(1000, model.nu))
    k = [0]
    per = max(1, round(mj_steps_per_env_step))

    def run():
        for _ in range(50):
            d.ctrl[:] = ctrl[k[0] % 1000]
            mujoco.mj_step(model, d, per)
            k[0] += 1
            if k[0] % 200 == 0:
                mujoco.mj_resetData(model, d)
        return 50

    return rate(run, seconds) * per / mj_steps_per_env_step


def play_pairs(env, policy: GaussianPolicy | None, n: int = 64, steps: int = 50,
               seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (state, action) of every env step of one batched run of ``n`` instances from
    uniform states, as ``batched`` plays it: the policy's sampled actions, or with no policy
    ``batched``'s random ones. The workload a raw reference replays."""
    actor = NumpyActor(policy) if policy is not None else None
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    states = env.sample_uniform_states(n, rng)
    goals = env.goal_of(env.sample_uniform_states(n, rng))
    pairs = []
    for _ in range(steps):
        if actor is None:
            a = rng.normal(0, 0.5, size=(n, env.action_dim))
        else:
            a = actor.sample(policy_input(env, states, goals), gen)
        pairs += list(zip(states, a, strict=True))
        states = env.step(states, a)
    return pairs


def raw_maze(env, pairs: list[tuple[np.ndarray, np.ndarray]], seconds: float) -> float:
    """Env steps/s of ``reference_step`` over ``pairs``: plain ``mj_step`` on one MjData,
    one instance at a time, the same MuJoCo steps the batched engine takes for them
    (the settle loop included: a push of 10 steps, then chunks of 5 until still)."""
    data = mujoco.MjData(env.model)
    k = [0]

    def run():
        for _ in range(50):
            s, a = pairs[k[0] % len(pairs)]
            reference_step(env, data, s, a)
            k[0] += 1
        return 50

    return rate(run, seconds)


def gym_vector(mode: str, num_envs: int = 64):
    """Env steps/s of ``gym.make_vec("regrow/SparseReacher-v0", num_envs)``, random actions,
    autoreset included: ``vector_entry_point`` (regrow's batched VectorEnv) or ``sync``."""
    env = gym.make_vec("regrow/SparseReacher-v0", num_envs=num_envs, vectorization_mode=mode)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(50)]

    def run():
        for a in actions:
            env.step(a)
        return 50 * num_envs

    return lambda seconds: rate(run, seconds)


def busy_core():
    """A process spinning on one core, as a second worker would keep it busy."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def gym_reacher(seconds: float) -> float:
    env = gym.make("Reacher-v5")
    env.reset(seed=0)

    def run():
        for _ in range(50):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        return 50

    return rate(run, seconds)


def batched(env, batch: int, seconds: float, policy: GaussianPolicy | None) -> float:
    """Env steps/s of ``batch`` instances, always all running (new states every 50 steps).

    With a policy, each step acts as the training loop acts (``NumpyActor``, torch
    noise) and, as in ``collect_rollouts``, an environment with thread lanes steps one
    group per lane (``lane_sizes``, ``run_in_lanes``), each with the policy in its loop.
    """
    actor = NumpyActor(policy) if policy is not None else None
    sizes = lane_sizes(env.threads, batch) if actor is not None else [batch]

    def loop(j: int, lane) -> tuple[int, float]:
        n = sizes[j]
        rng = np.random.default_rng(j)
        gen = torch.Generator().manual_seed(j)
        states = lane.sample_uniform_states(n, rng)
        goals = lane.goal_of(lane.sample_uniform_states(n, rng))
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(50):
                if actor is None:
                    a = rng.normal(0, 0.5, size=(n, lane.action_dim))
                else:
                    a = actor.sample(policy_input(lane, states, goals), gen)
                states = lane.step(states, a)
            steps += 50 * n
            states = lane.sample_uniform_states(n, rng)
        return steps, time.perf_counter() - t0

    results = run_in_lanes(env, [partial(loop, j) for j in range(len(sizes))])
    return sum(steps for steps, _ in results) / max(dt for _, dt in results)


def paired(reference, candidate, block: float, pairs: int) -> tuple[float, float, float]:
    """(median ratio candidate/reference over adjacent blocks, median reference, median
    candidate); the order within a pair alternates so neither side always goes first."""
    refs, cands, ratios = [], [], []
    for k in range(pairs):
        first, second = (reference, candidate) if k % 2 == 0 else (candidate, reference)
        x, y = first(block), second(block)
        r, c = (x, y) if k % 2 == 0 else (y, x)
        refs.append(r)
        cands.append(c)
        ratios.append(c / r)
    return statistics.median(ratios), statistics.median(refs), statistics.median(cands)


def no_cliff(reacher, policy: GaussianPolicy, B: float, P: int, verdicts: list) -> None:
    """Batch 256 against batch 64 with the policy, paired, on a quiet machine and with
    the other core busy (as with two workers): NumPy's BLAS at one thread
    (``core/fast/threads.py``) removes the cliff that the busy core caused."""
    for busy in (False, True):
        spinner = busy_core() if busy else None
        try:
            ratio, r, c = paired(lambda t: batched(reacher, 64, t, policy),
                                 lambda t: batched(reacher, 256, t, policy), B, P)
        finally:
            if spinner is not None:
                spinner.kill()
                spinner.wait()
        name = ("SparseReacher b256 + policy >= b64 + policy"
                + (", the other core busy" if busy else ""))
        print(f"  {name}: {c:,.0f} vs {r:,.0f} env steps/s, ratio {ratio:.2f}")
        verdicts.append((name, ratio >= 1.0, ratio))


def maze_targets(S: float, repeats: int, B: float, P: int, verdicts: list) -> None:
    """The Maze's table and its targets, against ``reference_step`` over the same states."""
    maze = make_env("Maze")
    maze2 = make_env("Maze", nthread=2)
    mpolicy = GaussianPolicy(maze.obs_dim + maze.goal_dim, 2, (64, 64), -0.5)
    pairs = play_pairs(maze, mpolicy)
    batched(maze, 64, S, None)
    per_step = maze.mujoco_steps_per_env_step
    mrows: dict[str, list[float]] = {}
    mrefs, mforce = [], []
    for _ in range(repeats):
        mrefs.append(raw_maze(maze, pairs, S))
        mforce.append(raw_mj_step(maze.model, per_step, S))
        for b in BATCHES:
            mrows.setdefault(f"random b{b}", []).append(batched(maze, b, S, None))
            mrows.setdefault(f"policy b{b}", []).append(batched(maze, b, S, mpolicy))
        mrows.setdefault("policy b64 2 threads", []).append(batched(maze2, 64, S, mpolicy))
    mraw = statistics.median(mrefs)
    print(f"Maze (env steps/s; {maze.mujoco_steps_per_env_step:.1f} MuJoCo steps per env step "
          f"on average: push {maze.push_steps}, settle in chunks of {maze.settle_chunk}, "
          f"cap {maze.settle_chunks * maze.settle_chunk})")
    print(f"  raw mj_step, 1 thread, the same pushes and settles (reference_step): {mraw:10,.0f}")
    print(f"  raw mj_step under a constant random force from the reset state:      "
          f"{statistics.median(mforce):10,.0f}  (the reference until issue 14: the cube leaves "
          f"the table, so its steps have few contacts; not the Maze's workload)")
    for name, values in mrows.items():
        v = statistics.median(values)
        print(f"  batched, {name:22s} {v:10,.0f}  ({v / mraw:.2f}x raw)")
    m64 = statistics.median(mrows["policy b64"])
    verdicts.append(("Maze b64 + policy >= 3,000 env steps/s per core", m64 >= 3000, m64))
    ratio, r, c = paired(lambda t: raw_maze(maze, pairs, t),
                         lambda t: batched(maze, 64, t, mpolicy), B, P)
    print(f"  paired: Maze b64 + policy: {c:,.0f} vs {r:,.0f} env steps/s, ratio {ratio:.2f}")
    verdicts.append(("Maze b64 + policy >= 0.8x raw", ratio >= 0.8, ratio))


def raw_task(env, pairs: list[tuple[np.ndarray, np.ndarray]], seconds: float) -> float:
    """Env steps/s of plain ``mj_step`` over ``pairs`` on one MjData: per pair one
    ``mj_setState`` of its state, warm start and control (``MujocoTask.warm_rows``, the
    least a loop must do to step a given state) and ``mj_step`` x frame skip; nothing is
    read back. The same MuJoCo steps, contacts and solver work as the task takes for them."""
    m, d = env.model, mujoco.MjData(env.model)
    states, actions = (np.array(x) for x in zip(*pairs, strict=True))
    rows = list(env.warm_rows(states, actions))
    k, fs = [0], env.frame_skip
    set_state, step = mujoco.mj_setState, mujoco.mj_step

    def run():
        for _ in range(50):
            set_state(m, d, rows[k[0] % len(rows)], WARM_IN)
            step(m, d, fs)
            k[0] += 1
        return 50

    return rate(run, seconds)


def robotics_targets(S: float, repeats: int, B: float, P: int, verdicts: list) -> None:
    """MujocoTask on models regrow did not write: Gymnasium-Robotics' PointMaze_Medium (the
    target) and AntMaze_UMaze (its rate, for sizing runs).

    Raw is plain ``mj_step`` over the same states and actions (``raw_task``: the runs of
    ``play_pairs``, random actions for the random rows and the policy's for the policy
    rows), as the Maze's reference is. Printed beside it, the earlier reference: raw
    ``mj_step`` under random controls from the model's reset state, one trajectory reset
    every 200 steps (``raw_mj_step``), whose ball mostly rolls free of the walls.

    The target (issue 39) is the task's stepping: random actions at batch 64 >= 0.8x raw,
    judged for both of its paths: the default, which carries the warm start (three MuJoCo
    calls per instance, Gymnasium-Robotics' step to the bit), and ``warmstart=False`` (one
    ``rollout`` call a batch, within the solver's tolerance of it). With the policy in the
    loop the ratio also counts the actor's forward pass (NumPy, a 64x64 network), printed
    without a target."""
    for name in ("PointMaze_Medium", "AntMaze_UMaze"):
        env = make_env(name)
        torch.manual_seed(0)
        policy = GaussianPolicy(env.obs_dim + env.goal_dim, env.action_dim, (64, 64), -0.5)
        random_pairs, policy_pairs = play_pairs(env, None), play_pairs(env, policy)
        rows: dict[str, list[float]] = {}
        refs: dict[str, list[float]] = {}
        batches = (1, 16, 64, 256) if name.startswith("Point") else (16, 64)
        for _ in range(repeats):
            refs.setdefault("random", []).append(raw_task(env, random_pairs, S))
            refs.setdefault("policy", []).append(raw_task(env, policy_pairs, S))
            refs.setdefault("reset", []).append(raw_mj_step(env.model, env.frame_skip, S))
            for b in batches:
                rows.setdefault(f"random b{b}", []).append(batched(env, b, S, None))
                rows.setdefault(f"policy b{b}", []).append(batched(env, b, S, policy))
        raw = {k: statistics.median(v) for k, v in refs.items()}
        print(f"{name} through MujocoTask (env steps/s; frame skip {env.frame_skip}, the "
              f"warm start carried: Gymnasium-Robotics' stepping to the bit)")
        print(f"  raw mj_step x{env.frame_skip}, the same states and random actions: "
              f"{raw['random']:10,.0f}")
        print(f"  raw mj_step x{env.frame_skip}, the same states and policy actions: "
              f"{raw['policy']:10,.0f}")
        print(f"  raw mj_step x{env.frame_skip} from the reset state (the earlier reference): "
              f"{raw['reset']:10,.0f}")
        for row, values in rows.items():
            v, ref = statistics.median(values), raw[row.split()[0]]
            print(f"  MujocoTask, {row:12s} {v:10,.0f}  ({v / ref:.2f}x raw on the same "
                  f"states, {v / raw['reset']:.2f}x from reset)")
        if name.startswith("Point"):
            for kind, pairs, pol in (("random actions", random_pairs, None),
                                     ("policy", policy_pairs, policy)):
                ratio, r, c = paired(lambda t, e=env, q=pairs: raw_task(e, q, t),
                                     lambda t, e=env, p=pol: batched(e, 64, t, p), B, P)
                print(f"  paired: {name} b64, {kind}: {c:,.0f} vs {r:,.0f} env steps/s, "
                      f"ratio {ratio:.2f}")
                if pol is None:
                    verdicts.append((f"{name} (MujocoTask) b64 >= 0.8x raw mj_step on the "
                                     "same states", ratio >= 0.8, ratio))
            cold = make_env(name, warmstart=False)
            ratio, r, c = paired(lambda t, e=env, q=random_pairs: raw_task(e, q, t),
                                 lambda t, e=cold: batched(e, 64, t, None), B, P)
            print(f"  paired: {name} b64, random actions, warmstart=False (one rollout call, "
                  f"the solver cold): {c:,.0f} vs {r:,.0f} env steps/s, ratio {ratio:.2f}")
            verdicts.append((f"{name} (MujocoTask, warmstart=False) b64 >= 0.8x raw mj_step "
                             "on the same states", ratio >= 0.8, ratio))
            cold.close()
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--block", type=float, default=0.25,
                        help="seconds per block of a paired measurement")
    parser.add_argument("--pairs", type=int, default=15,
                        help="block pairs per target ratio")
    parser.add_argument("--only", choices=["robotics"], default=None,
                        help="measure only Gymnasium-Robotics' models through MujocoTask")
    args = parser.parse_args()
    use_one_thread()
    S = args.seconds
    verdicts = []
    if args.only == "robotics":
        robotics_targets(S, args.repeats, args.block, args.pairs, verdicts)
        print("Targets:")
        for name, ok, value in verdicts:
            print(f"  {'meets' if ok else 'MISSES'}: {name} (measured {value:,.2f})")
        return

    reacher = make_env("SparseReacher")
    reacher2 = make_env("SparseReacher", nthread=2)
    torch.manual_seed(0)
    policy = GaussianPolicy(reacher.obs_dim + reacher.goal_dim, 2, (64, 64), -0.5)
    rows: dict[str, list[float]] = {}
    refs, gyms, unchanged = [], [], []
    reacher_xml = mujoco.MjModel.from_xml_path(REACHER_XML)
    vector, sync = gym_vector("vector_entry_point"), gym_vector("sync")
    for _ in range(args.repeats):  # interleaved, medians: the machine's speed drifts
        refs.append(raw_mj_step(reacher.model, 2, S))
        unchanged.append(raw_mj_step(reacher_xml, 2, S))
        gyms.append(gym_reacher(S))
        for b in BATCHES:
            rows.setdefault(f"random b{b}", []).append(batched(reacher, b, S, None))
            rows.setdefault(f"policy b{b}", []).append(batched(reacher, b, S, policy))
        rows.setdefault("policy b64 2 threads", []).append(batched(reacher2, 64, S, policy))
        rows.setdefault("gym.make_vec(64), vector", []).append(vector(S))
        rows.setdefault("gym.make_vec(64), sync", []).append(sync(S))
    raw, ref_gym = statistics.median(refs), statistics.median(gyms)
    print("SparseReacher (env steps/s; ratios to the single-thread raw mj_step rate, frame skip 2)")
    print(f"  raw mj_step x2, 1 thread: {raw:10,.0f}")
    raw_xml = statistics.median(unchanged)
    print(f"  the same on reacher.xml unchanged: {raw_xml:,.0f} "
          f"(the simulated model runs {raw / raw_xml:.2f}x as fast)")
    print(f"  gym.make('Reacher-v5'):   {ref_gym:10,.0f}  ({ref_gym / raw:.2f}x raw)")
    for name, values in rows.items():
        v = statistics.median(values)
        print(f"  batched, {name:22s} {v:10,.0f}  ({v / raw:.2f}x raw, {v / ref_gym:.2f}x gym)")
    B, P = args.block, args.pairs
    print(f"Paired ratios (median over {P} adjacent block pairs of {B} s):")
    targets = [
        ("SparseReacher b64 + policy >= 0.8x raw", 0.8,
         lambda t: raw_mj_step(reacher.model, 2, t), lambda t: batched(reacher, 64, t, policy)),
        ("SparseReacher b64 + policy >= 1.5x Reacher-v5", 1.5,
         gym_reacher, lambda t: batched(reacher, 64, t, policy)),
        ("SparseReacher b64 + policy, 2 threads >= 1.3x raw", 1.3,
         lambda t: raw_mj_step(reacher.model, 2, t), lambda t: batched(reacher2, 64, t, policy)),
        ("SparseReacher gym.make_vec(num_envs=64), vector_entry_point >= 0.8x raw", 0.8,
         lambda t: raw_mj_step(reacher.model, 2, t), vector),
    ]
    for name, target, reference, candidate in targets:
        ratio, r, c = paired(reference, candidate, B, P)
        print(f"  {name}: {c:,.0f} vs {r:,.0f} env steps/s, ratio {ratio:.2f}")
        verdicts.append((name, ratio >= target, ratio))
    no_cliff(reacher, policy, B, P, verdicts)

    maze_targets(S, args.repeats, B, P, verdicts)
    robotics_targets(S, args.repeats, B, P, verdicts)
    print("Targets:")
    for name, ok, value in verdicts:
        print(f"  {'meets' if ok else 'MISSES'}: {name} (measured {value:,.2f})")


if __name__ == "__main__":
    main()
