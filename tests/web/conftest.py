"""Browser fixtures: Debian's chromium driven by Playwright against a real server seeded
through the real API with fabricated runs."""

from __future__ import annotations

from pathlib import Path

import pytest
from browser import CHROMIUM, FLAGS
from fabricated import fabricate
from live_server import REPO, LiveServer

OUTPUT = REPO / "test-output"


@pytest.fixture(scope="module")
def seeded(tmp_path_factory):
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} is not installed (apt-get install chromium)")
    with LiveServer(tmp_path_factory.mktemp("web")) as server:
        yield server, fabricate(server.url)


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def page(browser, seeded):
    context = browser.new_context(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    requests: list[str] = []
    pg.on("request", lambda r: requests.append(r.url))
    pg.errors = errors  # type: ignore[attr-defined]
    pg.requests = requests  # type: ignore[attr-defined]
    yield pg
    context.close()
    assert not errors, errors
    server = seeded[0]
    local = (server.url, "data:", f"blob:{server.url}")  # blob: the page's own exports
    outside = [u for u in requests if not u.startswith(local)]
    assert not outside, outside  # the page loads nothing from the internet


@pytest.fixture(scope="session")
def output_dir() -> Path:
    OUTPUT.mkdir(exist_ok=True)
    return OUTPUT

