"""Evaluation videos: played, rendered, encoded, logged to MCAP as Foxglove images."""

import base64
import io
import json

import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from PIL import Image

from regrow.core import records as M
from regrow.core.config import DEFAULT_VIDEO_EPISODES, EvalConfig, TrainConfig
from regrow.core.envs import BatchedEnv, PointRoom, make_env
from regrow.core.loop import Trainer
from regrow.core.mcap_log import ITERATION_NS, RunLogWriter, load_run
from regrow.core.policy import GaussianPolicy
from regrow.core.records import IterationRecord
from regrow.core.video import BORDER, EvalVideo, play, record


def room_video(size=32):
    env = PointRoom()
    torch.manual_seed(0)
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, 2, (8,), -0.5)
    starts = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]])
    goals = np.array([[0.0, 0.0], [-0.5, -0.5]])      # the first starts on its goal, at rest
    return env, record(env, policy, starts, goals, iteration=7, horizon=12, seed=3, size=size,
                       fps=10.0)


def test_play_stops_each_episode_when_it_reaches_its_goal():
    env = PointRoom()
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, 2, (8,), -0.5)
    starts = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]])
    trace, reached_at = play(env, policy, starts, np.array([[0.0, 0.0], [-0.5, -0.5]]),
                             horizon=12, generator=torch.Generator().manual_seed(3))
    assert reached_at[0] == 1 and reached_at[1] == -1   # reached at its first step; never
    assert trace.shape == (13, 2, 4)
    np.testing.assert_array_equal(trace[1:, 0], np.repeat(trace[1:2, 0], 12, axis=0))
    assert np.any(trace[2:, 1] != trace[1:-1, 1])        # the other kept moving


def test_record_tiles_the_episodes_and_frames_a_success_in_green():
    _, video = room_video(size=32)
    assert video.frames.shape == (13, 32, 64, 3) and video.frames.dtype == np.uint8
    assert video.reached.tolist() == [True, False] and video.episodes == 2
    first = video.frames[:, :, :32]
    assert (first[1:, :BORDER] == (40, 190, 60)).all()   # the border from the step it reached
    assert not (first[0, :BORDER] == (40, 190, 60)).all()
    assert not (video.frames[:, :BORDER, 32:] == (40, 190, 60)).all()


def test_record_renders_each_held_frame_once_and_shows_what_rendering_all_would():
    """An ended episode's held frames are copies of its last rendered one: the video equals
    rendering every step of the trace, with fewer frames rendered."""
    env, video = room_video(size=32)
    torch.manual_seed(0)
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, 2, (8,), -0.5)
    starts = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]])
    goals = np.array([[0.0, 0.0], [-0.5, -0.5]])
    trace, reached_at = play(env, policy, starts, goals, horizon=12,
                             generator=torch.Generator().manual_seed(3))
    every = env.render_frames(trace.reshape(26, -1), np.tile(goals, (13, 1)), (32, 32))
    every = every.reshape(13, 2, 32, 32, 3)
    inner = slice(BORDER, -BORDER)   # the green border aside
    np.testing.assert_array_equal(video.frames[:, inner, :32][:, :, inner],
                                  every[:, 0, inner, inner])
    np.testing.assert_array_equal(video.frames[:, :, 32:], every[:, 1])
    rendered = []
    original = env.render_frames
    env.render_frames = lambda s, g, size: rendered.append(len(s)) or original(s, g, size)
    record(env, policy, starts, goals, iteration=7, horizon=12, seed=3, size=32, fps=10.0)
    assert rendered == [13 + 2]   # the second episode's 13 frames, the first's 2


def test_webp_plays_every_frame_at_the_environment_s_pace_and_jpegs_decode():
    _, video = room_video()
    img = Image.open(io.BytesIO(video.webp()))
    assert img.format == "WEBP" and img.size == (64, 32) and img.info.get("loop") == 0
    shown, total = [], 0            # WebP merges repeated frames into one longer frame
    for k in range(img.n_frames):
        img.seek(k)
        shown.append(np.asarray(img.convert("RGB")))
        total += img.info["duration"]
    assert total == 13 * 100        # 13 frames at 10 frames/s
    distinct = [f for k, f in enumerate(video.frames) if k == 0 or (f != video.frames[k - 1]).any()]
    assert len(shown) == len(distinct)
    for mine, theirs in zip(shown, distinct, strict=True):
        np.testing.assert_array_equal(mine, theirs)    # lossless
    jpegs = video.jpegs()
    assert len(jpegs) == 13 and all(j[:2] == b"\xff\xd8" for j in jpegs)
    assert Image.open(io.BytesIO(jpegs[0])).size == (64, 32)


def test_an_independent_mcap_reader_sees_foxglove_compressed_images(tmp_path):
    _, video = room_video()
    path = tmp_path / "run.mcap"
    with RunLogWriter(path) as w:
        w.write_config({}, seed=0)
        w.write_iteration(IterationRecord(iteration=7, env_steps=100,
                                          metrics={"train/success_rate": 0.5}, video=video))
    with open(path, "rb") as f:
        reader = make_reader(f)
        frames = list(reader.iter_messages(topics=["/eval/video"]))
    assert len(frames) == 13
    schema, channel, _ = frames[0]
    assert schema.name == "foxglove.CompressedImage" and schema.encoding == "jsonschema"
    assert set(json.loads(schema.data)["properties"]) == {"timestamp", "frame_id", "data",
                                                           "format"}
    assert channel.message_encoding == "json"
    times = [m.log_time for _, _, m in frames]
    assert times == sorted(times) and times[0] >= 7 * ITERATION_NS and times[-1] < 8 * ITERATION_NS
    body = json.loads(frames[3][2].data)
    assert body["format"] == "jpeg" and body["timestamp"] == {"sec": 0, "nsec": 300_000_000}
    assert base64.b64decode(body["data"])[:2] == b"\xff\xd8"
    run = load_run(path)
    assert list(run.videos) == [7] and len(run.videos[7]) == 13


@pytest.mark.parametrize("every, iterations, expected", [
    (0, [2, 4, 6], [6]),            # the last evaluation only (the default)
    (2, [2, 4, 6], [4, 6]),         # and every 2nd evaluation
])
def test_videos_come_at_the_last_evaluation_and_every_nth_if_asked(every, iterations,
                                                                   expected):
    cfg = TrainConfig(env="PointRoom", iterations=6, eval=EvalConfig(
        period=2, n_pairs=4, video_episodes=2, video_every=every, video_size=24))
    records = list(Trainer(cfg, seed=0))
    assert [r.iteration for r in records if r.video is not None] == expected
    last = records[-1].video
    assert isinstance(last, EvalVideo) and last.frames.shape[1:] == (24, 48, 3)
    assert last.fps == 10.0                       # PointRoom's dt = 0.1 s
    assert records[-1].metrics["time/video"] > 0 and records[0].metrics["time/video"] < 1e-3


def test_no_video_when_video_episodes_is_zero():
    cfg = TrainConfig(env="PointRoom", iterations=2, eval=EvalConfig(period=1, n_pairs=4,
                                                                     video_episodes=0))
    assert all(r.video is None for r in Trainer(cfg, seed=0))


class Unrendered(PointRoom):
    """PointRoom as a task that does not render: ``render_frames`` is the base class's."""

    render_frames = BatchedEnv.render_frames


def test_a_task_says_whether_it_renders():
    assert PointRoom().renders and not Unrendered().renders
    for name in ("SparseReacher", "Maze-v1"):
        env = make_env(name)
        assert env.renders, name
        env.close()


@pytest.mark.parametrize("video_episodes", [None, 2])
def test_a_task_that_cannot_render_skips_its_video_and_records_so(video_episodes):
    """The default (None) and an explicit count alike: the run ends, without a video, and
    the iteration that was due one says it was skipped."""
    cfg = TrainConfig(env="PointRoom", iterations=4, eval=EvalConfig(
        period=2, n_pairs=4, video_episodes=video_episodes, video_size=24))
    records = list(Trainer(cfg, seed=0, env=Unrendered()))
    assert all(r.video is None for r in records)
    assert [r.metrics.get(M.VIDEO_SKIPPED) for r in records] == [None, None, None, 1.0]
    rendered = list(Trainer(cfg, seed=0))
    assert rendered[-1].video is not None and M.VIDEO_SKIPPED not in rendered[-1].metrics
    assert rendered[-1].video.episodes == (video_episodes or DEFAULT_VIDEO_EPISODES)
