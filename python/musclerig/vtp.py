"""VTK XML PolyData (.vtp) meshes, as OpenSim's bone geometry comes: points and polygons (fanned
into triangles), with DataArrays in ASCII, inline binary (base64) or zlib-compressed binary, and
the raw or base64 appended block. No VTK needed.

Binary layout (VTK's): each array is a header of UInt32 (or UInt64, header_type) numbers, then the
data. Uncompressed: [bytes] + data. zlib: [blocks, block size, last block size, each block's
compressed size...] + the compressed blocks. Inline, the header and the data are two base64
strings back to back when compressed, one string otherwise.
"""

from __future__ import annotations

import base64
import zlib

import numpy as np


class VtpError(ValueError):
    """A .vtp file that cannot be read; the message names the file and the array."""


TYPES = {"Float32": "<f4", "Float64": "<f8", "Int8": "<i1", "UInt8": "<u1", "Int16": "<i2", "UInt16": "<u2",
         "Int32": "<i4", "UInt32": "<u4", "Int64": "<i8", "UInt64": "<u8"}


# zlib's largest expansion (deflate's limit is about 1032:1): a header that claims more data than its
# compressed bytes could inflate to is refused before anything is inflated.
MAX_ZLIB_RATIO = 1032


def _b64(text: str) -> bytes:
    return base64.b64decode("".join(text.split()))


def _where(file: str, el) -> str:
    return f"{file}:{getattr(el, '_line', '?')}:{getattr(el, '_column', '?')}: DataArray '{el.get('Name', '')}'"


def _fits(count: int, min_bytes: float, remaining: int, where: str, what: str) -> None:
    """VtpError unless `count` items of at least `min_bytes` bytes each fit in `remaining` bytes."""
    if count < 0:
        raise VtpError(f"{where}: a negative number of {what} ({count})")
    if count * min_bytes > max(remaining, 0):
        raise VtpError(f"{where}: {count} {what} cannot fit in the {max(remaining, 0)} bytes left of the file")


def _decode_binary(raw_text: str, dtype, header: str, compressed: bool, where: str, need: int, what: str) -> np.ndarray:
    ht = np.dtype("<u8" if header == "UInt64" else "<u4")
    hs = ht.itemsize
    text = "".join(raw_text.split())
    if not compressed:
        return _raw(_b64(text), ht, dtype, where, need, what)
    # The header's own base64 string: 3 + blocks numbers, padded to whole 4-character groups.
    first = base64.b64decode(text[:((3 * hs + 2) // 3) * 4])
    blocks = int(np.frombuffer(first[:hs], ht)[0])
    _fits(blocks, 4 * hs / 3, len(text), where, "zlib blocks")
    head_len = ((hs * (3 + blocks) + 2) // 3) * 4
    head = np.frombuffer(base64.b64decode(text[:head_len]), ht)[:3 + blocks]
    data = base64.b64decode(text[head_len:])
    return _inflate(head, data, dtype, where, need, what)


def _raw(blob: bytes, ht, dtype, where: str, need: int, what: str) -> np.ndarray:
    """Uncompressed: [bytes] + data, the byte count checked against the values expected."""
    hs = ht.itemsize
    if len(blob) < hs:
        raise VtpError(f"{where}: the data is cut short")
    n = int(np.frombuffer(blob[:hs], ht)[0])
    if n != need * dtype.itemsize:
        raise VtpError(f"{where}: its header gives {n} bytes where {what} need {need * dtype.itemsize}")
    if len(blob) < hs + n:
        raise VtpError(f"{where}: the data is cut short ({len(blob) - hs} of {n} bytes)")
    return np.frombuffer(blob[hs:hs + n], dtype)


def _inflate(head, data: bytes, dtype, where: str, need: int, what: str) -> np.ndarray:
    """zlib: [blocks, block size, last block size, compressed sizes...] + blocks; each block inflated
    to at most the size its header gives, the sizes checked against the values expected first."""
    if len(head) < 3:
        raise VtpError(f"{where}: the zlib header is cut short")
    blocks, block, last = int(head[0]), int(head[1]), int(head[2])
    sizes = [int(s) for s in head[3:3 + blocks]]
    if len(sizes) != blocks:
        raise VtpError(f"{where}: the zlib header is cut short ({len(sizes)} of {blocks} block sizes)")
    expected = [block] * max(blocks - 1, 0) + ([last or block] if blocks else [])
    total = sum(expected)
    if total != need * dtype.itemsize:
        raise VtpError(f"{where}: its header gives {total} bytes where {what} need {need * dtype.itemsize}")
    _fits(total, 1.0 / MAX_ZLIB_RATIO, len(data), where, "inflated bytes")
    if sum(sizes) > len(data):
        raise VtpError(f"{where}: the zlib blocks are cut short ({len(data)} of {sum(sizes)} bytes)")
    out, pos = [], 0
    for s, e in zip(sizes, expected):
        inflater = zlib.decompressobj()
        try:
            chunk = inflater.decompress(data[pos:pos + s], e + 1)
        except zlib.error as exc:
            raise VtpError(f"{where}: a zlib block does not inflate ({exc})") from None
        if len(chunk) > e:
            raise VtpError(f"{where}: a zlib block inflates to more than the {e} bytes its header gives")
        if len(chunk) < e:
            raise VtpError(f"{where}: a zlib block inflates to {len(chunk)} bytes, its header gives {e}")
        out.append(chunk)
        pos += s
    return np.frombuffer(b"".join(out), dtype)


def _ascii(el, file: str, dtype, where: str, need: int, what: str) -> np.ndarray:
    text = el.text or ""
    words = text.split()
    if len(words) != need:
        raise VtpError(f"{where}: {len(words)} values where {what} need {need}")
    try:
        v = np.array(words, dtype=float)
    except ValueError:
        raise VtpError(f"{where}: not numbers") from None
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        import re
        m = next(m for k, m in enumerate(re.finditer(r"\S+", text)) if k == bad[0])
        line, column = getattr(el, "_text_at", (getattr(el, "_line", 0), 1))
        before = text[:m.start()]
        if "\n" in before:
            line, column = line + before.count("\n"), m.start() - before.rfind("\n")
        else:
            column += m.start()
        raise VtpError(f"{file}:{line}:{column}: DataArray '{el.get('Name', '')}': '{m.group()}' is not a finite number")
    if dtype.kind in "iu":
        if np.any(v != np.floor(v)):
            raise VtpError(f"{where}: not whole numbers")
        return v.astype(np.int64)
    return v


def _array(el, file: str, header: str, compressed: bool, appended: bytes | None, appended_encoding: str,
           need: int, what: str) -> np.ndarray:
    """The values of a DataArray: exactly `need` of them (`what` says whose), finite; integer types
    as int64 (never wrapped), real types as float64."""
    where = _where(file, el)
    t = el.get("type")
    if t not in TYPES:
        raise VtpError(f"{where}: type '{t}' is not supported")
    dtype = np.dtype(TYPES[t])
    fmt = el.get("format", "ascii")
    if fmt == "ascii":
        return _ascii(el, file, dtype, where, need, what)
    if fmt == "binary":
        try:
            v = _decode_binary(el.text or "", dtype, header, compressed, where, need, what)
        except (ValueError, IndexError) as exc:  # binascii.Error is a ValueError
            if isinstance(exc, VtpError):
                raise
            raise VtpError(f"{where}: its binary data is corrupt ({exc})") from None
    elif fmt == "appended":
        try:
            v = _appended(el, dtype, header, compressed, appended, appended_encoding, where, need, what)
        except (ValueError, IndexError) as exc:
            if isinstance(exc, VtpError):
                raise
            raise VtpError(f"{where}: its appended data is corrupt or cut short ({exc})") from None
    else:
        raise VtpError(f"{where}: format '{fmt}' is not supported")
    if dtype.kind in "iu":
        return v.astype(np.int64)
    v = v.astype(np.float64)
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise VtpError(f"{where}: value {bad[0] + 1} is not a finite number")
    return v


def _appended(el, dtype, header, compressed, appended, appended_encoding, where, need, what):
    """An array in the raw AppendedData block at the element's offset."""
    if appended is None:
        raise VtpError(f"{where}: format 'appended' but the file has no AppendedData")
    if appended_encoding == "base64":
        raise VtpError(f"{where}: base64 AppendedData is not supported; save the mesh with raw or inline data")
    ht = np.dtype("<u8" if header == "UInt64" else "<u4")
    hs = ht.itemsize
    blob = appended[int(el.get("offset", "0")):]
    if not compressed:
        return _raw(blob, ht, dtype, where, need, what)
    blocks = int(np.frombuffer(blob[:hs], ht)[0])
    _fits(blocks, hs, len(blob), where, "zlib blocks")
    head = np.frombuffer(blob[:hs * (3 + blocks)], ht)
    return _inflate(head, blob[hs * (3 + blocks):], dtype, where, need, what)


def _count(file: str, piece, name: str, default: str | None = None) -> int:
    text = piece.get(name, default)
    where = f"{file}:{getattr(piece, '_line', '?')}"
    if text is None:
        raise VtpError(f"{where}: the Piece has no {name}")
    try:
        n = int(text)
    except ValueError:
        raise VtpError(f"{where}: {name} '{text}' is not a whole number") from None
    if n < 0:
        raise VtpError(f"{where}: {name} is negative ({n})")
    return n


def read_vtp(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 [n, 3], triangles int32 [m, 3]) of a .vtp file's first piece. VtpError
    names the file, line (and column) of anything malformed: counts its data cannot hold, zlib blocks
    that inflate past their header's sizes, non-finite coordinates, polygons naming no point."""
    from .osim import parse_xml
    try:
        with open(path, "rb") as f:
            content = f.read()
    except OSError as exc:
        raise VtpError(f"{path}: {exc.strerror}") from None
    appended, encoding = None, "raw"
    marker = content.find(b"<AppendedData")
    if marker >= 0:  # raw bytes may not be valid XML text: cut them out before parsing
        start = content.find(b"_", marker) + 1
        end = content.rfind(b"</AppendedData>")
        appended = content[start:end]
        tag_end = content.find(b">", marker)
        encoding = "base64" if b'encoding="base64"' in content[marker:tag_end] else "raw"
        content = content[:marker] + b"</VTKFile>"
    root = parse_xml(path, VtpError, content)
    if root.tag != "VTKFile" or root.get("type") != "PolyData":
        raise VtpError(f"{path}: not a VTK PolyData file")
    header = root.get("header_type", "UInt32")
    if root.get("byte_order", "LittleEndian") != "LittleEndian":
        raise VtpError(f"{path}: byte order '{root.get('byte_order')}' is not supported (LittleEndian is)")
    compressed = root.get("compressor", "") != ""
    if compressed and "ZLib" not in root.get("compressor", ""):
        raise VtpError(f"{path}: compressor '{root.get('compressor')}' is not supported (zlib is)")
    piece = root.find("PolyData/Piece")
    if piece is None:
        raise VtpError(f"{path}: no PolyData Piece")
    pts = piece.find("Points/DataArray")
    if pts is None:
        raise VtpError(f"{path}: no Points")
    n = _count(path, piece, "NumberOfPoints")
    V = _array(pts, path, header, compressed, appended, encoding, 3 * n, f"{n} points").reshape(n, 3)
    tris = []
    for kind in ("Polys", "Strips"):
        el = piece.find(kind)
        cells = _count(path, piece, f"NumberOf{kind}", "0")
        if el is None or cells == 0:
            continue
        arrays = {a.get("Name"): a for a in el.findall("DataArray")}
        if "connectivity" not in arrays or "offsets" not in arrays:
            raise VtpError(f"{path}:{getattr(el, '_line', '?')}: {kind} without connectivity and offsets")
        offs = _array(arrays["offsets"], path, header, compressed, appended, encoding, cells, f"{cells} {kind.lower()}")
        if np.any(np.diff(offs) < 0) or offs[0] < 0:
            raise VtpError(f"{_where(path, arrays['offsets'])}: the {kind} offsets do not rise from 0")
        size = int(offs[-1])
        conn = _array(arrays["connectivity"], path, header, compressed, appended, encoding, size,
                      f"{kind.lower()} ending at offset {size}")
        bad = np.flatnonzero((conn < 0) | (conn >= n))
        if bad.size:
            raise VtpError(f"{_where(path, arrays['connectivity'])}: entry {bad[0] + 1} names point {conn[bad[0]]} "
                           f"(of {n} points)")
        start = 0
        for end in offs:
            idx = conn[start:end]
            if kind == "Polys":
                tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
            else:
                tris += [(idx[k], idx[k + 1], idx[k + 2]) if k % 2 == 0 else (idx[k + 1], idx[k], idx[k + 2])
                         for k in range(len(idx) - 2)]
            start = end
    F = np.array(tris, dtype=np.int64).reshape(-1, 3).astype(np.int32)
    return V, F
