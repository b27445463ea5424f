# SPDX-License-Identifier: GPL-3.0-or-later
"""A scene's render-related settings and objects, kept and given back.

:func:`kept` records every writable plain property (numbers, flags, enums,
strings, arrays) of the structs a render changes (``scene.render`` and its
image and FFmpeg settings, ``scene.display`` and its shading, the colour
management view, ``scene.cycles`` when Cycles is there), the scene's camera,
world, frame range and current frame, and which objects and data-blocks
exist; on leaving it sets them back and removes what was added, also when
the block failed. Recording every property rather than a list of the ones
touched today means a setting changed later (or by Blender as a side
effect: a new file format resets the colour mode) is put back too.
"""

import contextlib

import bpy

__all__ = ["kept"]

_SCENE_PROPS = ("camera", "world", "frame_start", "frame_end", "frame_step")
# Data-blocks a render setup may add (a camera, a ground plane, its material).
_DATA = ("objects", "cameras", "meshes", "materials", "lights")


def _structs(scene):
    structs = [scene.render, scene.render.image_settings, scene.render.ffmpeg,
               scene.display, scene.display.shading, scene.view_settings]
    cycles = getattr(scene, "cycles", None)
    if cycles is not None:
        structs.append(cycles)
    return structs


# The scene's wireframe colour type holds 0, which no item of its enum
# matches: reading it logs a warning. A viewport setting no render uses.
_SKIPPED = {"rna_type", "wireframe_color_type"}


def _plain(prop):
    return (not prop.is_readonly and prop.identifier not in _SKIPPED
            and prop.type not in {'POINTER', 'COLLECTION'})


def _value(struct, name):
    value = getattr(struct, name)
    if hasattr(value, "__len__") and not isinstance(value, str):
        if isinstance(value, (set, frozenset)):   # enum flags
            return set(value)
        return tuple(tuple(v) if hasattr(v, "__len__") else v for v in value)
    return value


def _record(struct):
    return [(p.identifier, _value(struct, p.identifier))
            for p in struct.bl_rna.properties if _plain(p)]


def _restore(struct, values):
    """Set back what differs; a second pass catches the values one setting
    resets when another is set (format, then its colour mode)."""
    for attempt in range(2):
        for name, value in values:
            if _value(struct, name) == value:
                continue
            try:
                setattr(struct, name, value)
            except (TypeError, ValueError, AttributeError):
                if attempt:   # refused twice: not settable in this state
                    raise


@contextlib.contextmanager
def kept(scene):
    """Run the block, then give ``scene`` back its settings and objects.

    Parameters
    ----------
    scene : bpy.types.Scene

    Yields
    ------
    None
        Objects, cameras, meshes, materials and lights made inside the block
        are removed after it; every recorded setting is set back, the frame
        last (with ``frame_set``, so the scene is evaluated there again).
    """
    structs = [(s, _record(s)) for s in _structs(scene)]
    scene_values = [(name, getattr(scene, name)) for name in _SCENE_PROPS]
    frame = (scene.frame_current, scene.frame_subframe)
    existing = {kind: set(getattr(bpy.data, kind)) for kind in _DATA}
    try:
        yield
    finally:
        for name, value in scene_values:
            if getattr(scene, name) != value:
                setattr(scene, name, value)
        for kind in _DATA:   # objects first: their data then has no users
            collection = getattr(bpy.data, kind)
            for block in [b for b in collection if b not in existing[kind]]:
                collection.remove(block)
        for struct, values in structs:
            _restore(struct, values)
        scene.frame_set(frame[0], subframe=frame[1])
