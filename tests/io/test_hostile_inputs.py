"""Readers that cannot crash or run away (issue 18): hostile files, each crafted here and small, end in
a named error naming the file and line (and column), quickly and in little memory; out-of-range
indices from Python are refused by argument and row; Blender never builds a mesh that its own
validation would change without saying so.

The files that once ran away (huge headers, a zlib bomb) are read in a fresh Python, so that the
test measures that process alone: its wall time and the growth of its peak RSS (ru_maxrss) are
bounds against a runaway, not timings."""

import json
import math
import struct
import subprocess
import sys
import textwrap
import zlib

import numpy as np
import pytest

import musclerig_native as native
from musclerig import osim
from musclerig.vtp import VtpError, read_vtp

# Bounds of a refused file: well over what a check costs, well under what the runaways took
# (58 s, 2 GB and more).
SECONDS = 5.0
RSS_MB = 100.0


def bounded(code: str, timeout: float = 60.0) -> dict:
    """Runs `code` (which may raise) in a fresh Python; the exception's type and message, its wall
    time and its peak-RSS growth in MB."""
    script = textwrap.dedent("""
        import json, resource, time
        import musclerig_native as native
        from musclerig import osim, vtp
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t = time.perf_counter()
        out = {}
        try:
        {code}
        except Exception as exc:
            out.update(error=type(exc).__name__, message=str(exc))
        out["seconds"] = time.perf_counter() - t
        out["rss_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024.0
        print(json.dumps(out))
    """).replace("{code}", textwrap.indent(textwrap.dedent(code), "    "))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def refused(result: dict, error: str, *fragments: str) -> None:
    assert result.get("error") == error, result
    for f in fragments:
        assert f in result["message"], result
    assert result["seconds"] < SECONDS and result["rss_mb"] < RSS_MB, result


def parse_error(path, fn=native.read_mesh):
    with pytest.raises(native.ParseError) as info:
        fn(str(path))
    return info.value


# ---- Open Inventor: an index that overflowed past the check -----------------------------------------

IV_OVERFLOW = ("#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }\n"
               "Coordinate3 { point [ 0 0 1 ] }\nIndexedFaceSet { coordIndex [ 0,\n 2147483647, 0, -1 ] }\n")


def test_an_iv_index_past_the_second_point_block_is_refused_at_its_line(tmp_path):
    (tmp_path / "over.iv").write_text(IV_OVERFLOW)
    e = parse_error(tmp_path / "over.iv")
    assert (e.file, e.line, e.column) == (str(tmp_path / "over.iv"), 5, 2)
    assert "out of range" in e.message and "2147483647" in e.message


# ---- nested blocks: bounded depth --------------------------------------------------------------------

def test_a_template_nested_too_deep_is_refused_not_a_stack_overflow(tmp_path):
    deep = "BODY{\n" + "A{ " * 100000 + "}" * 100000 + "\n}\n"
    with pytest.raises(native.ParseError) as info:
        native.parse_template(deep, "deep.tpl")
    e = info.value
    assert e.file == "deep.tpl" and e.line == 2 and "nested deeper than 64" in e.message
    # Through a .M file: its skeleton's template.
    from musclerig.model import load_model
    (tmp_path / "deep.tpl").write_text(deep)
    (tmp_path / "m.M").write_text('inst skeleton 1 { template "deep.tpl" , } ;\n')
    with pytest.raises(native.MuscleRigError, match=r"deep.tpl:2:\d+: .*nested deeper than 64"):
        load_model(str(tmp_path / "m.M"))


# ---- indices from Python -------------------------------------------------------------------------------

V4 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float64)
F4 = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]], np.int32)


@pytest.mark.parametrize("bad", [4, -1, 2 ** 31 - 1])
@pytest.mark.parametrize("call", [
    lambda F: native.mesh_volume(V4, F),
    lambda F: native.principal_axis(V4, F),
    lambda F: native.resample(V4, F, 4, 4, [0, 0, -1], [0, 0, 2], 0.0, "m"),
    lambda F: native.validate_closed_mesh(V4, F, "m"),
    lambda F: native.mesh_self_intersections(V4, F),
    lambda F: native.write_obj("/dev/null", V4, F),
    lambda F: native.check_mesh(V4, F, "m"),
], ids=["mesh_volume", "principal_axis", "resample", "validate_closed_mesh", "mesh_self_intersections", "write_obj",
        "check_mesh"])
def test_face_indices_out_of_range_from_python_are_named_by_row(call, bad):
    F = F4.copy()
    F[2, 1] = bad
    with pytest.raises(ValueError, match=rf"faces: row 2 names vertex {bad}, " + ("a negative" if bad < 0 else "out of range for 4 vertices")):
        call(F)


def test_node_and_frame_indices_from_python_are_checked():
    grid = native.resample(*native.ellipsoid(10, 10, 30, 8, 10), 6, 6, [0, 0, -30], [0, 0, 30], 0.0, "e")
    p = native.MuscleParams()
    p.slices, p.points = 6, 6
    m = native.Muscle(grid, p, "m")
    O = np.zeros((1, 3))
    R = np.eye(3)[None]
    with pytest.raises(ValueError, match=r"node 99999 is out of range"):
        native.bind_zonal(m, O, R, 0, [0, 99999], 1.0)
    with pytest.raises(ValueError, match=r"frame.*5"):
        native.bind_zonal(m, O, R, 5, [0], 1.0)


def test_ray_arrays_from_python_must_agree():
    with pytest.raises(ValueError, match=r"ray directions: 1 rows for 5 ray origins"):
        native.skin_cast_rays([], np.zeros((1, 3)), np.eye(3)[None], 0.5, np.zeros((5, 3)), np.zeros((1, 3)), 100.0)


def test_mesh_edge_report_refuses_negative_indices():
    with pytest.raises(ValueError, match=r"faces: row 0"):
        native.mesh_edge_report(np.array([[0, -5, 1]], np.int32))


# ---- element counts against the bytes that could hold them -------------------------------------------

HUGE = {
    "vertices.off": b"OFF\n2000000000 1 0\n0 0 0\n",
    "corners.off": b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n1000000000 0 1 2\n",
    "faces.off": b"OFF\n3 2000000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    "vertices.ply": b"ply\nformat ascii 1.0\nelement vertex 2000000000\nproperty float x\nproperty float y\n"
                    b"property float z\nend_header\n0 0 0\n",
    "binary.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\n"
                  b"property float y\nproperty float z\nend_header\n" + bytes(12),
    "corners.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   b"property float z\nelement face 1\nproperty list int int vertex_indices\nend_header\n" + bytes(36)
                   + struct.pack("<i", 1000000000) + bytes(12),
    "facets.stl": b"x" * 80 + struct.pack("<I", 2000000000) + bytes(50),
}


@pytest.mark.parametrize("name", sorted(HUGE))
def test_huge_counts_are_refused_before_allocating(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(HUGE[name])
    r = bounded(f"native.read_mesh({str(path)!r})")
    refused(r, "ParseError", str(path), "the file")
    assert not r["message"].startswith(f"{path}:0:"), r  # names the line where the count is written


def test_a_vtp_zlib_bomb_is_refused_by_its_header(tmp_path):
    # The header says 1 block of 36 bytes (three points); the block inflates to 256 MB.
    bomb = zlib.compress(bytes(256 << 20), 9)
    head = struct.pack("<4I", 1, 36, 36, len(bomb))
    xml = (b'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
           b'header_type="UInt32" compressor="vtkZLibDataCompressor"><PolyData><Piece NumberOfPoints="3" '
           b'NumberOfPolys="0">\n<Points><DataArray type="Float32" Name="Points" NumberOfComponents="3" '
           b'format="appended" offset="0"/></Points></Piece></PolyData>'
           b'<AppendedData encoding="raw">_' + head + bomb + b"</AppendedData></VTKFile>")
    path = tmp_path / "bomb.vtp"
    path.write_bytes(xml)
    r = bounded(f"vtp.read_vtp({str(path)!r})")
    refused(r, "VtpError", f"{path}:3:", "Points", "inflates to more than")
    # A header that claims more than its points need is refused too, before inflating.
    head = struct.pack("<4I", 1, 1 << 30, 1 << 30, len(bomb))
    path.write_bytes(xml.replace(struct.pack("<4I", 1, 36, 36, len(bomb)), head))
    refused(bounded(f"vtp.read_vtp({str(path)!r})"), "VtpError", "Points", "3 points")


def test_an_osim_of_nested_elements_is_refused_by_depth(tmp_path):
    path = tmp_path / "nest.osim"
    path.write_text('<OpenSimDocument Version="40000"><Model name="m">\n' + "<a>" * 200000 + "</a>" * 200000 +
                    "</Model></OpenSimDocument>")
    refused(bounded(f"osim.read_model({str(path)!r})"), "OsimError", f"{path}:2:", "nested deeper than")


def test_an_osim_model_without_bodies_is_refused(tmp_path):
    path = tmp_path / "empty.osim"
    path.write_text('<OpenSimDocument Version="40000"><Model name="m"><BodySet><objects/></BodySet></Model>'
                    "</OpenSimDocument>")
    with pytest.raises(osim.OsimError, match=r"empty.osim.*model 'm' has no bodies"):
        osim.read_model(str(path))


# ---- non-finite numbers -----------------------------------------------------------------------------

@pytest.mark.parametrize("name,text,line,column", [
    ("nan.obj", "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", 2, 5),
    ("inf.obj", "v 0 0 0\nv 1 0 0\nv 0 1 1e999\nf 1 2 3\n", 3, 7),
    ("nan.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 -inf 0\n3 0 1 2\n", 5, 3),
    ("nan.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 NaN\n0 1 0\n3 0 1 2\n",
     11, 5),
    ("nan.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex nan 1 0\nendloop\n"
                "endfacet\nendsolid s\n", 6, 8),
    ("nan.iv", "#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 0 0,\n 0 nan 0 ] }\n"
               "IndexedFaceSet { coordIndex [ 0, 1, 2, -1 ] }\n", 3, 4),
])
def test_non_finite_mesh_numbers_are_refused_where_they_stand(tmp_path, name, text, line, column):
    (tmp_path / name).write_text(text)
    e = parse_error(tmp_path / name)
    assert (e.line, e.column) == (line, column), str(e)
    assert "not a finite number" in e.message, str(e)


def test_a_binary_stl_with_nan_names_its_facet(tmp_path):
    facet = struct.pack("<12f", 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0) + bytes(2)
    bad = struct.pack("<12f", 0, 0, 1, 0, 0, 0, 1, 0, 0, math.nan, 1, 0) + bytes(2)
    (tmp_path / "b.stl").write_bytes(bytes(80) + struct.pack("<I", 2) + facet + bad)
    e = parse_error(tmp_path / "b.stl")
    assert "facet 2" in e.message and "not a finite number" in e.message, str(e)


def test_non_finite_vtp_points_are_refused_at_their_line_and_column(tmp_path):
    path = tmp_path / "nan.vtp"
    path.write_text('<VTKFile type="PolyData" byte_order="LittleEndian">\n<PolyData><Piece NumberOfPoints="3" '
                    'NumberOfPolys="1">\n<Points>\n  <DataArray type="Float32" Name="Points" NumberOfComponents="3" '
                    'format="ascii">0 0 0 1 0 0\n 0 nan 0</DataArray></Points>\n<Polys><DataArray type="Int32" '
                    'Name="connectivity" format="ascii">0 1 2</DataArray><DataArray type="Int32" Name="offsets" '
                    'format="ascii">3</DataArray></Polys></Piece></PolyData></VTKFile>')
    with pytest.raises(VtpError, match=rf"{path}:5:4: DataArray 'Points': 'nan' is not a finite number"):
        read_vtp(str(path))
    binary = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, math.inf, 0)
    import base64
    text = base64.b64encode(struct.pack("<I", len(binary)) + binary).decode()
    path.write_text(path.read_text().replace('format="ascii">0 0 0 1 0 0\n 0 nan 0', f'format="binary">{text}'))
    with pytest.raises(VtpError, match=rf"{path}:4:\d+: DataArray 'Points': value 8 is not a finite number"):
        read_vtp(str(path))


def test_non_finite_motion_values_are_refused_at_their_line_and_column(tmp_path):
    mot = tmp_path / "walk.mot"
    mot.write_text("Coordinates\ninDegrees=no\nendheader\ntime\tq\n0\t0.1\n0.01\tnan\n")
    with pytest.raises(osim.OsimError, match=rf"{mot}:6:6: 'nan' is not a finite number"):
        osim.read_motion(str(mot))
    sto = tmp_path / "walk.sto"
    sto.write_text("version=1\nendheader\ntime /jointset/j/q/value\n0 inf\n")
    with pytest.raises(osim.OsimError, match=rf"{sto}:4:3: 'inf' is not a finite number"):
        osim.read_motion(str(sto))


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "NaN"])
def test_non_finite_model_and_mms_numbers_are_refused(value):
    with pytest.raises(native.ParseError) as info:
        native.parse_model_file(f"inst skeleton 1 {{\n  high {value} , }} ;", "m.M")
    assert (info.value.line, info.value.column) == (2, 8) and "finite" in info.value.message
    with pytest.raises(native.ParseError) as info:
        native.parse_mms(f".IV FILE NAME = a.iv\nTOTAL MASS = {value}\n", "m.mms")
    assert info.value.line == 2 and "finite" in info.value.message


# ---- face indices out of range in files --------------------------------------------------------------

def test_vtp_indices_past_int32_are_refused_not_wrapped(tmp_path):
    from test_vtp import write
    path = tmp_path / "wrap.vtp"
    write(path, "ascii")
    text = path.read_text().replace('type="Int32" Name="connectivity"', 'type="Int64" Name="connectivity"')
    path.write_text(text.replace(">0 2 1 0", f">0 {2 ** 32 + 2} 1 0", 1))
    with pytest.raises(VtpError, match=rf"{path}:\d+:\d+: .*connectivity.* point {2 ** 32 + 2} .*4 points"):
        read_vtp(str(path))


@pytest.mark.parametrize("name,text,line,column", [
    ("far.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 999999\n", 4, 7),
    ("neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 -7 3\n", 4, 5),
    ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4, 3),
    ("far.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", 6, 7),
    ("far.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -2\n",
     13, 7),
])
def test_face_indices_out_of_range_in_files_are_refused(tmp_path, name, text, line, column):
    (tmp_path / name).write_text(text)
    e = parse_error(tmp_path / name)
    assert (e.line, e.column) == (line, column), str(e)
    assert "out of range" in e.message or "no vertex" in e.message, str(e)


def test_good_meshes_of_every_format_still_read(tmp_path):
    """The readers keep reading what they read: polygons fanned, OBJ's slashes and negative indices,
    PLY in ASCII and both binary byte orders, STL's shared corners merged."""
    quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2//1 3/1 -1\n"
    (tmp_path / "q.obj").write_text("# a quad\n" + quad)
    V, F = native.read_mesh(str(tmp_path / "q.obj"))
    assert V.shape == (4, 3) and F.tolist() == [[0, 1, 2], [0, 2, 3]]
    (tmp_path / "q.off").write_text("OFF\n# quad\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    V2, F2 = native.read_mesh(str(tmp_path / "q.off"))
    assert np.array_equal(V, V2) and np.array_equal(F, F2)
    header = ("ply\nformat {fmt} 1.0\ncomment q\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\n"
              "end_header\n")
    (tmp_path / "a.ply").write_text(header.format(fmt="ascii") + "0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n4 0 1 2 3\n")
    for order, e in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
        body = b"".join(struct.pack(e + "fffB", *p, 1) for p in V.tolist()) + struct.pack(e + "B4i", 4, 0, 1, 2, 3)
        (tmp_path / f"{order}.ply").write_bytes(header.format(fmt=order).encode() + body)
    for name in ("a.ply", "binary_little_endian.ply", "binary_big_endian.ply"):
        V3, F3 = native.read_mesh(str(tmp_path / name))
        assert np.array_equal(V, V3) and np.array_equal(F, F3), name
    tris = [((0, 0, 0), (1, 0, 0), (1, 1, 0)), ((0, 0, 0), (1, 1, 0), (0, 1, 0))]
    ascii_stl = "solid q\n" + "".join("facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in t)
                                      + "endloop\nendfacet\n" for t in tris) + "endsolid q\n"
    (tmp_path / "a.stl").write_text(ascii_stl)
    (tmp_path / "b.stl").write_bytes(b"solid but binary".ljust(80) + struct.pack("<I", 2) + b"".join(
        struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *p) for p in t) + bytes(2) for t in tris))
    for name in ("a.stl", "b.stl"):
        V4_, F4_ = native.read_mesh(str(tmp_path / name))
        assert len(V4_) == 4 and len(F4_) == 2, name
        assert np.array_equal(V4_[F4_].reshape(-1, 3), np.array(tris, np.float32).reshape(-1, 3)), name


# ---- Blender: no mesh built that Mesh.validate() would change, unsaid ----------------------------------

@pytest.fixture
def blender_addon(request):
    pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")
    return request.getfixturevalue("addon")


def test_a_model_file_with_a_hostile_bone_imports_with_warnings_not_a_crash(blender_addon, tmp_path):
    import bpy
    from addon.io import model_io
    (tmp_path / "over.iv").write_text(IV_OVERFLOW)
    # A bone with a triangle twice and a degenerate one: they draw nothing and are left out before
    # building, so Blender's validation has nothing to change.
    (tmp_path / "twice.obj").write_text("v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"
                                        "f 1 2 4\nf 1 1 2\n")
    (tmp_path / "m.M").write_text(
        'inst bone 1 { name "over" , parent joint r_elbow_flexion , file "over.iv" , } ;\n'
        'inst bone 2 { name "twice" , parent joint r_elbow_flexion , file "twice.obj" , } ;\n')
    warnings = model_io.import_model(bpy.context, str(tmp_path / "m.M"))
    over = [w for w in warnings if "'over'" in w]
    assert over and "over.iv:5:2:" in over[0] and "out of range" in over[0], warnings
    assert "over" not in bpy.data.objects
    me = bpy.data.objects["twice"].data
    assert len(me.polygons) == 4 and not me.validate(verbose=False)  # what was built is what Blender keeps


def test_meshes_are_checked_before_building_and_what_validation_changes_is_said(blender_addon, monkeypatch):
    import bpy
    from addon.io import model_io, osim_import
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float64)
    with pytest.raises(ValueError, match=r"'femur'.*faces: row 0 .*7"):
        osim_import._mesh("femur", V, np.array([[0, 1, 7]], np.int32), [])
    warnings = []
    me = osim_import._mesh("pelvis", V, np.array([[0, 1, 2], [0, 0, 1], [2, 1, 0]], np.int32), warnings)
    assert len(me.polygons) == 1 and not me.validate(verbose=False) and warnings == []
    # Were a mesh to reach Blender that its validation changes, the import says so by name.
    monkeypatch.setattr(native, "check_mesh", lambda V, F, name: F)
    me = osim_import._mesh("pelvis", V, np.array([[0, 1, 2], [0, 0, 1]], np.int32), warnings)
    assert len(me.polygons) == 1 and warnings and "mesh 'pelvis'" in warnings[0], warnings
    warnings = []
    obj = model_io._mesh_object("rib", V, np.array([[0, 1, 2], [0, 1, 2]], np.int32), bpy.context.collection,
                                warnings, "bone 'rib'")
    assert len(obj.data.polygons) == 1 and warnings and "bone 'rib'" in warnings[0] and "'rib'" in warnings[0]
    assert "validation changed it" in warnings[0]


# ---- fuzz findings (docs/fuzzing.md): each was an exception other than the reader's or a bad read --

FUZZ = __import__("pathlib").Path(__file__).resolve().parents[2] / "native" / "fuzz" / "seeds"


def _pl_model():
    """Ground and a body on a pin whose angle is a piecewise linear function of coordinate 0 (the
    model of osim-2.py); coordinate 1 is coupled to 0 by a linear function of slope 0."""
    I = np.eye(4)
    return {"body_count": 2,
            "functions": [{"kind": 3, "a": 0.0, "b": 0.0, "x": [0.0, 1.0], "y": [0.0, 1.0], "cb": None, "cc": None,
                           "cd": None, "inner": -1},
                          {"kind": 1, "a": 0.0, "b": 1.0, "x": None, "y": None, "cb": None, "cc": None, "cd": None,
                           "inner": -1}],
            "joints": [{"parent": 0, "X_PF": I, "X_MB": I, "axes": []},
                       {"parent": 0, "X_PF": I, "X_MB": I, "axes": [(True, np.array([0, 0, 1.0]), 0, 0)]}],
            "couplers": [(1, 0, 1)], "defaults": [0.0, 0.0], "wraps": [],
            "muscles": [{"name": "m", "points": [
                {"body": 0, "local": np.zeros(3), "condition": -1, "lo": 0.0, "hi": 0.0, "moving": False,
                 "coordinates": [-1, -1, -1], "functions": [-1, -1, -1]},
                {"body": 1, "local": np.array([0.1, 0, 0]), "condition": -1, "lo": 0.0, "hi": 0.0, "moving": False,
                 "coordinates": [-1, -1, -1], "functions": [-1, -1, -1]}], "wraps": []}]}


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("call", [
    lambda m, q: m.resolve(q), lambda m, q: m.body_frames(q), lambda m, q: m.lengths(q),
    lambda m, q: m.shown_points(0, q), lambda m, q: m.polyline(0, q),
    lambda m, q: native.osim_moment_arms(m, q, 0),
], ids=["resolve", "body_frames", "lengths", "shown_points", "polyline", "osim_moment_arms"])
def test_osim_coordinate_values_must_be_finite(call, value):
    """osim-2: body_frames([nan]) evaluated the piecewise linear function at NaN and read past its
    table; every entry point taking coordinate values refuses a non-finite one by name."""
    m = native.build_osim_model(_pl_model())
    call(m, np.array([0.5, 0.0]))
    with pytest.raises(native.ValidationError, match=r"values\[0\] \(coordinate 0\) is (NaN|infinite)"):
        call(m, np.array([value, 0.0]))


def test_osim_non_finite_defaults_and_steps_are_refused():
    d = _pl_model()
    d["defaults"] = [math.nan, 0.0]
    with pytest.raises(native.ValidationError, match=r"default of coordinate 0 is not finite"):
        native.build_osim_model(d)
    m = native.build_osim_model(_pl_model())
    for step in (0.0, -1e-6, math.nan, math.inf):
        with pytest.raises(native.ValidationError, match=r"step must be a positive finite number"):
            native.osim_moment_arms(m, np.array([0.5, 0.0]), 0, step)


def test_osim_couplers_that_make_non_finite_values_are_refused():
    """A coupler's function that turns a finite value into an infinite one (slope 1e300 at 1e300)
    is refused by resolve, not carried on as NaN (0 * inf) by the next."""
    d = _pl_model()
    d["functions"][1]["a"] = 1e300
    m = native.build_osim_model(d)
    with pytest.raises(native.ValidationError, match=r"coupler 0 makes coordinate 1"):
        m.resolve(np.array([1e300, 0.0]))
    with pytest.raises(native.ValidationError, match=r"coupler 0 makes coordinate 1"):
        native.osim_moment_arms(m, np.array([1e300, 0.0]), 0)


@pytest.mark.parametrize("section,fix", [
    ("axes", lambda d: d["joints"][1].__setitem__("axes", [(True, np.array([0, 0, 1.0]))])),
    ("couplers", lambda d: d.__setitem__("couplers", [(1, 0)])),
    ("wraps", lambda d: d["muscles"][0].__setitem__("wraps", [(0,)])),
])
def test_osim_description_tuples_that_are_too_short_are_refused_by_name(section, fix):
    """bindings-2: a description tuple too short raised IndexError from t[k]."""
    d = _pl_model()
    fix(d)
    with pytest.raises(native.ValidationError, match={
            "axes": r"joint 1's axis 0 \(rotation, axis, coordinate, function\) has 2 items, not 4",
            "couplers": r"coupler 0 \(dependent, independent, function\) has 2 items, not 3",
            "wraps": r"muscle 'm': wrap 0 \(object, start, end, method\) has 1 items, not 4"}[section]):
        native.build_osim_model(d)


@pytest.mark.parametrize("call", [
    lambda V: native.mesh_volume(V, F4), lambda V: native.validate_closed_mesh(V, F4, "m"),
    lambda V: native.write_obj("/dev/null", V, F4), lambda V: native.check_mesh(V, F4, "m"),
], ids=["mesh_volume", "validate_closed_mesh", "write_obj", "check_mesh"])
@pytest.mark.parametrize("V", [np.float64(1.0), np.zeros(3)], ids=["0-d", "1-d"])
def test_vertex_shapes_are_checked_before_their_rows_are_counted(call, V):
    """bindings-1: V.shape(0) of a 0-d array (IndexError) was read before the vertices' shape check."""
    with pytest.raises(native.ValidationError, match=r"vertices: expected an array of shape \(n, 3\)"):
        call(V)


@pytest.mark.parametrize("encoding,what", [("UTF-4", "unknown"), ("UTF-7", "multi-byte"), ("x" * 300, "unknown")])
def test_xml_declarations_naming_encodings_expat_cannot_read_are_refused(tmp_path, encoding, what):
    """osim_xml-1, -2: expat raised LookupError (an unknown encoding) or a plain ValueError (a
    multi-byte one) out of parse_xml, for .osim and .vtp alike."""
    head = f'<?xml version="1.0" encoding="{encoding}" ?>\n'
    path = tmp_path / "e.osim"
    path.write_text(head + '<OpenSimDocument Version="40000"><Model name="m"/></OpenSimDocument>\n')
    with pytest.raises(osim.OsimError, match=rf"e.osim:1: .*encoding") as info:
        osim.read_model(str(path))
    assert type(info.value) is osim.OsimError
    path = tmp_path / "e.vtp"
    path.write_text(head + '<VTKFile type="PolyData"><PolyData/></VTKFile>\n')
    with pytest.raises(VtpError, match=rf"e.vtp:1: .*encoding"):
        read_vtp(str(path))


@pytest.mark.parametrize("name", ["found-1", "found-2"])
def test_the_osim_xml_fuzz_findings_are_osim_errors(name):
    with pytest.raises(osim.OsimError):
        osim.read_model(str(FUZZ / "osim_xml" / name))


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_osim_resolve_in_python_refuses_non_finite_values_by_name(value):
    """The Python resolve (couplers evaluated in Python, before the native frames) refuses what the
    native bindings refuse: a non-finite coordinate, and a coupler that would make one."""
    model = osim.read_model(str(FUZZ.parents[2] / "tests" / "data" / "opensim" / "small" / "joints.osim"))
    with pytest.raises(osim.OsimError, match=r"coordinate 'free_rx' is (nan|inf), not a finite number"):
        osim.body_frames(model, {"free_rx": value})
    with pytest.raises(osim.OsimError, match=r"coordinate 'pin_angle' is"):
        osim.resolve(model, {"pin_angle": value})


def test_osim_resolve_in_python_refuses_a_coupler_that_makes_a_non_finite_value(monkeypatch):
    model = osim.read_model(str(FUZZ.parents[2] / "tests" / "data" / "opensim" / "small" / "joints.osim"))
    (c,) = osim.coupler_order(model)
    monkeypatch.setattr(c, "function", lambda v: v * 1e300)
    with pytest.raises(osim.OsimError, match=r"the coupler of 'universal_y' makes inf from 'pin_angle' = 1e\+300"):
        osim.resolve(model, {"pin_angle": 1e300})
