"""One colour per variant, up to an experiment's most, the same on the page and in reports."""

import re
from pathlib import Path

from regrow.core.spec import MAX_VARIANTS
from regrow.report import PALETTE

COLORS_JS = Path(__file__).resolve().parent.parent / "web" / "lib" / "colors.js"


def test_the_page_and_the_report_share_a_palette_of_one_colour_per_variant():
    page = re.search(r"PALETTE = \[(.*?)\];", COLORS_JS.read_text(), re.S).group(1)
    assert tuple(re.findall(r'"(#[0-9a-f]{6})"', page)) == PALETTE
    assert len(set(PALETTE)) == len(PALETTE) == MAX_VARIANTS
