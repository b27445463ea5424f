# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker pairs for the correspondence (issue 3): vertex groups
``marker.<name>`` on the template and on a target, paired by name.

The template is the active object; the target is the one set in the
Correspondence panel (``ob.dmorph_correspond.target``), else the other
selected mesh object. Operators here add a pair (from the active vertex of
each object in Edit Mode, or from vertex indices given as properties),
rename, remove and select a pair, and import/export pairs as a text file of
0-based ``template target`` vertex indices, one pair a line (what
:func:`core.correspond.read_markers` reads; the names follow as comments).
"""

import os
import re

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from ..bridge import markers as bm_markers
from ..bridge.markers import MARKER_PREFIX, MarkerError
from ..bridge.context import active_template as _template

__all__ = ["pair_objects", "active_marker", "add_pair", "export_pairs", "import_pairs",
           "DMORPH_OT_marker_add", "DMORPH_OT_marker_rename", "DMORPH_OT_marker_remove",
           "DMORPH_OT_marker_select", "DMORPH_OT_markers_export", "DMORPH_OT_markers_import"]


def pair_objects(context, target_name=""):
    """The template (active object) and the target of a marker or
    correspondence operator.

    The target is, in this order: the object named ``target_name``, the
    template's ``dmorph_correspond.target``, the one other selected mesh.

    Raises
    ------
    MarkerError
        No mesh template, a target that is missing, not a mesh or the
        template itself, or no single other selected mesh.
    """
    template = context.object
    if template is None or template.type != 'MESH':
        what = "nothing" if template is None else f"'{template.name}' ({template.type.lower()})"
        raise MarkerError(f"the active object must be the template mesh, not {what}")
    target = None
    if target_name:
        target = bpy.data.objects.get(target_name)
        if target is None:
            raise MarkerError(f"no object named '{target_name}'")
    else:
        settings = getattr(template, "dmorph_correspond", None)
        target = settings.target if settings is not None else None
        if target is None:
            others = [o for o in (getattr(context, "selected_objects", None) or ())
                      if o != template]
            if len(others) != 1:
                raise MarkerError(
                    f"choose the target of '{template.name}': set it in the Correspondence "
                    f"panel or select exactly one other object ({len(others)} are selected)")
            target = others[0]
    if target.type != 'MESH':
        raise MarkerError(f"the target '{target.name}' is a {target.type.lower()} object, "
                          "not a mesh")
    if target == template or target.data == template.data:
        raise MarkerError(f"the target '{target.name}' is the template itself (or shares its mesh)")
    return template, target


def active_marker(ob):
    """The active vertex group of ``ob`` when it is a marker, else ""."""
    group = ob.vertex_groups.active
    return group.name if group is not None and group.name.startswith(MARKER_PREFIX) else ""


def add_pair(template, target, template_vertex, target_vertex, name=""):
    """Add the marker ``name`` (``marker.NNN`` when empty) on both objects.

    Nothing is written unless both groups can be made.

    Returns
    -------
    str
        The group name.
    """
    group = bm_markers.group_name(name) if name.strip() else \
        bm_markers.next_marker_name(template, target)
    if group == MARKER_PREFIX:
        raise MarkerError("a marker needs a name after 'marker.'")
    for ob, vertex in ((template, template_vertex), (target, target_vertex)):
        if ob.vertex_groups.get(group) is not None:
            raise MarkerError(f"'{ob.name}' already has a vertex group '{group}'")
        n = len(ob.data.vertices)
        if ob.mode == 'EDIT':
            ob.update_from_editmode()
            n = len(ob.data.vertices)
        if not 0 <= vertex < n:
            raise MarkerError(f"'{ob.name}': vertex {vertex} is outside 0..{n - 1}")
    bm_markers.add_marker(template, group, template_vertex)
    try:
        bm_markers.add_marker(target, group, target_vertex)
    except Exception:
        bm_markers.remove_marker(template, group)
        raise
    return group


def export_pairs(template, target, path):
    """Write the pairs as ``template target  # name`` lines.

    Returns
    -------
    MarkerPairs
    """
    found = bm_markers.pair_markers(template, target)
    lines = [f"# marker pairs: 0-based vertex indices, template '{template.name}' first, "
             f"then target '{target.name}'"]
    lines += [f"{a} {b}  # {name}" for name, (a, b) in zip(found.names, found.pairs.tolist())]
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise MarkerError(f"{path}: its folder does not exist")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return found


_NAMED = re.compile(r"^\s*\d+\s*[,:\s]\s*\d+\s*#\s*(\S+)\s*$")


def import_pairs(template, target, path, replace=False):
    """Make marker groups from a pair file on both objects.

    Names come from the ``# name`` comments that :func:`export_pairs`
    writes; other files get ``marker.NNN``. Pairs already present (same two
    vertices under any marker name) are skipped. All indices are checked
    before anything is written.

    Returns
    -------
    (added names, skipped count)
    """
    from ..core.correspond import check_markers, read_markers
    from ..core.mesh import MeshError

    try:
        pairs = read_markers(path)
        pairs = check_markers(pairs, len(template.data.vertices), len(target.data.vertices),
                              f"{path} ({template.name} -> {target.name})")
    except MeshError as exc:
        raise MarkerError(str(exc)) from exc
    names = {}
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            match = _NAMED.match(line)
            if match:
                a, b = (int(x) for x in re.findall(r"\d+", line.split("#", 1)[0])[:2])
                names[(a, b)] = bm_markers.group_name(match.group(1))
    if replace:
        for ob in (template, target):
            for name in bm_markers.marker_group_names(ob):
                bm_markers.remove_marker(ob, name)
    existing = set()
    if not replace:
        try:
            found = bm_markers.pair_markers(template, target)
            existing = {tuple(p) for p in found.pairs.tolist()}
        except MarkerError:
            pass  # an empty marker group: nothing to compare with; it is reported at the fit
    added, skipped = [], 0
    for a, b in pairs.tolist():
        if (a, b) in existing:
            skipped += 1
            continue
        name = names.get((a, b), "")
        if name and (template.vertex_groups.get(name) or target.vertex_groups.get(name)):
            name = ""
        added.append(add_pair(template, target, a, b, name))
    return added, skipped


def _report_error(op, exc):
    op.report({'ERROR'}, str(exc))
    return {'CANCELLED'}


class _PairOperator:
    target: StringProperty(
        name="Target", options={'SKIP_SAVE'},
        description="Target object (empty: the panel's target, else the other selected mesh)")

    @classmethod
    def poll(cls, context):
        return _template(context) is not None


class DMORPH_OT_marker_add(_PairOperator, bpy.types.Operator):
    """Add a marker pair: the active vertex in Edit Mode on the template (active object) and on
    the target"""

    bl_idname = "dmorph.marker_add"
    bl_label = "Add Marker Pair"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Name", options={'SKIP_SAVE'},
                         description="Marker name (empty: marker.001, marker.002, ...)")
    template_vertex: IntProperty(name="Template Vertex", default=-1, min=-1,
                                 options={'SKIP_SAVE'},
                                 description="Vertex index on the template (-1: the active vertex "
                                             "selected in Edit Mode)")
    target_vertex: IntProperty(name="Target Vertex", default=-1, min=-1, options={'SKIP_SAVE'},
                               description="Vertex index on the target (-1: the active vertex "
                                           "selected in Edit Mode)")

    def execute(self, context):
        try:
            template, target = pair_objects(context, self.target)
            a = self.template_vertex if self.template_vertex >= 0 else \
                bm_markers.active_vertex(template)
            b = self.target_vertex if self.target_vertex >= 0 else \
                bm_markers.active_vertex(target)
            name = add_pair(template, target, a, b, self.name)
        except MarkerError as exc:
            return _report_error(self, exc)
        template.vertex_groups.active_index = template.vertex_groups[name].index
        self.report({'INFO'}, f"{name}: '{template.name}' vertex {a} <-> '{target.name}' "
                              f"vertex {b}")
        return {'FINISHED'}


class DMORPH_OT_marker_rename(_PairOperator, bpy.types.Operator):
    """Rename a marker pair on both objects"""

    bl_idname = "dmorph.marker_rename"
    bl_label = "Rename Marker Pair"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Marker", options={'SKIP_SAVE'},
                         description="Marker to rename (empty: the template's active marker)")
    new_name: StringProperty(name="New Name", options={'SKIP_SAVE'})

    def invoke(self, context, event):
        ob = _template(context)
        if not self.name:
            self.name = active_marker(ob)
        if not self.new_name:
            self.new_name = self.name[len(MARKER_PREFIX):]
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        try:
            template, target = pair_objects(context, self.target)
            old = bm_markers.group_name(self.name) if self.name else active_marker(template)
            if not old:
                raise MarkerError(f"'{template.name}' has no active marker to rename")
            new = bm_markers.group_name(self.new_name)
            if new == MARKER_PREFIX:
                raise MarkerError("give the marker a new name")
            owners = [ob for ob in (template, target) if ob.vertex_groups.get(old) is not None]
            if not owners:
                raise MarkerError(f"neither '{template.name}' nor '{target.name}' has '{old}'")
            for ob in owners:
                if old != new and ob.vertex_groups.get(new) is not None:
                    raise MarkerError(f"'{ob.name}' already has a vertex group '{new}'")
            for ob in owners:
                bm_markers.rename_marker(ob, old, new)
        except MarkerError as exc:
            return _report_error(self, exc)
        self.report({'INFO'}, f"{old} -> {new} on {', '.join(repr(o.name) for o in owners)}")
        return {'FINISHED'}


class DMORPH_OT_marker_remove(_PairOperator, bpy.types.Operator):
    """Remove a marker pair from both objects"""

    bl_idname = "dmorph.marker_remove"
    bl_label = "Remove Marker Pair"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Marker", options={'SKIP_SAVE'},
                         description="Marker to remove (empty: the template's active marker)")

    def execute(self, context):
        template = _template(context)
        name = bm_markers.group_name(self.name) if self.name else active_marker(template)
        if not name:
            self.report({'ERROR'}, f"'{template.name}' has no active marker to remove")
            return {'CANCELLED'}
        try:
            _, target = pair_objects(context, self.target)
        except MarkerError:
            target = None  # an unpaired marker can be removed from the template alone
        removed = [ob.name for ob in (template, target)
                   if ob is not None and bm_markers.remove_marker(ob, name)]
        if not removed:
            self.report({'ERROR'}, f"no object has the marker '{name}'")
            return {'CANCELLED'}
        self.report({'INFO'}, f"removed {name} from {', '.join(repr(n) for n in removed)}")
        return {'FINISHED'}


class DMORPH_OT_marker_select(_PairOperator, bpy.types.Operator):
    """Select the marker's vertex on the template and the target in Edit Mode (and frame it in
    the 3D View)"""

    bl_idname = "dmorph.marker_select"
    bl_label = "Select Marker Pair"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Marker", options={'SKIP_SAVE'},
                         description="Marker to select (empty: the template's active marker)")
    frame: BoolProperty(name="Frame", default=True, options={'SKIP_SAVE'},
                        description="Frame the selection in the 3D View")

    def execute(self, context):
        import bmesh

        template = _template(context)
        name = bm_markers.group_name(self.name) if self.name else active_marker(template)
        if not name:
            self.report({'ERROR'}, f"'{template.name}' has no active marker to select")
            return {'CANCELLED'}
        try:
            _, target = pair_objects(context, self.target)
        except MarkerError:
            target = None
        chosen = {}
        for ob in (template, target):
            if ob is None or ob.vertex_groups.get(name) is None:
                continue
            idx, w = bm_markers.marker_vertices(ob, [name])[name]
            if len(idx) == 0:
                self.report({'ERROR'}, f"'{ob.name}': marker group '{name}' holds no vertex")
                return {'CANCELLED'}
            chosen[ob] = idx
        if not chosen:
            self.report({'ERROR'}, f"no object has the marker '{name}'")
            return {'CANCELLED'}
        if context.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        view_layer = context.view_layer
        for ob in view_layer.objects:
            if ob.select_get() and ob not in chosen:
                ob.select_set(False)
        for ob in chosen:
            ob.select_set(True)
        view_layer.objects.active = template
        # Both objects in Edit Mode together (multi-object editing), only the
        # marker's vertices selected, its vertex the active element.
        with context.temp_override(active_object=template, object=template,
                                   selected_objects=list(chosen),
                                   selected_editable_objects=list(chosen)):
            bpy.ops.object.mode_set(mode='EDIT')
            bpy.ops.mesh.select_mode(type='VERT')
            bpy.ops.mesh.select_all(action='DESELECT')
        for ob, idx in chosen.items():
            bm = bmesh.from_edit_mesh(ob.data)
            bm.verts.ensure_lookup_table()
            for i in idx.tolist():
                bm.verts[i].select = True
            bm.select_history.clear()
            bm.select_history.add(bm.verts[int(idx[0])])
            bmesh.update_edit_mesh(ob.data, loop_triangles=False, destructive=False)
        template.vertex_groups.active_index = template.vertex_groups[name].index
        if self.frame and context.area is not None and context.area.type == 'VIEW_3D':
            bpy.ops.view3d.view_selected()
        self.report({'INFO'}, f"{name}: " + ", ".join(
            f"'{ob.name}' vertex {int(idx[0])}" for ob, idx in chosen.items()))
        return {'FINISHED'}


class DMORPH_OT_markers_export(_PairOperator, bpy.types.Operator):
    """Write the marker pairs as a text file of 0-based vertex index pairs (template target, one
    a line)"""

    bl_idname = "dmorph.markers_export"
    bl_label = "Export Marker Pairs"

    filepath: StringProperty(subtype='FILE_PATH', options={'SKIP_SAVE'})
    filter_glob: StringProperty(default="*.txt;*.cons;*.corr", options={'HIDDEN'})

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = bpy.path.ensure_ext(
                f"{_template(context).name}_markers", ".txt")
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        if not self.filepath:
            self.report({'ERROR'}, "give a file to write the marker pairs to")
            return {'CANCELLED'}
        try:
            template, target = pair_objects(context, self.target)
            found = export_pairs(template, target, bpy.path.abspath(self.filepath))
        except (MarkerError, OSError) as exc:
            return _report_error(self, exc)
        if found.unpaired:
            self.report({'WARNING'}, f"left out {len(found.unpaired)} unpaired markers: "
                                     f"{', '.join(found.unpaired[:5])}")
        self.report({'INFO'}, f"wrote {len(found.names)} pairs to {self.filepath}")
        return {'FINISHED'}


class DMORPH_OT_markers_import(_PairOperator, bpy.types.Operator):
    """Make marker pairs from a text file of 0-based vertex index pairs (template target, one a
    line; .cons/.corr with a count line too)"""

    bl_idname = "dmorph.markers_import"
    bl_label = "Import Marker Pairs"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: StringProperty(subtype='FILE_PATH', options={'SKIP_SAVE'})
    filter_glob: StringProperty(default="*.txt;*.cons;*.corr;*.yml;*.yaml", options={'HIDDEN'})
    replace: BoolProperty(name="Replace", default=False,
                          description="Remove the objects' marker groups first")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        if not os.path.isfile(path):
            self.report({'ERROR'}, f"{self.filepath}: no such marker file")
            return {'CANCELLED'}
        try:
            template, target = pair_objects(context, self.target)
            added, skipped = import_pairs(template, target, path, self.replace)
        except MarkerError as exc:
            return _report_error(self, exc)
        self.report({'INFO'}, f"{len(added)} marker pairs from {self.filepath}"
                              + (f" ({skipped} already there)" if skipped else ""))
        return {'FINISHED'}


classes = (DMORPH_OT_marker_add, DMORPH_OT_marker_rename, DMORPH_OT_marker_remove,
           DMORPH_OT_marker_select, DMORPH_OT_markers_export, DMORPH_OT_markers_import)
