"""`regrow report` on fabricated runs stored through the real API, and from pulled logs."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys

import httpx
import numpy as np
import pytest
from fabricated import ITERATIONS, fabricate
from live_server import REPO, LiveServer, free_port

from regrow.client import UserClient
from regrow.core import records as M
from regrow.report import (
    RunSeries,
    aggregate,
    from_api,
    mean_std,
    outcome_table,
    seed_stats,
)

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds

REGROW = [sys.executable, "-m", "regrow.cli"]


def run_cli(*args, timeout=120):
    return subprocess.run([*REGROW, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ), cwd=REPO)


@pytest.fixture(scope="module")
def seeded(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("report")) as server:
        yield server, fabricate(server.url)


def series(variant, seed, values, steps_per_it=100.0):
    its = np.arange(1, len(values) + 1)
    return RunSeries(variant, seed, its, its * steps_per_it, {"m": np.array(values, float)})


def test_curves_are_mean_and_sample_std_over_seeds():
    runs = [series("a", 0, [0.0, 0.2, np.nan, 0.6]), series("a", 1, [0.2, 0.4, 0.5, 0.8]),
            series("b", 0, [1.0, 1.0, 1.0, 1.0])]
    c = aggregate(runs, "m")
    np.testing.assert_allclose(c["a"].mean, [0.1, 0.3, 0.5, 0.7])
    np.testing.assert_allclose(c["a"].std[[0, 1, 3]], [np.sqrt(0.02)] * 3)  # (0.1^2 * 2) / 1
    assert math.isnan(c["a"].std[2]) and c["a"].n.tolist() == [2, 2, 1, 2]
    assert c["b"].n.tolist() == [1, 1, 1, 1]


def test_final_auc_and_steps_to_threshold_by_hand():
    # 20 iterations: the last 10% are iterations 18, 19, 20.
    values = [0.1 * (i // 2) for i in range(20)]          # 0, 0, 0.1, 0.1, ..., 0.9, 0.9
    s = seed_stats([series("a", 0, values), series("a", 1, [0.0] * 20)], "m", threshold=0.5)
    a = s["a"]
    assert a.final[0] == pytest.approx((0.8 + 0.9 + 0.9) / 3)   # iterations 18, 19, 20
    assert a.auc[0] == pytest.approx(np.mean(values))
    assert a.steps_to_threshold[0] == 1100.0                  # value 0.5 first at iteration 11
    assert math.isnan(a.steps_to_threshold[1]) and a.final[1] == 0.0


def test_outcome_table_gives_each_variant_s_final_values_over_seeds():
    # 10 iterations: the final value averages iterations 9 and 10 (as in seed_stats' test)
    def run(variant, seed, last_eval, last_train, mean_action=True):
        def ending_at(x):
            return np.r_[np.zeros(8), x, x]

        metrics = {M.EVAL_SUCCESS: ending_at(last_eval), M.SUCCESS_RATE: ending_at(last_train)}
        if mean_action:
            metrics[M.EVAL_SUCCESS_MEAN_ACTION] = ending_at(last_eval / 2)
        its = np.arange(1, 11)
        return RunSeries(variant, seed, its, its * 100.0, metrics)

    runs = [run("uniform", 0, 0.2, 0.1), run("uniform", 1, 0.4, 0.3),
            run("adaptive", 0, 0.8, 0.9, mean_action=False)]
    lines = outcome_table(runs).splitlines()
    assert lines[0].split() == ["variant", "seeds", "eval", "success", "eval,", "mean", "action",
                                "training", "success"]
    # uniform: eval 0.3 +/- sqrt(0.02) = 0.141, mean action half that, training 0.2 +/- 0.141
    assert lines[2].split() == ["uniform", "2", "0.300", "+/-", "0.141", "0.150", "+/-", "0.071",
                                "0.200", "+/-", "0.141"]
    # one seed has no std; a metric the runs never logged is a dash
    assert lines[3].split() == ["adaptive", "1", "0.800", "+/-", "-", "-", "0.900", "+/-", "-"]


def test_status_gives_the_outcome_so_far_of_the_runs_with_records(seeded):
    server, data = seeded
    exp = data["experiment"]["id"]
    r = run_cli("status", str(exp), "--server", server.url)
    assert r.returncode == 0, r.stderr
    # runs are still running: the outcome is "so far", each cell the seeds' final values
    _, table = r.stdout.split("the outcome so far (", 1)[1].split("\n", 1)
    _, runs = from_api(UserClient(server.url), exp, progress=lambda *_: None)
    finals = seed_stats(runs, "eval/success_rate", threshold=1.0)
    rows = {line.split("  ")[1].strip(): line for line in table.splitlines()[2:5]}
    assert set(rows) == {"uniform", "sigma 0.5", "adaptive"}
    for variant, line in rows.items():
        assert line.split()[len(variant.split())] == "3"          # seeds
        assert mean_std(finals[variant].final) in line
    # the fabricated uniform runs never logged the mean-action evaluation: a dash
    assert rows["uniform"].split()[5] == "-" and rows["uniform"].count("+/-") == 2
    assert rows["adaptive"].count("+/-") == 3


def test_report_from_the_api_writes_figures_csv_and_summary(seeded, tmp_path):
    server, data = seeded
    exp = data["experiment"]["id"]
    r = run_cli("report", str(exp), "--server", server.url, "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "fetching runs 9/9" in r.stderr  # the progress line
    assert "runs of 3 variants (uniform, sigma 0.5, adaptive)" in r.stdout
    for stem in ("reward", "eval", "eval_mean_action", "sigma"):
        for ext in ("png", "svg"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 1000
    assert (tmp_path / "reward.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((tmp_path / "curves.csv").read_text().splitlines()))
    reward = [x for x in rows if x["metric"] == "train/success_rate" and x["variant"] == "uniform"]
    assert [int(x["iteration"]) for x in reward] == list(range(1, ITERATIONS + 1))
    assert {x["variant"] for x in rows if x["metric"] == "sampler/sigma"} == {"sigma 0.5",
                                                                              "adaptive"}
    summary = (tmp_path / "summary.md").read_text()
    assert f"experiment {exp}: browser test" in summary
    for metric in ("train/success_rate", "eval/success_rate", "sampler/sigma"):
        assert f"## `{metric}`" in summary
    assert "| uniform | 0, 1, 2 |" in summary


def test_report_from_pulled_logs_matches_the_api(seeded, tmp_path):
    server, data = seeded
    exp = data["experiment"]["id"]
    assert run_cli("logs", "pull", str(exp), "--server", server.url, "--out",
                   str(tmp_path / "logs")).returncode == 0
    r = run_cli("report", "--logs", str(tmp_path / "logs"), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "reading logs" in r.stderr and (tmp_path / "out" / "eval.svg").exists()


def test_report_fails_clearly(seeded, tmp_path):
    server, _ = seeded
    r = run_cli("report", "999", "--server", server.url, "--out", str(tmp_path))
    assert r.returncode == 1 and "404" in r.stderr and "Traceback" not in r.stderr
    dead = f"http://127.0.0.1:{free_port()}"
    r = run_cli("report", "1", "--server", dead, "--out", str(tmp_path))
    assert r.returncode == 1 and "cannot reach the regrow server" in r.stderr
    r = run_cli("report", "--logs", str(tmp_path / "nothing"))
    assert r.returncode == 1 and "no such directory" in r.stderr


def test_report_without_matplotlib_says_how_to_install_it(tmp_path):
    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "from regrow.cli import main; main(['report', '1', '--out', 'x'])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                       timeout=60)
    assert r.returncode == 1 and "pip install 'regrow[report]'" in r.stderr


def test_spread_picks_the_first_last_and_evenly_between():
    from regrow.regions import spread
    assert spread([5, 10, 15, 20, 25, 30, 35], None) == [5, 15, 25, 35]
    assert spread([3, 1, 2], None) == [1, 2, 3]           # fewer than 4: all of them
    assert spread([1, 2, 3, 4], [4, 2]) == [4, 2]
    with pytest.raises(Exception, match="no region snapshot at iteration 7"):
        spread([1, 2, 3], [7])
    with pytest.raises(Exception, match="no region snapshot yet"):
        spread([], None)


def test_report_regions_draws_the_run_s_snapshots_from_the_api_and_from_logs(seeded, tmp_path):
    server, data = seeded
    exp = data["experiment"]["id"]
    r = run_cli("report", str(exp), "--server", server.url, "--out", str(tmp_path / "api"),
                "--regions", "--region-iterations", "1,5,10,14")
    assert r.returncode == 0, r.stderr
    png, svg = tmp_path / "api" / "regions.png", tmp_path / "api" / "regions.svg"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = svg.read_text()
    for i in (1, 5, 10, 14):   # adaptive seed 0 stopped at 14 (fabricated)
        assert f"iteration {i} (40 states)" in text
    assert "adaptive, seed 0" in text and "average reward" in text
    # where each variant of seed 0 fails, on the same pairs, at its last evaluation; the
    # runs fabricated with per-pair outcomes are drawn (sigma 0.5 seed 0, job 1, has none)
    fails = (tmp_path / "api" / "failures.svg").read_text()
    assert (tmp_path / "api" / "failures.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    runs = httpx.get(f"{server.url}/api/v1/experiments/{exp}/runs").json()
    drawn = 0
    for run in (r for r in runs if r["seed"] == 0):
        listed = httpx.get(f"{server.url}/api/v1/runs/{run['id']}/evaluations").json()
        if not listed["iterations"]:
            assert f"{run['variant']}: " not in fails
            continue
        ev = httpx.get(f"{server.url}/api/v1/runs/{run['id']}/evaluations/0").json()
        assert (f"{run['variant']}: {sum(ev['reached'])} of {ev['n']} reached" in fails
                and f"(iteration {ev['iteration']})" in fails)
        drawn += 1
    assert drawn == 2 and "where the policy fails" in fails
    assert run_cli("logs", "pull", str(exp), "--server", server.url, "--out",
                   str(tmp_path / "logs")).returncode == 0
    r = run_cli("report", "--logs", str(tmp_path / "logs"), "--out", str(tmp_path / "logs_out"),
                "--regions", "sigma 0.5:1")
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "logs_out" / "regions.svg").read_text()
    assert "sigma 0.5, seed 1" in text and "iteration" in text
    # from the logs' /eval topic, the same map as from the API
    from_logs = (tmp_path / "logs_out" / "failures.svg").read_text()
    assert "where the policy fails" in from_logs and " reached" in from_logs


def test_report_regions_fails_clearly(seeded, tmp_path):
    server, data = seeded
    exp = str(data["experiment"]["id"])
    for args, message in [
        (["--regions", "adaptive"], "give VARIANT:SEED"),
        (["--regions", "nope:0"], "has no run 'nope' seed 0 (variants: adaptive, sigma 0.5, "
                                  "uniform)"),
        (["--regions", "uniform:0"], "has no region snapshot yet"),
        (["--regions", "--region-iterations", "1,x"], "separated by commas"),
        (["--regions", "--region-iterations", "999"], "no region snapshot at iteration 999"),
    ]:
        r = run_cli("report", exp, "--server", server.url, "--out", str(tmp_path), *args)
        assert r.returncode == 1 and message in r.stderr and "Traceback" not in r.stderr, (
            args, r.stderr)
