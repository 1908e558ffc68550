"""Writes samples/body/: a full-body muscle model at the scale of the thesis's section 5.5 (33
muscles as 105 fusiform parts on 186 action lines), on the newton BODY skeleton.

    python tools/make_body_sample.py [--out samples/body]

The thesis counts the muscles of its model but does not list them (Figure 5.13 is a picture): the
choice here is the large superficial muscles of the trunk and limbs, paired, and the diaphragm, the
one unpaired muscle (33 = 2 x 16 + 1). One table below (MUSCLES) says everything: each muscle's
anatomical name, its skin groups and its parts; per part its action lines (the first one carries
the part's shape, the others are the thesis's extra lines, mechanical only), where along its first
line the belly lies (the rest is tendon) and the belly's size. Paired muscles are given for the
right side and mirrored onto the left; the diaphragm is given whole.

A point is `(joint, x, y, z)`: the bone it rides on (a BODY joint's) and where it is on the
standing skeleton, mm in the BODY frame at the zero pose (x to the body's right, y to its front, z
up from the floor), so that every muscle of the table can be read against every other. The .M
file wants positions in a DOF node's frame: each point is written in its joint's last DOF node
(the frame the joint's bone has once all its DOFs have turned), as the add-on's export does.
Control points (lines with more than two points) are where a line must bend round a joint: over
the patella, round the ribcage to the armpit, over the humeral head, through the carpal tunnel,
under the ankle's retinaculum.

Shapes are designed as the thesis's ellipsoids are (4.4.2), drawn out along the belly: a
fusiform tube from one end of the belly to the other, its cross-sections ellipses `width` across
and `thickness` deep (semi-axes, mm), thickest at `peak`, pushed out along `out` (a body-axes
direction: away from the bone it lies on) so that it lies on the bone rather than round the line.
The line stays inside the belly, as the resampling (4.4.4) needs. Each is an OBJ file in the BODY
frame at the zero pose (the .M convention for shape files).

The volume primitives (PRIMITIVES) fill the body under the muscles and make the head, hands and
feet, and `inst skin` gives the skin's settings. Everything is written deterministically: the same
table gives the same bytes.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass, field, replace

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "python"))

OUT = os.path.join(ROOT, "samples", "body")
TEMPLATE = os.path.join(ROOT, "samples", "newton.tpl")
MODEL = "body.M"
MESHES = "meshes"

RINGS = 14   # a shape's rings from tip to tip (tips included)
AROUND = 12  # vertices round each ring
WIDTH_POWER, THICKNESS_POWER = 0.35, 0.5  # a belly's profile: sin(pi t) to these powers across and deep
POINTS, SLICES = 10, 8  # the simulated grid: points per slice, slices (82 particles, as thesis 4.8's muscle)


# ---- the table -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Line:
    points: tuple  # ((joint, x, y, z), ...): origin, control points..., insertion (see the docstring)


def L(*points) -> Line:
    return Line(tuple(points))


@dataclass(frozen=True)
class Part:
    name: str
    lines: tuple            # the first carries the shape
    width: float            # semi-axis across the belly, mm
    thickness: float        # semi-axis along `out`, mm
    out: tuple = (0.0, 0.0, 0.0)  # the belly's outward direction (body axes); zero: the muscle's
    belly: tuple = (0.06, 0.88)   # where the belly starts and ends, as fractions of the first line
    peak: float = 0.5       # where along the belly it is thickest (0..1)
    bulge: float = 0.55     # how far the belly is pushed out along `out`, as a fraction of its thickness


@dataclass(frozen=True)
class Muscle:
    name: str
    groups: tuple
    parts: tuple
    out: tuple = (0.0, 1.0, 0.0)
    paired: bool = True     # given for the right side, mirrored onto the left


def P(name, *lines, w, h, out=(0.0, 0.0, 0.0), belly=(0.06, 0.88), peak=0.5, bulge=0.55) -> Part:
    return Part(name, tuple(lines), float(w), float(h), tuple(map(float, out)), tuple(belly), peak, bulge)


M = Muscle
MUSCLES = [
    # ---- trunk --------------------------------------------------------------------------------------
    M("trapezius", ("upper_torso",), out=(0, -1, 0.2), parts=(
        P("descending",
          L(("vc7", 8, -62, 1545), ("r_clav", 125, -6, 1446)),
          L(("vc8", 6, -68, 1585), ("r_clav", 110, -2, 1444)),
          L(("vc7", 6, -58, 1515), ("r_clav", 100, 0, 1440)),
          w=36, h=12, out=(0, -0.55, 1), belly=(0.04, 0.9)),
        P("transverse",
          L(("vt6", 5, -100, 1455), ("r_scap", 150, -40, 1443)),
          L(("vt6", 5, -105, 1420), ("r_scap", 132, -55, 1430)),
          L(("vc7", 5, -88, 1490), ("r_scap", 160, -28, 1446)),
          w=41, h=10, out=(0, -1, 0.25), belly=(0.04, 0.9)),
        P("ascending",
          L(("vt4", 5, -120, 1264), ("r_scap", 90, -107, 1396)),
          L(("vt5", 5, -126, 1330), ("r_scap", 95, -104, 1402)),
          w=36, h=9, out=(0, -1, 0), belly=(0.04, 0.92)),
    )),
    M("latissimus_dorsi", ("lower_torso", "upper_torso"), out=(0.2, -1, 0), parts=(
        P("thoracic",
          L(("vt4", 5, -128, 1208), ("vt5", 140, -84, 1290), ("r_shoulder", 168, 14, 1326)),
          L(("vt4", 5, -124, 1168), ("vt5", 142, -80, 1282), ("r_shoulder", 168, 14, 1323)),
          L(("vt4", 5, -130, 1252), ("vt5", 134, -88, 1300), ("r_shoulder", 168, 14, 1329)),
          w=48, h=10, belly=(0.02, 0.6), bulge=0.6),
        P("lumbar",
          L(("vl2", 5, -94, 1082), ("vt4", 146, -56, 1210), ("r_shoulder", 168, 14, 1321)),
          L(("vl3", 5, -110, 1150), ("vt4", 144, -60, 1220), ("r_shoulder", 168, 14, 1321)),
          L(("pelvic", 5, -98, 1020), ("vt4", 147, -52, 1200), ("r_shoulder", 168, 14, 1319)),
          w=48, h=9, belly=(0.02, 0.58), bulge=0.6),
        P("iliac",
          L(("pelvic", 68, -78, 1037), ("vt4", 142, -26, 1175), ("r_shoulder", 168, 14, 1317)),
          L(("pelvic", 92, -58, 1047), ("vt4", 144, -19, 1170), ("r_shoulder", 168, 14, 1317)),
          w=36, h=9, out=(0.8, -0.6, 0), belly=(0.02, 0.5), bulge=0.6),
    )),
    M("pectoralis_major", ("upper_torso",), out=(0, 1, 0), parts=(
        P("clavicular",
          L(("r_clav", 45, 40, 1430), ("vt5", 128, 62, 1372), ("r_shoulder", 172, 25, 1336)),
          L(("r_clav", 76, 32, 1434), ("vt5", 130, 60, 1370), ("r_shoulder", 172, 25, 1336)),
          w=26, h=16, out=(0.2, 1, 0.5), belly=(0.03, 0.62), bulge=0.7),
        P("sternocostal_upper",
          L(("vt5", 8, 74, 1390), ("vt5", 132, 66, 1345), ("r_shoulder", 172, 25, 1333)),
          L(("vt5", 8, 66, 1415), ("vt5", 132, 68, 1350), ("r_shoulder", 172, 25, 1333)),
          w=31, h=22, belly=(0.03, 0.72), bulge=0.75),
        P("sternocostal_lower",
          L(("vt5", 8, 92, 1330), ("vt5", 130, 64, 1328), ("r_shoulder", 172, 25, 1330)),
          L(("vt5", 8, 84, 1360), ("vt5", 130, 66, 1335), ("r_shoulder", 172, 25, 1330)),
          w=31, h=22, belly=(0.03, 0.72), bulge=0.75),
        P("abdominal",
          L(("vt4", 42, 108, 1245), ("vt5", 128, 60, 1310), ("r_shoulder", 172, 25, 1328)),
          L(("vt4", 62, 105, 1232), ("vt5", 126, 58, 1306), ("r_shoulder", 172, 25, 1328)),
          w=24, h=15, out=(0, 1, -0.3), belly=(0.03, 0.68), bulge=0.7),
    )),
    M("obliquus_externus_abdominis", ("upper_torso", "lower_torso", "hip"), out=(1, 0.3, 0), parts=(
        P("upper",
          L(("vt4", 110, 62, 1250), ("vl2", 70, 100, 1120)),
          L(("vt4", 118, 45, 1228), ("vl2", 80, 98, 1100)),
          w=34, h=10, out=(0.6, 1, 0), belly=(0.04, 0.85)),
        P("middle",
          L(("vt4", 135, 20, 1200), ("vl2", 88, 92, 1060)),
          L(("vt4", 140, 5, 1180), ("vl2", 95, 86, 1040)),
          w=36, h=11, out=(1, 0.6, 0), belly=(0.04, 0.85)),
        P("lower",
          L(("vt4", 145, -15, 1155), ("pelvic", 105, 72, 1010)),
          L(("vl3", 145, -5, 1115), ("pelvic", 112, 60, 1012)),
          w=36, h=11, out=(1, 0.3, 0), belly=(0.04, 0.9)),
        P("iliac",
          L(("vl3", 130, -30, 1100), ("pelvic", 120, 25, 1030)),
          L(("vl3", 124, -45, 1095), ("pelvic", 115, 10, 1035)),
          w=26, h=11, out=(1, 0, 0), belly=(0.04, 0.92)),
    )),
    M("rectus_abdominis", ("lower_torso", "upper_torso", "hip"), out=(0, 1, 0), parts=(
        P("pubic",
          L(("pelvic", 22, 80, 902), ("vl2", 36, 106, 1010)),
          L(("pelvic", 42, 78, 905), ("vl2", 60, 102, 1010)),
          w=22, h=10, belly=(0.02, 0.98), bulge=0.5),
        P("umbilical",
          L(("vl2", 36, 106, 1010), ("vl2", 40, 110, 1087)),
          L(("vl2", 60, 102, 1010), ("vl2", 68, 104, 1087)),
          w=26, h=11, belly=(0.02, 0.98), bulge=0.5),
        P("supraumbilical",
          L(("vl2", 40, 110, 1087), ("vl3", 45, 110, 1168)),
          L(("vl2", 68, 104, 1087), ("vl3", 76, 104, 1168)),
          w=29, h=11, belly=(0.02, 0.98), bulge=0.5),
        P("costal",
          L(("vl3", 45, 110, 1168), ("vt4", 52, 104, 1257)),
          L(("vl3", 76, 104, 1168), ("vt4", 88, 92, 1254)),
          w=34, h=10, belly=(0.02, 0.98), bulge=0.5),
    )),
    # ---- arm ----------------------------------------------------------------------------------------
    M("deltoid", ("right_shoulder", "right_upper_arm"), out=(1, 0, 0.3), parts=(
        P("clavicular",
          L(("r_clav", 128, 30, 1443), ("r_shoulder", 199, 16, 1287)),
          L(("r_clav", 112, 34, 1440), ("r_shoulder", 197, 18, 1290)),
          w=26, h=21, out=(0.45, 1, 0.25), belly=(0.03, 0.86), peak=0.38, bulge=0.75),
        P("acromial",
          L(("r_scap", 184, -8, 1434), ("r_shoulder", 190, 0, 1386), ("r_shoulder", 200, 11, 1285)),
          L(("r_scap", 180, -20, 1434), ("r_shoulder", 200, 9, 1283)),
          w=26, h=20, out=(1, 0, 0.25), belly=(0.03, 0.86), peak=0.38, bulge=0.75),
        P("spinal",
          L(("r_scap", 142, -50, 1437), ("r_shoulder", 199, 8, 1285)),
          L(("r_scap", 117, -66, 1428), ("r_shoulder", 197, 6, 1288)),
          w=26, h=21, out=(0.45, -1, 0.25), belly=(0.03, 0.86), peak=0.38, bulge=0.75),
    )),
    M("biceps_brachii", ("right_shoulder", "right_upper_arm", "right_lower_arm"), out=(0, 1, 0), parts=(
        P("long_head",
          L(("r_scap", 164, 3, 1412), ("r_shoulder", 178, 27, 1361), ("r_elbow", 238, 19, 1096)),
          w=17, h=19, out=(0.2, 1, 0), belly=(0.28, 0.82), peak=0.55),
        P("short_head",
          L(("r_scap", 136, 34, 1404), ("r_elbow", 236, 18, 1098)),
          L(("r_scap", 136, 34, 1404), ("r_elbow", 223, 23, 1066)),
          w=17, h=18, out=(-0.2, 1, 0), belly=(0.2, 0.82), peak=0.55),
    )),
    M("triceps_brachii", ("right_shoulder", "right_upper_arm", "right_lower_arm"), out=(0, -1, 0), parts=(
        P("long_head",
          L(("r_scap", 152, -22, 1372), ("r_elbow", 238, -26, 1126)),
          L(("r_scap", 148, -18, 1376), ("r_elbow", 234, -24, 1121)),
          w=20, h=19, out=(-0.6, -1, 0), belly=(0.1, 0.8), peak=0.45),
        P("lateral_head",
          L(("r_shoulder", 187, -15, 1346), ("r_elbow", 238, -26, 1126)),
          L(("r_shoulder", 183, -13, 1361), ("r_elbow", 242, -24, 1122)),
          w=19, h=16, out=(0.7, -1, 0), belly=(0.05, 0.78), peak=0.45),
        P("medial_head",
          L(("r_shoulder", 201, -11, 1251), ("r_elbow", 237, -24, 1127)),
          L(("r_shoulder", 189, -11, 1271), ("r_elbow", 233, -22, 1125)),
          w=18, h=12, out=(0, -1, 0), belly=(0.05, 0.85)),
    )),
    M("flexor_digitorum_superficialis", ("right_lower_arm",), out=(-0.5, 1, 0), parts=(
        P("index",
          L(("r_elbow", 250, 27, 1070), ("r_elbow", 265, 19, 905), ("r_wrist", 272, 15, 842)),
          w=11, h=12, out=(0, 1, 0), belly=(0.04, 0.62), peak=0.3),
        P("middle",
          L(("r_elbow", 228, 19, 1095), ("r_elbow", 262, 15, 904), ("r_wrist", 266, 7, 838)),
          w=11, h=12, out=(-0.4, 1, 0), belly=(0.04, 0.64), peak=0.3),
        P("ring",
          L(("r_shoulder", 212, 2, 1128), ("r_elbow", 259, 10, 903), ("r_wrist", 262, -3, 838)),
          w=11, h=12, out=(-1, 0.6, 0), belly=(0.06, 0.62), peak=0.3),
        P("little",
          L(("r_shoulder", 214, -5, 1124), ("r_elbow", 256, 5, 902), ("r_wrist", 258, -11, 840)),
          w=10, h=11, out=(-1, -0.2, 0), belly=(0.06, 0.6), peak=0.3),
    )),
    M("extensor_digitorum", ("right_lower_arm",), out=(0.5, -1, 0), parts=(
        P("index",
          L(("r_shoulder", 272, -4, 1124), ("r_elbow", 282, -8, 906), ("r_wrist", 288, -16, 842)),
          w=11, h=10, out=(1, -0.3, 0), belly=(0.06, 0.64), peak=0.3),
        P("middle",
          L(("r_shoulder", 270, -10, 1126), ("r_elbow", 276, -18, 905), ("r_wrist", 283, -28, 840)),
          w=11, h=10, out=(0.6, -1, 0), belly=(0.06, 0.64), peak=0.3),
        P("ring",
          L(("r_shoulder", 266, -16, 1125), ("r_elbow", 269, -27, 904), ("r_wrist", 278, -38, 840)),
          w=11, h=10, out=(0.1, -1, 0), belly=(0.06, 0.64), peak=0.3),
        P("little",
          L(("r_shoulder", 262, -22, 1122), ("r_elbow", 261, -34, 903), ("r_wrist", 272, -46, 842)),
          w=10, h=9, out=(-0.4, -1, 0), belly=(0.06, 0.64), peak=0.3),
    )),
    # ---- leg ----------------------------------------------------------------------------------------
    M("gluteus_maximus", ("hip", "right_upper_leg"), out=(0.3, -1, 0), parts=(
        P("superior",
          L(("pelvic", 62, -100, 1032), ("r_hip", 152, -28, 840)),
          L(("pelvic", 80, -92, 1042), ("r_hip", 154, -24, 850)),
          w=34, h=24, out=(0.6, -1, 0.2), belly=(0.03, 0.85), bulge=0.7),
        P("middle",
          L(("pelvic", 30, -108, 967), ("r_hip", 140, -44, 802)),
          L(("pelvic", 45, -106, 1002), ("r_hip", 146, -38, 810)),
          w=36, h=31, out=(0.3, -1, 0), belly=(0.03, 0.85), bulge=0.7),
        P("inferior",
          L(("pelvic", 14, -94, 907), ("r_hip", 132, -52, 778)),
          L(("pelvic", 22, -100, 932), ("r_hip", 136, -48, 786)),
          w=31, h=26, out=(0.2, -1, -0.3), belly=(0.03, 0.85), bulge=0.7),
    )),
    M("quadriceps_femoris", ("hip", "right_upper_leg", "right_lower_leg"), out=(0, 1, 0), parts=(
        P("rectus_femoris",
          L(("pelvic", 100, 48, 945), ("r_hip", 80, 12, 505), ("r_knee", 82, -6, 431)),
          L(("pelvic", 98, 42, 958), ("r_hip", 80, 12, 505), ("r_knee", 82, -6, 431)),
          w=23, h=19, belly=(0.08, 0.72), peak=0.45),
        P("vastus_lateralis",
          L(("r_hip", 136, -18, 840), ("r_hip", 104, 0, 512), ("r_knee", 84, -6, 431)),
          L(("r_hip", 132, -34, 770), ("r_hip", 104, 0, 512), ("r_knee", 84, -6, 431)),
          w=29, h=20, out=(1, 0.35, 0), belly=(0.03, 0.78), peak=0.42),
        P("vastus_medialis",
          L(("r_hip", 66, -26, 780), ("r_hip", 56, 0, 508), ("r_knee", 80, -6, 431)),
          L(("r_hip", 68, -34, 690), ("r_hip", 56, 0, 508), ("r_knee", 80, -6, 431)),
          w=24, h=20, out=(-1, 0.5, 0), belly=(0.25, 0.76), peak=0.7),
        P("vastus_intermedius",
          L(("r_hip", 96, 10, 800), ("r_hip", 80, 0, 506), ("r_knee", 82, -6, 431)),
          w=24, h=12, belly=(0.04, 0.76), bulge=0.3),
    )),
    M("biceps_femoris", ("hip", "right_upper_leg", "right_lower_leg"), out=(0.5, -1, 0), parts=(
        P("long_head",
          L(("pelvic", 52, -78, 814), ("r_knee", 118, -78, 449)),
          L(("pelvic", 48, -74, 820), ("r_knee", 116, -72, 443)),
          w=22, h=21, belly=(0.08, 0.82)),
        P("short_head",
          L(("r_hip", 108, -54, 700), ("r_knee", 118, -78, 449)),
          w=17, h=14, out=(1, -0.4, 0), belly=(0.05, 0.8), peak=0.6),
    )),
    M("adductor_magnus", ("hip", "right_upper_leg"), out=(-1, -0.3, 0), parts=(
        P("minimus",
          L(("pelvic", 26, 16, 852), ("r_hip", 88, -28, 800)),
          L(("pelvic", 32, 4, 842), ("r_hip", 90, -32, 790)),
          w=24, h=18, out=(-0.6, 0.3, -1), belly=(0.04, 0.9)),
        P("adductor",
          L(("pelvic", 16, -18, 835), ("r_hip", 78, -46, 620)),
          L(("pelvic", 26, -36, 826), ("r_hip", 82, -48, 575)),
          w=31, h=26, out=(-1, 0, 0), belly=(0.04, 0.9), bulge=0.65),
        P("ischiocondylar",
          L(("pelvic", 48, -62, 816), ("r_hip", 50, -42, 520)),
          w=24, h=21, out=(-0.8, -0.6, 0), belly=(0.05, 0.85)),
    )),
    M("triceps_surae", ("right_lower_leg", "right_ankle"), out=(0, -1, 0), parts=(
        P("gastrocnemius_medial",
          L(("r_hip", 52, -76, 502), ("r_subtalar", 80, -132, 47)),
          w=26, h=19, out=(-0.45, -1, 0), belly=(0.03, 0.5), peak=0.38, bulge=0.65),
        P("gastrocnemius_lateral",
          L(("r_hip", 102, -76, 502), ("r_subtalar", 80, -132, 47)),
          w=22, h=16, out=(0.5, -1, 0), belly=(0.03, 0.45), peak=0.38, bulge=0.65),
        P("soleus",
          L(("r_knee", 100, -82, 431), ("r_subtalar", 80, -132, 47)),
          L(("r_knee", 64, -78, 411), ("r_subtalar", 80, -132, 47)),
          w=36, h=14, belly=(0.1, 0.8), peak=0.5, bulge=0.45),
    )),
    M("tibialis_anterior", ("right_lower_leg", "right_ankle"), out=(0.6, 1, 0), parts=(
        P("belly",
          L(("r_knee", 100, -30, 426), ("r_knee", 78, -56, 104), ("r_mid_foot", 62, 18, 40)),
          w=17, h=14, belly=(0.03, 0.62), peak=0.4),
    )),
    # ---- the diaphragm (unpaired) ---------------------------------------------------------------------
    M("diaphragm", ("upper_torso", "lower_torso"), paired=False, out=(0, 0, 1), parts=(
        P("sternal",
          L(("vt4", 0, 68, 1235), ("vt4", 0, 24, 1281)),
          L(("vt4", 0, 64, 1225), ("vt4", 0, 34, 1269)),
          w=18, h=4, out=(0, 0.6, 1), belly=(0.05, 0.95)),
        P("right_costal",
          L(("vt4", 118, 26, 1169), ("vt4", 48, 12, 1279)),
          L(("vt4", 122, -19, 1149), ("vt4", 52, -8, 1271)),
          w=40, h=4, out=(1, 0, 1), belly=(0.05, 0.95)),
        P("left_costal",
          L(("vt4", -118, 26, 1169), ("vt4", -48, 12, 1279)),
          L(("vt4", -122, -19, 1149), ("vt4", -52, -8, 1271)),
          w=40, h=4, out=(-1, 0, 1), belly=(0.05, 0.95)),
        P("right_crus",
          L(("vl2", 12, 24, 1100), ("vt4", 24, -8, 1255)),
          w=12, h=6, out=(1, 1, 0), belly=(0.05, 0.95)),
        P("left_crus",
          L(("vl2", -12, 24, 1100), ("vt4", -24, -8, 1255)),
          w=12, h=6, out=(-1, 1, 0), belly=(0.05, 0.95)),
    )),
]


# ---- the volume primitives under the muscles ------------------------------------------------------

@dataclass(frozen=True)
class Prim:
    """A metaball on `joint`: a blob at an offset (right, front, up) from the joint with semi-axes
    along the body's axes; or, with `to`, a link from the joint to another one (or a site), its z
    along them, semi-axes (x, y) across and half its length plus `pad` along."""
    name: str
    groups: tuple
    joint: str
    offset: tuple = (0.0, 0.0, 0.0)
    axes: tuple = ()
    to: str = ""
    radii: tuple = ()
    pad: float = 0.0
    tilt: float = 0.0       # a blob's turn about the body's x axis, degrees (its top leaning back)
    kind: str = "metaball"
    paired: bool = True


PRIMITIVES = [
    Prim("pelvis", ("hip",), "pelvic", offset=(0, 5, -85), axes=(142, 100, 140), paired=False),
    Prim("abdomen", ("lower_torso",), "vl2", offset=(0, 30, 25), axes=(134, 86, 128), paired=False),
    Prim("lower_back", ("lower_torso",), "vl2", offset=(0, -5, 40), axes=(108, 65, 118), paired=False),
    Prim("chest", ("upper_torso",), "vt4", offset=(0, 52, 80), axes=(142, 100, 165), tilt=14, paired=False),
    Prim("back", ("upper_torso",), "vt4", offset=(0, 0, 30), axes=(116, 66, 150), paired=False),
    Prim("neck", ("upper_torso",), "vc7", offset=(0, 15, 25), axes=(50, 52, 72), paired=False),
    Prim("head", ("upper_torso",), "vc8", offset=(0, 35, 100), axes=(80, 95, 105), paired=False),
    Prim("r_shoulder_girdle", ("upper_torso", "right_shoulder"), "r_scap", offset=(-60, -10, 0),
         axes=(50, 35, 28)),
    Prim("r_shoulder", ("right_shoulder",), "r_shoulder", offset=(0, 0, -5), axes=(40, 44, 46)),
    Prim("r_upper_arm", ("right_upper_arm",), "r_shoulder", to="r_elbow", radii=(43, 45), pad=5),
    Prim("r_forearm", ("right_lower_arm",), "r_elbow", to="r_wrist", radii=(35, 36), pad=5),
    Prim("r_hand", ("right_lower_arm",), "r_wrist", to="r_middle_tip", radii=(22, 45)),
    Prim("r_hip", ("hip",), "r_hip", offset=(10, 0, -45), axes=(60, 76, 86)),
    Prim("r_thigh", ("right_upper_leg",), "r_hip", to="r_knee", radii=(68, 72), pad=20),
    Prim("r_shank", ("right_lower_leg",), "r_knee", to="r_ankle", radii=(48, 50), pad=10),
    Prim("r_foot", ("right_ankle",), "r_ankle", to="r_toe_extr", radii=(46, 32), pad=25),
    Prim("r_heel", ("right_ankle",), "r_ankle", offset=(0, -45, -45), axes=(35, 45, 35)),
]

SKIN = {"rays": 24, "sections": 8, "torso_sections": 24, "transitions": 2, "tessellation": 2,
        "ray_length": 400.0, "threshold": 0.6, "joint_zone": 0.35, "smoothing": 4}


# ---- mirroring -------------------------------------------------------------------------------------

def _other(text: str) -> str:
    """A right-side name on the left (r_clav -> l_clav, right_shoulder -> left_shoulder)."""
    if text.startswith("r_"):
        return "l_" + text[2:]
    if text.startswith("right_"):
        return "left_" + text[6:]
    return text


def _mirror_point(p):
    joint, x, y, z = p
    return (_other(joint), -x, y, z)


def _mirror_part(part: Part) -> Part:
    return replace(part, lines=tuple(Line(tuple(_mirror_point(p) for p in line.points)) for line in part.lines),
                   out=(-part.out[0], part.out[1], part.out[2]))


def sided_muscles():
    """(side, Muscle) for every muscle of the body: right and left of each paired one, then the unpaired."""
    out = []
    for m in MUSCLES:
        if not m.paired:
            out.append(("", m))
            continue
        out.append(("right", m))
        out.append(("left", replace(m, groups=tuple(_other(g) for g in m.groups),
                                    parts=tuple(_mirror_part(p) for p in m.parts),
                                    out=(-m.out[0], m.out[1], m.out[2]))))
    order = {"right": 0, "left": 1, "": 2}
    return sorted(out, key=lambda sm: order[sm[0]])


def muscle_name(side: str, m: Muscle) -> str:
    return f"{side}_{m.name}" if side else m.name


def sided_primitives():
    out = []
    for p in PRIMITIVES:
        out.append(p)
        if p.paired:
            out.append(replace(p, name=_other(p.name), groups=tuple(_other(g) for g in p.groups),
                               joint=_other(p.joint), to=_other(p.to), offset=(-p.offset[0], *p.offset[1:])))
    return out


# ---- geometry --------------------------------------------------------------------------------------

class Body:
    """The newton skeleton at its zero pose: joint origins, each joint's last DOF node's frame, sites."""

    def __init__(self, template: str = TEMPLATE):
        from musclerig.skeleton import load_skeleton
        self.loaded = load_skeleton(template)
        sk = self.sk = self.loaded.skeleton
        st = self.state = sk.state()
        sk.forward(st)
        self.joints = list(sk.joint_names)
        self.sites = list(sk.site_names)

    def origin(self, joint: str) -> np.ndarray:
        if joint in self.joints:
            return np.asarray(self.state.joint_origin[self.joints.index(joint)], dtype=np.float64)
        return np.asarray(self.state.site_pos[self.sites.index(joint)], dtype=np.float64)

    def node(self, joint: str) -> int:
        """The joint's last DOF node (a joint without DOFs: its parent's)."""
        sk = self.sk
        j = self.joints.index(joint)
        while sk.joint_dof_num[j] == 0 and sk.joint_parent[j] >= 0:
            j = sk.joint_parent[j]
        return sk.joint_dof_adr[j] + sk.joint_dof_num[j] - 1

    def world(self, p) -> np.ndarray:
        return np.array(p[1:], dtype=np.float64)

    def local(self, p) -> tuple[str, np.ndarray]:
        """(DOF node name, position in its frame, mm) of a table point."""
        d = self.node(p[0])
        j = self.sk.dof_joint[d]
        D = np.asarray(self.state.dof_frame[d], dtype=np.float64)
        o = np.asarray(self.state.joint_origin[j], dtype=np.float64)
        return self.sk.dof_names[d], D.T @ (self.world(p) - o)


def polyline_at(points: np.ndarray, s: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    run = 0.0
    for k, length in enumerate(seg):
        if s <= run + length or k == len(seg) - 1:
            t = min(max((s - run) / length, 0.0), 1.0) if length > 0 else 0.0
            return points[k] + t * (points[k + 1] - points[k])
        run += length
    return points[-1]


def line_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _r(x: float, digits: int = 3) -> float:
    v = round(float(x), digits)
    return 0.0 if v == 0 else v


@dataclass
class Shape:
    vertices: np.ndarray  # [n, 3] mm, BODY frame at the zero pose
    faces: np.ndarray     # [m, 3]
    tendon_origin: float
    tendon_insertion: float
    start: np.ndarray     # the belly's ends
    end: np.ndarray
    frame: tuple          # (u along the belly, n outward, b across)
    part: Part

    def _profile(self, t):
        s = np.sin(np.pi * np.clip(t, 0.0, 1.0) ** (math.log(0.5) / math.log(self.part.peak)))
        return s, s ** WIDTH_POWER, s ** THICKNESS_POWER

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which points [k, 3] lie inside the belly (its rings are across its axis, so exactly)."""
        u, n, b = self.frame
        axis = self.end - self.start
        q = np.asarray(points, dtype=np.float64) - self.start
        t = q @ u / np.linalg.norm(axis)
        s, across, deep = self._profile(t)
        r = q - np.outer(t, axis)
        x = r @ b / np.maximum(self.part.width * across, 1e-9)
        y = (r @ n - self.part.bulge * self.part.thickness * s) / np.maximum(self.part.thickness * deep, 1e-9)
        return (t > 0) & (t < 1) & (x * x + y * y < 1.0)


def belly_shape(part: Part, muscle_out, body: Body) -> Shape:
    """The part's fusiform belly along its first line (see the module's docstring)."""
    pts = np.array([body.world(p) for p in part.lines[0].points])
    length = line_length(pts)
    a, b = part.belly
    t_o, t_i = _r(a * length, 2), _r((1 - b) * length, 2)
    p0, p1 = polyline_at(pts, t_o), polyline_at(pts, length - t_i)
    axis = p1 - p0
    u = axis / np.linalg.norm(axis)
    out = np.asarray(part.out if any(part.out) else muscle_out, dtype=np.float64)
    n = out - out.dot(u) * u
    if np.linalg.norm(n) < 1e-6:
        raise ValueError(f"part '{part.name}': its outward direction lies along its line")
    n /= np.linalg.norm(n)
    bdir = np.cross(u, n)
    exponent = math.log(0.5) / math.log(part.peak)  # t -> t**exponent puts the thickest ring at `peak`
    verts = [p0]
    for i in range(1, RINGS - 1):
        t = i / (RINGS - 1)
        s = math.sin(math.pi * t ** exponent)
        across, deep = s ** WIDTH_POWER, s ** THICKNESS_POWER
        centre = p0 + t * axis + part.bulge * part.thickness * s * n
        for k in range(AROUND):
            th = 2 * math.pi * k / AROUND
            verts.append(centre + part.width * across * math.cos(th) * bdir + part.thickness * deep * math.sin(th) * n)
    verts.append(p1)
    V = np.array(verts)
    F = []
    ring = lambda i, k: 1 + (i - 1) * AROUND + (k % AROUND)  # noqa: E731
    last = len(V) - 1
    for k in range(AROUND):
        F.append((0, ring(1, k + 1), ring(1, k)))
        F.append((last, ring(RINGS - 2, k), ring(RINGS - 2, k + 1)))
    for i in range(1, RINGS - 2):
        for k in range(AROUND):
            F.append((ring(i, k), ring(i, k + 1), ring(i + 1, k + 1)))
            F.append((ring(i, k), ring(i + 1, k + 1), ring(i + 1, k)))
    F = np.array(F, dtype=np.int64)
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    if vol < 0:
        F = F[:, [0, 2, 1]]
    return Shape(V, F, t_o, t_i, p0, p1, (u, n, bdir), part)


def shapes(template: str = TEMPLATE) -> dict:
    """Every part's belly: '<muscle>_<part>' -> Shape."""
    body = Body(template)
    return {f"{muscle_name(side, m)}_{part.name}": belly_shape(part, m.out, body)
            for side, m in sided_muscles() for part in m.parts}


def overlaps(all_shapes: dict, worst: float = 0.0) -> list:
    """(fraction, a, b): the share of part a's surface inside part b, for the pairs above `worst`,
    largest first. Neighbours touch (a few percent); a part inside another is a design error."""
    names = list(all_shapes)
    boxes = {k: (v.vertices.min(0), v.vertices.max(0)) for k, v in all_shapes.items()}
    out = []
    for a in names:
        lo, hi = boxes[a]
        for b in names:
            if a == b or np.any(boxes[b][0] > hi) or np.any(boxes[b][1] < lo):
                continue
            frac = float(all_shapes[b].contains(all_shapes[a].vertices).mean())
            if frac > worst:
                out.append((frac, a, b))
    return sorted(out, reverse=True)


def obj_text(V: np.ndarray, F: np.ndarray, title: str) -> str:
    lines = [f"# {title}: MuscleRig body sample (tools/make_body_sample.py), mm, BODY frame at the zero pose"]
    lines += [f"v {_r(x, 2):.2f} {_r(y, 2):.2f} {_r(z, 2):.2f}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    return "\n".join(lines) + "\n"


def _quat(R: np.ndarray) -> tuple:
    from musclerig.body import _quat_from_matrix
    q = np.asarray(_quat_from_matrix(R))
    if q[0] < 0:
        q = -q
    return tuple(q)


def primitive_shape(p: Prim, body: Body) -> tuple:
    """(centre, rotation matrix, semi-axes) of a primitive in the BODY frame at the zero pose."""
    A = body.origin(p.joint)
    if p.to:
        B = body.origin(p.to)
        z = B - A
        length = float(np.linalg.norm(z))
        z /= length
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        return (A + B) / 2, R, (p.radii[0], p.radii[1], length / 2 + p.pad)
    a = math.radians(p.tilt)
    R = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
    return A + np.asarray(p.offset, dtype=np.float64), R, tuple(p.axes)


# ---- the files ---------------------------------------------------------------------------------------

def mms_fields(file: str) -> list:
    """An `inst mms`: the shape file, then one key per row of the parameter table: Figure 4.19's
    always, MuscleRig's where they differ from the thesis's (what a missing key means)."""
    import musclerig_native as N
    from musclerig.model import Quoted, make_field
    values = {r["name"]: r["default"] for r in N.muscle_parameters()}
    values.update(points=POINTS, slices=SLICES)
    fields = [make_field("file", Quoted(file))]
    for r in N.muscle_parameters():
        v = values[r["name"]]
        if not r["flags"] & N.PARAM_FIGURE and float(v) == r["thesis"]:
            continue
        if r["kind"] == "enum":
            v = r["choices"][int(v)]
        elif r["kind"] == "int":
            v = int(v)
        fields.append(make_field(r["model_key"], v))
    return fields


@dataclass
class Written:
    files: dict = field(default_factory=dict)  # relative path -> text
    muscles: int = 0
    parts: int = 0
    lines: int = 0


def build(template: str = TEMPLATE) -> Written:
    """Every file of the sample as text (relative path -> text)."""
    from musclerig.model import Quoted, make_field, make_instance, model_file_text, primitive_instance, \
        skin_instance, PrimitiveSpec, ShapeSpec
    body = Body(template)
    out = Written()
    instances = [make_instance("skeleton", 1, [
        make_field("high", 1749.790039), make_field("spine_ratio", 1.0), make_field("high_lateral_scale", 1.0),
        make_field("low_lateral_scale", 1.0), make_field("frontal_ratio", 1.0), make_field("gender", "male"),
        make_field("template", Quoted("newton.tpl"))])]
    mms_id = 0
    for k, (side, m) in enumerate(sided_muscles()):
        name = muscle_name(side, m)
        fields = [make_field("name", Quoted(name)), make_field("type", "muscle"), make_field("group", *m.groups)]
        mms = []
        for part in m.parts:
            shape = belly_shape(part, m.out, body)
            mms_id += 1
            file = f"{MESHES}/{name}_{part.name}.obj"
            out.files[file] = obj_text(shape.vertices, shape.faces, f"{name}, {part.name.replace('_', ' ')}")
            mms.append(make_instance("mms", mms_id, mms_fields(file)))
            for li, line in enumerate(part.lines):
                ends = [body.local(p) for p in line.points]
                length = line_length(np.array([body.world(p) for p in line.points]))
                tendons = (shape.tendon_origin, shape.tendon_insertion) if li == 0 else (0.0, 0.0)
                fields.append(make_field("origin", "joint", ends[0][0], "position", *(_r(c, 4) for c in ends[0][1])))
                for dof, pos in ends[1:-1]:
                    fields.append(make_field("control", "joint", dof, "position", *(_r(c, 4) for c in pos)))
                fields.append(make_field("insertion", "joint", ends[-1][0], "position",
                                         *(_r(c, 4) for c in ends[-1][1])))
                fields += [make_field("tendon_origin", tendons[0]), make_field("tendon_insertion", tendons[1]),
                           make_field("mms", mms_id if li == 0 else -1), make_field("rotation", 0.0)]
                if length <= tendons[0] + tendons[1]:
                    raise ValueError(f"{name} {part.name}: its tendons leave no belly")
                out.lines += 1
            out.parts += 1
        instances.append(make_instance("model", 100 + k, fields))
        instances += mms
        out.muscles += 1
    for k, p in enumerate(sided_primitives()):
        centre, R, axes = primitive_shape(p, body)
        d = body.node(p.joint)
        j = body.sk.dof_joint[d]
        D = np.asarray(body.state.dof_frame[d], dtype=np.float64)
        o = np.asarray(body.state.joint_origin[j], dtype=np.float64)
        shape = ShapeSpec(tuple(_r(c, 4) for c in D.T @ (centre - o)), tuple(_r(a, 3) for a in axes),
                          tuple(_r(c, 6) for c in _quat(D.T @ R)))
        instances.append(primitive_instance(PrimitiveSpec(500 + k, p.name, p.kind, body.sk.dof_names[d],
                                                          list(p.groups), shape)))
    instances.append(skin_instance(SKIN, 1))
    out.files[MODEL] = model_file_text(MODEL, instances)
    out.files.update(skeleton_files(template))  # the skeleton beside the model: the folder is self-contained
    out.files["README.md"] = readme(out)
    return out


def readme(w: Written) -> str:
    rows = []
    for side, m in sided_muscles():
        if side == "left":
            continue
        lines = sum(len(p.lines) for p in m.parts)
        parts = ", ".join(p.name.replace("_", " ") for p in m.parts)
        groups = ", ".join(m.groups)
        if any(g.startswith("right_") for g in m.groups):
            groups += " (left_ on the left)"
        rows.append(f"| {m.name.replace('_', ' ')} | {'right and left' if m.paired else 'unpaired'} | "
                    f"{len(m.parts)}: {parts} | {lines} | {groups} |")
    prims = ", ".join(p.name for p in PRIMITIVES)
    skin = ", ".join(f"{k} {v:g}" for k, v in SKIN.items())
    return "\n".join([
        "# The full-body sample",
        "",
        "`body.M` is a whole body of muscles on the newton BODY skeleton (`newton.tpl`, a copy of `samples/newton.tpl` beside it, as a model reads its files only from its own folder) at the scale of the",
        f"thesis's section 5.5: {w.muscles} muscles made of {w.parts} fusiform parts on {w.lines} action lines, "
        "with the volume",
        "primitives that fill the body under them and the skin's settings. Import it with *File > Import >",
        "MuscleRig Model* (or `bpy.ops.musclerig.import_model`): an armature, one muscle object per part",
        "(named after its shape file, e.g. `right_deltoid_acromial`), the primitives and a skin over them all.",
        "`tools/demo_body.py` walks it (`out/demo/body_walk_*.png`, `body_walk.blend`) and `make bench` times",
        "its frame.",
        "",
        "The thesis counts its model's muscles but does not list them (its Figure 5.13 is a picture), so the",
        "choice is this sample's own: the large superficial muscles of the trunk and limbs, paired, and the",
        "diaphragm, the one unpaired muscle (33 = 2 x 16 + 1).",
        "",
        "Every file here is written by `tools/make_body_sample.py` from one table; edit the table and run it",
        "again (`.venv/bin/python tools/make_body_sample.py`), never these files. `meshes/` holds each part's",
        "shape (OBJ, mm, the BODY frame at the zero pose): a fusiform belly designed as the thesis's ellipsoids",
        "are (4.4.2), drawn out along the part's first action line and lying on the bones beneath it. A part's",
        "other lines are the thesis's extra action lines: they pull, and the shape follows the first.",
        "",
        "| muscle | sides | parts | action lines (each side) | skin groups |",
        "| --- | --- | --- | --- | --- |",
        *rows,
        "",
        "The table gives each point on the bone it rides on, where it is on the standing skeleton; the file",
        "writes it in that joint's last DOF node frame (mm). Control points bend a line over the patella, round",
        "the ribcage to the armpit, over the humeral head, through the carpal tunnel and under the ankle's",
        f"retinaculum. Each part simulates a grid of {POINTS} points by {SLICES} slices "
        f"({POINTS * SLICES + 2} particles), quasi-static (MuscleRig's default).",
        "",
        f"Primitives (metaballs; `r_`/`l_` ones on both sides): {prims}. Skin: {skin}.",
        "",
    ])


def skeleton_files(template: str = TEMPLATE) -> dict:
    """The template and its joint limits, copied beside the model (name -> text)."""
    folder = os.path.dirname(template)
    return {name: open(os.path.join(folder, name), encoding="utf-8").read() for name in ("newton.tpl", "newton.jts")}


def write(out_dir: str = OUT, template: str = TEMPLATE) -> Written:
    w = build(template)
    os.makedirs(os.path.join(out_dir, MESHES), exist_ok=True)
    for rel, text in w.files.items():
        with open(os.path.join(out_dir, rel), "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    return w


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=OUT)
    args = p.parse_args()
    w = write(args.out)
    print(f"{args.out}: {w.muscles} muscles, {w.parts} parts, {w.lines} action lines, {len(w.files)} files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
