"""
Rebuild an MCAP log whose writer was killed (the ``mcap-recover`` program's work).

A writer killed with SIGKILL (or a machine that lost power) leaves a file without its
summary and footer, which most readers (rosbags among them) refuse. Everything up to the
last complete chunk is still there: :func:`recover` reads the file front to back, keeps
every chunk that is whole and passes its CRC, with the schemas, channels and metadata
records met on the way, and writes them into a new, complete file of the same layout
(profile, channel metadata, zstd chunks). It stops at the first record that is cut short
or corrupt.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from pendimpact_ros.core.errors import OutputExistsError, RecorderError


@dataclasses.dataclass
class Recovery:
    """
    What :func:`recover` kept.

    Attributes
    ----------
    messages, chunks, channels, schemas, metadata, attachments
        Records written to the new file.
    complete
        True if the old file was whole (it had its data end record).
    stopped
        Why reading stopped early ('' if it did not).

    """

    messages: int = 0
    chunks: int = 0
    channels: int = 0
    schemas: int = 0
    metadata: int = 0
    attachments: int = 0
    complete: bool = False
    stopped: str = ''


def recover(broken: str | os.PathLike[str], fixed: str | os.PathLike[str], *,
            overwrite: bool = False) -> Recovery:
    """
    Copy every complete chunk of ``broken`` into a new, complete MCAP file ``fixed``.

    Raises
    ------
    RecorderError
        If ``broken`` cannot be read or has no MCAP header, or ``fixed`` exists (and
        ``overwrite`` is false) or cannot be written.

    """
    from mcap.records import (Attachment, Channel, Chunk, DataEnd, Footer, Header, Message,
                              Metadata, Schema)
    from mcap.stream_reader import breakup_chunk, StreamReader
    from mcap.writer import CompressionType, Writer
    from pendimpact_ros.recording.mcap_log import CHUNK_SIZE

    src, dst = Path(broken), Path(fixed)
    if src.resolve() == dst.resolve():
        raise RecorderError(f'{dst}: the fixed file must not be the broken one')
    try:
        fin = open(src, 'rb')
    except OSError as exc:
        raise RecorderError(f'cannot read {src}: {exc.strerror}') from None
    result = Recovery()
    with fin:
        try:
            fout = open(dst, 'wb' if overwrite else 'xb')
        except FileExistsError:
            raise OutputExistsError(dst) from None
        except OSError as exc:
            raise RecorderError(f'cannot create {dst}: {exc.strerror}') from None
        with fout:
            writer = Writer(fout, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
            schemas: dict[int, int] = {}
            channels: dict[int, int] = {}
            started = False

            def take(record: object) -> None:
                nonlocal started
                if isinstance(record, Header):
                    writer.start(profile=record.profile, library=record.library)
                    started = True
                elif isinstance(record, Schema):
                    if record.id not in schemas:
                        schemas[record.id] = writer.register_schema(
                            record.name, record.encoding, record.data)
                        result.schemas += 1
                elif isinstance(record, Channel):
                    if record.id not in channels:
                        channels[record.id] = writer.register_channel(
                            record.topic, record.message_encoding,
                            schemas.get(record.schema_id, 0), record.metadata)
                        result.channels += 1
                elif isinstance(record, Message):
                    if record.channel_id in channels:
                        writer.add_message(channels[record.channel_id], record.log_time,
                                           record.data, record.publish_time, record.sequence)
                        result.messages += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, record.metadata)
                    result.metadata += 1
                elif isinstance(record, Attachment):
                    writer.add_attachment(record.create_time, record.log_time, record.name,
                                          record.media_type, record.data)
                    result.attachments += 1

            reader = StreamReader(fin, skip_magic=False, emit_chunks=True,
                                  validate_crcs=True)
            try:
                for record in reader.records:
                    if isinstance(record, (DataEnd, Footer)):
                        result.complete = True
                        break
                    if isinstance(record, Chunk):
                        # Decompressed and checked whole before any of it is kept.
                        inner = breakup_chunk(record, validate_crc=True)
                        for item in inner:
                            take(item)
                        result.chunks += 1
                    else:
                        take(record)
                    if not started:
                        break
            # The file may end anywhere: in a record's length, its body, a chunk's
            # compressed data; every reader error means the same, the rest is lost.
            except Exception as exc:  # noqa: B902
                detail = ' '.join(str(exc).split())
                result.stopped = (f'{type(exc).__name__}: {detail}' if detail
                                  else type(exc).__name__)[:200]
            if not started:
                fout.close()
                dst.unlink()
                raise RecorderError(f'{src}: no MCAP header at the start: nothing to recover')
            writer.finish()  # type: ignore[no-untyped-call]
    return result
