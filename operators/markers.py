# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker pairs for the correspondence (:mod:`services.markers`): add, rename,
remove and select a pair, import and export them as a text file."""

import os

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from ..bridge.context import active_template
from ..bridge.markers import MARKER_PREFIX
from ..core.errors import InputError
from .base import DmorphOperator

__all__ = ["DMORPH_OT_marker_add", "DMORPH_OT_marker_rename", "DMORPH_OT_marker_remove",
           "DMORPH_OT_marker_select", "DMORPH_OT_markers_export", "DMORPH_OT_markers_import"]


class _PairOperator(DmorphOperator):
    target: StringProperty(
        name="Target", options={'SKIP_SAVE'},
        description="Target object (empty: the panel's target, else the other selected mesh)")

    @classmethod
    def poll(cls, context):
        return active_template(context) is not None


class DMORPH_OT_marker_add(_PairOperator, bpy.types.Operator):
    """Add a marker pair: the active vertex in Edit Mode on the template (active object) and on
    the target"""

    bl_idname = "dmorph.marker_add"
    bl_label = "Add Marker Pair"

    name: StringProperty(name="Name", options={'SKIP_SAVE'},
                         description="Marker name (empty: marker.001, marker.002, ...)")
    template_vertex: IntProperty(name="Template Vertex", default=-1, min=-1,
                                 options={'SKIP_SAVE'},
                                 description="Vertex index on the template (-1: the active vertex "
                                             "selected in Edit Mode)")
    target_vertex: IntProperty(name="Target Vertex", default=-1, min=-1, options={'SKIP_SAVE'},
                               description="Vertex index on the target (-1: the active vertex "
                                           "selected in Edit Mode)")

    def run(self, context):
        from ..services import markers

        template, target = markers.pair_objects(context, self.target)
        name, a, b = markers.add_pair(template, target, self.template_vertex, self.target_vertex,
                                      self.name)
        template.vertex_groups.active_index = template.vertex_groups[name].index
        return self.done(context, f"{name}: '{template.name}' vertex {a} <-> '{target.name}' "
                                  f"vertex {b}")


class DMORPH_OT_marker_rename(_PairOperator, bpy.types.Operator):
    """Rename a marker pair on both objects"""

    bl_idname = "dmorph.marker_rename"
    bl_label = "Rename Marker Pair"

    name: StringProperty(name="Marker", options={'SKIP_SAVE'},
                         description="Marker to rename (empty: the template's active marker)")
    new_name: StringProperty(name="New Name", options={'SKIP_SAVE'},
                             description="New marker name (without the marker. prefix)")

    def invoke(self, context, event):
        from ..services import markers

        if not self.name:
            self.name = markers.active_marker(active_template(context))
        if not self.new_name:
            self.new_name = self.name[len(MARKER_PREFIX):]
        return context.window_manager.invoke_props_dialog(self)

    def run(self, context):
        from ..services import markers

        template, target = markers.pair_objects(context, self.target)
        old = markers.marker_named(template, self.name, "rename")
        new, owners = markers.rename_pair(template, target, old, self.new_name)
        return self.done(context, f"{old} -> {new} on {', '.join(repr(o.name) for o in owners)}")


class DMORPH_OT_marker_remove(_PairOperator, bpy.types.Operator):
    """Remove a marker pair from both objects"""

    bl_idname = "dmorph.marker_remove"
    bl_label = "Remove Marker Pair"

    name: StringProperty(name="Marker", options={'SKIP_SAVE'},
                         description="Marker to remove (empty: the template's active marker)")

    def run(self, context):
        from ..services import markers

        template = active_template(context)
        name = markers.marker_named(template, self.name, "remove")
        removed = markers.remove_pair(context, template, name, self.target)
        return self.done(context, f"removed {name} from {', '.join(repr(n) for n in removed)}")


class DMORPH_OT_marker_select(_PairOperator, bpy.types.Operator):
    """Select the marker's vertex on the template and the target in Edit Mode (and frame it in
    the 3D View)"""

    bl_idname = "dmorph.marker_select"
    bl_label = "Select Marker Pair"

    name: StringProperty(name="Marker", options={'SKIP_SAVE'},
                         description="Marker to select (empty: the template's active marker)")
    frame: BoolProperty(name="Frame", default=True, options={'SKIP_SAVE'},
                        description="Frame the selection in the 3D View")

    def run(self, context):
        from ..services import markers

        template = active_template(context)
        name = markers.marker_named(template, self.name, "select")
        chosen = markers.select_pair(context, template, name, self.target, self.frame)
        return self.done(context, f"{name}: " + ", ".join(
            f"'{ob.name}' vertex {int(idx[0])}" for ob, idx in chosen.items()))


class DMORPH_OT_markers_export(_PairOperator, bpy.types.Operator):
    """Write the marker pairs as a text file of 0-based vertex index pairs (template target, one
    a line)"""

    bl_idname = "dmorph.markers_export"
    bl_label = "Export Marker Pairs"
    bl_options = {'REGISTER'}

    filepath: StringProperty(subtype='FILE_PATH', options={'SKIP_SAVE'},
                             description="Text file the marker pairs are written to")
    filter_glob: StringProperty(default="*.txt;*.cons;*.corr", options={'HIDDEN'})

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = bpy.path.ensure_ext(f"{active_template(context).name}_markers", ".txt")
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def run(self, context):
        from ..services import markers

        if not self.filepath:
            raise InputError("give a file to write the marker pairs to")
        template, target = markers.pair_objects(context, self.target)
        found = markers.export_pairs(template, target, bpy.path.abspath(self.filepath))
        left_out = ([f"left out {len(found.unpaired)} unpaired markers: "
                     f"{', '.join(found.unpaired[:5])}"] if found.unpaired else [])
        return self.done(context, f"wrote {len(found.names)} pairs to {self.filepath}", left_out)


class DMORPH_OT_markers_import(_PairOperator, bpy.types.Operator):
    """Make marker pairs from a text file of 0-based vertex index pairs (template target, one a
    line; .cons/.corr with a count line too)"""

    bl_idname = "dmorph.markers_import"
    bl_label = "Import Marker Pairs"

    filepath: StringProperty(subtype='FILE_PATH', options={'SKIP_SAVE'},
                             description="Text file of marker pairs to read")
    filter_glob: StringProperty(default="*.txt;*.cons;*.corr;*.yml;*.yaml", options={'HIDDEN'})
    replace: BoolProperty(name="Replace", default=False,
                          description="Remove the objects' marker groups first")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def run(self, context):
        from ..services import markers

        path = bpy.path.abspath(self.filepath)
        if not os.path.isfile(path):
            raise InputError(f"{self.filepath}: no such marker file")
        template, target = markers.pair_objects(context, self.target)
        added, skipped = markers.import_pairs(template, target, path, self.replace)
        return self.done(context, f"{len(added)} marker pairs from {self.filepath}"
                                  + (f" ({skipped} already there)" if skipped else ""))


classes = (DMORPH_OT_marker_add, DMORPH_OT_marker_rename, DMORPH_OT_marker_remove,
           DMORPH_OT_marker_select, DMORPH_OT_markers_export, DMORPH_OT_markers_import)
