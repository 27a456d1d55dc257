"""regrow worker: pulls runs from the server over HTTP, trains them with core, logs MCAP.

Needs only ``core`` and ``httpx`` (``pip install regrow[worker]``); never imports server.
"""
