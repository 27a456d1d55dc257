"""The MCAP log of one run: format, writer, tolerant reader, segment merge, ``load_run``.

Messages are JSON with JSON-Schema schemas (the convention Foxglove reads).
Topics, each with its own schema:

| topic      | when               | content                                              |
|------------|--------------------|------------------------------------------------------|
| ``/config``  | once, log time 0   | run identity, seed, the full TrainConfig              |
| ``/metrics`` | every iteration    | ``iteration``, ``env_steps`` and every metric         |
| ``/eval``    | every evaluation   | ``iteration``, ``success_rate`` (sampled actions),    |
|            |                    | ``success_rate_mean_action`` (absent in older logs);  |
|            |                    | pair by pair ``starts`` (f_g), ``goals``, ``reached``, |
|            |                    | ``reached_mean_action`` (absent in older logs)        |
| ``/region``  | every snapshot     | ``iteration``, region states, goals, average rewards  |
| ``/eval/video`` | every evaluation video | one ``foxglove.CompressedImage`` per frame (JPEG) |

A metric named ``group/name`` (``regrow.core.records``) is the nested field
``group.name`` of ``/metrics``, so Foxglove's Plot panel reads it as
``/metrics.train.success_rate``. Log time is ``iteration * 1 s``: derived from
the iteration, never the wall clock, so segments written by different attempts
of a resumed run line up, and merging them is a matter of choosing, per
iteration, the newest attempt that has it. A video's frames share their
iteration's second (frame k at ``iteration + k / frames`` s), so Foxglove's Image
panel plays one video per second of log time; each message's ``timestamp`` is the
frame's time in the episode (k / fps) and its ``frame_id`` says which episodes it shows.

The writer flushes a chunk after every iteration; a file whose writer was
killed is readable up to its last flush by ``read_messages``, which reads
records linearly and stops quietly at a truncated tail.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from regrow.core import records as M
from regrow.core.records import EvalOutcomes, EvalVideo, IterationRecord, RegionSnapshot

ITERATION_NS = 1_000_000_000
"""Log time of iteration i is i * ITERATION_NS nanoseconds."""
CONFIG, METRICS, EVAL, REGION, VIDEO = "/config", "/metrics", "/eval", "/region", "/eval/video"
TOPICS = (CONFIG, METRICS, EVAL, REGION, VIDEO)
PROFILE = "regrow"

_NUMBER_OR_NULL = {"type": ["number", "null"]}
SCHEMAS: dict[str, dict[str, Any]] = {
    CONFIG: {
        "title": "regrow.Config",
        "type": "object",
        "properties": {
            "run": {"type": "object"},
            "seed": {"type": "integer"},
            "config": {"type": "object"},
        },
    },
    METRICS: {
        "title": "regrow.Metrics",
        "type": "object",
        "properties": {"iteration": {"type": "integer"}, "env_steps": {"type": "integer"}},
        "additionalProperties": {"type": "object", "additionalProperties": _NUMBER_OR_NULL},
    },
    EVAL: {
        "title": "regrow.Eval",
        "type": "object",
        "properties": {
            "iteration": {"type": "integer"}, "success_rate": {"type": "number"},
            "success_rate_mean_action": {"type": "number"},
            "starts": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "goals": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "reached": {"type": "array", "items": {"type": "boolean"}},
            "reached_mean_action": {"type": "array", "items": {"type": "boolean"}},
        },
    },
    REGION: {
        "title": "regrow.Region",
        "type": "object",
        "properties": {
            "iteration": {"type": "integer"},
            "states": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "goals": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "avg_reward": {"type": "array", "items": _NUMBER_OR_NULL},
        },
    },
    VIDEO: {  # as Foxglove publishes it (github.com/foxglove/schemas), so its panels know it
        "title": "foxglove.CompressedImage",
        "description": "A compressed image",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "title": "time", "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
                "description": "Timestamp of image"},
            "frame_id": {"type": "string", "description": "Frame of reference for the image"},
            "data": {"type": "string", "contentEncoding": "base64",
                     "description": "Compressed image data"},
            "format": {"type": "string", "description": "Image format"},
        },
    },
}
SCHEMA_NAMES = {topic: schema["title"] for topic, schema in SCHEMAS.items()}


def nest_metrics(metrics: dict[str, float]) -> dict[str, dict[str, float | None]]:
    """``{"train/success_rate": 0.5}`` -> ``{"train": {"success_rate": 0.5}}``."""
    nested: dict[str, dict[str, float | None]] = {}
    for name, value in metrics.items():
        group, _, leaf = name.partition("/")
        nested.setdefault(group, {})[leaf] = M.finite_or_none(value)
    return nested


def flatten_metrics(nested: dict[str, Any]) -> dict[str, float]:
    """Inverse of ``nest_metrics`` (nulls become NaN)."""
    return {f"{group}/{leaf}": (math.nan if v is None else float(v))
            for group, leaves in nested.items() if isinstance(leaves, dict)
            for leaf, v in leaves.items()}


@contextmanager
def _opened(target: IO[bytes] | str | Path, mode: str) -> Iterator[IO[bytes]]:
    """A path opened (and closed after), or a stream passed through untouched."""
    if isinstance(target, str | Path):
        with open(target, mode) as f:
            yield f
    else:
        yield target


def _rows(a: np.ndarray) -> list:
    return [[M.finite_or_none(x) for x in row] for row in a.tolist()]


class RunLogWriter:
    """Writes one run's (segment of a) log; ``write_iteration`` flushes each iteration."""

    def __init__(self, output: str | Path | IO[bytes], *, chunk_size: int = 1 << 20):
        self._own = isinstance(output, str | Path)
        # Kept open across calls and closed by close(): a context manager cannot span them.
        self._file: IO[bytes] = (
            open(output, "wb") if isinstance(output, str | Path)  # noqa: SIM115
            else output)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="regrow")
        self._channels: dict[str, int] = {}
        for topic in TOPICS:
            schema_id = self._writer.register_schema(
                name=SCHEMA_NAMES[topic], encoding="jsonschema",
                data=json.dumps(SCHEMAS[topic]).encode())
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id)
        self._finished = False

    def _add(self, topic: str, iteration: int, payload: dict[str, Any],
             offset_ns: int = 0) -> None:
        t = iteration * ITERATION_NS + offset_ns
        self._writer.add_message(self._channels[topic], log_time=t, publish_time=t,
                                 data=json.dumps(payload, allow_nan=False).encode())

    def write_config(self, config: dict[str, Any], *, seed: int,
                     run: dict[str, Any] | None = None) -> None:
        self._add(CONFIG, 0, {"run": run or {}, "seed": seed, "config": config})
        self.flush()

    def write_iteration(self, record: IterationRecord) -> None:
        metrics = {k: v for k, v in record.metrics.items()}
        self._add(METRICS, record.iteration, {
            "iteration": record.iteration, "env_steps": record.env_steps,
            **nest_metrics(metrics)})
        if M.EVAL_SUCCESS in metrics:
            evaluation: dict[str, Any] = {"iteration": record.iteration,
                                          "success_rate": metrics[M.EVAL_SUCCESS]}
            if M.EVAL_SUCCESS_MEAN_ACTION in metrics:
                evaluation["success_rate_mean_action"] = metrics[M.EVAL_SUCCESS_MEAN_ACTION]
            if (ev := record.evaluation) is not None:
                evaluation.update(starts=_rows(ev.starts), goals=_rows(ev.goals),
                                  reached=ev.reached.tolist(),
                                  reached_mean_action=ev.reached_mean_action.tolist())
            self._add(EVAL, record.iteration, evaluation)
        if record.snapshot is not None:
            snap = record.snapshot
            self._add(REGION, record.iteration, {
                "iteration": record.iteration, "states": _rows(snap.states),
                "goals": _rows(snap.goals),
                "avg_reward": [M.finite_or_none(x) for x in snap.avg_reward.tolist()]})
        if record.video is not None:
            self._write_video(record.iteration, record.video)
        self.flush()

    def _write_video(self, iteration: int, video: EvalVideo) -> None:
        jpegs = video.jpegs()
        step = (ITERATION_NS - 1) // len(jpegs)
        frame_id = f"eval: {video.episodes} episodes, iteration {iteration}"
        for k, jpeg in enumerate(jpegs):
            ns = round(k / video.fps * 1e9)
            self._add(VIDEO, iteration, {
                "timestamp": {"sec": ns // ITERATION_NS, "nsec": ns % ITERATION_NS},
                "frame_id": frame_id, "data": base64.b64encode(jpeg).decode("ascii"),
                "format": "jpeg"}, offset_ns=k * step)

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS: a kill loses nothing written so far."""
        self._writer.flush()
        self._file.flush()

    def close(self) -> None:
        """Finish the file: summary, indexes and footer."""
        if not self._finished:
            self._finished = True
            self._writer.finish()
            self._file.flush()
            if self._own:
                self._file.close()

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class LogMessage:
    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    log_time: int
    publish_time: int
    data: bytes

    @property
    def iteration(self) -> int:
        return self.log_time // ITERATION_NS

    def decode(self) -> Any:
        return json.loads(self.data)


@dataclass
class ReadStatus:
    """What ``read_messages`` learnt of the file's end, once its iteration is over."""

    complete: bool = False
    """The file ended with its footer: a finished log. False for a log still being
    written, or one cut short (a killed writer, a truncated download): it holds only the
    chunks before the cut, possibly none."""


def read_messages(stream: IO[bytes] | str | Path, status: ReadStatus | None = None
                  ) -> Iterator[LogMessage]:
    """Every message of an MCAP file in file order, finished or not.

    Reads records linearly; a truncated tail (the chunk a killed writer had not
    flushed) ends the iteration without an error. Pass ``status`` to learn whether the
    file was complete.
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with _opened(stream, "rb") as f:
        records = StreamReader(f, skip_magic=False).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except Exception:  # a truncated or torn record: the end of what was flushed
                return
            if isinstance(record, Footer):
                if status is not None:
                    status.complete = True
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue
                schema = schemas.get(channel.schema_id)
                yield LogMessage(
                    topic=channel.topic,
                    schema_name=schema.name if schema else "",
                    schema_encoding=schema.encoding if schema else "",
                    schema_data=schema.data if schema else b"",
                    message_encoding=channel.message_encoding,
                    log_time=record.log_time,
                    publish_time=record.publish_time,
                    data=record.data,
                )


def merge_segments(segments: Iterable[tuple[int, IO[bytes] | str | Path]],
                   output: IO[bytes] | str | Path) -> dict[str, int]:
    """Merge the segments of a run's attempts into one finished, indexed MCAP.

    ``segments`` are (attempt, file) pairs. Every iteration is taken from the
    newest attempt that logged it (a resumed attempt restarts after its
    checkpoint, so past that point it wins); ``/config`` from the newest attempt
    that has one. Returns counts: iterations and messages written.
    """
    by_attempt: list[tuple[int, list[LogMessage]]] = sorted(
        ((attempt, list(read_messages(src))) for attempt, src in segments),
        key=lambda pair: pair[0])
    winner: dict[int, int] = {}
    config: LogMessage | None = None
    for attempt, messages in by_attempt:
        for msg in messages:
            if msg.topic == CONFIG:
                config = msg
            else:
                winner[msg.iteration] = attempt
    chosen: list[LogMessage] = [config] if config is not None else []
    for attempt, messages in by_attempt:
        chosen.extend(m for m in messages
                      if m.topic != CONFIG and winner.get(m.iteration) == attempt)
    order = {topic: i for i, topic in enumerate(TOPICS)}
    chosen.sort(key=lambda m: (m.log_time, order.get(m.topic, len(order))))

    with _opened(output, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="regrow")
        channels: dict[str, int] = {}
        for m in chosen:
            if m.topic not in channels:
                schema_id = writer.register_schema(m.schema_name, m.schema_encoding,
                                                   m.schema_data)
                channels[m.topic] = writer.register_channel(m.topic, m.message_encoding,
                                                            schema_id)
            writer.add_message(channels[m.topic], log_time=m.log_time, data=m.data,
                               publish_time=m.publish_time)
        writer.finish()
    return {"iterations": len(winner), "messages": len(chosen)}


@dataclass
class RunLog:
    """A run's log as arrays: what ``load_run`` returns."""

    config: dict[str, Any] | None
    """The ``/config`` message: run identity, seed, TrainConfig as a dict."""
    iterations: np.ndarray
    """Iterations present, ascending (int64)."""
    env_steps: np.ndarray
    """Learner env steps after each iteration (int64), aligned with ``iterations``."""
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    """Every metric by name, aligned with ``iterations``; NaN where an iteration lacks it."""
    snapshots: dict[int, RegionSnapshot] = field(default_factory=dict)
    """Region snapshots by iteration."""
    videos: dict[int, list[bytes]] = field(default_factory=dict)
    """Evaluation videos by iteration: each frame's JPEG bytes, in order."""
    evaluations: dict[int, EvalOutcomes] = field(default_factory=dict)
    """Each evaluation pair by pair, by iteration (none in logs older than per-pair outcomes)."""
    complete: bool = True
    """False when the file has no footer: the run was still being written, or the file
    was cut short (a killed writer, a truncated download). It then holds the whole
    chunks before the end, up to ``iterations[-1]``, possibly none at all."""

    def metric(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(iterations, values) of one metric where it is defined (e.g. evaluations).

        A metric the log never recorded (``eval/success_rate_mean_action`` in a log
        written before it existed) raises a KeyError that lists the ones it has."""
        if name not in self.metrics:
            raise KeyError(f"this log has no metric {name!r}; it has: "
                           f"{', '.join(sorted(self.metrics))}")
        values = self.metrics[name]
        keep = ~np.isnan(values)
        return self.iterations[keep], values[keep]


def load_run(path: str | Path | IO[bytes]) -> RunLog:
    """Read a run's MCAP log (finished or not) into arrays by iteration; ``complete`` says
    which."""
    config = None
    rows: dict[int, tuple[int, dict[str, float]]] = {}
    snapshots: dict[int, RegionSnapshot] = {}
    videos: dict[int, list[bytes]] = {}
    evaluations: dict[int, EvalOutcomes] = {}
    status = ReadStatus()
    for msg in read_messages(path, status):
        if msg.topic == CONFIG:
            config = msg.decode()
        elif msg.topic == METRICS:
            body = msg.decode()
            it = int(body.pop("iteration"))
            steps = int(body.pop("env_steps"))
            rows[it] = (steps, flatten_metrics(body))
        elif msg.topic == REGION:
            body = msg.decode()
            snapshots[int(body["iteration"])] = RegionSnapshot(
                states=np.array(body["states"], dtype=np.float32),
                goals=np.array(body["goals"], dtype=np.float32),
                avg_reward=M.none_to_nan(body["avg_reward"]).astype(np.float32),
            )
        elif msg.topic == EVAL:
            body = msg.decode()
            if "reached" in body:
                evaluations[int(body["iteration"])] = EvalOutcomes(
                    starts=np.array(body["starts"], dtype=np.float32),
                    goals=np.array(body["goals"], dtype=np.float32),
                    reached=np.array(body["reached"], dtype=bool),
                    reached_mean_action=np.array(body["reached_mean_action"], dtype=bool))
        elif msg.topic == VIDEO:
            videos.setdefault(msg.iteration, []).append(base64.b64decode(msg.decode()["data"]))
    iterations = np.array(sorted(rows), dtype=np.int64)
    names = sorted({name for _, m in rows.values() for name in m})
    metrics = {name: np.array([rows[i][1].get(name, np.nan) for i in iterations.tolist()])
               for name in names}
    env_steps = np.array([rows[i][0] for i in iterations.tolist()], dtype=np.int64)
    return RunLog(config=config, iterations=iterations, env_steps=env_steps, metrics=metrics,
                  snapshots=snapshots, videos=videos, evaluations=evaluations,
                  complete=status.complete)
