"""Writes the fuzz targets' seed corpora, native/fuzz/seeds/<target>/ (docs/fuzzing.md), from
samples/, tests/data/ and tiny files written here. Deterministic: run it again and nothing changes.

    .venv/bin/python native/fuzz/make_seeds.py

Seeds must not crash their target (`make fuzz-smoke` runs each once); a seed left out because it
does crash is listed in EXCLUDED with its finding.
"""

from __future__ import annotations

import base64
import io
import os
import random
import struct
import sys
import zlib

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SEEDS = os.path.join(ROOT, "native", "fuzz", "seeds")

# target -> seed file names left out because they crash (see /tmp/fuzz_findings/README.txt at the time).
EXCLUDED: dict[str, list[str]] = {}


def _read(rel: str) -> bytes:
    with open(os.path.join(ROOT, rel), "rb") as f:
        return f.read()


TET_V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
TET_F = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)]
CUBE_V = [(x, y, z) for z in (0, 1) for y in (0, 1) for x in (0, 1)]
CUBE_Q = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]


def off() -> dict:
    tet = "OFF\n4 4 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in TET_V) + "".join(f"3 {a} {b} {c}\n" for a, b, c in TET_F)
    cube = ("OFF\n# a cube of quads\n8 6 12\n" + "".join(f"{x}.0 {y}.0 {z}.0\n" for x, y, z in CUBE_V)
            + "".join(f"4 {a} {b} {c} {d}\n" for a, b, c, d in CUBE_Q))
    coff = "COFF\n4 4 0\n" + "".join(f"{x} {y} {z} 255 0 0 255\n" for x, y, z in TET_V) + "".join(f"3 {a} {b} {c}\n" for a, b, c in TET_F)
    return {"tetrahedron.off": tet, "cube_quads.off": cube, "colour.off": coff}


def obj() -> dict:
    tet = "# tetrahedron\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in TET_V) + "".join(f"f {a+1} {b+1} {c+1}\n" for a, b, c in TET_F)
    cube = ("o cube\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in CUBE_V) + "vt 0 0\nvn 0 0 1\n"
            + "".join(f"f {a+1}/1/1 {b+1}/1/1 {c+1}/1/1 {d+1}/1/1\n" for a, b, c, d in CUBE_Q))
    neg = "".join(f"v {x} {y} {z}\n" for x, y, z in TET_V) + "".join(f"f {a-4} {b-4} {c-4}\n" for a, b, c in TET_F)
    return {"tetrahedron.obj": tet, "cube_quads.obj": cube, "negative_indices.obj": neg}


def ply() -> dict:
    head = "ply\nformat {fmt} 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n" \
           "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
    asc = head.format(fmt="ascii") + "".join(f"{x} {y} {z}\n" for x, y, z in TET_V) + "".join(f"3 {a} {b} {c}\n" for a, b, c in TET_F)
    le = head.format(fmt="binary_little_endian").encode()
    le += b"".join(struct.pack("<3f", *v) for v in TET_V) + b"".join(struct.pack("<B3i", 3, *f) for f in TET_F)
    be = head.format(fmt="binary_big_endian").encode()
    be += b"".join(struct.pack(">3f", *v) for v in TET_V) + b"".join(struct.pack(">B3i", 3, *f) for f in TET_F)
    return {"tetrahedron_ascii.ply": asc, "tetrahedron_le.ply": le, "tetrahedron_be.ply": be}


def stl() -> dict:
    asc = "solid tet\n"
    for f in TET_F:
        asc += "  facet normal 0 0 0\n    outer loop\n" + "".join(
            "      vertex {} {} {}\n".format(*TET_V[i]) for i in f) + "    endloop\n  endfacet\n"
    asc += "endsolid tet\n"
    binary = b"binary tetrahedron".ljust(80, b" ") + struct.pack("<I", len(TET_F))
    for f in TET_F:
        binary += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *TET_V[i]) for i in f) + b"\0\0"
    return {"tetrahedron_ascii.stl": asc, "tetrahedron_binary.stl": binary}


def iv() -> dict:
    pts = ",\n".join(f"      {x} {y} {z}" for x, y, z in TET_V)
    idx = ",\n".join(f"      {a}, {b}, {c}, -1" for a, b, c in TET_F)
    tet = (f"#Inventor V2.1 ascii\n\nSeparator {{\n  Coordinate3 {{\n    point [\n{pts}\n    ]\n  }}\n"
           f"  IndexedFaceSet {{\n    coordIndex [\n{idx}\n    ]\n  }}\n}}\n")
    # The sample's first rings (its header and syntax, cut short to keep the seed small).
    text = _read("samples/muscles/triceps_longhead.iv").decode()
    return {"tetrahedron.iv": tet, "triceps_longhead_head.iv": text[:1500]}


def tpl() -> dict:
    return {"newton.tpl": _read("samples/newton.tpl"), "empty_block.tpl": "BODY{\n}\n"}


def jts() -> dict:
    text = _read("samples/newton.jts").decode()
    return {"newton.jts": text, "first_lines.jts": "\n".join(text.splitlines()[:8]) + "\n}}\n"}


def mms() -> dict:
    out = {}
    for rel in ("samples/muscles/biceps.mms", "samples/muscles/triceps_longhead.mms", "samples/arm/r_brachialis.mms"):
        out[os.path.basename(rel)] = _read(rel)
    return out


def model() -> dict:
    return {"arm.M": _read("samples/arm/arm.M"), "skeleton_bone_model.M": OLD_MODEL_SEED,
            "skin.M": 'inst skeleton 1 { high 1749.79 , template "newton.tpl" , } ;\n'
                      'inst skin 2 { rays 16 , sections 6 , threshold 0.6 , } ;\n'
                      'inst model 3 { name \u201ctypographic\u201d , type muscle , group r_arm_upper r_shoulder , '
                      'origin joint r_clav_abduct position -52.0 117.0 -34.0 keyblob 10 , } ;\n'}


OLD_MODEL_SEED = """inst skeleton 1 { high 1749.790039 , spine_ratio 1.000 , high_lateral_scale 0.950 ,
  low_lateral_scale 1.000 , frontal_ratio 1.000 , gender male , template "newton.tpl" , } ;
inst bone 5 { name "lhumerus" , parent joint l_shoulder_twisting , file "lhumerus.iv" ,
  group l_arm_upper l_shoulder , } ;
inst model 297 { name "right_triceps" , type muscle , group r_arm_upper r_arm_lower r_shoulder ,
  origin joint r_clav_abduct position -52.0 117.0 -34.0 keyblob 10 ,
  control joint r_scap_abduct position 0 0 10 ,
  insertion joint r_shoulder_abduct position -5.0 13.0 -13.0 keyblob 5 ,
  tendon_origin 0.0 , tendon_insertion 36.0 , mms 1 , rotation 36.0 , } ;
inst mms 1 { file "triceps_Lportion.iv" , degree_of_subdivision_on_x 10 ,
  degree_of_subdivision_on_y 5 , elasticity_horizontal 0.0 , elasticity_vertical 5.0 ,
  curvature_horizontal 0.0 , curvature_vertical 5.0 , total_mass 20.0 , damping 0.5 , } ;
"""  # the first fuzzer's seed (Figure 5.8's instances)
OLD_MUSCLE_SEED = bytes.fromhex("2824780608001c2e2bb8569d806c1251dcc9bee389120ebaeea3c2d8545a78760c5aa65845b85de4d4bab5b9e452ccec7ffa8effb5e8ecb3e9f971a65589f59e9bd0")


def _random_seeds(name: str, count: int, lo: int, hi: int) -> dict:
    rng = random.Random(name)
    out = {f"zeros_{hi}": bytes(hi)}
    for k in range(count):
        out[f"random_{k}"] = bytes(rng.randrange(256) for _ in range(rng.randrange(lo, hi)))
    return out


def muscle() -> dict:
    out = _random_seeds("muscle", 4, 24, 96)
    out["first_fuzzer"] = OLD_MUSCLE_SEED
    out["ellipsoid"] = bytes([40, 40, 120, 6, 8, 0, 0, 128, 12, 16] + [128] * 30)
    return out


def osim_native() -> dict:
    return _random_seeds("osim", 8, 64, 512)


def skin() -> dict:
    out = _random_seeds("skin", 4, 64, 512)
    out["rest_figure"] = bytes(16)  # the test's figure as it is: a whole skin evaluated
    return out


def osim_xml() -> dict:
    return {n: _read(f"tests/data/opensim/small/{n}")
            for n in ("wrap_cylinder.osim", "wrap_sphere.osim", "wrap_torus.osim", "wrap_ellipsoid.osim",
                      "custom_functions.osim", "joints.osim")}


def _vtp(fmt: str, header: str = "UInt32", compressed: bool = False) -> bytes:
    V = np.array(TET_V, np.float32)
    conn = np.array(TET_F, np.int32).ravel()
    offs = np.array([3, 6, 9, 12], np.int32)
    appended = bytearray()
    parts = []
    for name, a, t in (("Points", V, "Float32"), ("connectivity", conn, "Int32"), ("offsets", offs, "Int32")):
        comps = 3 if name == "Points" else 1
        if fmt == "ascii":
            parts.append(f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{comps}" format="ascii">'
                         + " ".join(str(x) for x in a.ravel()) + "</DataArray>")
            continue
        h = "Q" if header == "UInt64" else "I"
        data = a.tobytes()
        if compressed:
            block = zlib.compress(data)
            head = struct.pack("<" + h * 4, 1, len(data), len(data), len(block))
        else:
            block, head = b"", struct.pack("<" + h, len(data)) + data
        if fmt == "binary":
            text = base64.b64encode(head).decode() + (base64.b64encode(block).decode() if block else "")
            parts.append(f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{comps}" format="binary">{text}</DataArray>')
        else:
            parts.append(f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{comps}" format="appended" '
                         f'offset="{len(appended)}"/>')
            appended += head + block
    comp = ' compressor="vtkZLibDataCompressor"' if compressed else ""
    xml = (f'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
           f'header_type="{header}"{comp}><PolyData><Piece NumberOfPoints="4" NumberOfPolys="4">'
           f'<Points>{parts[0]}</Points><Polys>{parts[1]}{parts[2]}</Polys></Piece></PolyData>').encode()
    if fmt == "appended":
        xml += b'<AppendedData encoding="raw">_' + bytes(appended) + b"</AppendedData>"
    return xml + b"</VTKFile>"


def vtp() -> dict:
    return {"ascii.vtp": _vtp("ascii"), "binary.vtp": _vtp("binary"), "binary64_zlib.vtp": _vtp("binary", "UInt64", True),
            "appended.vtp": _vtp("appended"), "appended64_zlib.vtp": _vtp("appended", "UInt64", True)}


def motion() -> dict:
    mot = ("Coordinates\nversion=1\nnRows=3\nnColumns=3\ninDegrees=yes\nendheader\n"
           "time\tr_hip_flexion\tpelvis_tx\n0.0\t10.0\t0.1\n0.5\t20.0\t0.2\n1.0\t30.0\t0.3\n")
    sto = ("states\nversion=1\ninDegrees=no\nendheader\n"
           "time /jointset/hip/hip_flexion/value /jointset/knee/knee_angle/value\n0 0.1 -0.2\n0.1 0.2 -0.4\n")
    # The first byte's low bit picks whether the harness passes a model (see tools/fuzz_python.py).
    return {"degrees.mot": mot, "no_model.mot": "n" + mot, "states.sto": sto}


def bake_npz() -> dict:
    sys.path.insert(0, os.path.join(ROOT, "tools"))
    import musclerig_native as native

    V, F = native.ellipsoid(10.0, 10.0, 40.0, 6, 8)
    p = native.thesis_params()
    p.slices, p.points = 3, 4
    grid = native.resample(V, F, 3, 4, np.array([0, 0, -40.0]), np.array([0, 0, 40.0]))
    mu = native.Muscle(grid, p, "fuzz")
    size = mu.state_size
    out = {}
    for name, frames in (("two_frames.npz", [1, 2]), ("one_frame.npz", [7])):
        buf = io.BytesIO()
        st = np.zeros((len(frames), size))
        st[:, : min(size, 3)] = 1.0
        np.savez(buf, format=np.array(2), frames=np.array(frames, np.int32), states=st,
                 keys=np.zeros((len(frames), 4)), signature=np.array("fuzz-signature"))
        out[name] = buf.getvalue()
    buf = io.BytesIO()
    np.savez_compressed(buf, frames=np.array([1], np.int32), states=np.zeros((1, size)), keys=np.zeros((1, 2)),
                        signature=np.array("compressed"))
    out["compressed.npz"] = buf.getvalue()
    buf = io.BytesIO()
    np.savez(buf, nodes=np.zeros((2, 3)))  # format 1: no states
    out["format1.npz"] = buf.getvalue()
    from musclerig import bake_files  # the writer's own bytes, with the marker
    out["marked.npz"] = bake_files.to_bytes(bake_files.Bake(np.array([3, 4, 5]), np.ones((3, size)), np.zeros((3, 2)), "s"))
    return out


def bindings() -> dict:
    return _random_seeds("bindings", 12, 16, 256)


TARGETS = {
    "mesh_off": off, "mesh_obj": obj, "mesh_ply": ply, "mesh_stl": stl, "iv": iv, "tpl": tpl, "jts": jts,
    "mms": mms, "model": model, "muscle": muscle, "osim": osim_native, "skin": skin,
    "osim_xml": osim_xml, "vtp": vtp, "motion": motion, "bake_npz": bake_npz, "bindings": bindings,
}


def main() -> None:
    """Writes each target's generated seeds anew. Seeds written by hand or kept from findings
    (`found-*`) are committed files this script does not make: they stay (`git status` shows any
    generated seed it no longer writes)."""
    for target, make in TARGETS.items():
        d = os.path.join(SEEDS, target)
        os.makedirs(d, exist_ok=True)
        for name, data in make().items():
            if name in EXCLUDED.get(target, []):
                continue
            with open(os.path.join(d, name), "wb") as f:
                f.write(data.encode() if isinstance(data, str) else data)
        print(f"{target}: {len(os.listdir(d))} seeds")


if __name__ == "__main__":
    main()
