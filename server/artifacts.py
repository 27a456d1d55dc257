"""Artifact files under the data directory: streamed in, size-limited, sha256-checked.

File names are built by the server from integers (run, attempt, iteration);
nothing the client sends becomes part of a path.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from collections.abc import AsyncIterator
from pathlib import Path

from regrow.server.errors import BadRequest, TooLarge

SHA256 = re.compile(r"^[0-9a-f]{64}$")


class ArtifactStore:
    def __init__(self, root: Path, *, max_bytes: int):
        self.root = root.resolve()
        self.max_bytes = max_bytes
        (self.root / "tmp").mkdir(parents=True, exist_ok=True)

    def path(self, relative: str) -> Path:
        p = (self.root / relative).resolve()
        if self.root not in p.parents:
            raise ValueError(f"artifact path {relative!r} leaves the data directory")
        return p

    async def receive(self, chunks: AsyncIterator[bytes], *, sha256: str | None
                      ) -> tuple[Path, int, str]:
        """Stream a body to a temporary file; returns (path, size, sha256)."""
        if sha256 is not None and not SHA256.match(sha256):
            raise BadRequest("X-Content-SHA256 must be 64 lowercase hex digits")
        digest = hashlib.sha256()
        size = 0
        fd, name = tempfile.mkstemp(dir=self.root / "tmp")
        tmp = Path(name)
        try:
            with os.fdopen(fd, "wb") as f:
                async for chunk in chunks:
                    size += len(chunk)
                    if size > self.max_bytes:
                        raise TooLarge(f"artifact exceeds the limit of {self.max_bytes} bytes")
                    digest.update(chunk)
                    f.write(chunk)
            actual = digest.hexdigest()
            if sha256 is not None and actual != sha256:
                raise BadRequest(f"sha256 mismatch: body has {actual}, header says {sha256}")
            if size == 0:
                raise BadRequest("empty artifact")
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        return tmp, size, actual

    def place(self, tmp: Path, relative: str) -> Path:
        final = self.path(relative)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, final)
        return final

    def remove(self, relative: str) -> None:
        self.path(relative).unlink(missing_ok=True)


def checkpoint_name(run_id: int, attempt: int, iteration: int) -> str:
    return f"runs/{run_id}/checkpoint-i{iteration}-a{attempt}.pt"


def log_part_name(run_id: int, attempt: int, first_iteration: int) -> str:
    return f"runs/{run_id}/log-a{attempt}-i{first_iteration}.mcap"


def video_name(run_id: int, attempt: int, iteration: int) -> str:
    return f"runs/{run_id}/video-i{iteration}-a{attempt}.webp"


def is_webp(path: Path) -> bool:
    """Whether the file starts as a WebP does: ``RIFF``, a size, ``WEBP``."""
    with open(path, "rb") as f:
        head = f.read(12)
    return len(head) == 12 and head[:4] == b"RIFF" and head[8:] == b"WEBP"


def merged_log_name(run_id: int, key: str) -> str:
    return f"runs/{run_id}/merged-{key}.mcap"
