"""Server settings, from ``REGROW_*`` environment variables (one pydantic-settings object)."""

from __future__ import annotations

import ipaddress
from pathlib import Path

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="REGROW_", extra="ignore")

    database_url: str = Field(
        default="sqlite:///regrow.db",
        description="SQLAlchemy URL; default an SQLite file in the working directory")
    data_dir: Path = Field(default=Path("regrow-data"),
                           description="where checkpoints and MCAP segments are kept")
    token: str | None = Field(default=None,
                              description="if set, write endpoints need 'Bearer <token>'")
    private: bool = Field(default=False,
                          description="every read needs a token too: the API, the logs, "
                                      "the artifacts and so the page's data (the write token "
                                      "or read_token)")
    read_token: str | None = Field(default=None,
                                   description="a token that may read a private server, "
                                               "not write")
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    lease_seconds: float = Field(default=60.0, gt=0,
                                 description="a claimed run returns to the queue this long "
                                             "after its last heartbeat")
    max_attempts: int = Field(default=3, ge=1,
                              description="attempts (claims) per run before it fails")
    start_wait_seconds: float = Field(
        default=60.0, ge=0, description="how long a starting server waits for its database "
                                        "(a replica restarted while the database's link is "
                                        "down must not stop the others)")
    max_body_bytes: int = Field(default=16 << 20, description="JSON request bodies")
    max_artifact_bytes: int = Field(default=1 << 30, description="one checkpoint or segment")
    web_dir: Path | None = Field(default=None, description="static page; default the packaged web/")

    @field_validator("token", "read_token")
    @classmethod
    def _normalised(cls, token: str | None) -> str | None:
        """The one normalisation of both sides of the comparison (``normalise_token``); a
        token of only whitespace is no token."""
        return normalise_token(token) or None

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


MIN_TOKEN_LENGTH = 16
"""Characters a token needs before the server listens beyond loopback (``openssl rand -hex
16`` gives 32)."""


def normalise_token(token: str | None) -> str:
    """A token as compared: surrounding whitespace dropped, on the server's side and the
    client's alike."""
    return (token or "").strip()


def check_bind(settings: Settings) -> None:
    """Refuse to listen beyond this machine without a token of ``MIN_TOKEN_LENGTH``, and to
    keep reads private without a token to read with."""
    if settings.private and not (settings.token or settings.read_token):
        raise SystemExit("REGROW_PRIVATE needs REGROW_TOKEN or REGROW_READ_TOKEN: the token "
                         "that reads")
    if is_loopback(settings.host):
        return
    if not settings.token:
        raise SystemExit(
            f"refusing to bind {settings.host}: set REGROW_TOKEN to serve beyond loopback")
    if len(settings.token) < MIN_TOKEN_LENGTH:
        raise SystemExit(
            f"refusing to bind {settings.host}: REGROW_TOKEN has {len(settings.token)} "
            f"characters; beyond loopback it needs at least {MIN_TOKEN_LENGTH} "
            "(for example: openssl rand -hex 16)")
