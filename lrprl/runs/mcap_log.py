"""MCAP run logs: JSON messages with a JSON-schema per topic (plottable in Foxglove).

Each message is ``{"frame": int, <field>: number | list | str, ...}`` on a topic such as
``/train``, ``/episode``, ``/eval``, ``/perf``; the run's resolved config is an MCAP metadata
record named ``config``. The writer finishes the chunk in progress every ``flush_every_s``
seconds, so a killed run loses at most that much; :func:`read_log` recovers every complete
chunk of a truncated file and says what was wrong.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, BinaryIO

from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

JSON_TYPES = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array"}


def _schema_of(message: Mapping[str, Any]) -> dict:
    props = {k: {"type": JSON_TYPES.get(type(v), "number")} for k, v in message.items()}
    return {"type": "object", "properties": props}


class McapWriter:
    """Append-only writer of JSON messages; one channel (and schema) per topic."""

    def __init__(
        self, path: str | os.PathLike, metadata: Mapping[str, Mapping[str, str]] = (), flush_every_s=2.0
    ):
        self.path = os.fspath(path)
        self._file: BinaryIO = open(self.path, "wb")  # closed in close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="lrprl")
        self._channels: dict[str, int] = {}
        self._flush_every = flush_every_s
        self._last_flush = time.monotonic()
        for name, data in dict(metadata).items():
            self._writer.add_metadata(name, dict(data))

    def log(self, topic: str, message: Mapping[str, Any], log_time_ns: int | None = None):
        message = {k: _plain(v) for k, v in message.items()}
        if topic not in self._channels:
            schema = self._writer.register_schema(
                name=topic.strip("/") or "root",
                encoding="jsonschema",
                data=json.dumps(_schema_of(message)).encode(),
            )
            self._channels[topic] = self._writer.register_channel(
                topic, message_encoding="json", schema_id=schema
            )
        now = time.time_ns() if log_time_ns is None else log_time_ns
        self._writer.add_message(
            self._channels[topic], log_time=now, data=json.dumps(message).encode(), publish_time=now
        )
        if time.monotonic() - self._last_flush > self._flush_every:
            self.flush()

    def flush(self):
        self._writer.flush()
        os.fsync(self._file.fileno())
        self._last_flush = time.monotonic()

    def close(self):
        if not self._file.closed:
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _plain(v):
    if hasattr(v, "tolist"):
        v = v.tolist()
    return v


@dataclass
class LogContents:
    """Everything readable in an MCAP log. ``complete`` is False for a truncated/corrupt file."""

    messages: list[tuple[str, int, dict]] = field(default_factory=list)  # (topic, log_time_ns, message)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    error: str | None = None

    def topic(self, name: str) -> list[dict]:
        return [m for t, _, m in self.messages if t == name]

    @property
    def config(self) -> dict | None:
        raw = self.metadata.get("config", {}).get("json")
        return json.loads(raw) if raw else None


def read_log(path: str | os.PathLike) -> LogContents:
    """Stream every record of ``path``; stop at the first damaged one and report it.

    A file whose writer was killed lacks its footer: every complete chunk before the damage is
    still returned (``complete=False``, ``error`` says what was wrong and where).
    """
    out = LogContents()
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    continue
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    out.messages.append(
                        (channels[record.channel_id].topic, record.log_time, json.loads(record.data))
                    )
                elif isinstance(record, Metadata):
                    out.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    out.complete = True
        except Exception as e:  # truncated or corrupt: keep what was read
            out.error = f"{type(e).__name__}: {e or 'the file ends inside a record'} (read up to byte {f.tell()} of {size})"
    if not out.complete and out.error is None:
        out.error = f"no footer: the file ends at byte {size} before the writer finished"
    return out


def write_log(
    path, contents: LogContents, messages: Iterable[tuple[str, int, dict]] | None = None
) -> McapWriter:
    """Start a new log at ``path`` holding ``contents`` (or only ``messages``); returns the open writer."""
    writer = McapWriter(path, contents.metadata)
    for topic, t, m in contents.messages if messages is None else messages:
        writer.log(topic, m, log_time_ns=t)
    return writer


def rewrite_log(
    path, keep: Callable[[str, dict], bool] | None = None, metadata: Mapping | None = None
) -> tuple[McapWriter, LogContents]:
    """Replace the log at ``path`` by its readable messages that ``keep(topic, message)`` accepts,
    with ``metadata`` merged into its metadata: ``(open writer to append to, the old contents)``.

    Crash-safe: the old log is moved to ``prev-<name>`` first and removed only once the copy is
    flushed; after an interrupted rewrite the ``prev-`` file is the source again.
    """
    path = Path(path)
    prev = path.with_name("prev-" + path.name)
    if not prev.exists():
        os.replace(path, prev)
    old = read_log(prev)
    kept = [m for m in old.messages if keep is None or keep(m[0], m[2])]
    writer = write_log(path, replace(old, metadata={**old.metadata, **dict(metadata or {})}), kept)
    writer.flush()
    prev.unlink()
    return writer, old
