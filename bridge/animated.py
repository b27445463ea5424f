# SPDX-License-Identifier: GPL-3.0-or-later
"""Custom property values of an object over a range of frames, as Blender's
animation system gives them (what a driver reading the property sees).

A property animated by one F-curve of the object's active action, and
nothing else, is that F-curve evaluated at each frame: no scene
evaluation. Anything else that can set it — a driver on the property, NLA
strips, an action played at another influence or blend, a muted F-curve —
is only known by evaluating the scene at each frame, so then the frames are
stepped through (``scene.frame_set``) and the evaluated object's values read;
the current frame is given back afterwards.
"""

import math

import bpy
import numpy as np

from . import compat

__all__ = ["property_values"]


def _steps_needed(ob, paths, curves):
    """Whether any of ``paths`` is set by more than its own active-action F-curve."""
    anim = ob.animation_data
    if anim is None:
        return False
    if any(fc.data_path in paths for fc in anim.drivers):
        return True
    if anim.use_nla and any(not track.mute for track in anim.nla_tracks):
        return True
    if anim.action is not None and (anim.action_influence != 1.0
                                    or anim.action_blend_type != 'REPLACE'):
        return True
    return any(curves[path].mute for path in paths if path in curves)


def _set_frame(scene, frame):
    whole = math.floor(frame)
    scene.frame_set(int(whole), subframe=float(frame - whole))


def property_values(ob, names, frames):
    """The custom properties ``names`` of ``ob`` at each of ``frames``.

    Parameters
    ----------
    ob : bpy.types.Object
    names : sequence of str
        Custom property names (``ob[name]`` holds a number).
    frames : (k,) int or float array

    Returns
    -------
    dict str -> (k,) float64 array
    """
    frames = np.asarray(frames, dtype=np.float64)
    paths = {f'["{name}"]': name for name in names}
    curves = {fc.data_path: fc for fc in compat.action_fcurves(ob) if fc.data_path in paths}
    if not _steps_needed(ob, paths, curves):
        out = {}
        for path, name in paths.items():
            fcurve = curves.get(path)
            out[name] = (np.full(len(frames), float(ob[name])) if fcurve is None else
                         np.array([fcurve.evaluate(f) for f in frames], dtype=np.float64))
        return out
    scene = bpy.context.scene
    current = scene.frame_current + scene.frame_subframe
    out = {name: np.empty(len(frames)) for name in names}
    try:
        for k, frame in enumerate(frames):
            _set_frame(scene, frame)
            evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
            for name in names:
                out[name][k] = float(evaluated[name])
    finally:
        _set_frame(scene, current)
    return out
