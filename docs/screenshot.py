"""Screenshot an experiment's page for the README: python docs/screenshot.py URL OUT.png
[REGION.png]

URL is the experiment's page, e.g. http://127.0.0.1:8000/#/experiments/1; Debian's
chromium is driven by Playwright with the flags the browser tests use. The shot waits for
the region viewer and, when the experiment has one, the evaluation video; REGION.png, if
given, gets the region viewer and the video alone.
"""

from __future__ import annotations

import sys

from playwright.sync_api import sync_playwright

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]


def main(url: str, out: str, region: str | None = None) -> None:
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(url)
        page.wait_for_function("window.regrow && window.regrow.region !== null")
        page.wait_for_function("'video' in window.regrow && (window.regrow.video === null || "
                               "document.querySelector('#eval-video').complete)")
        page.wait_for_timeout(500)
        page.screenshot(path=out, full_page=True)
        if region:
            page.locator(".region").screenshot(path=region)
        browser.close()


if __name__ == "__main__":
    main(*sys.argv[1:4])
