"""16-bit colour PNG: the layouts Pillow reads and writes only as 8-bit.

Pillow decodes 16-bit RGB, RGBA and gray + alpha PNGs to 8 bits per sample (the low byte is
dropped) and cannot write them. This leaf module reads the chunk stream itself (zlib +
the five PNG row filters, Adam7 interlacing included) and writes such images with the "Up"
filter on every row. 8-bit, palette and 16-bit gray files stay with Pillow.

References
----------
W3C, "Portable Network Graphics (PNG) Specification (Third Edition)", 2025, §§ 7-9.
"""

from __future__ import annotations

import struct
import zlib
from typing import NamedTuple

import numpy as np

from ._errors import VeilError

__all__ = ["PngHeader", "decode", "encode", "read_header"]

SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: Samples per pixel of each PNG colour type.
CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}

#: PNG colour type of each channel count (for writing).
COLOUR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}

# Adam7 passes: (row start, column start, row step, column step).
ADAM7 = ((0, 0, 8, 8), (0, 4, 8, 8), (4, 0, 8, 4), (0, 2, 4, 4), (2, 0, 4, 2), (0, 1, 2, 2),
         (1, 0, 2, 1))


class PngHeader(NamedTuple):
    """The IHDR fields that decide the decoded array."""

    width: int
    height: int
    bit_depth: int
    colour_type: int
    interlaced: bool

    @property
    def channels(self) -> int:
        """Samples per pixel once decoded (palette images expand to RGB(A) in Pillow)."""
        return 4 if self.colour_type == 3 else CHANNELS.get(self.colour_type, 4)

    @property
    def needs_own_decoder(self) -> bool:
        """16-bit with more than one sample: Pillow would drop the low byte."""
        return self.bit_depth == 16 and self.colour_type in (2, 4, 6)


def read_header(head: bytes) -> PngHeader | None:
    """IHDR of a PNG from its first 33 bytes; ``None`` when ``head`` is not a PNG."""
    if len(head) < 33 or not head.startswith(SIGNATURE) or head[12:16] != b"IHDR":
        return None
    width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", head[16:29])
    return PngHeader(width, height, depth, colour, interlace == 1)


def _chunks(data: bytes, name: str) -> tuple[bytes, bytes | None]:
    """The concatenated IDAT payload and the eXIf chunk (or ``None``)."""
    pos, idat, exif = len(SIGNATURE), [], None
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if len(body) != length:
            raise VeilError(f"{name}: truncated PNG (chunk {kind!r} is cut short)")
        if kind == b"IDAT":
            idat.append(body)
        elif kind == b"eXIf":
            exif = body
        elif kind == b"IEND":
            break
        pos += 12 + length
    if not idat:
        raise VeilError(f"{name}: PNG without image data (no IDAT chunk)")
    return b"".join(idat), exif


def _unfilter(rows: np.ndarray, height: int, width: int, bpp: int) -> np.ndarray:
    """Undo the per-row filters of ``rows`` (height, 1 + width * bpp) → (height, width, bpp)."""
    kinds = rows[:, 0]
    if kinds.size and int(kinds.max()) > 4:
        raise VeilError(f"unknown PNG row filter {int(kinds.max())}")
    filt = rows[:, 1:].reshape(height, width, bpp).astype(np.int32)
    out = np.zeros((height + 1, width + 1, bpp), np.int32)   # a zero row above, column left
    if kinds.size and int(kinds.max()) <= 2:
        # None / Sub / Up only: every row in one vectorised step (Sub is a running sum).
        for row in range(height):
            if kinds[row] == 0:
                out[row + 1, 1:] = filt[row]
            elif kinds[row] == 1:
                out[row + 1, 1:] = np.cumsum(filt[row], axis=0) & 255
            else:
                out[row + 1, 1:] = (filt[row] + out[row, 1:]) & 255
        return out[1:, 1:]
    # Average / Paeth depend on the left neighbour: sweep anti-diagonals, each one in a
    # vectorised step (a pixel needs only its left, upper and upper-left neighbours).
    for diagonal in range(height + width - 1):
        r = np.arange(max(0, diagonal - width + 1), min(height - 1, diagonal) + 1)
        c = diagonal - r
        left, up, up_left = out[r + 1, c], out[r, c + 1], out[r, c]
        kind = kinds[r][:, None]
        p = left + up - up_left
        pa, pb, pc = np.abs(p - left), np.abs(p - up), np.abs(p - up_left)
        paeth = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, up_left))
        pred = np.select([kind == 1, kind == 2, kind == 3, kind == 4],
                         [left, up, (left + up) >> 1, paeth], 0)
        out[r + 1, c + 1] = (filt[r, c] + pred) & 255
    return out[1:, 1:]


def decode(data: bytes, name: str = "image") -> tuple[np.ndarray, bytes | None]:
    """Decode a 16-bit PNG to ``(H, W, C)`` uint16; also return its eXIf payload."""
    header = read_header(data[:33])
    if header is None:
        raise VeilError(f"{name}: not a PNG file")
    if header.bit_depth != 16 or header.colour_type not in CHANNELS:
        raise VeilError(f"{name}: decode handles 16-bit PNGs only")
    idat, exif = _chunks(data, name)
    try:
        raw = np.frombuffer(zlib.decompress(idat), np.uint8)
    except zlib.error as exc:
        raise VeilError(f"{name}: corrupt PNG image data ({exc})") from None
    channels = CHANNELS[header.colour_type]
    bpp = 2 * channels
    height, width = header.height, header.width
    out = np.zeros((height, width, bpp), np.uint8)
    passes = ADAM7 if header.interlaced else ((0, 0, 1, 1),)
    pos = 0
    for row0, col0, row_step, col_step in passes:
        h = max(0, (height - row0 + row_step - 1) // row_step)
        w = max(0, (width - col0 + col_step - 1) // col_step)
        if h == 0 or w == 0:
            continue
        size = h * (1 + w * bpp)
        if pos + size > raw.size:
            raise VeilError(f"{name}: truncated PNG (image data ends early)")
        rows = raw[pos:pos + size].reshape(h, 1 + w * bpp)
        out[row0::row_step, col0::col_step] = _unfilter(rows, h, w, bpp)
        pos += size
    samples = out.reshape(height, width * bpp).view(">u2").reshape(height, width, channels)
    return samples.astype(np.uint16), exif


def encode(arr: np.ndarray, level: int = 6) -> bytes:
    """A PNG file holding ``arr``: (H, W) or (H, W, C ∈ 1..4), uint8 or uint16."""
    if arr.ndim == 2:
        arr = arr[..., None]
    height, width, channels = arr.shape
    if arr.dtype not in (np.uint8, np.uint16) or channels not in COLOUR_TYPE:
        raise VeilError(f"PNG holds 1-4 channels of uint8 or uint16, got {channels} channels "
                        f"of {arr.dtype}")
    depth = 8 * arr.dtype.itemsize
    raw = np.ascontiguousarray(arr.astype(arr.dtype.newbyteorder(">")))
    rows = raw.view(np.uint8).reshape(height, width * channels * arr.dtype.itemsize)
    up = rows.copy()
    up[1:] = rows[1:] - rows[:-1]            # the "Up" filter (uint8 arithmetic wraps mod 256)
    body = np.concatenate([np.full((height, 1), 2, np.uint8), up], axis=1)

    def chunk(kind: bytes, payload: bytes) -> bytes:
        crc = zlib.crc32(kind + payload) & 0xFFFFFFFF
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, depth, COLOUR_TYPE[channels], 0, 0, 0)
    return (SIGNATURE + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(body.tobytes(), level)) + chunk(b"IEND", b""))
