"""Thread lanes: a batch cut over lanes, lanes stepped on their own threads, and
rollouts played in one group per lane, all giving results independent of timing."""

import threading

import numpy as np
import pytest
import torch

from regrow.core.envs import PointRoom, make_env
from regrow.core.envs.base import lane_sizes
from regrow.core.envs.mj_batch import MIN_LANE_STEPS
from regrow.core.fast.passes import NumpyActor
from regrow.core.play import run_in_lanes
from regrow.core.policy import GaussianPolicy, ValueFunction
from regrow.core.rollouts import collect_rollouts
from regrow.core.sampler import sample_uniform_pairs

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds


@pytest.fixture(scope="module")
def one():
    return make_env("SparseReacher")


@pytest.fixture(scope="module")
def two():
    return make_env("SparseReacher", nthread=2)


def actions(rng, n):
    return rng.uniform(-1.5, 1.5, size=(n, 2))


@pytest.mark.parametrize("n", [1, 15, 16, 17, 63, 64, 100])
def test_a_batch_cut_over_lanes_steps_exactly_as_one_lane(one, two, rng, n):
    s = one.sample_uniform_states(n, rng)
    s[:, 2:] = rng.normal(size=(n, 2))
    a = actions(rng, n)
    for _ in range(3):
        want, got = one.step(s, a), two.step(s, a)
        np.testing.assert_array_equal(got, want)
        s = want


def test_a_batch_is_cut_only_when_each_lane_gets_enough_mujoco_steps(rng):
    """SparseReacher steps 2 MuJoCo steps a call: 32 instances a lane at least, so 63 stay
    on the calling thread's lane and 64 are cut in two. The Maze's push (10 steps) of 16
    instances is cut 8 / 8, its settle chunks (5 steps) of at most 16 are not."""
    assert MIN_LANE_STEPS == 64
    reacher = make_env("SparseReacher", nthread=2)
    for n, on_lane_1 in ((63, 0), (64, 32 * 2)):
        before = reacher.lane(1).engine.steps
        reacher.step(reacher.sample_uniform_states(n, rng), actions(rng, n))
        assert reacher.lane(1).engine.steps - before == on_lane_1
    maze, alone = make_env("Maze", nthread=2), make_env("Maze")
    s = maze.sample_uniform_states(16, rng)
    a = rng.uniform(-1.0, 1.0, size=(16, 2))
    np.testing.assert_array_equal(maze.step(s, a), alone.step(s, a))
    assert maze.lane(1).engine.steps == 8 * maze.push_steps
    assert maze.engine.steps == alone.engine.steps > 16 * maze.push_steps   # it settled
    for env in (reacher, maze, alone):
        env.close()


def test_lanes_stepped_on_their_own_threads_match_one_lane(one, two, rng):
    starts = [one.sample_uniform_states(32, rng) for _ in range(2)]
    acts = [[actions(rng, 32) for _ in range(20)] for _ in range(2)]
    got = [None, None]

    def play(k):
        lane, s = two.lane(k), starts[k]
        for a in acts[k]:
            s = lane.step(s, a)
        got[k] = s

    threads = [threading.Thread(target=play, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(2):
        s = starts[k]
        for a in acts[k]:
            s = one.step(s, a)
        np.testing.assert_array_equal(got[k], s)


def test_lane_copies_share_the_model_and_the_step_counts():
    maze = make_env("Maze", nthread=2)
    assert maze.lane(1) is maze.lane(1) and maze.lane(1).model is maze.model
    assert maze.lane(0).threads == 1 and maze.threads == 2
    rng = np.random.default_rng(0)
    s = maze.sample_uniform_states(4, rng)
    maze.lane(1).step(s, np.ones((4, 2)))
    assert maze.engine.env_steps == 4 and maze.engine.steps >= 4 * maze.push_steps
    assert maze.lane(1).engine.env_steps == 4 and maze.lane(0).engine.env_steps == 0
    # the physics' wall time is counted where it was spent, and summed over the lanes
    assert maze.lane(1).engine.seconds > 0.0 and maze.lane(0).engine.seconds == 0.0
    assert maze.engine.seconds == maze.lane(1).engine.seconds
    assert maze.mujoco_steps_per_env_step >= maze.push_steps
    maze.lane(1).engine.close()            # a view frees nothing: the lane still steps
    maze.lane(1).step(s, np.ones((4, 2)))
    with pytest.raises(IndexError):
        maze.lane(2)
    with pytest.raises(IndexError):
        PointRoom().lane(1)


def test_lane_sizes():
    assert lane_sizes(PointRoom().threads, 100) == [100]
    two = make_env("SparseReacher", nthread=2)
    assert lane_sizes(two.threads, 64) == [32, 32]
    assert lane_sizes(two.threads, 17) == [8, 9]
    assert lane_sizes(two.threads, 15) == [15]    # groups of fewer than 8 are not worth a thread
    assert lane_sizes(two.threads, 63, least=32) == [63]
    assert lane_sizes(two.threads, 64, least=32) == [32, 32]


def test_run_in_lanes_keeps_job_order_and_raises_a_failure(two):
    seen = {}

    def job(k):
        def run(lane):
            seen[k] = threading.current_thread().name
            if k == 1:
                raise RuntimeError("lane 1 failed")
            return k, lane
        return run

    with pytest.raises(RuntimeError, match="lane 1 failed"):
        run_in_lanes(two, [job(0), job(1)])
    results = run_in_lanes(two, [lambda lane: (0, lane), lambda lane: (1, lane)])
    assert [k for k, _ in results] == [0, 1]
    assert results[0][1] is two.lane(0) and results[1][1] is two.lane(1)
    assert run_in_lanes(two, [lambda lane: lane])[0] is two   # one job: the env itself
    assert seen[0] == threading.current_thread().name != seen[1]   # job 0 on the caller


def collect(env, *, n_envs, seed=0, batch_size=640):
    torch.manual_seed(0)
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, 2, (16,), init_log_std=0.0)
    value = ValueFunction(env.obs_dim + env.goal_dim, (16,))

    def pairs(n, rng):
        starts, goals = sample_uniform_pairs(n, env=env, rng=rng)
        return starts, goals, np.arange(n)

    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    batch, episodes = collect_rollouts(env, policy, value, pairs, batch_size=batch_size,
                                       n_envs=n_envs, horizon=20, step_penalty=0.01,
                                       gamma=0.99, lam=0.95, rng=rng, generator=gen)
    return batch, episodes, rng, gen


def test_grouped_rollouts_are_deterministic_and_hold_whole_episodes(two):
    a, ea, rng_a, gen_a = collect(two, n_envs=32)
    b, eb, rng_b, gen_b = collect(two, n_envs=32)
    for x, y in [(a.obs, b.obs), (a.actions, b.actions), (a.advantages, b.advantages)]:
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    np.testing.assert_array_equal(ea.lengths, eb.lengths)
    # the caller's streams advance by the same draws: the next iteration is reproducible
    assert rng_a.integers(1 << 30) == rng_b.integers(1 << 30)
    assert torch.equal(torch.randn(3, generator=gen_a), torch.randn(3, generator=gen_b))
    n = len(a.obs)
    assert n >= 640 and ea.lengths.sum() == n
    assert a.advantages.shape == a.returns.shape == (n,) and a.log_prob is None
    c, *_ = collect(two, n_envs=32, seed=1)
    assert not torch.equal(a.obs[:16], c.obs[:16])


def test_one_group_on_a_two_lane_env_is_the_single_lane_run(one, two):
    """Below two groups' worth of instances the run is exactly the one-thread run."""
    a, ea, *_ = collect(one, n_envs=12, batch_size=240)
    b, eb, *_ = collect(two, n_envs=12, batch_size=240)
    torch.testing.assert_close(a.obs, b.obs, rtol=0, atol=0)
    torch.testing.assert_close(a.returns, b.returns, rtol=0, atol=0)
    np.testing.assert_array_equal(ea.success, eb.success)


def test_trainer_on_two_lanes_resumes_exactly():
    from regrow.core.config import CurriculumConfig, EvalConfig, RolloutConfig, TrainConfig
    from regrow.core.loop import Trainer
    cfg = TrainConfig(env="SparseReacher", env_kwargs={"nthread": 2}, iterations=4,
                      rollout=RolloutConfig(batch_size=320, n_envs=32, horizon=10),
                      curriculum=CurriculumConfig(K=2, n_oversample=100),
                      eval=EvalConfig(period=2, n_pairs=8))
    full = [r.deterministic_part() for r in Trainer(cfg, seed=3)]
    first = Trainer(cfg, seed=3)
    first.step()
    resumed = Trainer.from_checkpoint(first.checkpoint())
    assert [r.deterministic_part() for r in resumed] == full[1:]


def lane_collect(env, source, lanes=None, seed=0):
    torch.manual_seed(0)
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, 2, (16,), init_log_std=0.0)
    value = ValueFunction(env.obs_dim + env.goal_dim, (16,))
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    out = collect_rollouts(env, policy, value, source, batch_size=640, n_envs=32, horizon=20,
                           step_penalty=0.01, gamma=0.99, lam=0.95, rng=rng, generator=gen,
                           lanes=lanes)
    return out, rng.integers(1 << 30), torch.randn(2, generator=gen)


@pytest.mark.parametrize("name, k", [("SparseReacher", 2), ("Maze", 2), ("SparseReacher", 3)])
def test_lane_processes_play_the_threads_batch_bit_for_bit(name, k):
    from regrow.core.fast.lanes import LaneProcesses
    from regrow.core.sampler import PairSource
    env = make_env(name, nthread=k)
    region = env.sample_uniform_states(6, np.random.default_rng(1))
    sources = [PairSource(None, None), PairSource(region, region[:2], P_new=0.5, P_rest=0.5)]
    lanes = LaneProcesses(name, {"nthread": k}, k)
    try:
        for source in sources:
            before = [env.lane(j).engine.steps for j in range(k)]
            (a, ea), rng_a, gen_a = lane_collect(env, source)
            on_threads = [env.lane(j).engine.steps - before[j] for j in range(k)]
            before = [env.lane(j).engine.steps for j in range(k)]
            (b, eb), rng_b, gen_b = lane_collect(env, source, lanes)
            in_processes = [env.lane(j).engine.steps - before[j] for j in range(k)]
            for x, y in [(a.obs, b.obs), (a.actions, b.actions), (a.advantages, b.advantages),
                         (a.returns, b.returns)]:
                torch.testing.assert_close(x, y, rtol=0, atol=0)
            for field in ("start_index", "success", "returns", "lengths"):
                np.testing.assert_array_equal(getattr(ea, field), getattr(eb, field))
            assert rng_a == rng_b and torch.equal(gen_a, gen_b)
            # each process's physics is counted on its lane, as the thread's was
            assert on_threads == in_processes and min(in_processes) > 0
        assert len(lanes._children) == k - 1    # one process a lane, kept across calls
    finally:
        lanes.close()
        env.close()


def test_a_lane_process_failure_is_raised_and_the_next_call_works(two):
    from regrow.core.fast.child import ChildEnded
    from regrow.core.fast.lanes import LaneProcesses
    from regrow.core.sampler import PairSource
    lanes = LaneProcesses("SparseReacher", {"nthread": 2}, 2)
    try:
        bad = PairSource(np.zeros((3, 7)), np.zeros((3, 7)))   # states of the wrong length
        with pytest.raises(ValueError, match="shape mismatch"):   # group 0's, here
            lane_collect(two, bad, lanes)
        with pytest.raises(TypeError, match="PairSource"):
            lane_collect(two, lambda n, rng: None, lanes)
        source = PairSource(None, None)   # the failed call's reply was read: in step again
        (a, _), *_ = lane_collect(two, source)
        (b, _), *_ = lane_collect(two, source, lanes)
        torch.testing.assert_close(a.obs, b.obs, rtol=0, atol=0)
    finally:
        lanes.close()
    broken = LaneProcesses("SparseReacher", {"nthread": 2, "epsilon": -1.0}, 2)
    try:   # its process cannot build the environment, and ends
        with pytest.raises(ChildEnded, match="rollout lane 1"):
            lane_collect(two, PairSource(None, None), broken)
    finally:
        broken.close()


def test_a_trainer_on_two_lanes_plays_in_a_process_and_closes_it():
    from regrow.core.config import EvalConfig, RolloutConfig, TrainConfig
    from regrow.core.loop import Trainer
    cfg = TrainConfig(env="SparseReacher", env_kwargs={"nthread": 2}, iterations=2,
                      rollout=RolloutConfig(batch_size=320, n_envs=32, horizon=10),
                      eval=EvalConfig(period=2, n_pairs=8))
    trainer = Trainer(cfg, seed=0)
    threaded = Trainer(cfg, seed=0)
    threaded.lanes = None        # the same run with its groups on threads
    try:
        for _ in range(2):
            assert trainer.step().deterministic_part() == threaded.step().deterministic_part()
        assert trainer.lanes is not None
        (process,) = [c.process for c in trainer.lanes._children]
    finally:
        trainer.close()
        threaded.close()
    assert process.poll() is not None
    assert Trainer(TrainConfig(env="SparseReacher"), seed=0).lanes is None
    # an environment made by the caller may differ from what the config names: threads
    given = make_env("SparseReacher", nthread=2, epsilon=0.05)
    try:
        assert Trainer(cfg, seed=0, env=given).lanes is None
    finally:
        given.close()


def test_a_packed_group_unpacks_array_for_array(one):
    from regrow.core.play import Played, play
    torch.manual_seed(0)
    actor = NumpyActor(GaussianPolicy(one.obs_dim + one.goal_dim, 2, (16,), init_log_std=0.0))

    def pairs(n, rng):
        starts, goals = sample_uniform_pairs(n, env=one, rng=rng)
        return starts, goals, np.arange(n)

    p = play(one, actor, pairs, quota=200, n_envs=16, horizon=12, step_penalty=0.01,
             rng=np.random.default_rng(0), generator=torch.Generator().manual_seed(0))
    assert p.final_at and len(p.slots) > 12    # episodes cut by the horizon, and restarts
    q = Played.unpack(p.packed())
    for field in ("slots", "obs", "actions", "rewards", "terminated", "truncated",
                  "final_obs"):
        a, b = getattr(p, field), getattr(q, field)
        assert len(a) == len(b) and all(np.array_equal(x, y) and x.dtype == y.dtype
                                        for x, y in zip(a, b, strict=True))
    assert [(t, s.tolist()) for t, s in p.final_at] == [(t, s.tolist()) for t, s in q.final_at]
    assert q.n_envs == p.n_envs and q.steps == p.steps and q.episodes is p.episodes


def test_lane_processes_evaluate_as_one_call_on_all_rows(two):
    from regrow.core.fast.lanes import LaneProcesses
    from regrow.core.rollouts import evaluate_policy
    torch.manual_seed(1)
    policy = GaussianPolicy(two.obs_dim + two.goal_dim, 2, (16,), init_log_std=-0.5)
    rng = np.random.default_rng(2)
    starts, goals = sample_uniform_pairs(40, env=two, rng=rng)
    goals = two.goal_of(starts) + rng.normal(0.0, 0.02, size=goals.shape)  # some reachable
    starts, goals = np.concatenate([starts] * 2), np.concatenate([goals] * 2)
    mean_action = np.repeat([False, True], 40)
    want = evaluate_policy(two, policy, starts, goals, horizon=15, deterministic=mean_action,
                           generator=torch.Generator().manual_seed(9))
    lanes = LaneProcesses("SparseReacher", {"nthread": 2}, 2)
    try:
        before = two.lane(1).engine.steps
        got = lanes.evaluate(two, NumpyActor(policy), starts, goals, mean_action, horizon=15,
                             seed=9)
        assert two.lane(1).engine.steps > before      # the process's physics, counted
    finally:
        lanes.close()
    np.testing.assert_array_equal(got, want)
    assert 0 < want[:40].sum() < 40 and want[:40].tolist() != want[40:].tolist()
