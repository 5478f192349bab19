"""Read an ``.rrd`` file as far as it goes: a whole file, or what a killed writer left.

A Rerun 0.41 file is a 12-byte header (``RRF2``, the SDK version, the encoding options), then
messages, each a 16-byte header (kind, payload length: two little-endian u64) and its payload,
closed by an end message (kind 0) that carries the file's index, and a footer. A process killed
while logging leaves a file cut inside a message, or one without the end message; the SDK's
reader refuses the first (``exceeds file size``) and warns about the second.

``read_rrd`` reads a whole file with the SDK. If that fails, it walks the message headers, keeps
the complete messages before the cut (or before the first one the SDK cannot decode) in a
temporary copy and reads that; ``RrdContent.lost`` then says, in one phrase, what could not be
read. A file with nothing readable (empty, not a recording, cut inside its first message)
raises ``ValueError`` with one line.
"""

from __future__ import annotations

import os
import struct
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

from rerun.chunk import Chunk, RrdReader

RRD_MAGIC = b"RRF2"  # the first four bytes of every Rerun 0.2x+ .rrd file
FILE_HEADER_BYTES = 12
MESSAGE_HEADER_BYTES = 16
END_MESSAGE = 0  # the message kind that closes a file (its index follows)
KNOWN_KINDS = range(0, 16)  # message kinds are small integers; anything else is garbage


@dataclass
class RrdContent:
    path: Path
    application_id: str | None
    recording_id: str | None
    chunks: list[Chunk]  # of the file's (first) recording
    blueprints: int  # blueprint stores read
    lost: str | None = None  # what could not be read (None: the whole file was read)


@dataclass(frozen=True)
class Frames:
    """The message layout of a file: ``ends`` [byte offset after each complete message],
    ``closed`` (an end message was reached), ``size`` (bytes), ``cut`` (the offset where a
    message runs past the end of the file or its header is garbage; None: no such message)."""

    ends: list[int]
    closed: bool
    size: int
    cut: int | None


def scan_frames(path: str | Path) -> Frames:
    """Walk the message headers of ``path`` (payloads are skipped, not read)."""
    size = os.path.getsize(path)
    ends: list[int] = []
    with open(path, "rb") as handle:
        offset = FILE_HEADER_BYTES
        while offset + MESSAGE_HEADER_BYTES <= size:
            handle.seek(offset)
            kind, length = struct.unpack("<QQ", handle.read(MESSAGE_HEADER_BYTES))
            end = offset + MESSAGE_HEADER_BYTES + length
            if kind not in KNOWN_KINDS or end > size:
                return Frames(ends, False, size, offset)
            if kind == END_MESSAGE:
                return Frames(ends, True, size, None)
            ends.append(end)
            offset = end
    return Frames(ends, False, size, offset if offset < size else None)


def read_rrd(path: str | Path) -> RrdContent:
    """The chunks of ``path``'s recording, as far as they can be read (module docstring)."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if size == 0:
        raise ValueError(f"{path}: empty file (0 bytes): nothing was recorded in it")
    if not looks_like_rrd(path):
        raise ValueError(f"{path}: not a Rerun recording (.rrd)")
    if size < FILE_HEADER_BYTES:
        raise ValueError(f"{path}: cut off inside its header ({size} bytes): nothing readable")
    try:
        content = _read_whole(path)
    except (RuntimeError, ValueError, OSError):
        content = None
    frames = scan_frames(path)
    if content is not None:
        if not frames.closed:
            content.lost = "not closed by its writer (no end marker): whatever it had not yet written is lost"
        return content
    if not frames.ends:
        raise ValueError(f"{path}: damaged before its first complete message ({size} bytes): nothing readable")
    kept, content = _read_longest_prefix(path, frames.ends)
    if content is None:
        raise ValueError(f"{path}: damaged: no readable recording in it ({size} bytes)")
    if kept == len(frames.ends) and frames.cut is not None:
        content.lost = (f"cut off inside a message: the last {size - frames.ends[-1]} of {size} bytes "
                        "(and the file's end marker) are unreadable")
    else:
        content.lost = (f"unreadable from byte {frames.ends[kept - 1]} of {size} on "
                        f"({len(frames.ends) - kept + (frames.cut is not None)} message(s) lost)")
    return content


def looks_like_rrd(path: str | Path) -> bool:
    """The file starts as an .rrd does (one cut inside the magic: as far as it goes)."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(RRD_MAGIC))
    except OSError:
        return False
    return bool(head) and RRD_MAGIC.startswith(head)


def _read_whole(path: Path) -> RrdContent:
    with warnings.catch_warnings():  # a file without an end marker: reported in ``lost`` instead
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        stores = reader.recordings()
        if not stores:
            raise ValueError(f"{path}: no recording in this file")
        store = stores[0]
        chunks = reader.stream(store=store).to_chunks()
        return RrdContent(path, store.application_id, store.recording_id, chunks, len(reader.blueprints()))


def _read_longest_prefix(path: Path, ends: list[int]) -> tuple[int, RrdContent | None]:
    """(k, content): the most complete messages (``ends[:k]``) the SDK reads, by bisection
    (a prefix that reads stays readable when shortened)."""
    with open(path, "rb") as handle:
        data = handle.read(ends[-1])
    with tempfile.TemporaryDirectory(prefix="rrd-salvage-") as tmp:
        copy = Path(tmp) / path.name

        def attempt(k: int) -> RrdContent | None:
            copy.write_bytes(data[:ends[k - 1]])
            try:
                content = _read_whole(copy)
            except (RuntimeError, ValueError, OSError):
                return None
            content.path = path
            return content

        best = attempt(len(ends))
        if best is not None:
            return len(ends), best
        lo, hi = 0, len(ends) - 1  # invariant: prefix lo reads (0: trivially), prefix hi+1 does not
        while lo < hi:
            mid = (lo + hi + 1) // 2
            content = attempt(mid)
            if content is not None:
                lo, best = mid, content
            else:
                hi = mid - 1
        return lo, best
