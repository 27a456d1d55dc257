"""Run in the server's network namespace by tests/netns_hosts.py: one JSON request per
line on stdin ({"method", "path", "json"}), one JSON response per line on stdout
({"status", "body" in base64}; status 0 when the server cannot be reached)."""

import base64
import json
import sys

import httpx

base, token = sys.argv[1], sys.argv[2]
client = httpx.Client(base_url=base + "/api/v1", timeout=30,
                      headers={"Authorization": f"Bearer {token}"})
for line in sys.stdin:
    req = json.loads(line)
    try:
        r = client.request(req["method"], req["path"], json=req.get("json"))
        out = {"status": r.status_code, "body": base64.b64encode(r.content).decode()}
    except httpx.HTTPError as e:
        out = {"status": 0, "error": str(e)}
    print(json.dumps(out), flush=True)
