"""Fabricated runs stored through the real API: what the page's and the report's tests read."""

from __future__ import annotations

import dataclasses
import hashlib
import io

import httpx
import numpy as np
import torch

from regrow.core.config import TrainConfig
from regrow.core.envs import make_env
from regrow.core.envs.render import render_fps
from regrow.core.mcap_log import RunLogWriter
from regrow.core.policy import GaussianPolicy
from regrow.core.records import EvalOutcomes, EvalVideo, IterationRecord, RegionSnapshot
from regrow.core.spec import ExperimentSpec
from regrow.core.video import record
from regrow.worker.client import iteration_in

ITERATIONS = 30
EVAL_PAIRS = 50


def fabricated_records(rng: np.random.Generator, k: int, region: bool, n_its: int
                       ) -> list[IterationRecord]:
    """Job k's records: success rising with noise, sigma for region variants, an
    evaluation every 5 iterations (pair by pair: 50 fixed pairs, those whose goal lies right
    of the wall reached less often), and a region growing outward."""
    records = []
    pairs_rng = np.random.default_rng(100 + k)   # its own stream: the other draws unchanged
    starts, goals = (pairs_rng.uniform(-1, 1, size=(EVAL_PAIRS, 2)).astype(np.float32)
                     for _ in range(2))
    for i in range(1, n_its + 1):
        success = float(np.clip(i / ITERATIONS + rng.normal(0, 0.1), 0, 1))
        metrics = {"train/success_rate": success, "train/episode_return": float(i / ITERATIONS)}
        if region:
            metrics["sampler/sigma"] = float(0.1 + 0.9 * rng.uniform())
        if i % 5 == 0:
            metrics["eval/success_rate"] = float(min(1.0, i / ITERATIONS + rng.uniform(0, .1)))
            if region:  # the uniform runs stand for runs logged before this metric
                metrics["eval/success_rate_mean_action"] = float(i / ITERATIONS / 2)
        evaluation = None
        if i % 5 == 0 and k != 1:     # job 1 stands for runs logged before per-pair outcomes
            p = (i / ITERATIONS) * np.where(goals[:, 0] > 0.1, 0.3, 1.0)
            evaluation = EvalOutcomes(starts=starts, goals=goals,
                                      reached=pairs_rng.uniform(size=EVAL_PAIRS) < p,
                                      reached_mean_action=pairs_rng.uniform(size=EVAL_PAIRS) < p)
        snap = None
        if region:
            n = 40
            xy = rng.uniform(-0.9, 0.9, size=(n, 2)) * (0.2 + 0.8 * i / ITERATIONS)
            states = np.concatenate([xy, np.zeros((n, 2))], axis=1).astype(np.float32)
            avg = rng.uniform(size=n).astype(np.float32)
            snap = RegionSnapshot(states=states, goals=states[:, :2].copy(), avg_reward=avg)
        records.append(IterationRecord(iteration=i, env_steps=1000 * i + 10 * k,
                                       metrics=metrics, snapshot=snap, evaluation=evaluation))
    return records


def rendered_video(config: TrainConfig, iteration: int) -> EvalVideo:
    """A real evaluation video of the run's environment: an untrained policy on 3 pairs."""
    env = make_env(config.env, **config.env_kwargs)
    torch.manual_seed(0)
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, env.action_dim, (16,), -0.5)
    rng = np.random.default_rng(0)
    starts = env.sample_uniform_states(3, rng)
    goals = env.goal_of(env.sample_uniform_states(3, rng))
    return record(env, policy, starts, goals, iteration=iteration, horizon=20, seed=0,
                  size=96, fps=render_fps(env))


def upload(http: httpx.Client, run_id: int, attempt: int, records: list[IterationRecord],
           seed: int, config: dict | None = None) -> None:
    """Post the records and their one-part MCAP log, as a worker does (``config``: the
    run's TrainConfig as a dict, logged as a worker logs it)."""
    bodies = [iteration_in(r).model_dump(mode="json") for r in records]
    http.post(f"/runs/{run_id}/iterations",
              json={"attempt": attempt, "records": bodies}).raise_for_status()
    buf = io.BytesIO()
    with RunLogWriter(buf) as w:
        w.write_config(config or {"fabricated": True}, seed=seed)
        for rec in records:
            w.write_iteration(rec)
    data = buf.getvalue()
    http.put(f"/runs/{run_id}/log-parts", content=data,
             params={"attempt": attempt, "first_iteration": 1},
             headers={"X-Content-SHA256": hashlib.sha256(data).hexdigest()}
             ).raise_for_status()


def fabricate(url: str, token: str | None = None) -> dict:
    """An experiment of 3 variants x 3 seeds; 2 runs done, some running, one failed."""
    http = httpx.Client(base_url=url + "/api/v1", timeout=30,
                        headers={"Authorization": f"Bearer {token}"} if token else {})
    spec = {"name": "browser test", "env": "PointRoom", "iterations": ITERATIONS,
            "seeds": [0, 1, 2],
            "env_kwargs": {"walls": [[-0.1, -1.0, 0.1, 0.2]]},
            "variants": [{"name": "uniform", "sampler": "uniform"},
                         {"name": "sigma 0.5", "sampler": "region", "sigma": 0.5},
                         {"name": "adaptive", "sampler": "region", "sigma": "adaptive"}]}
    exp = http.post("/experiments", json=spec).json()
    rng = np.random.default_rng(0)
    jobs = []
    while (r := http.post("/worker/claim", json={"worker": "fab"})).status_code == 200:
        jobs.append(r.json())
    for k, job in enumerate(jobs):
        run, attempt = job["run"], job["attempt"]
        n_its = ITERATIONS if k < 2 else 10 + 2 * k
        records = fabricated_records(rng, k, run["variant"] != "uniform", n_its)
        config = ExperimentSpec.model_validate(job["spec"]).train_config(run["variant"])
        if n_its == ITERATIONS:  # a finished run has its last evaluation's video
            records[-1] = dataclasses.replace(records[-1], video=rendered_video(config,
                                                                                ITERATIONS))
        upload(http, run["id"], attempt, records, run["seed"], config.to_dict())
        if records[-1].video is not None:
            webp = records[-1].video.webp()
            http.put(f"/runs/{run['id']}/videos", content=webp,
                     params={"attempt": attempt, "iteration": ITERATIONS}).raise_for_status()
        if n_its == ITERATIONS:
            http.post(f"/runs/{run['id']}/complete", json={"attempt": attempt}).raise_for_status()
        elif k == len(jobs) - 1:
            http.post(f"/runs/{run['id']}/fail", json={
                "attempt": attempt, "error": "Traceback (most recent call last):\n"
                                             "  ...\nRuntimeError: fabricated failure"})
    return {"experiment": exp, "jobs": jobs}
