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
import xml.etree.ElementTree as ET
import zlib

import numpy as np


class VtpError(ValueError):
    """A .vtp file that cannot be read; the message names the file and the array."""


TYPES = {"Float32": "<f4", "Float64": "<f8", "Int8": "<i1", "UInt8": "<u1", "Int16": "<i2", "UInt16": "<u2",
         "Int32": "<i4", "UInt32": "<u4", "Int64": "<i8", "UInt64": "<u8"}


def _b64(text: str) -> bytes:
    return base64.b64decode("".join(text.split()))


def _decode_binary(raw_text: str, dtype, header: str, compressed: bool, where: str) -> np.ndarray:
    ht = np.dtype("<u8" if header == "UInt64" else "<u4")
    hs = ht.itemsize
    text = "".join(raw_text.split())
    if not compressed:
        blob = _b64(text)
        n = int(np.frombuffer(blob[:hs], ht)[0])
        return np.frombuffer(blob[hs:hs + n], dtype)
    # The header's own base64 string: 3 + blocks numbers, padded to whole 4-character groups.
    first = base64.b64decode(text[:((3 * hs + 2) // 3) * 4])
    blocks = int(np.frombuffer(first[:hs], ht)[0])
    head_len = ((hs * (3 + blocks) + 2) // 3) * 4
    head = np.frombuffer(base64.b64decode(text[:head_len]), ht)[:3 + blocks]
    data = base64.b64decode(text[head_len:])
    return _inflate(head, data, dtype, where)


def _inflate(head, data: bytes, dtype, where: str) -> np.ndarray:
    blocks = int(head[0])
    sizes = [int(s) for s in head[3:3 + blocks]]
    out, pos = [], 0
    for s in sizes:
        try:
            out.append(zlib.decompress(data[pos:pos + s]))
        except zlib.error as exc:
            raise VtpError(f"{where}: a zlib block does not inflate ({exc})") from None
        pos += s
    return np.frombuffer(b"".join(out), dtype)


def _array(el, file: str, header: str, compressed: bool, appended: bytes | None, appended_encoding: str):
    where = f"{file}: DataArray '{el.get('Name', '')}'"
    t = el.get("type")
    if t not in TYPES:
        raise VtpError(f"{where}: type '{t}' is not supported")
    dtype = np.dtype(TYPES[t])
    fmt = el.get("format", "ascii")
    if fmt == "ascii":
        try:
            return np.array((el.text or "").split(), dtype=float).astype(dtype)
        except ValueError:
            raise VtpError(f"{where}: not numbers") from None
    if fmt == "binary":
        try:
            return _decode_binary(el.text or "", dtype, header, compressed, where)
        except (ValueError, IndexError) as exc:  # binascii.Error is a ValueError
            if isinstance(exc, VtpError):
                raise
            raise VtpError(f"{where}: its binary data is corrupt ({exc})") from None
    if fmt == "appended":
        try:
            return _appended(el, dtype, header, compressed, appended, appended_encoding, where)
        except (ValueError, IndexError) as exc:
            if isinstance(exc, VtpError):
                raise
            raise VtpError(f"{where}: its appended data is corrupt or cut short ({exc})") from None
    raise VtpError(f"{where}: format '{fmt}' is not supported")


def _appended(el, dtype, header, compressed, appended, appended_encoding, where):
    """An array in the raw AppendedData block at the element's offset."""
    if appended is None:
        raise VtpError(f"{where}: format 'appended' but the file has no AppendedData")
    if appended_encoding == "base64":
        raise VtpError(f"{where}: base64 AppendedData is not supported; save the mesh with raw or inline data")
    ht = np.dtype("<u8" if header == "UInt64" else "<u4")
    hs = ht.itemsize
    blob = appended[int(el.get("offset", "0")):]
    if not compressed:
        n = int(np.frombuffer(blob[:hs], ht)[0])
        if len(blob) < hs + n:
            raise VtpError(f"{where}: the appended data is cut short")
        return np.frombuffer(blob[hs:hs + n], dtype)
    blocks = int(np.frombuffer(blob[:hs], ht)[0])
    head = np.frombuffer(blob[:hs * (3 + blocks)], ht)
    return _inflate(head, blob[hs * (3 + blocks):], dtype, where)


def read_vtp(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 [n, 3], triangles int32 [m, 3]) of a .vtp file's first piece."""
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
    try:
        root = ET.fromstring(content)
    except ET.ParseError as exc:
        raise VtpError(f"{path}: malformed XML: {exc}") from None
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
    V = _array(pts, path, header, compressed, appended, encoding).astype(np.float64)
    try:
        n = int(piece.get("NumberOfPoints", len(V) // 3))
    except ValueError:
        raise VtpError(f"{path}: NumberOfPoints '{piece.get('NumberOfPoints')}' is not a whole number") from None
    if V.size != 3 * n:
        raise VtpError(f"{path}: {V.size} point coordinates for {n} points")
    V = V.reshape(n, 3)
    tris = []
    for kind in ("Polys", "Strips"):
        el = piece.find(kind)
        if el is None or int(piece.get(f"NumberOf{kind}", "0")) == 0:
            continue
        arrays = {a.get("Name"): a for a in el.findall("DataArray")}
        if "connectivity" not in arrays or "offsets" not in arrays:
            raise VtpError(f"{path}: {kind} without connectivity and offsets")
        conn = _array(arrays["connectivity"], path, header, compressed, appended, encoding).astype(np.int64)
        offs = _array(arrays["offsets"], path, header, compressed, appended, encoding).astype(np.int64)
        if np.any(np.diff(offs) < 0) or (len(offs) and (offs[0] < 0 or offs[-1] > len(conn))):
            raise VtpError(f"{path}: the {kind} offsets do not rise through the connectivity")
        start = 0
        for end in offs:
            idx = conn[start:end]
            if kind == "Polys":
                tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
            else:
                tris += [(idx[k], idx[k + 1], idx[k + 2]) if k % 2 == 0 else (idx[k + 1], idx[k], idx[k + 2])
                         for k in range(len(idx) - 2)]
            start = end
    F = np.array(tris, dtype=np.int32).reshape(-1, 3)
    if F.size and (F.min() < 0 or F.max() >= n):
        raise VtpError(f"{path}: a polygon names a point that does not exist")
    return V, F
