"""A stand-in for Blender's UILayout in background tests (bpy has no window there): it records
what a panel or dialog draws and checks each name against the real RNA of the data and the
registered operators."""

import bpy

ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())


class _OperatorProps:
    def __init__(self, idname):
        module, name = idname.split(".")
        self.__dict__["_props"] = getattr(getattr(bpy.ops, module), name).get_rna_type().properties

    def __setattr__(self, key, value):
        assert key in self._props, f"operator has no property {key!r}"


class RecordingLayout:
    def __init__(self, log):
        self.log = log
        self.alert = False
        self.enabled = True

    def _icon(self, kw):
        assert kw.get("icon", "NONE") in ICONS, kw["icon"]

    def row(self, **kw):
        return RecordingLayout(self.log)

    column = box = row

    def label(self, text="", icon="NONE", **kw):
        self._icon({"icon": icon})
        self.log.append(("label", text))
        self.log.append(("icon", icon))

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{data.bl_rna.identifier} has no property {name!r}"
        self._icon(kw)
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kw):
        assert name in data.bl_rna.properties and search_name in search_data.bl_rna.properties
        self.log.append(("prop_search", name))

    def operator(self, idname, **kw):
        self._icon(kw)
        self.log.append(("operator", idname))
        return _OperatorProps(idname)

    def menu(self, idname, **kw):
        assert hasattr(bpy.types, idname), idname
        self.log.append(("menu", idname))

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kw):
        assert hasattr(bpy.types, list_type)
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("list", prop))


def draw(panel, context=None):
    context = context or bpy.context
    log = []
    panel_self = type("PanelSelf", (), {"layout": RecordingLayout(log)})()
    if hasattr(panel, "poll"):
        assert panel.poll(context)
    panel.draw(panel_self, context)
    return log
