# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap the template object onto a target object: the scene's side of
:mod:`services.correspond`.

Both meshes and their marker pairs (vertex groups ``marker.*``,
:mod:`services.markers`) are read once and checked, then the same
:func:`services.correspond.prepare` as the verb's checks them again as
arrays. The result, the unified model, becomes a shape key on the template
named after the target, and the fit report is stored on the template's Key
ID as ``key["dmorph_fit"][<key name>]`` (a dict custom property), with a
checksum of the positions written: that record is how a later run knows the
key as its own. A key of the target's name that no wrap wrote, or that was
changed since, is never overwritten: the result takes a free name
(``Dog.001``) and a warning says so. The template is held by identity (its
``session_uid``), so a rename during a modal run cannot send the result to
another mesh that took its name.

The meshes are read as they are, without modifiers or shape keys: the
template's key then sits under its own modifiers like any key of it, and a
target whose modifiers or keys change the shape the viewport shows (a
Subdivision, an Armature's pose, a key at 1) is wrapped as its mesh is, with
a warning naming them.

Frames: the target is read in the template's local frame (so object
transforms, including a non-uniform scale, count as the user sees them; a
mirroring one reverses the target's winding there, as Blender draws it).
The key is, by default, mapped back by the inverse of the markers'
similarity, so the unified model sits where the template is and has its
size (``frame = 'TEMPLATE'``); ``'TARGET'`` keeps it where the target is.
"""

import time
import zlib

import bpy
import numpy as np

from ..bridge import markers as bm_markers
from ..bridge import shape_keys
from ..bridge.mesh import (object_by_uid, read_mesh, triangles_in_space_of, unseen_changes,
                           vertices_in_space_of)
from ..core.errors import InputError
from .correspond import (CorrespondOptions, PaperWeights, Side, check_sides, flipped,
                         unified_vertices)
from .correspond import prepare as prepare_arrays
from .mesh_pair import check_mesh_pair

__all__ = ["FIT_PROPERTY", "CorrespondError", "options_from_settings", "prepare",
           "template_object", "is_own_key", "key_name_to_write", "write", "stored_report",
           "summary"]

FIT_PROPERTY = "dmorph_fit"
MAX_NAME = 63  # Blender's longest name, in bytes

# Figures of the core's report kept on the Key ID (all plain numbers / names).
REPORT_FIELDS = ("mean_distance_rel", "max_distance_rel", "mean_distance", "max_distance",
                 "matched", "flipped", "seconds", "markers", "marker_mean", "marker_max",
                 "marker_mean_rel", "marker_max_rel",
                 "coverage_mean_rel", "coverage_max_rel", "vertices", "triangles",
                 "target_vertices", "target_diagonal", "solves")


class CorrespondError(InputError):
    """Inputs the correspondence cannot run on; the message names the object."""


def options_from_settings(settings):
    """The :class:`services.correspond.CorrespondOptions` of a template's
    correspondence settings (``Object.dmorph_correspond``)."""
    paper = PaperWeights(
        w_smooth=settings.w_smooth, w_identity=settings.w_identity,
        closest_first=settings.closest_first, closest_last=settings.closest_last,
        steps=settings.steps, iterations=settings.paper_iterations,
        marker_first=settings.marker_first, marker_after=settings.marker_after)
    return CorrespondOptions(
        schedule=settings.schedule.lower(), iterations=settings.iterations, paper=paper,
        max_angle=float(settings.max_angle), max_distance=float(settings.max_distance) or None,
        reverse=float(settings.reverse), rigidity=float(settings.rigidity),
        frame=settings.frame.lower(), flip_target=bool(settings.flip_target),
        min_matched=float(settings.min_matched))


def _listed(names):
    return ", ".join(names[:6]) + (" ..." if len(names) > 6 else "")


def prepare(template, target, options, checked=None):
    """Read and check the template, the target and their markers.

    Parameters
    ----------
    template, target : bpy.types.Object
        Mesh objects (checked).
    options : services.correspond.CorrespondOptions
    checked : services.correspond.WrapJob, optional
        An earlier job of these objects. Where its meshes are these (the
        same arrays, the same flip), their checks stand and are not run
        again: a live wrap prepares the same meshes at every marker change
        (SCAPE: 0.09 of its 0.12 s).

    Returns
    -------
    services.correspond.WrapJob
        With ``key_name`` (the target's name) and ``marker_names``.

    Raises
    ------
    InputError
        With the object named: not a mesh, the template in Edit Mode, an empty
        or NaN mesh, a template and a target whose normals face opposite ways
        (``flip_target`` reverses the target's winding in the job's arrays,
        never in its mesh), an empty marker group, fewer than 3 pairs, a piece
        of the template with no marker and no overlap, a key name that is the
        template's Basis.
    """
    check_mesh_pair(template, target, ("template", "target"), CorrespondError,
                    {"template": "the result is written as a shape key"},
                    keys_written=("template",))
    tmesh = read_mesh(template)
    # A mirroring transform turns the target inside out in the template's
    # frame; Blender draws it as its winding says, and so the wrap takes it.
    F_target = triangles_in_space_of(target, template, read_mesh(target).F)
    sides = (Side(template.name, f"'{template.name}'", tmesh.V, tmesh.F),
             Side(target.name, f"'{target.name}'", vertices_in_space_of(target, template),
                  F_target))
    pieces = None
    if checked is not None and _same_meshes(checked, sides, options):
        mesh_warnings, pieces = list(checked.mesh_warnings), checked.template_pieces
    else:
        mesh_warnings = check_sides(*sides, options.flip_target)
    warnings = list(mesh_warnings)
    unseen = unseen_changes(target)
    if unseen:
        warnings.append(f"'{target.name}': the viewport shows it changed by its "
                        f"{_listed(unseen)}; the wrap reads its mesh without them (apply them, "
                        "or turn them off, to wrap onto the shape you see)")
    found = bm_markers.pair_markers(template, target, sides[0].V, sides[1].V)
    if found.template_only:
        warnings.append(f"'{template.name}': markers with no partner on '{target.name}' are "
                        f"left out: {_listed(found.template_only)}")
    if found.target_only:
        warnings.append(f"'{target.name}': markers with no partner on '{template.name}' are "
                        f"left out: {_listed(found.target_only)}")
    if found.several:
        warnings.append(found.several_warning())
    if len(found.names) < 3:
        raise CorrespondError(
            f"'{template.name}' and '{target.name}' share {len(found.names)} marker pairs; "
            "aligning the template with the target needs at least 3 (vertex groups "
            "'marker.<name>' of one vertex, with the same name on both)")
    if shape_keys.basis_name(template) == target.name:
        # With no keys yet the wrap makes a Basis of that name: the result would be the rest.
        raise CorrespondError(f"the target '{target.name}' has the name of the Basis key of "
                              f"'{template.name}' (or of the one the wrap makes when it has "
                              "none): rename one of them")
    job = prepare_arrays(*sides, found.pairs, options,
                         markers_label=f"markers '{template.name}' -> '{target.name}'",
                         warnings=warnings, marker_names=found.names, key_name=target.name,
                         template_pieces=pieces)
    job.template_uid = template.session_uid
    job.mesh_warnings = mesh_warnings
    return job


def _same_meshes(job, sides, options):
    """Whether ``job`` was made of the meshes ``sides`` with the same flip."""
    if job.mesh_warnings is None or job.options.flip_target != options.flip_target:
        return False
    target = flipped(sides[1]) if options.flip_target else sides[1]
    return all(np.array_equal(a.V, b.V) and np.array_equal(a.F, b.F)
               for a, b in ((job.template, sides[0]), (job.target, target)))


def template_object(job):
    """The job's template object, found by identity (``session_uid``), not by
    name: renamed meanwhile it is still found, and another mesh that took its
    name is not.

    Raises
    ------
    CorrespondError
        The template was deleted.
    """
    if job.template_uid is None:
        found = bpy.data.objects.get(job.template.name)
    else:
        found = object_by_uid(job.template_uid)
    if found is None or found.type != 'MESH':
        raise CorrespondError(f"the template '{job.template.name}' is gone")
    return found


def _fingerprint(template, name):
    """A checksum of the key's stored positions (hex text: ID properties hold
    32-bit signed integers only)."""
    co = shape_keys.read_key(template, name).astype(np.float32)
    return f"{zlib.crc32(co.tobytes()):08x}"


def is_own_key(template, name):
    """True when the key ``name`` of ``template`` is one a wrap wrote and
    nobody has changed since: its fit report is stored and its positions
    still have the checksum written then (a report from before checksums
    were kept counts as the wrap's)."""
    keys = template.data.shape_keys
    if keys is None or name not in keys.key_blocks or FIT_PROPERTY not in keys.keys():
        return False
    fits = keys[FIT_PROPERTY]
    if name not in fits.keys():
        return False
    written = fits[name].get("fingerprint")
    return written is None or written == _fingerprint(template, name)


def key_name_to_write(template, wanted):
    """``wanted`` when it is free or a key of our own (:func:`is_own_key`),
    else the first of ``wanted.001``, ``wanted.002``, ... that is: a key the
    user made (or changed) is never overwritten, and a rerun replaces the
    key it wrote before."""
    blocks = shape_keys.key_names(template) if template.data.shape_keys else []
    if wanted not in blocks or is_own_key(template, wanted):
        return wanted
    stem = wanted[:MAX_NAME - 4]
    for k in range(1, 1000):
        name = f"{stem}.{k:03d}"
        if name not in blocks or is_own_key(template, name):  # a rerun replaces its own
            return name
    raise CorrespondError(f"'{template.name}' has no free key name after '{wanted}'")


def _setting_record(options):
    """The settings a run used, as the panel's properties name them."""
    used = options.record()
    used.update(schedule=options.schedule.upper(), frame=options.frame.upper())
    return used


def write(job, result):
    """Write the unified model as the key ``job.key_name`` on the template
    and its fit report on the Key ID.

    The template is found by identity (:func:`template_object`); a key of
    that name the user made or changed is kept, and the result gets a free
    name (:func:`key_name_to_write`; ``job.key_name`` then says which, and
    ``job.warnings`` why).

    Raises
    ------
    CorrespondError
        The template went away or changed its vertex count during the run,
        or the result is not finite. Nothing is written then.

    Returns
    -------
    dict
        The stored report.
    """
    template = template_object(job)
    if len(template.data.vertices) != len(job.template.V):
        raise CorrespondError(f"'{template.name}' changed its vertex count during the run "
                              f"({len(job.template.V)} -> {len(template.data.vertices)})")
    if template.mode == 'EDIT':
        raise CorrespondError(f"'{template.name}' is in Edit Mode: the key was not written")
    V = unified_vertices(result, job.options.frame)
    if not np.isfinite(V).all():
        raise CorrespondError(f"the fit of '{template.name}' onto '{job.target.name}' is not "
                              "finite")
    if shape_keys.basis_name(template) == job.key_name:
        raise CorrespondError(f"'{template.name}': its Basis is now called '{job.key_name}', "
                              "like the key to write: the key was not written")
    name = key_name_to_write(template, job.key_name)
    if name != job.key_name:
        job.warnings.append(f"'{template.name}' has a key '{job.key_name}' that no wrap wrote "
                            f"(or that was changed since): the result is the new key '{name}'")
        job.key_name = name
    shape_keys.write_key(template, job.key_name, V)
    report = {"fingerprint": _fingerprint(template, job.key_name)}
    for field in REPORT_FIELDS:
        value = result.report.get(field)
        if value is not None:  # plain numbers: ID properties take no numpy scalars
            report[field] = int(value) if isinstance(value, (int, np.integer)) else float(value)
    scale, rotation, translation = result.similarity
    report.update({"target": job.target.name, "frame": job.options.frame.upper(),
                   "similarity_scale": float(scale),
                   "similarity_rotation": np.asarray(rotation, dtype=float).ravel().tolist(),
                   "similarity_translation": np.asarray(translation, dtype=float).tolist(),
                   "marker_names": len(job.marker_names), "warnings": len(job.warnings),
                   "written": time.strftime("%Y-%m-%d %H:%M:%S")})
    report.update({f"setting_{k}": v for k, v in _setting_record(job.options).items()})
    key_id = template.data.shape_keys
    if FIT_PROPERTY not in key_id.keys():
        key_id[FIT_PROPERTY] = {}
    key_id[FIT_PROPERTY][job.key_name] = report
    return report


def stored_report(ob, key_name):
    """The stored fit report of the key ``key_name`` of ``ob``, or None."""
    keys = ob.data.shape_keys if ob is not None and ob.type == 'MESH' else None
    if keys is None or FIT_PROPERTY not in keys.keys():
        return None
    fits = keys[FIT_PROPERTY]
    if key_name not in fits.keys():
        return None
    return fits[key_name].to_dict()


def summary(report):
    """One line for a user, every distance in percent of the target's diagonal."""
    markers = (f"; markers off by {100 * report['marker_mean_rel']:.3f}%"
               if "marker_mean_rel" in report else "")  # fits stored before it was kept
    return (f"mean distance {100 * report['mean_distance_rel']:.3f}% of the target's diagonal, "
            f"max {100 * report['max_distance_rel']:.2f}%{markers}; "
            f"{100 * report['matched']:.1f}% matched; {100 * report['flipped']:.2f}% flipped; "
            f"{report['seconds']:.1f} s")
