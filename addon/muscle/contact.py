"""Contact, Blender's side (issue 19): which meshes are colliders, where they are on this frame, and
which colliders and muscles each muscle keeps out of. The solve itself is native (muscle/contact.h):
this module only writes its inputs, once per frame, before the frame step.

- A collider is any closed mesh marked *Muscle Collider* (`object.musclerig_collider`): a bone
  mesh, an OpenSim bone, a capsule the artist models. It is rigid: its mesh (modifiers not applied)
  moved by its object's transform, which may be scaled, even unevenly (the scale is built into
  the native copy; a changed scale builds a new one), but not sheared.
- A muscle touches the colliders and the other muscles that share one of its collision groups,
  except those in its exclusion list (either way round), when its Contact Thickness is above 0.
  Muscle against muscle also needs Muscles on for both.
- Which bodies touch, and where the colliders are, are inputs of the frame natively (its key), so
  a kept frame made with other contacts is never shown; a quasi-static frame stays a function of
  the frame alone.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from .. import native, status


class ContactError(Exception):
    """A collider that cannot be used, worded for the artist (names the object)."""


@dataclass
class _Kept:
    id: int
    signature: str


class Colliders:
    """The colliders of one native MuscleSystem (the live one, or a Bake Shape Keys copy): each
    collider object's native copy, made again when its mesh or scale changes."""

    def __init__(self, system):
        self.system = system
        self.kept: dict[str, _Kept] = {}
        self.refused: dict[str, tuple[str, str]] = {}  # name -> (signature, message): said once per change
        self.notes: dict[str, str] = {}  # name -> what is approximate about a collider that was built

    def sync(self, scene, depsgraph, mm: float, warn=None, only=None) -> dict[str, int]:
        """Every collider of the scene (or those named in `only`: the ones some muscle touches)
        placed for this frame: {object name: native id}. A collider that cannot be used is left
        out, and `warn(name, message)` says why (once per change)."""
        ids = {}
        used = [o for o in collider_objects(scene) if only is None or o.name in only]
        for obj in used:
            ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
            signature = None
            try:
                scale, R, t = placement(ev.matrix_world, mm, obj.name)
                signature = _signature(obj, scale, mm)
                kept = self.kept.get(obj.name)
                if kept is None or kept.signature != signature:
                    if self.refused.get(obj.name, ("",))[0] == signature:
                        continue  # refused as it is: said already
                    kept = _Kept(self._add(obj, scale, mm), signature)
                    self.kept[obj.name] = kept
                self.system.set_collider_transform(kept.id, R, t)
            except ContactError as exc:
                if self.refused.get(obj.name, (None, ""))[1] != str(exc):
                    print(f"MuscleRig: warning: {exc}")
                self.refused[obj.name] = (signature, str(exc))
                self.kept.pop(obj.name, None)
                continue
            if (self.refused.pop(obj.name, None) is not None or obj.name not in self.notes) and warn is not None \
                    and status.WARNINGS.get(obj.name, "").startswith("collider"):
                status.unwarn(obj.name)
            ids[obj.name] = kept.id
        for name in [n for n in self.refused if n not in {o.name for o in used}]:
            self.refused.pop(name)  # unticked, deleted or touched by no muscle now
            if warn is not None:
                status.unwarn(name)
        if warn is not None:
            for name, (_, message) in self.refused.items():
                warn(name, message)
            for name, message in self.notes.items():
                if name in ids:
                    warn(name, message)
        return ids

    def _add(self, obj, scale, mm: float) -> int:
        from . import runtime
        N = native.native
        V = runtime.mesh_positions(obj.data).astype(np.float64) * (np.asarray(scale) * mm)
        F = runtime.mesh_triangles(obj.data)
        if not len(F):
            raise ContactError(f"collider '{obj.name}': its mesh has no faces; give it a closed surface, or "
                               f"untick Muscle Collider")
        try:
            collider = N.RigidCollider(V, F, obj.name)
            note = getattr(collider, "warning", "")
            if note:  # built, but inside/outside is approximate near the defects: said once per change
                message = (f"collider '{obj.name}': {note}; muscles are kept out of it, approximately near those "
                           f"edges (close the mesh for an exact inside)")
                print(f"MuscleRig: warning: {message}")
                self.notes[obj.name] = message
            else:
                self.notes.pop(obj.name, None)
            return self.system.add_collider(collider)
        except N.MuscleRigError as exc:
            detail = str(exc)
            prefix = f"mesh 'collider '{obj.name}'': "
            detail = detail[len(prefix):] if detail.startswith(prefix) else detail
            detail = detail.replace(" (a muscle shape must be a closed surface)", "")
            raise ContactError(f"collider '{obj.name}': its mesh is not a closed surface ({detail}); close it "
                               f"(Mesh > Clean Up > Fill Holes, or a Remesh modifier applied) or untick Muscle "
                               f"Collider") from None


def collider_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_collider.enabled
            and not o.musclerig_muscle.enabled]


def placement(matrix, mm: float, name: str = "collider"):
    """(scale [3], rotation [3, 3], translation [3] mm) of an object's world matrix; ContactError
    for a sheared one (an unevenly scaled parent turned against its child)."""
    M = np.array(matrix, dtype=np.float64)
    A = M[:3, :3]
    scale = np.linalg.norm(A, axis=0)
    if not np.all(np.isfinite(M)) or np.any(scale < 1e-12):
        raise ContactError(f"collider '{name}': its transform has a zero or invalid scale; give it a "
                           f"non-zero scale")
    R = A / scale
    if np.linalg.det(R) < 0:  # a mirrored object: the mirror is built into the copy
        scale[0] = -scale[0]
        R[:, 0] = -R[:, 0]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-5:
        raise ContactError(f"collider '{name}': its transform is sheared (a parent scaled unevenly and "
                           f"turned); apply the parent's scale, or parent the collider elsewhere")
    return tuple(float(s) for s in scale), R, M[:3, 3] * mm


def _signature(obj, scale, mm: float) -> str:
    from . import runtime
    h = hashlib.blake2b(digest_size=12)
    h.update(runtime.mesh_positions(obj.data).tobytes())
    h.update(runtime.mesh_triangles(obj.data).tobytes())
    h.update(np.round(np.asarray(scale, dtype=np.float64) * mm, 9).tobytes())
    return h.hexdigest()


def _mask(groups) -> int:
    return sum(1 << i for i, on in enumerate(groups) if on)


def _excluded(settings) -> set[str]:
    return {e.target.name for e in settings.contact_exclude if e.target is not None}


def wanted(muscles, collider_masks: dict[str, int]) -> dict[str, tuple[list[str], list[str]]]:
    """Pure: which colliders and muscles each muscle touches. `muscles`: [(name, thickness, mask,
    collide_muscles, excluded names)]; `collider_masks`: {collider name: mask}. Returns {muscle:
    (collider names, muscle names)}, both sorted; a muscle with thickness 0 touches nothing."""
    out = {}
    by_name = {m[0]: m for m in muscles}
    for name, thickness, mask, with_muscles, excluded in muscles:
        if not thickness > 0:
            out[name] = ([], [])
            continue
        cols = sorted(c for c, cm in collider_masks.items() if cm & mask and c not in excluded and c != name)
        others = []
        if with_muscles:
            for other, t2, m2, w2, ex2 in by_name.values():
                if other != name and t2 > 0 and w2 and m2 & mask and other not in excluded and name not in ex2:
                    others.append(other)
        out[name] = (cols, sorted(others))
    return out


def wanted_in_scene(scene, running) -> dict[str, tuple[list[str], list[str]]]:
    """`wanted` for the scene's colliders and these running muscles ([(obj, handle, extra)])."""
    masks = {o.name: _mask(o.musclerig_collider.groups) for o in collider_objects(scene)}
    rows = []
    for obj, _, _ in running:
        s = obj.musclerig_muscle
        rows.append((obj.name, s.contact_thickness, _mask(s.collision_groups), s.collide_muscles, _excluded(s)))
    return wanted(rows, masks)


def assign(system, collider_ids: dict[str, int], running, want) -> None:
    """Gives each running muscle its colliders and neighbours for this frame (`want`: from
    wanted_in_scene; colliders without an id, refused, are left out). Native calls are made only
    when a set changed."""
    handle_of = {obj.name: h for obj, h, _ in running}
    neighbours = hasattr(system, "set_muscle_neighbours")
    for obj, handle, extra in running:
        cols, others = want[obj.name]
        cols = [c for c in cols if c in collider_ids]
        ids = [collider_ids[c] for c in cols]
        if extra.get("contact_colliders") != ids:
            system.set_muscle_colliders(handle, ids)
            extra["contact_colliders"] = ids
        hs = [handle_of[o] for o in others]
        if neighbours and extra.get("contact_neighbours") != hs:
            system.set_muscle_neighbours(handle, hs)
            extra["contact_neighbours"] = hs
        extra["contact_names"] = (cols, others)


def _object(name: str):
    import bpy
    return bpy.data.objects.get(name)


# ---- the live system's colliders ----------------------------------------------------------------------

LIVE: dict = {"colliders": None}


def live(system) -> Colliders:
    c = LIVE["colliders"]
    if c is None or c.system is not system:
        c = LIVE["colliders"] = Colliders(system)
    return c


def clear() -> None:
    """The live system was dropped (file loaded, undo): its colliders go with it."""
    LIVE["colliders"] = None


def changed() -> None:
    """A collider or a muscle's contact settings changed: the next frame reads them again (nothing
    is kept from them but the native copies, which are checked by signature every frame)."""
    import bpy
    for window in getattr(bpy.context.window_manager, "windows", []):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def prepare(system, colliders: Colliders, scene, depsgraph, mm: float, running) -> None:
    """Before a frame step: the colliders some running muscle touches placed, and every running
    muscle given its contacts (nothing is built or placed while no muscle has contact on)."""
    want = wanted_in_scene(scene, running)
    needed = {c for cols, _ in want.values() for c in cols}
    ids = colliders.sync(scene, depsgraph, mm, warn=status.warn, only=needed)
    assign(system, ids, running, want)


# ---- the artist's edits (operators/contact.py) ---------------------------------------------------------

def mark_colliders(objects, on: bool = True) -> list[str]:
    """Marks meshes as colliders (or not); muscles are left alone. Returns the names changed."""
    changed_names = []
    for obj in objects:
        if obj.type == "MESH" and not obj.musclerig_muscle.enabled and obj.musclerig_collider.enabled != on:
            obj.musclerig_collider.enabled = on
            changed_names.append(obj.name)
    return changed_names


def exclude(muscle, others) -> list[str]:
    """Adds bodies to a muscle's exclusion list (it passes through them). Returns those added."""
    have = _excluded(muscle.musclerig_muscle)
    added = []
    for o in others:
        if o is not muscle and o.name not in have and (o.musclerig_collider.enabled or o.musclerig_muscle.enabled):
            muscle.musclerig_muscle.contact_exclude.add().target = o
            added.append(o.name)
    return added


def include(muscle, index: int) -> None:
    """Removes entry `index` of a muscle's exclusion list."""
    items = muscle.musclerig_muscle.contact_exclude
    if not 0 <= index < len(items):
        raise IndexError(f"muscle '{muscle.name}' has no exclusion {index + 1}")
    items.remove(index)


# ---- what the panel and the overlay show ---------------------------------------------------------------

_REPORTS: dict = {}


def report(obj, system=None) -> list[tuple[str, int, float]]:
    """Where a muscle presses at the frame it shows: [(body, nodes touching it, closest distance
    mm)]: per collider, its nodes within 0.05 mm of the gap and the closest node's distance (the
    gap when pressed); per neighbour muscle the native figures (a negative distance: overlap left).
    Cached per frame shown."""
    from . import runtime
    rt = runtime.RUNTIME.get(obj.name)
    if rt is None or not rt.last_decision:
        return []
    system = system or runtime.system()
    key = (rt.handle, obj.musclerig_muscle.contact_thickness, id(system), _frame_key(system, rt.handle))
    kept = _REPORTS.get(obj.name)
    if kept is not None and kept[0] == key:
        return kept[1]
    cols, _ = rt.extra.get("contact_names", ([], []))
    nodes = system.shown_world(rt.handle)
    gap = obj.musclerig_muscle.contact_thickness * rt.mm
    out = []
    colliders = live(system).kept
    for name in cols:
        kept_c = colliders.get(name)
        if kept_c is None:
            continue
        _, _, d = system.collider(kept_c.id).closest_points(nodes)
        touching = int((d < gap + 0.05).sum())
        if touching:
            out.append((name, touching, float(d.min())))
    if hasattr(system, "contact_pairs"):
        for other, depth, count in system.contact_pairs(rt.handle):
            other_name = next((n for n, r in runtime.RUNTIME.items() if r.handle == other), str(other))
            out.append((other_name, int(count), -float(depth)))
    _REPORTS[obj.name] = (key, out)
    return out


def rest_overlaps(obj, system=None) -> list[tuple[str, float, int]]:
    """[(other muscle, deepest mm, nodes)]: the muscles this one overlaps at the rest pose, an
    overlap kept as their rest offset (only pressing beyond it is contact)."""
    from . import runtime
    rt = runtime.RUNTIME.get(obj.name)
    system = system or runtime.system()
    if rt is None or not hasattr(system, "rest_overlaps"):
        return []
    names = {r.handle: n for n, r in runtime.RUNTIME.items()}
    return [(names.get(o, str(o)), float(d), int(c)) for o, d, c in system.rest_overlaps(rt.handle) if d > 0]


def _frame_key(system, handle) -> bytes:
    return np.asarray(system.shown_matrix(handle)).tobytes() + np.asarray(system.shown_nodes(handle))[:4].tobytes()


def pressed_points(obj, system=None) -> np.ndarray:
    """World mm [k, 3]: the muscle's nodes that lie on a collider (within 0.05 mm of the gap)."""
    from . import runtime
    rt = runtime.RUNTIME.get(obj.name)
    if rt is None or not rt.last_decision:
        return np.empty((0, 3))
    system = system or runtime.system()
    nodes = system.shown_world(rt.handle)
    gap = obj.musclerig_muscle.contact_thickness * rt.mm
    hit = np.zeros(len(nodes), dtype=bool)
    colliders = live(system).kept
    for name in rt.extra.get("contact_names", ([], []))[0]:
        kept_c = colliders.get(name)
        if kept_c is not None:
            _, _, d = system.collider(kept_c.id).closest_points(nodes)
            hit |= d < gap + 0.05
    return nodes[hit]
