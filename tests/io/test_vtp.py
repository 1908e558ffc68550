"""OpenSim's bone meshes (.vtp): the same tetrahedron written in every encoding VTK uses (ASCII,
inline base64, zlib-compressed, raw appended, 32- and 64-bit headers) reads back the same; the
bundled gait2392 meshes read; bad files name what is wrong."""

import base64
import struct
import zlib

import numpy as np
import pytest

from musclerig.vtp import VtpError, read_vtp

from conftest import SHARED

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
CONN = np.array([0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2], np.int32)
OFFS = np.array([3, 6, 9, 12], np.int32)


def _binary(a: np.ndarray, header: str, compressed: bool) -> bytes:
    h = "Q" if header == "UInt64" else "I"
    data = a.tobytes()
    if not compressed:
        return struct.pack("<" + h, len(data)) + data, None
    block = zlib.compress(data)
    return struct.pack("<" + h * 4, 1, len(data), len(data), len(block)), block


def _array_xml(name, a, t, fmt, header, compressed, appended):
    if fmt == "ascii":
        body = " ".join(str(x) for x in a.ravel())
        return f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{3 if name == "Points" else 1}" format="ascii">{body}</DataArray>'
    head, block = _binary(a, header, compressed)
    if fmt == "binary":
        text = base64.b64encode(head).decode() + (base64.b64encode(block).decode() if block else "")
        return f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{3 if name == "Points" else 1}" format="binary">{text}</DataArray>'
    off = len(appended)
    appended += head + (block or b"")
    return (f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{3 if name == "Points" else 1}" '
            f'format="appended" offset="{off}"/>'), appended


def write(path, fmt, header="UInt32", compressed=False):
    appended = bytearray()
    parts = []
    for name, a, t in (("Points", V, "Float32"), ("connectivity", CONN, "Int32"), ("offsets", OFFS, "Int32")):
        x = _array_xml(name, a, t, fmt, header, compressed, appended)
        if isinstance(x, tuple):
            x, appended = x
        parts.append(x)
    comp = ' compressor="vtkZLibDataCompressor"' if compressed else ""
    xml = (f'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
           f'header_type="{header}"{comp}><PolyData><Piece NumberOfPoints="4" NumberOfPolys="4">'
           f'<Points>{parts[0]}</Points><Polys>{parts[1]}{parts[2]}</Polys></Piece></PolyData>')
    data = xml.encode()
    if fmt == "appended":
        data += b'<AppendedData encoding="raw">_' + bytes(appended) + b"</AppendedData>"
    data += b"</VTKFile>"
    path.write_bytes(data)


@pytest.mark.parametrize("fmt,header,compressed", [("ascii", "UInt32", False), ("binary", "UInt32", False),
                                                   ("binary", "UInt64", False), ("binary", "UInt32", True),
                                                   ("binary", "UInt64", True), ("appended", "UInt32", False),
                                                   ("appended", "UInt64", True)])
def test_every_encoding_reads_the_same_mesh(tmp_path, fmt, header, compressed):
    p = tmp_path / "t.vtp"
    write(p, fmt, header, compressed)
    Vr, F = read_vtp(str(p))
    assert np.array_equal(Vr, V.astype(np.float64))
    assert np.array_equal(F, CONN.reshape(-1, 3))


def test_the_gait2392_bone_meshes_read():
    geometry = SHARED / "data" / "opensim" / "Geometry"
    if not geometry.exists():
        pytest.skip("the OpenSim test data is not beside this checkout")
    V, F = read_vtp(str(geometry / "femur_r.vtp"))
    assert V.shape == (456, 3) and F.shape == (908, 3)
    assert 0.35 < V[:, 1].max() - V[:, 1].min() < 0.5  # a femur, in metres


def test_bad_files_say_what_is_wrong(tmp_path):
    p = tmp_path / "bad.vtp"
    p.write_text("<VTKFile type='UnstructuredGrid'></VTKFile>")
    with pytest.raises(VtpError, match="bad.vtp: not a VTK PolyData file"):
        read_vtp(str(p))
    write(p, "binary", compressed=True)
    p.write_bytes(p.read_bytes().replace(b'format="binary">', b'format="binary">AAAA', 1))
    with pytest.raises(VtpError, match="bad.vtp"):
        read_vtp(str(p))
    with pytest.raises(VtpError, match="missing.vtp"):
        read_vtp(str(tmp_path / "missing.vtp"))


def test_cut_short_big_endian_and_disordered_files_are_named(tmp_path):
    p = tmp_path / "cut.vtp"
    write(p, "appended", compressed=False)
    data = p.read_bytes()
    p.write_bytes(data[:data.index(b"</AppendedData>") - 20] + b"</AppendedData></VTKFile>")
    with pytest.raises(VtpError, match=r"cut.vtp:\d+:\d+: DataArray .* cut short"):
        read_vtp(str(p))
    write(p, "ascii")
    p.write_bytes(p.read_bytes().replace(b'byte_order="LittleEndian"', b'byte_order="BigEndian"'))
    with pytest.raises(VtpError, match="byte order 'BigEndian' is not supported"):
        read_vtp(str(p))
    write(p, "ascii")
    p.write_bytes(p.read_bytes().replace(b">3 6 9 12<", b">3 9 6 12<"))
    with pytest.raises(VtpError, match="offsets do not rise"):
        read_vtp(str(p))
