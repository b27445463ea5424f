# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer Shape Keys between objects of .blend files: the ``transfer``
verb's workflow for ``SOURCE.blend:Object TARGET.blend:Object --out OUT.blend``.

The target's file is opened and the result saved as OUT.blend (the inputs
are never written). The source is that file's object when both specs name
one file; otherwise it is appended from its own file for the run (with
what its drivers read: the append brings their targets along) and removed
again afterwards. An appended object that a transferred driver reads (a
control empty, a face rig) is linked into the target's scene, so the saved
file plays the keys; the rest of the append is dropped. Then the same
:mod:`services.transfer_scene` as Transfer Shape Keys: read, compute, write.
Nothing is saved unless every key was written.
"""

import os
import time

import bpy

from ..bridge.mesh import append_object
from ..core.errors import InputError
from . import blendfile, transfer_scene
from .meshfiles import split_blend_spec
from .transfer import plain_report

__all__ = ["transfer_blend"]


def _object(path, name, role):
    ob = bpy.data.objects.get(name)
    if ob is None:
        raise InputError(f"{path}: has no object named {name!r} (objects: "
                         f"{', '.join(sorted(o.name for o in bpy.data.objects)) or 'none'})")
    if ob.type != 'MESH':
        raise InputError(f"{path}:{name}: the {role} is a {ob.type.lower()} object, not a mesh")
    return ob


def _append(path, name):
    """Append object ``name`` of ``path``; (it, the other objects the append brought)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    before = set(bpy.data.objects)
    source = append_object(path, name)
    if source.type != 'MESH':
        raise InputError(f"{path}:{name}: the source is a {source.type.lower()} object, not a mesh")
    return source, [o for o in bpy.data.objects if o not in before and o != source]


def _driver_targets(target):
    """The objects the target's key drivers read."""
    keys = target.data.shape_keys
    anim = keys.animation_data if keys is not None else None
    found = set()
    for fc in (anim.drivers if anim is not None else ()):
        for var in fc.driver.variables:
            found.update(t.id for t in var.targets if isinstance(t.id, bpy.types.Object))
    return found


def _tidy_append(source, brought, target, scene):
    """Drop the appended source; keep (linked into ``scene``) what the drivers read.

    Returns
    -------
    list of str
        The objects kept.
    """
    read = _driver_targets(target)
    kept = []
    for ob in brought:
        if ob in read:
            if not ob.users_collection:
                scene.collection.objects.link(ob)
            kept.append(ob.name)
        else:
            bpy.data.objects.remove(ob)
    data = source.data
    bpy.data.objects.remove(source)
    if data is not None and data.users == 0:
        bpy.data.meshes.remove(data)
    return kept


def transfer_blend(source_spec, target_spec, markers_path, out, options, progress=None):
    """Transfer the source object's shape keys onto the target object and save OUT.blend.

    Parameters
    ----------
    source_spec, target_spec : str
        ``file.blend:Object``.
    markers_path : str
        A pair file (source vertex first), or "" for the ``marker.*`` groups.
    out : str
        The .blend to save.
    options : services.transfer.TransferOptions
    progress : callable, optional

    Returns
    -------
    dict
        What :func:`services.transfer_scene.write` reports, the run's report,
        ``source``, ``target``, ``out``, ``kept`` (objects appended for the
        drivers) and ``seconds_total``.
    """
    start = time.perf_counter()
    source_path, source_name = split_blend_spec(source_spec)
    target_path, target_name = split_blend_spec(target_spec)
    if not out.lower().endswith(".blend"):
        raise InputError(f"--out {out}: the keys go into a .blend file")
    blendfile.open_blend(target_path)
    target = _object(target_path, target_name, "target")
    same = os.path.abspath(source_path) == os.path.abspath(target_path)
    if same:
        source, brought = _object(source_path, source_name, "source"), []
    else:
        source, brought = _append(source_path, source_name)
    try:
        job = transfer_scene.prepare(source, target, options, markers_path)
        result = transfer_scene.run(job, progress)
        written = transfer_scene.write(job, result)
    except InputError as exc:
        raise InputError(f"{source_spec} -> {target_spec}: {exc}") from None
    kept = [] if same else _tidy_append(source, brought, target, bpy.context.scene)
    saved = blendfile.save_blend(out)
    return dict(written, report=plain_report(result.report), source=source_spec,
                target=target_spec, out=saved, kept=kept, options=options.record(),
                seconds_total=round(time.perf_counter() - start, 4))
