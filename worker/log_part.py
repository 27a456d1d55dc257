"""One part of an attempt's MCAP log, written locally iteration by iteration and uploaded
whole (at each checkpoint, and at the end)."""

from __future__ import annotations

from pathlib import Path

from regrow.core.mcap_log import RunLogWriter
from regrow.core.records import IterationRecord
from regrow.core.trainers import RunTrainer


class LogPart:
    """Iterations first..last of one attempt's log, finished on ``finish``."""

    def __init__(self, directory: Path, run_id: int, attempt: int, first: int,
                 trainer: RunTrainer, run_info: dict):
        directory.mkdir(parents=True, exist_ok=True)
        self.first = first
        self.path = directory / f"run{run_id}-a{attempt}-i{first}.mcap"
        self.writer = RunLogWriter(self.path)
        self.writer.write_config(trainer.config.to_dict(), seed=trainer.seed, run=run_info)
        self.count = 0

    def write(self, record: IterationRecord) -> None:
        self.writer.write_iteration(record)
        self.count += 1

    def finish(self) -> bytes:
        self.writer.close()
        return self.path.read_bytes()

    def discard(self) -> None:
        self.writer.close()
        self.path.unlink(missing_ok=True)
