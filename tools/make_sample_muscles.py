"""Writes the bundled sample muscle shapes (run once; the outputs are committed in samples/muscles).

A fusiform (spindle) surface of revolution, r(t) = R sin(pi t)^0.75 for t in [0, 1] along z, with a
slight flattening in y, written as Open Inventor (the thesis's format) and OBJ.
"""

from __future__ import annotations

import math
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "samples", "muscles")


def spindle(length: float, radius: float, flatten: float = 0.8, rings: int = 28, segments: int = 24):
    verts = [(0.0, 0.0, 0.0)]
    for r in range(1, rings):
        t = r / rings
        rad = radius * math.sin(math.pi * t) ** 0.75
        for s in range(segments):
            a = 2 * math.pi * s / segments
            verts.append((rad * math.cos(a), flatten * rad * math.sin(a), length * t))
    verts.append((0.0, 0.0, length))
    last = len(verts) - 1

    def ring(r, s):
        return 1 + (r - 1) * segments + s % segments

    faces = [(0, ring(1, s + 1), ring(1, s)) for s in range(segments)]
    for r in range(1, rings - 1):
        for s in range(segments):
            faces.append((ring(r, s), ring(r, s + 1), ring(r + 1, s + 1)))
            faces.append((ring(r, s), ring(r + 1, s + 1), ring(r + 1, s)))
    faces += [(last, ring(rings - 1, s), ring(rings - 1, s + 1)) for s in range(segments)]
    return verts, faces


def write_iv(path, verts, faces):
    with open(path, "w", encoding="ascii") as f:
        f.write("#Inventor V2.1 ascii\n\nSeparator {\n  Coordinate3 {\n    point [\n")
        f.write(",\n".join(f"      {x:.4f} {y:.4f} {z:.4f}" for x, y, z in verts))
        f.write("\n    ]\n  }\n  IndexedFaceSet {\n    coordIndex [\n")
        f.write(",\n".join(f"      {a}, {b}, {c}, -1" for a, b, c in faces))
        f.write("\n    ]\n  }\n}\n")


def write_obj(path, verts, faces):
    with open(path, "w", encoding="ascii") as f:
        for x, y, z in verts:
            f.write(f"v {x:.4f} {y:.4f} {z:.4f}\n")
        for a, b, c in faces:
            f.write(f"f {a + 1} {b + 1} {c + 1}\n")


def main():
    os.makedirs(OUT, exist_ok=True)
    v, f = spindle(240.0, 26.0)
    write_iv(os.path.join(OUT, "triceps_longhead.iv"), v, f)
    v, f = spindle(160.0, 22.0, flatten=0.85)
    write_obj(os.path.join(OUT, "biceps.obj"), v, f)


if __name__ == "__main__":
    main()
