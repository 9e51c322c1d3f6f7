"""Recover an MCAP recording whose writer died before writing the summary.

:class:`~wadc_ros._recorder.McapRecorder` writes and flushes each chunk as it fills, so after a
crash (SIGKILL, power loss) the file holds the header, the metadata and attachments written at
the start, and every complete chunk, but no summary section, Statistics record or footer; the
chunk in progress is cut off. :func:`recover_recording` reads such a file sequentially up to
its last complete record and writes a new file with the same header, schemas, channels
(ids renumbered, metadata kept), messages (times and sequence numbers kept), metadata and
attachments, followed by a proper summary (Statistics, schemas, channels, chunk and attachment
indexes) and footer, which ``ros2 bag play``, rosbags' ``AnyReader`` and mcap-ros2-support
need. A Metadata record ``wadc_recovery`` notes what was recovered.
"""

from __future__ import annotations

import os
import shutil
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

__all__ = ["RecoveryReport", "recover_recording"]


@dataclass
class RecoveryReport:
    """What :func:`recover_recording` found and wrote.

    Attributes
    ----------
    source, output : pathlib.Path
        Input file and recovered file.
    backup : pathlib.Path or None
        Copy of the original (in-place recovery only).
    truncated : bool
        True if the input ended before its footer (the writer did not finish).
    error : str
        Why reading stopped early ("" if the file was complete).
    input_bytes : int
        Size of the input file.
    messages : int
        Number of messages recovered.
    per_topic : collections.Counter
        Message count per topic.
    chunks : int
        Complete chunks read.
    schemas, channels, metadata, attachments : int
        Numbers of records of each kind recovered.
    """

    source: Path
    output: Path
    backup: Path | None = None
    truncated: bool = False
    error: str = ""
    input_bytes: int = 0
    messages: int = 0
    per_topic: Counter[str] = field(default_factory=Counter)
    chunks: int = 0
    schemas: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0

    def summary(self) -> str:
        """One paragraph for the command line."""
        state = f"truncated ({self.error})" if self.truncated else "complete (had a footer)"
        topics = ", ".join(f"{t}: {n}" for t, n in sorted(self.per_topic.items())) or "none"
        return (
            f"{self.source} ({self.input_bytes} bytes) was {state}.\n"
            f"Recovered {self.messages} messages from {self.chunks} complete chunks, "
            f"{self.schemas} schemas, {self.channels} channels, {self.metadata} metadata "
            f"records, {self.attachments} attachments into {self.output}"
            + (f" (original kept as {self.backup})" if self.backup else "")
            + f".\nMessages per topic: {topics}"
        )


def recover_recording(
    path: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    in_place: bool = False,
    chunk_size: int = 1024 * 1024,
    compression: str = "zstd",
) -> RecoveryReport:
    """Rewrite a (possibly truncated) MCAP recording with a complete summary.

    Parameters
    ----------
    path : str or path-like
        The recording, e.g. left behind by a killed recorder.
    output : str or path-like, optional
        Where to write; default ``<path without .mcap>.recovered.mcap``.
    in_place : bool
        Replace ``path`` itself, keeping the original as ``<path>.bak`` (``output`` must not be
        given).
    chunk_size : int
        Chunk size of the rewritten file (bytes).
    compression : {"zstd", "lz4", "none"}
        Chunk compression of the rewritten file.

    Returns
    -------
    RecoveryReport
        Counts of what was recovered.

    Raises
    ------
    ValueError
        If the file is not an MCAP file (no header) or both ``output`` and ``in_place`` are
        given.
    """
    src = Path(path)
    if in_place and output is not None:
        msg = "give either output or in_place, not both"
        raise ValueError(msg)
    if in_place:
        dst = src
        tmp = src.with_name(src.name + ".recovering")
    else:
        dst = Path(output) if output is not None else src.with_name(_recovered_name(src.name))
        tmp = dst.with_name(dst.name + ".tmp")
    report = RecoveryReport(source=src, output=dst, input_bytes=src.stat().st_size)
    comp = {
        "zstd": CompressionType.ZSTD,
        "lz4": CompressionType.LZ4,
        "none": CompressionType.NONE,
    }[compression.lower()]

    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    channel_topics: dict[int, str] = {}
    header_seen = footer_seen = False
    try:
        with open(src, "rb") as f, open(tmp, "wb") as out:
            writer = Writer(out, chunk_size=chunk_size, compression=comp)
            records = StreamReader(f, record_size_limit=None, emit_chunks=True).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except (McapError, EOFError, ValueError, struct.error) as exc:
                    report.truncated = True
                    name = type(exc).__name__
                    report.error = f"{name}: {exc}" if str(exc) else name
                    break
                if isinstance(record, Header):
                    header_seen = True
                    writer.start(profile=record.profile, library=record.library)
                elif not header_seen:
                    msg = f"{src} does not start with an MCAP header"
                    raise ValueError(msg)
                elif isinstance(record, Chunk):
                    # Decode the chunk as a whole so that a chunk is taken entirely or not at all.
                    n = _copy_chunk(record, writer, schema_ids, channel_ids, channel_topics, report)
                    report.chunks += 1 if n >= 0 else 0
                elif isinstance(record, (Schema, Channel, Message)):
                    _copy_record(record, writer, schema_ids, channel_ids, channel_topics, report)
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                    report.metadata += 1
                elif isinstance(record, Attachment):
                    writer.add_attachment(
                        create_time=record.create_time,
                        log_time=record.log_time,
                        name=record.name,
                        media_type=record.media_type,
                        data=bytes(record.data),
                    )
                    report.attachments += 1
                elif isinstance(record, Footer):
                    footer_seen = True
                elif isinstance(record, Statistics):
                    pass  # rewritten from what was recovered
            if not header_seen:
                msg = f"{src} does not start with an MCAP header"
                raise ValueError(msg)
            if not footer_seen and not report.truncated:
                report.truncated = True
                report.error = "no footer"
            writer.add_metadata(
                "wadc_recovery",
                {
                    "source": src.name,
                    "source_bytes": str(report.input_bytes),
                    "truncated": str(report.truncated).lower(),
                    "stopped_at": report.error,
                    "messages": str(report.messages),
                    "complete_chunks": str(report.chunks),
                },
            )
            writer.finish()
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if in_place:
        report.backup = src.with_name(src.name + ".bak")
        shutil.copy2(src, report.backup)
    os.replace(tmp, dst)
    return report


def _recovered_name(name: str) -> str:
    stem = name[: -len(".mcap")] if name.endswith(".mcap") else name
    return f"{stem}.recovered.mcap"


def _copy_record(
    record: Schema | Channel | Message,
    writer: Writer,
    schema_ids: dict[int, int],
    channel_ids: dict[int, int],
    channel_topics: dict[int, str],
    report: RecoveryReport,
) -> None:
    if isinstance(record, Schema):
        if record.id not in schema_ids:
            schema_ids[record.id] = writer.register_schema(
                name=record.name, encoding=record.encoding, data=bytes(record.data)
            )
            report.schemas += 1
    elif isinstance(record, Channel):
        if record.id not in channel_ids:
            channel_ids[record.id] = writer.register_channel(
                topic=record.topic,
                message_encoding=record.message_encoding,
                schema_id=schema_ids.get(record.schema_id, 0),
                metadata=dict(record.metadata),
            )
            channel_topics[record.id] = record.topic
            report.channels += 1
    else:
        cid = channel_ids.get(record.channel_id)
        if cid is None:  # a message whose channel record was lost: cannot be decoded
            return
        writer.add_message(
            channel_id=cid,
            log_time=record.log_time,
            data=bytes(record.data),
            publish_time=record.publish_time,
            sequence=record.sequence,
        )
        report.messages += 1
        report.per_topic[channel_topics[record.channel_id]] += 1


def _copy_chunk(
    chunk: Chunk,
    writer: Writer,
    schema_ids: dict[int, int],
    channel_ids: dict[int, int],
    channel_topics: dict[int, str],
    report: RecoveryReport,
) -> int:
    """Copy the records of one complete chunk; return their number (-1 if it is corrupt)."""
    try:
        inner = list(breakup_chunk(chunk, validate_crc=True))
    except (McapError, EOFError, ValueError, struct.error):
        return -1
    for rec in inner:
        if isinstance(rec, (Schema, Channel, Message)):
            _copy_record(rec, writer, schema_ids, channel_ids, channel_topics, report)
    return len(inner)
