"""The page in a real browser: curves equal the API, legend toggles, region slider,
MCAP download, live update without reload, screenshots; plus the JS unit tests."""

from __future__ import annotations

import base64
import shutil
import subprocess

import httpx
import numpy as np
import pytest
from fabricated import ITERATIONS
from live_server import REPO

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds


def open_experiment(page, server, exp_id):
    page.goto(f"{server.url}/#/experiments/{exp_id}")
    page.wait_for_function("window.regrow && window.regrow.view === 'experiment' && "
                           "window.regrow.refreshes > 0 && window.regrow.region !== null")


def test_list_shows_the_experiment(page, seeded, output_dir):
    server, data = seeded
    page.goto(server.url + "/")
    page.wait_for_selector("#experiments tbody tr")
    row = " ".join(page.inner_text("#experiments tbody tr").split())
    assert "browser test" in row and "PointRoom" in row and "multi" in row
    counts = httpx.get(
        f"{server.url}/api/v1/experiments/{data['experiment']['id']}").json()["counts"]
    shown = {state: n for state, n in counts.items() if n}
    assert shown, counts
    for state, n in shown.items():      # each state with runs, and how many: the API's
        assert f"{state} {n}" in row, (state, n, row)
    page.screenshot(path=str(output_dir / "experiments.png"))


def test_band_values_equal_the_curves_endpoint(page, seeded, output_dir):
    server, data = seeded
    exp_id = data["experiment"]["id"]
    open_experiment(page, server, exp_id)
    api = httpx.get(f"{server.url}/api/v1/experiments/{exp_id}/curves",
                    params={"metric": "train/success_rate", "max_points": 500}).json()
    chart = page.evaluate("window.regrow.chartData['train/success_rate']")
    plotted = page.evaluate("""() => { const u = window.regrow.charts['train/success_rate'];
                                       return u.data.map(s => Array.from(s)); }""")
    assert chart["variants"] == ["uniform", "sigma 0.5", "adaptive"]
    x = plotted[0]
    for k, variant in enumerate(chart["variants"]):
        curve = api["metrics"]["train/success_rate"][variant]
        mean, lower, upper = plotted[1 + 3 * k], plotted[2 + 3 * k], plotted[3 + 3 * k]
        for it, m, s, n in zip(curve["iteration"], curve["mean"], curve["std"], curve["n"],
                               strict=True):
            i = x.index(it)
            assert mean[i] == pytest.approx(m)
            assert upper[i] - mean[i] == pytest.approx(s or 0.0, abs=1e-12)
            assert mean[i] - lower[i] == pytest.approx(s or 0.0, abs=1e-12)
            assert chart["n"][variant][i] == n
    page.screenshot(path=str(output_dir / "experiment.png"), full_page=True)


def test_both_evaluations_are_plotted_and_runs_without_one_still_plot(page, seeded):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    sampled = page.evaluate("window.regrow.chartData['eval/success_rate'].variants")
    mean_action = page.evaluate(
        "window.regrow.chartData['eval/success_rate_mean_action'].variants")
    assert sampled == ["uniform", "sigma 0.5", "adaptive"]
    assert mean_action == ["sigma 0.5", "adaptive"]  # uniform's runs never recorded it
    titles = page.locator(".chart h3").all_inner_texts()
    assert titles.index("Evaluation success on uniform start-goal pairs (sampled actions)") < \
        titles.index("Evaluation success, mean action")


def test_legend_toggles_a_variant(page, seeded):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    shown = "() => window.regrow.charts['train/success_rate'].series.map(s => s.show)"
    before = page.evaluate(shown)
    assert all(before)
    page.click("#legend button[data-variant='sigma 0.5']")
    after = page.evaluate(shown)
    assert after[4:7] == [False, False, False] and all(after[1:4]) and all(after[7:10])
    assert "off" in page.get_attribute("#legend button[data-variant='sigma 0.5']", "class")
    page.click("#legend button[data-variant='sigma 0.5']")
    assert all(page.evaluate(shown))


def test_region_slider_changes_the_plotted_points(page, seeded):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    latest = page.evaluate("window.regrow.region")
    slider = page.locator("#region-slider")
    slider.fill("0")
    page.wait_for_function(f"window.regrow.region.iteration !== {latest['iteration']}")
    first = page.evaluate("window.regrow.region")
    assert first["iteration"] == 1 and first["points"]["x"] != latest["points"]["x"]
    snap = httpx.get(f"{server.url}/api/v1/runs/{first['runId']}/snapshots/1").json()
    assert first["points"]["x"] == pytest.approx(snap["goals"][0])
    assert first["points"]["avgReward"] == pytest.approx(snap["avg_reward"])
    # pixels really changed on the canvas
    png = page.locator("#region-canvas").screenshot()
    slider.fill(str(ITERATIONS - 1))
    page.wait_for_function("window.regrow.region.iteration !== 1")
    assert page.locator("#region-canvas").screenshot() != png


def test_mcap_link_downloads_the_runs_log(page, seeded, tmp_path):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    link = page.locator("#runs a.mcap").first
    run_id = int(link.get_attribute("href").split("/")[-2])
    with page.expect_download() as info:
        link.click()
    path = tmp_path / "run.mcap"
    info.value.save_as(path)
    direct = httpx.get(f"{server.url}/api/v1/runs/{run_id}/log.mcap").content
    assert path.read_bytes() == direct
    from regrow.core.mcap_log import load_run
    assert len(load_run(path).iterations) > 0


def test_failed_run_shows_its_error_and_a_retry_button(page, seeded):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    failed = page.locator("#runs tr", has_text="failed")
    assert failed.count() == 1
    assert "fabricated failure" in failed.inner_text()
    assert failed.locator("button", has_text="retry").count() == 1


def test_a_new_iteration_appears_without_a_reload(page, seeded):
    server, data = seeded
    exp_id = data["experiment"]["id"]
    open_experiment(page, server, exp_id)
    running = [j for j in data["jobs"]
               if httpx.get(f"{server.url}/api/v1/runs/{j['run']['id']}").json()["state"]
               == "running"]
    job = running[0]
    run = httpx.get(f"{server.url}/api/v1/runs/{job['run']['id']}").json()
    nxt = run["iteration"] + 1
    page.evaluate("window.__marker = 'no reload'")
    x_before = page.evaluate("window.regrow.charts['train/success_rate'].data[0].length")
    rec = {"iteration": nxt, "env_steps": 1000 * nxt, "metrics": {"train/success_rate": 0.123}}
    if run["variant"] != "uniform":
        rec["metrics"]["sampler/sigma"] = 0.5
        states = np.zeros((3, 4), np.float32)
        rec["snapshot"] = {"n": 3, "state_dim": 4, "goal_dim": 2, "data": base64.b64encode(
            np.concatenate([states.ravel(), states[:, :2].ravel(), np.ones(3, np.float32)])
            .astype("<f4").tobytes()).decode()}
    httpx.post(f"{server.url}/api/v1/runs/{run['id']}/iterations",
               json={"attempt": job["attempt"], "records": [rec]}).raise_for_status()
    page.wait_for_function(
        f"""() => {{ const c = window.regrow.chartData['train/success_rate'];
                     const k = c.variants.indexOf({run['variant']!r});
                     const i = c.data[0].indexOf({nxt});
                     return i >= 0 && c.data[1 + 3 * k][i] !== null &&
                            window.regrow.refreshes > 1; }}""", timeout=15000)
    assert page.evaluate("window.__marker") == "no reload"
    assert page.evaluate("window.regrow.charts['train/success_rate'].data[0].length") >= x_before


def test_unreachable_server_and_empty_states(browser, tmp_path):
    from live_server import LiveServer
    with LiveServer(tmp_path / "empty") as server:
        context = browser.new_context()
        page = context.new_page()
        page.goto(server.url + "/")
        page.wait_for_selector("text=No experiments yet")
        server.stop()
        page.wait_for_selector("#banner:not(.hidden)", timeout=15000)
        assert "unreachable" in page.inner_text("#banner")
        context.close()


def test_javascript_unit_tests():
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed")
    r = subprocess.run([node, "--test", "web/tests/"], cwd=REPO, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "# fail 0" in r.stdout and "# pass 13" in r.stdout


def test_charts_export_png_svg_and_csv_that_parse(page, seeded, output_dir):
    import csv
    import io
    import xml.etree.ElementTree as ET
    server, data = seeded
    exp_id = data["experiment"]["id"]
    open_experiment(page, server, exp_id)
    chart = '.chart[data-metric="train/success_rate"]'
    files = {}
    for kind in ("png", "svg", "csv"):
        with page.expect_download() as d:
            page.click(f'{chart} button[data-export="{kind}"]')
        path = output_dir / d.value.suggested_filename
        d.value.save_as(path)
        files[kind] = path.read_bytes()
    assert files["png"].startswith(b"\x89PNG\r\n\x1a\n")
    svg = ET.fromstring(files["svg"])
    means = [e for e in svg.iter() if e.get("class") == "mean"]
    assert {e.get("data-variant") for e in means} == {"uniform", "sigma 0.5", "adaptive"}
    rows = list(csv.DictReader(io.StringIO(files["csv"].decode())))
    api = httpx.get(f"{server.url}/api/v1/experiments/{exp_id}/curves",
                    params={"metric": "train/success_rate", "max_points": 500}).json()
    curves = api["metrics"]["train/success_rate"]
    assert len(rows) == sum(len(c["mean"]) for c in curves.values())
    first = curves["adaptive"]
    row = next(r for r in rows if r["variant"] == "adaptive" and r["iteration"] == "1")
    assert float(row["mean"]) == pytest.approx(first["mean"][0])
    assert int(row["n"]) == first["n"][0]


def test_smoothing_is_off_by_default_and_smooths_mean_and_band_alike(page, seeded, output_dir):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    plotted = "() => window.regrow.charts['train/success_rate'].data.map(s => Array.from(s))"
    raw = page.evaluate("window.regrow.chartData['train/success_rate'].data")
    assert page.evaluate(plotted) == raw
    assert page.inner_text('.chart[data-metric="train/success_rate"] .smooth-note') == ""
    page.fill("#smoothing", "0.9")
    page.dispatch_event("#smoothing", "input")
    smooth = page.evaluate(plotted)
    assert smooth[0] == raw[0]
    for k in range(1, len(raw)):  # every series: s_i = 0.9 s_(i-1) + 0.1 v_i over non-nulls
        s, expect = None, []
        for v in raw[k]:
            if v is None:
                expect.append(None)
                continue
            s = v if s is None else 0.9 * s + 0.1 * v
            expect.append(s)
        assert smooth[k] == pytest.approx(expect)
    assert "EMA 0.90" in page.inner_text('.chart[data-metric="train/success_rate"] .smooth-note')
    page.screenshot(path=str(output_dir / "smoothing.png"), full_page=True)


def test_axes_are_labelled_and_the_readout_shows_every_visible_variant(page, seeded):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    labels = page.evaluate(
        "() => window.regrow.charts['train/success_rate'].axes.map(a => a.label)")
    assert labels == ["iteration", "success rate"]
    assert page.evaluate("() => window.regrow.charts['sampler/sigma'].axes[1].label") == "sigma"
    box = page.locator('.chart[data-metric="train/success_rate"] .plot .u-over').bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
    readout = page.inner_text('.chart[data-metric="train/success_rate"] .readout')
    i = page.evaluate("window.regrow.charts['train/success_rate'].cursor.idx")
    u = page.evaluate(
        "() => window.regrow.charts['train/success_rate'].data.map(s => Array.from(s))")
    for k, v in enumerate(["uniform", "sigma 0.5", "adaptive"]):
        mean = u[1 + 3 * k][i]
        if mean is not None:
            assert f"{v}: {mean:.3f} ± {u[3 + 3 * k][i] - mean:.3f}" in readout, readout


def test_the_seeds_toggle_draws_each_run_as_a_thin_line(page, seeded, output_dir):
    server, data = seeded
    exp_id = data["experiment"]["id"]
    open_experiment(page, server, exp_id)
    count = "() => window.regrow.charts['train/success_rate'].series.length"
    before = page.evaluate(count)
    assert before == 1 + 3 * 3  # x and three variants' mean, lower, upper
    page.check("#per-seed")
    page.wait_for_function(f"({count})() > {before}", timeout=15000)
    runs = httpx.get(f"{server.url}/api/v1/experiments/{exp_id}/runs").json()
    assert page.evaluate(count) == before + len(runs)  # every run has stored iterations
    labels = page.evaluate(
        "() => window.regrow.charts['train/success_rate'].series.slice(10).map(s => s.label)")
    plotted = page.evaluate(
        "() => window.regrow.charts['train/success_rate'].data.map(s => Array.from(s))")
    x = plotted[0]
    run = next(r for r in runs if r["variant"] == "adaptive" and r["seed"] == 1)
    line = plotted[10 + labels.index("adaptive seed 1")]
    stored = httpx.get(f"{server.url}/api/v1/runs/{run['id']}/metrics",
                       params={"metric": "train/success_rate"}).json()
    for it, v in zip(stored["iteration"], stored["metrics"]["train/success_rate"], strict=True):
        assert line[x.index(it)] == pytest.approx(v)
    page.screenshot(path=str(output_dir / "seeds.png"), full_page=True)
    page.uncheck("#per-seed")
    page.wait_for_function(f"({count})() === {before}", timeout=15000)


def test_compare_draws_variants_of_two_experiments_together(page, seeded, output_dir):
    """Last in this file: it adds a second experiment to the module's server."""
    from fabricated import fabricate
    server, data = seeded
    first = data["experiment"]["id"]
    second = fabricate(server.url)["experiment"]["id"]
    page.goto(f"{server.url}/#/compare?env=PointRoom&pick={first}:adaptive,{second}:uniform")
    page.wait_for_function("window.regrow && window.regrow.view === 'compare' && "
                           "window.regrow.chartData['train/success_rate'] && "
                           "window.regrow.chartData['train/success_rate'].variants.length === 2")
    chart = page.evaluate("window.regrow.chartData['train/success_rate']")
    assert chart["variants"] == [f"#{first} adaptive", f"#{second} uniform"]
    x = chart["data"][0]
    for k, (exp, variant) in enumerate([(first, "adaptive"), (second, "uniform")]):
        curve = httpx.get(f"{server.url}/api/v1/experiments/{exp}/curves",
                          params={"metric": "train/success_rate", "max_points": 500}
                          ).json()["metrics"]["train/success_rate"][variant]
        for it, m in zip(curve["iteration"], curve["mean"], strict=True):
            assert chart["data"][1 + 3 * k][x.index(it)] == pytest.approx(m)
    page.check(f'input[data-pick="#{second} adaptive"]')
    page.wait_for_function(
        "window.regrow.chartData['train/success_rate']?.variants.length === 3")
    assert f"pick={first}:adaptive,{second}:uniform,{second}:adaptive" in page.url
    page.screenshot(path=str(output_dir / "compare.png"), full_page=True)


def test_a_chart_without_data_survives_refreshes(page, seeded):
    """An experiment whose runs never record some charted metric (logs from before it
    existed): the page kept polling into a TypeError on its empty chart (bench/page.py's
    experiment, with 3 of the 4 charted metrics, stopped refreshing)."""
    server, _ = seeded
    http = httpx.Client(base_url=server.url + "/api/v1", timeout=30)
    exp = http.post("/experiments", json={
        "name": "train metrics only", "env": "PointRoom", "iterations": 5, "seeds": [0],
        "variants": [{"name": "u", "sampler": "uniform"}]}).json()
    job = http.post("/worker/claim", json={"worker": "t"}).json()
    http.post(f"/runs/{job['run']['id']}/iterations", json={"attempt": job["attempt"], "records": [
        {"iteration": i, "env_steps": 100 * i, "metrics": {"train/success_rate": 0.1 * i}}
        for i in (1, 2, 3)]}).raise_for_status()
    page.goto(f"{server.url}/#/experiments/{exp['id']}")
    page.wait_for_function("window.regrow && window.regrow.view === 'experiment' && "
                           "window.regrow.refreshes >= 3", timeout=20000)
    assert page.inner_text("#banner").strip() == ""
    assert "No data yet" in page.inner_text('.chart[data-metric="eval/success_rate"]')


def test_the_selected_run_s_evaluation_video_plays_beside_the_region(page, seeded, output_dir):
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    page.wait_for_function("window.regrow.video !== null && document.querySelector('#eval-video')"
                           ".complete && document.querySelector('#eval-video').naturalWidth > 0")
    img = page.locator("#eval-video")
    assert img.is_visible()
    size = page.evaluate("(() => { const i = document.querySelector('#eval-video');"
                         " return [i.naturalWidth, i.naturalHeight]; })()")
    assert size == [3 * 96, 96]                    # three episodes side by side, 96 px each
    videos = httpx.get(f"{server.url}/api/v1/experiments/{data['experiment']['id']}/videos").json()
    options = page.locator("#video-run option")
    assert options.count() == len(videos) == 2
    shown = page.evaluate("window.regrow.video")
    region_run = page.evaluate("window.regrow.region.runId")
    if any(v["run_id"] == region_run for v in videos):
        assert shown["runId"] == region_run        # it starts on the region viewer's run
    pick = next(v for v in videos if v["run_id"] != shown["runId"])
    page.select_option("#video-run", value=str(pick["run_id"]))
    page.wait_for_function(f"window.regrow.video && window.regrow.video.runId === {pick['run_id']}")
    other = page.evaluate("window.regrow.video")
    assert other["src"].endswith(f"/runs/{pick['run_id']}/videos/30")
    assert "iteration 30" in page.inner_text("#video-label")
    served = httpx.get(server.url + other["src"])
    assert served.headers["content-type"] == "image/webp"
    page.locator(".region").screenshot(path=str(output_dir / "page-video.png"))


def test_each_variants_own_settings_and_the_learner_are_shown(page, seeded):
    server, _ = seeded
    body = {"name": "overrides on the page", "env": "PointRoom", "iterations": 5,
            "learner": "ppo", "variants": [
                {"name": "uniform", "sampler": "uniform"},
                {"name": "adaptive R_pref 0.5", "sigma": "adaptive",
                 "overrides": {"curriculum": {"R_pref": 0.5}, "learner": "trpo"}}]}
    exp = httpx.post(f"{server.url}/api/v1/experiments", json=body).json()
    page.goto(f"{server.url}/#/experiments/{exp['id']}")
    page.wait_for_function("document.querySelector('#summary')?.textContent.includes('runs')")
    settings = page.inner_text("#variant-settings")
    assert settings == ("Variant settings beyond the experiment's: adaptive R_pref 0.5: "
                        "learner=trpo, curriculum.R_pref=0.5")
    assert " PPO " in page.inner_text("#summary")


def test_where_the_policy_fails_colours_each_evaluation_pair_over_the_geometry(
        page, seeded, output_dir):
    """Every run's fixed evaluation pairs, at their starts or goals, green where reached:
    the points are the API's, the slider moves through the evaluations, the start/goal and
    action switches redraw, and a run logged without per-pair outcomes says so."""
    server, data = seeded
    open_experiment(page, server, data["experiment"]["id"])
    page.wait_for_function("window.regrow.failures !== null")
    shown = page.evaluate("window.regrow.failures")
    run_id = shown["runId"]
    listed = httpx.get(f"{server.url}/api/v1/runs/{run_id}/evaluations").json()["iterations"]
    assert listed == [5, 10, 15, 20, 25, 30][:len(listed)] and shown["iteration"] == listed[-1]
    ev = httpx.get(f"{server.url}/api/v1/runs/{run_id}/evaluations/{listed[-1]}").json()
    assert shown["at"] == "start" and shown["action"] == "sampled"
    assert shown["points"]["x"] == pytest.approx(ev["starts"][0])
    assert shown["points"]["reached"] == ev["reached"]
    assert f"{sum(ev['reached'])} of {ev['n']} pairs reached" in page.inner_text("#fail-label")
    # uniform runs too: every started run is offered, not only the region variants'
    options = page.locator("#fail-run option")
    runs = httpx.get(f"{server.url}/api/v1/experiments/{data['experiment']['id']}/runs").json()
    assert options.count() == sum(r["iteration"] > 0 for r in runs)
    png = page.locator("#fail-canvas").screenshot()
    page.select_option("#fail-at", value="goal")
    page.wait_for_function("window.regrow.failures.at === 'goal'")
    at_goal = page.evaluate("window.regrow.failures")
    assert at_goal["points"]["y"] == pytest.approx(ev["goals"][1])
    page.select_option("#fail-action", value="mean")
    page.wait_for_function("window.regrow.failures.action === 'mean'")
    assert page.evaluate("window.regrow.failures.points.reached") == ev["reached_mean_action"]
    assert page.locator("#fail-canvas").screenshot() != png
    page.locator("#fail-slider").fill("0")
    page.wait_for_function(f"window.regrow.failures.iteration === {listed[0]}")
    first = httpx.get(f"{server.url}/api/v1/runs/{run_id}/evaluations/{listed[0]}").json()
    assert page.evaluate("window.regrow.failures.points.reached") == first["reached_mean_action"]
    page.locator(".failures").screenshot(path=str(output_dir / "page-failures.png"))
    # the run fabricated as logged before per-pair outcomes
    job1 = data["jobs"][1]["run"]["id"]
    page.select_option("#fail-run", value=str(job1))
    page.wait_for_function("window.regrow.failures === null")
    assert "No per-pair evaluation yet" in page.inner_text("#fail-label")
