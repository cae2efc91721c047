"""Bags of the graph's traffic: single MCAP files in ROS 2's profile, as `ros2 bag record -s mcap`
stores them.

Written with mcap's own writer (zstd-compressed chunks: a simulated episode's camera frames
shrink about 90 times, which rosbags' MCAP storage does not do; benchmarks/bag_recording.py);
each schema carries its type's full ROS 2 definition from rosbags' type store (the project's
own types included), so that `ros2 bag play FILE.mcap`, `ros2 bag info` and Foxglove decode
every topic. Read back with rosbags. A bag is written to a temporary beside it
(`.FILE.mcap.<random>.tmp`, fileio's convention) and renamed when closed: a file named FILE.mcap
is always a whole bag; a killed recorder leaves only the temporary.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import dump_qos_v9

from gravmad_core.command import run_command
from gravmad_core.fileio import temp_file_beside

from .ros_types import interface_class, typestore_for


class BagError(Exception):
    """A bag that cannot be read or written, with the reason."""


def _qos_time(duration: Any) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos_yaml(profiles: Sequence[QoSProfile]) -> str:
    """A topic's offered QoS profiles as rosbag2 (Jazzy) keeps them in a channel's metadata:
    `ros2 bag play` offers them again (a latched topic stays latched)."""
    qos = [Qos(QosHistory(int(p.history)), int(p.depth), QosReliability(int(p.reliability)),
               QosDurability(int(p.durability)), _qos_time(p.deadline), _qos_time(p.lifespan),
               QosLiveliness(int(p.liveliness)), _qos_time(p.liveliness_lease_duration),
               bool(p.avoid_ros_namespace_conventions)) for p in profiles]
    return yaml.safe_dump(dump_qos_v9(qos), default_flow_style=False, sort_keys=False).strip()


class BagWriter:
    """Writes serialized (CDR) messages into a new bag ``path`` (FILE.mcap); ``close`` puts it in
    place. Not thread-safe: one writer thread."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise BagError(f"a bag is an .mcap file, got {self.path}")
        if self.path.exists():
            raise BagError(f"bag {self.path} exists already; not overwriting it")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temp_file_beside(self.path)
        self._tmp = Path(tmp)
        self._file = os.fdopen(fd, "wb")
        try:
            self._writer = McapWriter(self._file, compression=CompressionType.ZSTD)
            self._writer.start(profile="ros2", library="gravmad_nodes.bags")
        except OSError:  # the header could not be written (a full disk): no temporary left behind
            self.abort()
            raise
        self._store = typestore_for(())
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, type_str: str, offered_qos: Sequence[QoSProfile] = ()) -> None:
        """Make ``topic`` writable, with its type's definition (ValueError for an unknown type)."""
        if type_str not in self._schemas:
            if type_str not in self._store.fielddefs:
                self._store = typestore_for([*self._store.fielddefs, type_str])
            definition, _ = self._store.generate_msgdef(type_str, ros_version=2)
            self._schemas[type_str] = self._writer.register_schema(type_str, "ros2msg", definition.encode())
        self._channels[topic] = self._writer.register_channel(
            topic, "cdr", self._schemas[type_str], {"offered_qos_profiles": offered_qos_yaml(offered_qos)})
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._writer.add_message(self._channels[topic], timestamp_ns, data, timestamp_ns, self.counts[topic])
        self.counts[topic] += 1

    def close(self) -> Path:
        """Finish the file and rename it into place; its path."""
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop what was written: no bag, no temporary."""
        try:
            self._file.close()
        except OSError:  # the buffered rest cannot be written either (a full disk)
            pass
        self._tmp.unlink(missing_ok=True)


@dataclass(frozen=True)
class TopicSummary:
    type: str
    count: int
    first_ns: int  # log (receive) times
    last_ns: int


@dataclass(frozen=True)
class BagSummary:
    path: Path
    size_bytes: int
    topics: dict[str, TopicSummary]

    @property
    def messages(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def duration_s(self) -> float:
        if not self.topics:
            return 0.0
        return (max(t.last_ns for t in self.topics.values()) - min(t.first_ns for t in self.topics.values())) / 1e9

    def table(self) -> str:
        """`ros2 bag info`'s facts, as Markdown."""
        lines = [f"bag {self.path}: {self.messages} messages on {len(self.topics)} topics, {self.duration_s:.1f} s, "
                 f"{self.size_bytes / 1e6:.1f} MB", "", "| topic | type | messages |", "|---|---|---|"]
        lines += [f"| {name} | {t.type} | {t.count} |" for name, t in sorted(self.topics.items())]
        return "\n".join(lines)


def _open(path: str | os.PathLike) -> Reader:
    path = Path(path)
    if not path.is_file():
        raise BagError(f"no bag {path} (an .mcap file)")
    reader = Reader(path)
    try:
        reader.open()
    except Exception as e:  # rosbags raises its own errors, and struct/KeyError on a damaged file
        raise BagError(f"cannot read bag {path}: {type(e).__name__}: {e}") from None
    return reader


def read_messages(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time ns, message) of a bag in log-time order, decoded with rclpy; BagError
    when the bag is damaged (a truncated file: where it ends)."""
    reader = _open(path)
    wanted = set(topics) if topics is not None else None
    try:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        classes = {c.msgtype: interface_class(c.msgtype) for c in connections}
        for connection, timestamp, data in reader.messages(connections=connections):
            yield connection.topic, timestamp, deserialize_message(bytes(data), classes[connection.msgtype])
    except BagError:
        raise
    except Exception as e:
        raise BagError(f"cannot read bag {path}: {type(e).__name__}: {e}") from None
    finally:
        reader.close()


def summarize(path: str | os.PathLike) -> BagSummary:
    """Topics, types, message counts and times of a bag, read through every message (so that a
    damaged file is found); BagError when it cannot be read."""
    reader = _open(path)
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    counts: dict[str, int] = {}
    try:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, timestamp, _ in reader.messages():
            first.setdefault(connection.topic, timestamp)
            last[connection.topic] = timestamp
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    except Exception as e:
        raise BagError(f"cannot read bag {path}: {type(e).__name__}: {e}") from None
    finally:
        reader.close()
    topics = {t: TopicSummary(types[t], counts.get(t, 0), first.get(t, 0), last.get(t, 0)) for t in types}
    return BagSummary(Path(path), Path(path).stat().st_size, topics)


def main(argv: list[str] | None = None) -> None:
    """gravmad-bag info BAG: what `ros2 bag info` tells (a ROS install's tool; not in the wheels)."""
    parser = argparse.ArgumentParser(prog="gravmad-bag", description="Look into a bag of the graph's traffic.")
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="topics, types, message counts, duration and size")
    info.add_argument("bag", help="an .mcap file (gravmad-bringup --record FILE.mcap)")
    info.set_defaults(func=lambda args: print(summarize(args.bag).table()))
    run_command("gravmad-bag", parser.parse_args(argv), (BagError,))


__all__ = ["BagError", "BagSummary", "BagWriter", "TopicSummary", "offered_qos_yaml", "read_messages", "summarize"]


if __name__ == "__main__":
    main()
