# SPDX-License-Identifier: GPL-3.0-or-later
"""Analyze Models, Export Analysis and Clear Analysis (:mod:`services.analysis_scene`)."""

import os

import bpy
from bpy.props import StringProperty

from ..bridge.context import active_template
from .base import TemplateOperator

__all__ = ["DMORPH_OT_analysis_run", "DMORPH_OT_analysis_export", "DMORPH_OT_analysis_clear"]


class _AnalysisOperator(TemplateOperator):
    status_owner = "dmorph_analysis"


class DMORPH_OT_analysis_run(_AnalysisOperator, bpy.types.Operator):
    """Compare the template's unified models by PCA over their deformation matrices"""

    bl_idname = "dmorph.analysis_run"
    bl_label = "Analyze Models"

    def run(self, context):
        from ..services import analysis_scene

        ob = active_template(context)
        selected = list(getattr(context, "selected_objects", None) or [])
        with self.reporting(context, f"Analysing the models of '{ob.name}'") as progress:
            analysis, paths = analysis_scene.run_analysis(ob, context.scene, selected, progress)
        message = ob.dmorph_analysis.status
        if paths:
            message += f"; files in {os.path.dirname(paths['distances.csv'])}"
        return self.done(context, message, analysis.pca.notes)


class DMORPH_OT_analysis_export(_AnalysisOperator, bpy.types.Operator):
    """Write the last analysis as CSV tables and PNG charts into a folder"""

    bl_idname = "dmorph.analysis_export"
    bl_label = "Export Analysis"
    bl_options = {'REGISTER'}
    status_owner = None

    directory: StringProperty(name="Folder", subtype='DIR_PATH',
                              description="Folder the CSV tables and PNG charts are written to")

    @classmethod
    def poll(cls, context):
        ob = active_template(context)
        return ob is not None and len(ob.dmorph_analysis.rows) >= 2

    def invoke(self, context, event):
        from ..services import analysis_scene

        if not self.directory:
            self.directory = analysis_scene.output_directory(context.object.dmorph_analysis)
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def run(self, context):
        from ..services import analysis_scene

        settings = active_template(context).dmorph_analysis
        paths = analysis_scene.export(settings, self.directory)
        return self.done(context, f"wrote {len(paths)} files to {settings.last_directory}")


class DMORPH_OT_analysis_clear(_AnalysisOperator, bpy.types.Operator):
    """Remove the analysis result and its scatter objects (collection 'DM Analysis')"""

    bl_idname = "dmorph.analysis_clear"
    bl_label = "Clear Analysis"

    def run(self, context):
        from ..services import analysis_scene

        analysis_scene.clear(active_template(context).dmorph_analysis)
        return {'FINISHED'}


classes = (DMORPH_OT_analysis_run, DMORPH_OT_analysis_export, DMORPH_OT_analysis_clear)
