"""Debian's chromium as the browser tests drive it (Playwright never downloads a browser here)."""

import os

CHROMIUM = os.environ.get("REGROW_CHROMIUM", "/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]
