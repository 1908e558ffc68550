"""Bone-name to BODY-joint mapping for rigs the user already has. No bpy: plain pytest covers it.

Recognised conventions: Rigify's human metarig and Rigify-generated rigs (DEF-/ORG- bones),
Mixamo (``mixamorig:`` prefixes), Unreal's mannequin (``spine_01``, ``neck_01``, ``thigh_l``, ...),
and common side markings (``.L``/``_l``/``-L``, ``Left``/``left_``).

One rule for the neck in every convention: vc7 is the neck's (lowest) bone, vc8 the head's, the
bone that turns the head, since in BODY the head hangs from vc8.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# Joints the automatic mapping can fill, in BODY order.
SIDED_JOINTS = ("hip", "knee", "ankle", "subtalar", "mid_foot", "toe", "clav", "scap", "shoulder", "elbow", "wrist")
CENTER_JOINTS = ("pelvic", "vl1", "vl2", "vl3", "vt4", "vt5", "vt6", "vc7", "vc8")
BODY_JOINTS = ("pelvic",) + tuple(f"{s}_{j}" for s in "rl" for j in SIDED_JOINTS) + CENTER_JOINTS[1:]

# Side-free bone base names (lower case, separators removed) for each sided joint, best first.
SIDED_ALIASES = {
    "hip": ("thigh", "upleg", "upperleg", "femur", "hip"),
    "knee": ("shin", "leg", "lowerleg", "calf", "knee"),
    "ankle": ("foot", "ankle"),
    "toe": ("toe", "toebase", "toes", "ball"),
    "clav": ("shoulder", "clavicle", "clav", "collar"),
    "scap": ("scapula", "scap"),
    "shoulder": ("upperarm", "arm", "humerus"),
    "elbow": ("forearm", "lowerarm", "elbow"),
    "wrist": ("hand", "wrist"),
}

# Spine chains by convention: bone base name -> joint.
RIGIFY_SPINE = {"spine": "pelvic", "spine001": "vl1", "spine002": "vt4", "spine003": "vt5",
                "spine004": "vc7", "spine006": "vc8"}
MIXAMO_SPINE = {"hips": "pelvic", "spine": "vl1", "spine1": "vt4", "spine2": "vt5", "neck": "vc7", "head": "vc8"}
UNREAL_SPINE = {"pelvis": "pelvic", "spine01": "vl1", "spine02": "vt4", "spine03": "vt5", "spine04": "vt6",
                "neck01": "vc7", "head": "vc8"}
GENERIC_SPINE = {"pelvis": "pelvic", "hips": "pelvic", "hip": "pelvic", "lumbar": "vl1", "spine": "vl1",
                 "chest": "vt5", "thorax": "vt5", "neck": "vc7", "head": "vc8"}

# What a joint left without a bone costs (the panel says it): nothing rides on it.
UNMAPPED_COST = ("muscles and action-line points on these joints have no bone to ride on: a .M model or "
                 "another rig's muscles placed on them cannot be built; give each one you need a bone")

_PREFIX = re.compile(r"^(?:(DEF|ORG|MCH)-|mixamorig\d*:)", re.IGNORECASE)
_SUFFIX_SIDE = re.compile(r"^(?P<base>.+?)[._\- ](?P<side>[LRlr]|left|right|Left|Right)$")
_PREFIX_SIDE = re.compile(r"^(?P<side>left|right|Left|Right|L|R|l|r)(?:[._\- ]|(?=[A-Z]))(?P<base>.+)$")
_CAMEL_SIDE = re.compile(r"^(?P<side>Left|Right)(?P<base>[A-Z].*)$")


@dataclass(frozen=True)
class ParsedName:
    bone: str
    base: str     # lower case, separators removed
    side: str     # "r", "l" or ""
    prefix: str   # "def", "org", "mch", "mixamo" or ""


def _squash(text: str) -> str:
    return re.sub(r"[^a-z0-9]", "", text.lower())


def parse_bone_name(bone: str) -> ParsedName:
    """Splits a bone name into convention prefix, side and base name."""
    name = bone
    prefix = ""
    m = _PREFIX.match(name)
    if m:
        prefix = (m.group(1) or "mixamo").lower()
        name = name[m.end():]
    side = ""
    for pattern in (_CAMEL_SIDE, _SUFFIX_SIDE, _PREFIX_SIDE):
        m = pattern.match(name)
        if m:
            side = "l" if m.group("side").lower().startswith("l") else "r"
            name = m.group("base")
            break
    return ParsedName(bone, _squash(name), side, prefix)


def _rank(p: ParsedName) -> int:
    """Lower is better: deform bones first, then original/metarig bones, then the rest."""
    return {"def": 0, "": 1, "mixamo": 1, "org": 2, "mch": 9}.get(p.prefix, 5)


def detect_mapping(bone_names) -> dict[str, str]:
    """Maps BODY joint names to bone names. Joints with no plausible bone are left out."""
    parsed = [parse_bone_name(b) for b in bone_names]
    parsed = [p for p in parsed if p.prefix != "mch"]
    bases = {p.base for p in parsed}
    if any(p.prefix == "mixamo" for p in parsed):
        spine_table = MIXAMO_SPINE
    elif "spine001" in bases:
        spine_table = RIGIFY_SPINE
    elif "spine01" in bases or "neck01" in bases:
        spine_table = UNREAL_SPINE
    else:
        spine_table = GENERIC_SPINE

    mapping: dict[str, str] = {}
    ranks: dict[str, tuple] = {}

    def offer(joint: str, p: ParsedName, preference: int):
        key = (preference, _rank(p), p.bone)
        if joint not in ranks or key < ranks[joint]:
            ranks[joint] = key
            mapping[joint] = p.bone

    for p in parsed:
        if p.side:
            for joint, aliases in SIDED_ALIASES.items():
                if p.base in aliases:
                    offer(f"{p.side}_{joint}", p, aliases.index(p.base))
        elif p.base in spine_table:
            offer(spine_table[p.base], p, 0)
    # One bone drives one joint.
    used: dict[str, str] = {}
    for joint in sorted(mapping, key=lambda j: ranks[j]):
        bone = mapping[joint]
        if bone in used:
            del mapping[joint]
        else:
            used[bone] = joint
    return {j: mapping[j] for j in BODY_JOINTS if j in mapping}


def unmapped_joints(mapping: dict[str, str]) -> list[str]:
    """BODY joints with no bone, in BODY order."""
    return [j for j in BODY_JOINTS if not mapping.get(j)]
