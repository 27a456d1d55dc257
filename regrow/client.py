"""The user side of the HTTP API, for the CLI: every failure becomes a readable message."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx

from regrow.http import ApiClient, error_detail


class CliError(Exception):
    """An error to show the user as it is, without a traceback."""


def explain(r: httpx.Response, url: str) -> str:
    detail = error_detail(r)
    if r.status_code == 401:
        return (f"the server at {url} needs a token for this: pass --token or set "
                f"REGROW_TOKEN ({detail})")
    if r.status_code == 422 and isinstance(detail, list):
        lines = [f"  {'.'.join(str(p) for p in e.get('loc', []) if p != 'body')}: {e.get('msg')}"
                 for e in detail]
        return "the server refused the spec:\n" + "\n".join(lines)
    return f"the server answered {r.status_code}: {detail}"


class UserClient(ApiClient):
    def request(self, method: str, path: str, **kwargs) -> Any:
        try:
            r = self.http.request(method, path, **kwargs)
        except httpx.TransportError as e:
            raise CliError(f"cannot reach the regrow server at {self.url} ({e}); start one with "
                           "`regrow serve` or `regrow up`, or pass --server") from None
        if r.status_code >= 400:
            raise CliError(explain(r, self.url))
        return None if r.status_code == 204 else r.json()

    def health(self) -> dict:
        return self.request("GET", "/health")

    def submit(self, spec: dict) -> dict:
        return self.request("POST", "/experiments", json=spec)

    def experiments(self) -> list[dict]:
        return self.request("GET", "/experiments", params={"limit": 200})["items"]

    def experiment(self, experiment_id: int) -> dict:
        return self.request("GET", f"/experiments/{experiment_id}")

    def runs(self, experiment_id: int) -> list[dict]:
        return self.request("GET", f"/experiments/{experiment_id}/runs")

    def curves(self, experiment_id: int, *metrics: str) -> dict:
        """Per metric, per variant: the curve over the seeds (``CurvesOut.metrics``)."""
        return self.request("GET", f"/experiments/{experiment_id}/curves",
                            params={"metric": list(metrics)})["metrics"]

    def run_metrics(self, run_id: int) -> dict:
        return self.request("GET", f"/runs/{run_id}/metrics")

    def cancel(self, experiment_id: int) -> dict:
        return self.request("POST", f"/experiments/{experiment_id}/cancel")

    def cancel_run(self, run_id: int) -> dict:
        return self.request("POST", f"/runs/{run_id}/cancel")

    def download_log(self, run_id: int, dest: Path, progress=None) -> int:
        try:
            with self.http.stream("GET", f"/runs/{run_id}/log.mcap") as r:
                if r.status_code >= 400:
                    r.read()
                    raise CliError(f"run {run_id}: " + explain(r, self.url))
                total = int(r.headers.get("content-length", 0))
                done = 0
                tmp = dest.with_suffix(".part")
                with open(tmp, "wb") as f:
                    for chunk in r.iter_bytes():
                        f.write(chunk)
                        done += len(chunk)
                        if progress:
                            progress(done, total)
                tmp.replace(dest)
                return done
        except httpx.TransportError as e:
            raise CliError(f"cannot reach the regrow server at {self.url} ({e})") from None
