"""The MCAP run log: round trip, truncated files, merging attempts, Foxglove conventions."""

import io
import json

import numpy as np
import pytest
from mcap.reader import make_reader

from regrow.core.config import CurriculumConfig, RolloutConfig, TrainConfig
from regrow.core.loop import Trainer
from regrow.core.mcap_log import (
    ITERATION_NS,
    RunLogWriter,
    flatten_metrics,
    load_run,
    merge_segments,
    nest_metrics,
    read_messages,
)


@pytest.fixture(scope="module")
def records():
    cfg = TrainConfig(iterations=6, rollout=RolloutConfig(batch_size=300, n_envs=10),
                      curriculum=CurriculumConfig(K=2, n_oversample=100))
    return cfg, list(Trainer(cfg, seed=0))


def write(cfg, recs, *, finish=True, sizes=None) -> bytes:
    buf = io.BytesIO()
    w = RunLogWriter(buf)
    w.write_config(cfg.to_dict(), seed=0, run={"run_id": 7})
    for r in recs:
        w.write_iteration(r)
        if sizes is not None:
            sizes.append(len(buf.getvalue()))
    if finish:
        w.close()
    return buf.getvalue()


def test_round_trip(records):
    cfg, recs = records
    run = load_run(io.BytesIO(write(cfg, recs)))
    assert run.complete
    assert run.iterations.tolist() == [1, 2, 3, 4, 5, 6]
    assert run.env_steps.tolist() == [r.env_steps for r in recs]
    assert run.config == {"run": {"run_id": 7}, "seed": 0, "config": cfg.to_dict()}
    for name in recs[0].metrics:
        np.testing.assert_allclose(run.metrics[name], [r.metrics[name] for r in recs])
    its, evals = run.metric("eval/success_rate")
    assert its.tolist() == [6]  # eval period 10: only the last iteration
    assert set(run.snapshots) == {1, 2, 3, 4, 5, 6}
    assert run.snapshots[4] == recs[3].snapshot


def test_truncated_file_gives_everything_up_to_the_last_flush(records):
    cfg, recs = records
    sizes: list[int] = []
    data = write(cfg, recs, finish=False, sizes=sizes)
    # cut inside the chunk of iteration 5: iterations 1-4 were flushed whole
    cut = data[: sizes[3] + (sizes[4] - sizes[3]) // 2]
    run = load_run(io.BytesIO(cut))
    assert run.iterations.tolist() == [1, 2, 3, 4] and not run.complete  # and says so
    assert run.config is not None and set(run.snapshots) == {1, 2, 3, 4}
    # an unfinished but whole file reads completely too, and is not complete either
    unfinished = load_run(io.BytesIO(data))
    assert unfinished.iterations.tolist() == [1, 2, 3, 4, 5, 6] and not unfinished.complete
    # and a file cut in its header yields nothing, without an error, and not complete
    head = load_run(io.BytesIO(data[:5]))
    assert head.iterations.tolist() == [] and not head.complete
    # a finished file cut anywhere, even just before its end, is not complete
    finished = write(cfg, recs)
    assert not load_run(io.BytesIO(finished[:-20])).complete


def test_finished_file_is_indexed_with_json_schemas(records):
    cfg, recs = records
    reader = make_reader(io.BytesIO(write(cfg, recs)))
    summary = reader.get_summary()
    frames = len(recs[-1].video.frames)   # the last evaluation's video, a message per frame
    # config, metrics, region, eval, video
    assert summary.statistics.message_count == 1 + 6 + 6 + 1 + frames
    assert summary.chunk_indexes
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {"regrow.Config", "regrow.Metrics", "regrow.Eval", "regrow.Region",
                            "foxglove.CompressedImage"}
    assert all(s.encoding == "jsonschema" for s in schemas.values())
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    msgs = list(reader.iter_messages(topics=["/metrics"]))
    assert [m[2].log_time for m in msgs] == [i * ITERATION_NS for i in range(1, 7)]
    body = json.loads(msgs[0][2].data)
    assert body["train"]["success_rate"] == recs[0].metrics["train/success_rate"]


def test_nested_metric_names_round_trip():
    flat = {"train/success_rate": 0.5, "sampler/sigma": 0.25, "trpo/kl": float("nan")}
    nested = nest_metrics(flat)
    assert nested == {"train": {"success_rate": 0.5}, "sampler": {"sigma": 0.25},
                      "trpo": {"kl": None}}
    back = flatten_metrics(nested)
    assert back["sampler/sigma"] == 0.25 and np.isnan(back["trpo/kl"])


def test_merge_takes_each_iteration_from_the_newest_attempt(records):
    cfg, recs = records
    old = write(cfg, recs[:5])            # attempt 1 reached iteration 5, then died
    new = write(cfg, recs[3:])            # attempt 2 resumed after a checkpoint at 3
    out = io.BytesIO()
    counts = merge_segments([(2, io.BytesIO(new)), (1, io.BytesIO(old))], out)
    assert counts == {"iterations": 6, "messages": 1 + 6 + 6 + 1 + len(recs[-1].video.frames)}
    msgs = list(read_messages(io.BytesIO(out.getvalue())))
    assert [m.iteration for m in msgs if m.topic == "/metrics"] == [1, 2, 3, 4, 5, 6]
    assert [m.topic for m in msgs].count("/config") == 1
    assert make_reader(io.BytesIO(out.getvalue())).get_summary() is not None


def test_both_evaluations_are_logged_and_an_older_log_with_one_still_loads(records):
    import dataclasses

    from regrow.core import records as M
    cfg, recs = records
    data = write(cfg, recs)
    evals = [json.loads(m.data) for _, ch, m in make_reader(io.BytesIO(data)).iter_messages()
             if ch.topic == "/eval"]
    rates = {k: evals[0].pop(k) for k in ("iteration", "success_rate",
                                          "success_rate_mean_action")}
    assert rates == {"iteration": 6, "success_rate": recs[-1].metrics[M.EVAL_SUCCESS],
                     "success_rate_mean_action": recs[-1].metrics[M.EVAL_SUCCESS_MEAN_ACTION]}
    assert sorted(evals[0]) == ["goals", "reached", "reached_mean_action", "starts"]
    # pair by pair, as the run evaluated them, and their mean is the headline
    ev = load_run(io.BytesIO(data)).evaluations
    assert list(ev) == [6] and ev[6] == recs[-1].evaluation
    assert ev[6].reached.mean() == recs[-1].metrics[M.EVAL_SUCCESS]
    assert ev[6].n == cfg.eval.n_pairs and ev[6].starts.shape == (cfg.eval.n_pairs, 2)
    # A log written before the mean-action evaluation and the pairs existed.
    old = [dataclasses.replace(r, evaluation=None,
                               metrics={k: v for k, v in r.metrics.items()
                                        if k != M.EVAL_SUCCESS_MEAN_ACTION}) for r in recs]
    run = load_run(io.BytesIO(write(cfg, old)))
    assert run.evaluations == {}
    assert run.metric(M.EVAL_SUCCESS)[0].tolist() == [6]
    with pytest.raises(KeyError, match="no metric 'eval/success_rate_mean_action'.*"
                                       "eval/success_rate"):
        run.metric(M.EVAL_SUCCESS_MEAN_ACTION)


def test_outcome_bytes_pack_two_bits_a_pair_by_hand():
    """11 pairs: reached 1,0,1,1,0,0,0,0 | 1,1,1 packs to 0b10110000, 0b11100000; the mean
    action's 0,...,0,1 (the last) to 0, 0b00100000."""
    from regrow.core.records import EvalOutcomes, outcome_nbytes
    reached = np.array([1, 0, 1, 1, 0, 0, 0, 0, 1, 1, 1], dtype=bool)
    mean = np.zeros(11, dtype=bool)
    mean[-1] = True
    xy = np.arange(22, dtype=np.float32).reshape(11, 2)
    ev = EvalOutcomes(starts=xy, goals=-xy, reached=reached, reached_mean_action=mean)
    assert ev.outcome_bytes() == bytes([0b10110000, 0b11100000, 0, 0b00100000])
    assert outcome_nbytes(11) == 4 and len(ev.pairs_bytes()) == 4 * 11 * 2 * 2
    back = EvalOutcomes.from_bytes(ev.pairs_bytes(), ev.outcome_bytes(), 11, 2)
    assert back == ev and back.metrics()["eval/success_rate"] == 6 / 11
    with pytest.raises(ValueError, match="need 4 bytes, got 3"):
        EvalOutcomes.from_bytes(ev.pairs_bytes(), b"\0\0\0", 11, 2)
    with pytest.raises(ValueError, match="mismatched shapes"):
        EvalOutcomes(starts=xy, goals=-xy, reached=reached[:5], reached_mean_action=mean)
