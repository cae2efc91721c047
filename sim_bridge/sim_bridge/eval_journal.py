"""The evaluation's journal: every finished episode appended to `<out>/journal.jsonl` as it
comes, so that an evaluation of hours (25 episodes x 3 seed sets x 23 tasks) survives a kill
or the end of a session and `gravmad-sim eval --resume` continues where it stopped.

Line 1 holds what makes the episodes comparable (the protocol and each checkpoint's weights
hash); each later line is one episode of one model. A line is written whole and flushed to
disk before the next episode is counted; a kill mid-write leaves at most a torn last line,
which is dropped on reading (that episode runs again).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

JOURNAL = "journal.jsonl"


class JournalError(ValueError):
    """The journal cannot serve this evaluation (other settings, or an unfinished one in the way)."""


class EvalJournal:
    """Episodes done so far, by model label and (task, variation, seed); `record` appends one."""

    def __init__(self, out_dir: str | os.PathLike, header: dict, resume: bool) -> None:
        self.path = Path(out_dir) / JOURNAL
        self.done: dict[str, dict[tuple[str, int, int], dict]] = {}
        if self.path.exists():
            if not resume:
                raise JournalError(f"{self.path} holds an unfinished evaluation: pass --resume to continue it, "
                                   "or write to another --out folder")
            self._read(header)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._append([{"header": header}])

    def _read(self, header: dict) -> None:
        lines = self.path.read_text().splitlines()
        rows = []
        for k, line in enumerate(lines):
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                if k == len(lines) - 1:
                    break  # torn by a kill mid-write: that episode runs again
                raise JournalError(f"{self.path}: line {k + 1} is not JSON") from None
        if not rows or rows[0].get("header") != header:
            theirs = rows[0].get("header") if rows else None
            raise JournalError(f"{self.path} was made with other settings or checkpoints: {theirs} vs {header}; "
                               "write to another --out folder")
        for row in rows[1:]:
            self.done.setdefault(row["model"], {})[(row["task"], row["variation"], row["seed"])] = row["episode"]
        # Rewrite without a torn tail, so that the next line starts on a line of its own.
        if len(rows) < len(lines) or not self.path.read_bytes().endswith(b"\n"):
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
            os.replace(tmp, self.path)

    def _append(self, rows: Iterable[dict]) -> None:
        with open(self.path, "a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def episodes(self, model: str) -> dict[tuple[str, int, int], dict]:
        return self.done.get(model, {})

    def record(self, model: str, job: tuple[str, int, int], episode: dict) -> None:
        task, variation, seed = job
        self._append([{"model": model, "task": task, "variation": variation, "seed": seed, "episode": episode}])
        self.done.setdefault(model, {})[job] = episode


def remove_journal(out_dir: str | os.PathLike) -> None:
    """The evaluation is complete and its report written (report.json has every episode): the
    journal goes, so that the folder can take a new evaluation."""
    (Path(out_dir) / JOURNAL).unlink(missing_ok=True)
