"""regrow.curriculum: the curriculum of Algorithm 1 as one object (core/curriculum.py).

The Trainer runs on it and yields, bit for bit, the records it yielded when it held the
region itself (tests/data/records-0b7567c.json, captured with 0b7567c); each method is
checked against a hand-computed case."""

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from kernels import run_pinned

from regrow.core.config import CurriculumConfig
from regrow.core.curriculum import RegionGrowing, UniformStarts
from regrow.core.envs import PointRoom
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer

DATA = Path(__file__).parent / "data"


def load_fixture_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_records_fixture",
                                                  DATA / "make_records_fixture.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FIXTURE = load_fixture_module()


FIXTURE_RUN = """
import json, runpy, sys
m = runpy.run_path("tests/data/make_records_fixture.py")
m["use_one_thread"]()
name = sys.argv[1]
if name == "adaptive, last_iteration, novel":
    cfg = m["config"](m["Variant"].adaptive_sigma(), reward_history="last_iteration",
                      r_avg_window="since_resample", on_empty="novel")
    out = m["records"](cfg, seed=4)
else:
    out = m["records"](m["config"](m["VARIANTS"][name]), seed=3)
print(json.dumps(out))
"""


@pytest.mark.parametrize("name", list(json.loads((DATA / "records-0b7567c.json")
                                                 .read_text())))
def test_the_trainer_on_the_curriculum_yields_the_records_of_before_bit_for_bit(name):
    """Under the kernels the fixture was captured with (tests/kernels.py)."""
    want = json.loads((DATA / "records-0b7567c.json").read_text())[name]
    got = run_pinned(f"import sys; sys.argv[1:] = [{name!r}]\n" + FIXTURE_RUN)
    assert got == want


def test_a_resumed_trainer_continues_its_curriculum_exactly():
    use_one_thread()
    cfg = FIXTURE.config(FIXTURE.Variant.adaptive_sigma())
    with Trainer(cfg, seed=5) as t:
        for _ in range(3):
            t.step()
        blob = t.checkpoint()
        rest = [t.step().deterministic_part() for _ in range(4)]
        stats = t.curriculum.stats()
    with Trainer.from_checkpoint(blob) as resumed:
        assert [resumed.step().deterministic_part() for _ in range(4)] == rest
        assert resumed.curriculum.stats() == stats


CFG = CurriculumConfig(N_new=6, N_old=2, n_oversample=40, n_parallel=4, brownian_horizon=5)


def region(seed=0, **kw) -> RegionGrowing:
    return RegionGrowing(PointRoom(), sigma=0.5, config=CurriculumConfig(
        **{**CFG.__dict__, **kw}), seed=seed)


def test_lines_1_and_2_grow_the_seed_into_a_region_with_the_brownian_steps_counted():
    c = region()
    env = PointRoom()
    assert len(c.s) == 8 and c.s_old.tolist() == [env.seed_state.tolist()]
    # rounds of 4 rollouts of 5 steps from {s_seed} until the set holds >= 40: 2 rounds
    assert c.sampler_env_steps == 40 and c.stats()["sampler_env_steps"] == 40.0
    assert c.first_id == 1          # the seed state's r was id 0
    assert np.isnan(c.r_mean()).all()


def test_sample_gives_ids_of_the_current_region_and_record_keys_outcomes_by_them():
    c = region()
    starts, goals, ids = c.sample(50)
    assert starts.shape == (50, 4) and goals.shape == (50, 2)
    assert set(ids.tolist()) <= set(range(1, 9))
    np.testing.assert_array_equal(starts, c.env.at_rest(c.s[ids - 1]))   # P_rest = 1
    c.begin_iteration()
    c.record([1, 1, 2, 8], [1.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(c.r_count, [2, 1, 0, 0, 0, 0, 0, 1])
    assert c.r_mean()[0] == 0.5 and c.r_avg == 0.75   # the iteration's 3 of 4
    assert c.stats()["episodes"] == 4.0


def test_late_outcomes_of_an_earlier_region_are_counted_and_ignored():
    c = region()
    c.begin_iteration()
    c.record([1, 2, 3, 4, 5, 6, 7, 8], np.ones(8))
    old_first = c.first_id
    c.update()
    assert c.first_id == old_first + 8
    before = c.r_count.copy()
    c.record([3, old_first + 8, -1], [1.0, 0.0, 1.0])   # late, current, uniform
    stats = c.stats()
    assert stats["stale"] == 1.0 and stats["uniform"] == 1.0 and stats["episodes"] == 9.0
    assert c.r_count[0] == before[0] + 1 and c.r_count.sum() == before.sum() + 1


def test_update_is_eq2_then_filter_union_and_resample():
    """Every start mastered (r_mean 1 > R_max): Eq. 2 moves sigma by k_sigma (r_avg -
    R_pref) = 2 (1 - 0.7) = 0.6, clipped to delta_sigma_max 0.5, from 0.5 to 1.0; nothing
    passes the filter, so the frontier rule keeps ceil(0.2 * 8) = 2 states, which join
    s_old (1 + 2 rows)."""
    c = region()
    c.begin_iteration()
    c.record(np.arange(1, 9), np.ones(8))
    assert c.r_avg == 1.0
    c.update()
    assert c.sigma == 1.0 and c.on_empty_used and len(c.s_old) == 3
    assert c.stats()["updates"] == 1.0 and c.stats()["region_size"] == 8.0
    constant = RegionGrowing(PointRoom(), sigma=0.5, adaptive=False, config=CFG, seed=0)
    constant.record(np.arange(1, 9), np.ones(8))
    constant.update()
    assert constant.sigma == 0.5


def test_r_avg_since_resampling_and_a_history_of_one_iteration():
    c = region(r_avg_window="since_resample", reward_history="last_iteration")
    c.begin_iteration()
    c.record([1, 2], [1.0, 1.0])
    c.begin_iteration()      # r forgets the last iteration; r_avg is over r
    c.record([1, 2], [0.0, 1.0])
    assert c.r_count.sum() == 2 and c.r_avg == 0.5


def test_the_same_seed_gives_the_same_starts_and_a_restored_state_continues_identically():
    a, b = region(seed=3), region(seed=3)
    for c in (a, b):
        c.record(np.arange(1, 9), np.linspace(0, 1, 8))
    np.testing.assert_array_equal(a.sample(20)[0], b.sample(20)[0])
    state = pickle.loads(pickle.dumps(a.state_dict()))
    c = region(seed=99)
    c.load_state_dict(state)
    for x in (a, c):
        x.update()
    np.testing.assert_array_equal(a.s, c.s)
    np.testing.assert_array_equal(a.sample(30)[2], c.sample(30)[2])
    assert a.stats() == c.stats()


def test_uniform_starts_draw_uniform_pairs_with_id_minus_one_and_only_count():
    u = UniformStarts(PointRoom(), seed=0)
    starts, goals, ids = u.sample(10)
    assert (ids == -1).all() and PointRoom().is_feasible(starts).all()
    u.record(ids, np.ones(10))
    u.update()
    assert u.stats()["episodes"] == 10.0 and u.stats()["region_size"] == 0.0
    single = UniformStarts(PointRoom(), goal_mode="single", seed=0)
    goal = PointRoom().goal_of(PointRoom().seed_state[None])
    np.testing.assert_array_equal(single.sample(3)[1], np.repeat(goal, 3, axis=0))


def test_bad_input_is_refused_clearly():
    with pytest.raises(ValueError, match="one success per start id"):
        region().record([1, 2], [1.0])
    with pytest.raises(ValueError, match="seed or a generator, not both"):
        RegionGrowing(PointRoom(), seed=0, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="goal_mode"):
        UniformStarts(PointRoom(), goal_mode="some")
