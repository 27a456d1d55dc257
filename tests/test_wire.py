"""The wire types are one list on both sides: the server's states and the page's."""

import json
import re

from live_server import REPO

from regrow.core.wire import ACTIVE_STATES, RunState


def js_list(source: str, name: str) -> list[str]:
    m = re.search(rf"export const {name} = (\[[^\]]*\]);", source)
    assert m, f"web/lib/states.js has no {name}"
    return json.loads(m.group(1))


def test_the_page_names_the_run_states_as_the_server_does():
    source = (REPO / "web/lib/states.js").read_text()
    assert js_list(source, "RUN_STATES") == [s.value for s in RunState]
    assert js_list(source, "ACTIVE") == [s.value for s in ACTIVE_STATES]
    assert set(js_list(source, "RETRYABLE")) == {RunState.FAILED, RunState.CANCELLED}
