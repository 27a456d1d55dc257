"""A private server in the browser: the page asks for the token once, keeps it for the
browser's session (as the server's session cookie, never in a URL), and its data, MCAP links
and videos work; a new session asks again."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from browser import CHROMIUM
from fabricated import fabricate
from live_server import LiveServer

pytestmark = pytest.mark.slow  # a server and a browser
TOKEN = "a-private-token-of-32-characters"


@pytest.fixture(scope="module")
def private(tmp_path_factory):
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} is not installed (apt-get install chromium)")
    with LiveServer(tmp_path_factory.mktemp("private"),
                    env={"REGROW_PRIVATE": "1", "REGROW_TOKEN": TOKEN}) as server:
        yield server, fabricate(server.url, token=TOKEN)


def test_the_page_asks_for_the_token_once_and_never_puts_it_in_a_url(browser, private,
                                                                     tmp_path):
    server, data = private
    assert httpx.get(f"{server.url}/api/v1/experiments").status_code == 401
    context = browser.new_context(accept_downloads=True)
    page = context.new_page()
    asked, urls = [], []
    page.on("dialog", lambda d: (asked.append(d.message), d.accept(TOKEN)))
    page.on("request", lambda r: urls.append(r.url))
    page.goto(server.url)
    page.wait_for_selector("#experiments tbody tr")
    assert len(asked) == 1 and "private" in asked[0]
    exp_id = data["experiment"]["id"]
    page.goto(f"{server.url}/#/experiments/{exp_id}")
    page.wait_for_selector("#runs a.mcap")
    page.reload()                                  # the same session: no second question
    page.wait_for_selector("#runs a.mcap")
    assert len(asked) == 1
    link = page.locator("#runs a.mcap").first     # a plain link: the cookie reads it
    with page.expect_download() as info:
        link.click()
    saved = tmp_path / "run.mcap"
    info.value.save_as(saved)
    run_id = int(link.get_attribute("href").split("/")[-2])
    direct = httpx.get(f"{server.url}/api/v1/runs/{run_id}/log.mcap",
                       headers={"Authorization": f"Bearer {TOKEN}"}).content
    assert saved.read_bytes() == direct and len(direct) > 0
    assert not [u for u in urls if TOKEN in u], "the token went into a URL"
    context.close()

    fresh = browser.new_context()                  # a new browser session asks again
    page = fresh.new_page()
    again = []
    page.on("dialog", lambda d: (again.append(d.message), d.accept(TOKEN)))
    page.goto(server.url)
    page.wait_for_selector("#experiments tbody tr")
    assert len(again) == 1
    fresh.close()


def test_a_wrong_token_is_asked_again_and_a_refusal_says_the_server_is_private(browser,
                                                                              private):
    server, _ = private
    context = browser.new_context()
    page = context.new_page()
    answers = iter(["wrong", None])

    def answer(d):
        if d.type == "prompt":
            a = next(answers)
            d.dismiss() if a is None else d.accept(a)
        else:
            d.accept()                             # the "Wrong token." alert

    page.on("dialog", answer)
    page.goto(server.url)
    page.wait_for_selector("#banner:not(.hidden)")
    assert "private" in page.locator("#banner").inner_text()
    context.close()
