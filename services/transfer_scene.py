# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer Shape Keys between two mesh objects: the scene's side of
:mod:`services.transfer`.

:func:`prepare` reads everything from Blender first: the source's chosen
keys (absolute positions, and what each is relative to), their settings
and drivers as plain data (:mod:`bridge.drivers`), the marker pairs
(``marker.*`` vertex groups, as the correspondence reads them, or a pair
file), the target's rest shape; and checks that no key it would write
belongs to the user. :func:`services.transfer.run` then computes every pose
on arrays (in a thread when modal), and :func:`write` writes all keys at
once: a failed or cancelled run has written nothing.

What the target gets, per chosen source key: a key of the same name (or two
halves ``<name>.L`` / ``<name>.R`` with a mirror split) holding the
transferred positions; its relative key mapped by name (a source key relative
to another key brings that key along, which is then written whole); its
``slider_min``/``slider_max``, ``value``, ``interpolation``, ``mute``, and its
``vertex_group`` when the target has a group of that name. The drivers on
the source key are copied onto each key made from it, every variable
pointing where the source's did, except that a reference to the source
itself (its object, its mesh, its Key) points at the target's own: a
corrective key driven by another key's value then follows the target's
key, and a key driven by a custom property of the source object reads that
property on the target (copied there, with its value, when the target has
none). Variables reading any other object (a face rig's bones, a control
empty) keep reading it, so one rig drives every character it was
transferred to.

The keys the extension made are recorded on the target's Key ID as
``key["dmorph_transfer"][<key name>] = {"source", "key", "digest"}`` (the
digest a fingerprint of the positions written): a re-run updates them. A key
of the same name that is not recorded, or whose positions are no longer the
ones written (sculpted since, or deleted and made again by the user), is the
user's, and the run refuses (naming it) rather than overwrite it. The
target's Basis and its other keys are never written.

Frames: the source is read in the target's local frame (object transforms
count as the user sees them; a mirroring one, a negative scale on either
object, reverses the source's winding there, as Blender draws it), so the
keys are in the target's own space.
"""

import hashlib
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..bridge import drivers as bm_drivers
from ..bridge import markers as bm_markers
from ..bridge import shape_keys
from ..bridge.mesh import object_by_uid, read_mesh, space_of, triangles_in_space_of
from ..bridge.vertex_groups import read_weights
from ..core.correspond import read_markers
from ..core.errors import InputError
from ..core.mirror import split_displacement
from .correspond import BackgroundRun, CorrespondenceCancelled, Side
from .mesh_pair import check_mesh_pair
from .transfer import TransferOptions, choose_keys, mirror_weights
from .transfer import prepare as prepare_arrays
from .transfer import run as run_arrays

__all__ = ["RECORD_PROPERTY", "TransferSceneError", "KeyPlan", "SceneTransfer",
           "options_from_settings", "pick_source", "made_keys", "check_objects", "marker_pairs",
           "prepare", "job_objects", "run",
           "BackgroundTransfer", "write", "summary", "CorrespondenceCancelled"]

RECORD_PROPERTY = "dmorph_transfer"
# Key settings copied as they are (the range before the value, which it clamps).
KEY_SETTINGS = ("slider_min", "slider_max", "value", "interpolation", "mute")


class TransferSceneError(InputError):
    """Objects Transfer Shape Keys cannot run on; the message names the object."""


@dataclass
class KeyPlan:
    """What one source key becomes on the target.

    Attributes
    ----------
    source_key : str
    names : tuple of str
        The target key, or its two halves (left, right).
    relative : str
        The source key it is relative to ("" for the Basis).
    settings : dict
        :data:`KEY_SETTINGS` and ``vertex_group`` ("" when the target has none of its name).
    drivers : list of dict
        :func:`bridge.drivers.read_drivers` of the source key.
    """

    source_key: str
    names: tuple
    relative: str
    settings: dict
    drivers: list


@dataclass
class SceneTransfer:
    """A checked transfer between two objects: the array job and what to write.

    Attributes
    ----------
    job : services.transfer.TransferJob
        Poses in the order of ``plans``.
    source_name, target_name : str
    plans : list of KeyPlan
    weights : (n_t,) float64 array or None
        Left-half share of each target vertex, when splitting.
    copied_properties : dict
        Custom properties of the source object its drivers read, to put on
        the target where it has none.
    warnings : list of str
    source_uid, target_uid : int or None
        The objects' ``session_uid``: :func:`write` finds them by identity,
        so a rename during a modal run does not send the keys to another
        object that took the target's name.
    """

    job: object
    source_name: str
    target_name: str
    plans: list
    weights: np.ndarray = None
    copied_properties: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    source_uid: int = None
    target_uid: int = None


def options_from_settings(settings):
    """The :class:`services.transfer.TransferOptions` of a target's transfer
    settings (``Object.dmorph_transfer``)."""
    keys = tuple(k.strip() for k in settings.keys.split(",") if k.strip())
    return TransferOptions(
        keys=keys, quality=settings.quality.lower(), frame=settings.frame.lower(),
        mirror=settings.mirror.lower(), mirror_axis=settings.mirror_axis.lower(),
        seam=float(settings.seam), mirror_group=settings.mirror_group,
        min_matched=float(settings.min_matched))


def pick_source(context, target, source_name=""):
    """The source of a transfer onto ``target`` (the active object): the
    object named ``source_name``, the target's ``dmorph_transfer.source``,
    or the one other selected mesh.

    Raises
    ------
    TransferSceneError
    """
    if target is None or target.type != 'MESH':
        what = "nothing" if target is None else f"'{target.name}' ({target.type.lower()})"
        raise TransferSceneError(f"the active object must be the target mesh, not {what}")
    if source_name:
        source = bpy.data.objects.get(source_name)
        if source is None:
            raise TransferSceneError(f"no object named '{source_name}'")
        return source
    settings = getattr(target, "dmorph_transfer", None)
    if settings is not None and settings.source is not None:
        return settings.source
    others = [o for o in (getattr(context, "selected_objects", None) or ()) if o != target]
    if len(others) != 1:
        raise TransferSceneError(
            f"choose the source of the keys for '{target.name}': set it in the Transfer panel "
            f"or select exactly one other object ({len(others)} are selected)")
    return others[0]


def _digest(target, name):
    """A fingerprint of a key's positions (float32 bytes as Blender holds them)."""
    V = shape_keys.read_key(target, name).astype(np.float32)
    return hashlib.blake2b(V.tobytes(), digest_size=8).hexdigest()


def made_keys(target, unchanged=False):
    """The keys of ``target`` a transfer made: {key name: {"source", "key", "digest"}}.

    Parameters
    ----------
    target : bpy.types.Object
    unchanged : bool
        Only those whose positions are still the ones the transfer wrote (a
        key the user has sculpted since, or replaced by one of the same name,
        is the user's).
    """
    keys = target.data.shape_keys if target is not None and target.type == 'MESH' else None
    if keys is None or RECORD_PROPERTY not in keys.keys():
        return {}
    record = keys[RECORD_PROPERTY].to_dict()
    present = {kb.name for kb in keys.key_blocks}
    return {name: value for name, value in record.items() if name in present
            and (not unchanged or value.get("digest") == _digest(target, name))}


def check_objects(source, target, keys_written=("target",)):
    """Two different mesh objects, neither in Edit Mode, the target's keys
    saved with the file when they are written, or TransferSceneError."""
    check_mesh_pair(source, target, ("source", "target"), TransferSceneError,
                    {role: "to transfer keys" for role in ("source", "target")},
                    keys_written=keys_written)


def _chosen_with_relatives(source, chosen, warnings):
    """The chosen keys and every key they are relative to (but the Basis)."""
    blocks, basis = source.data.shape_keys.key_blocks, shape_keys.reference_key(source)
    out = list(chosen)
    for name in out:  # grows while it runs: relatives of relatives
        relative = blocks[name].relative_key
        if relative is not None and relative != basis and relative.name not in out:
            out.append(relative.name)
            warnings.append(f"'{source.name}': key '{name}' is relative to '{relative.name}', "
                            "which is transferred too")
    return out


def _plans(source, target, keys, options, warnings):
    blocks, basis = source.data.shape_keys.key_blocks, shape_keys.reference_key(source)
    relatives = {blocks[k].relative_key.name for k in keys} - {basis.name}
    plans = []
    for name in keys:
        kb = blocks[name]
        # A key others are relative to is written whole: they need it as it is.
        split = options.mirror != "none" and name not in relatives
        settings = {s: getattr(kb, s) for s in KEY_SETTINGS}
        group = kb.vertex_group
        if group and target.vertex_groups.get(group) is None:
            warnings.append(f"'{target.name}' has no vertex group '{group}' (key '{name}' of "
                            f"'{source.name}' is limited to it): its key is not")
            group = ""
        settings["vertex_group"] = group
        try:
            described = bm_drivers.read_drivers(source.data.shape_keys, f'key_blocks["{name}"].')
        except bm_drivers.DriverCopyError as exc:
            raise TransferSceneError(f"'{source.name}': {exc}") from None
        relative = "" if kb.relative_key in (None, basis) else kb.relative_key.name
        names = (name + options.left, name + options.right) if split else (name,)
        plans.append(KeyPlan(name, names, relative, settings, described))
    split = {p.source_key for p in plans if len(p.names) == 2}
    for plan in plans:
        read = {t["data_path"] for d in plan.drivers for v in d["variables"]
                for t in v["targets"]
                if t["id_type"] == 'KEY' and t["id"] == source.data.shape_keys.name}
        for other in sorted(split):
            if any(path.startswith(f'key_blocks["{other}"]') for path in read):
                warnings.append(f"a driver of '{plan.source_key}' reads key '{other}', which "
                                f"is split into halves: on '{target.name}' it reads nothing")
    return plans


def _refuse_clashes(target, plans):
    """Refuse to write a key the user owns, or two keys of one name."""
    written = [n for p in plans for n in p.names]
    twice = sorted({n for n in written if written.count(n) > 1})
    if twice:
        raise TransferSceneError(f"the transfer would make two keys named {twice} on "
                                 f"'{target.name}' (a split half and a key of that name)")
    basis = shape_keys.basis_name(target)
    if basis in written:
        # With no keys yet the transfer makes a Basis of that name: the key would be the rest.
        raise TransferSceneError(f"'{target.name}': its Basis is called '{basis}' (or will be, "
                                 "when it has no keys yet), like a key the transfer would make: "
                                 "rename one of them")
    made, ours = made_keys(target), made_keys(target, unchanged=True)
    theirs = [n for n in written if n in shape_keys.key_names(target) and n not in ours]
    if theirs:
        edited = [n for n in theirs if n in made]
        raise TransferSceneError(
            f"'{target.name}' already has keys of its own named {', '.join(theirs[:6])}"
            f"{' ...' if len(theirs) > 6 else ''}"
            + (f" ({', '.join(edited[:6])} made by a transfer, but edited since)" if edited
               else "")
            + ": the transfer does not overwrite them (rename them, or leave those keys out)")


def _source_properties(source, plans):
    """Custom properties of the source object that its key drivers read."""
    found = {}
    for plan in plans:
        for driver in plan.drivers:
            for var in driver["variables"]:
                for t in var["targets"]:
                    path = t.get("data_path", "")
                    if (t["id_type"] == 'OBJECT' and t["id"] == source.name
                            and path.startswith('["') and path.endswith('"]')):
                        name = path[2:-2]
                        if name in source.keys():
                            found[name] = source[name]
    return found


def marker_pairs(source, target, V_source, V_target, markers_path, warnings):
    """The pairs of a file, or of the ``marker.*`` groups both objects share,
    and what messages call them; groups with no partner become a warning."""
    if markers_path:
        return read_markers(markers_path), markers_path
    found = bm_markers.pair_markers(source, target, V_source, V_target)
    if found.unpaired:
        warnings.append(f"markers with no partner are left out: {', '.join(found.unpaired[:6])}")
    if found.several:
        warnings.append(found.several_warning())
    if len(found.names) < 3:
        raise TransferSceneError(
            f"'{source.name}' and '{target.name}' share {len(found.names)} marker pairs; the "
            "transfer needs at least 3 (vertex groups 'marker.<name>' of one vertex, with the "
            "same name on both, or a pair file)")
    return found.pairs, f"markers '{source.name}' -> '{target.name}'"


def prepare(source, target, options, markers_path=""):
    """Read and check a transfer of the source's keys onto the target.

    Parameters
    ----------
    source, target : bpy.types.Object
    options : services.transfer.TransferOptions
    markers_path : str
        A pair file (source vertex first); empty: the ``marker.*`` groups.

    Returns
    -------
    SceneTransfer

    Raises
    ------
    InputError
        Naming the object: not a mesh, in Edit Mode, the source with no
        keys or none matching, a key the target owns by the name of one to
        make, too few markers, a bad pose (NaN), a missing mirror group.
    """
    options.check()
    check_objects(source, target)
    basis = shape_keys.reference_key(source)
    if basis is None:
        raise TransferSceneError(f"'{source.name}' has no shape keys to transfer")
    warnings = []
    chosen = choose_keys([n for n in shape_keys.key_names(source) if n != basis.name],
                         options.keys, f"'{source.name}'")
    keys = _chosen_with_relatives(source, chosen, warnings)
    plans = _plans(source, target, keys, options, warnings)
    _refuse_clashes(target, plans)

    # The source (rest and poses) in the target's local frame, its triangles
    # facing as Blender draws them there (a mirroring transform reverses them).
    to_target, _ = space_of(source, target)
    V_rest = shape_keys.read_key(source, basis.name)
    poses = np.stack([to_target(shape_keys.read_key(source, k)) for k in keys])
    V_target = shape_keys.read_rest(target)
    pairs, label = marker_pairs(source, target, V_rest, V_target, markers_path, warnings)
    job = prepare_arrays(Side(source.name, f"'{source.name}'", to_target(V_rest),
                              triangles_in_space_of(source, target, read_mesh(source).F)),
                         Side(target.name, f"'{target.name}'", V_target, read_mesh(target).F),
                         pairs, poses, keys, options, markers_label=label, warnings=warnings)
    weights = None
    if options.mirror != "none":
        group = None
        if options.mirror == "group":
            if target.vertex_groups.get(options.mirror_group) is None:
                raise TransferSceneError(f"'{target.name}' has no vertex group "
                                         f"'{options.mirror_group}' to split the keys by")
            group = read_weights(target, options.mirror_group)
        weights = mirror_weights(V_target, options, group)
    return SceneTransfer(job, source.name, target.name, plans, weights,
                         _source_properties(source, plans), job.warnings,
                         source.session_uid, target.session_uid)


def job_objects(job):
    """The source and target objects of a prepared job (a :class:`SceneTransfer`
    or an animation's): by identity when the job holds it, else by name;
    None for one that is gone."""
    found = []
    for name, uid in ((job.source_name, job.source_uid), (job.target_name, job.target_uid)):
        ob = bpy.data.objects.get(name) if uid is None else object_by_uid(uid)
        found.append(ob)
    return tuple(found)


def run(scene_job, progress=None, cancel=None):
    """Compute every key of a :class:`SceneTransfer` (arrays only: safe in a
    thread; :func:`services.transfer.run`)."""
    return run_arrays(scene_job.job, progress, cancel)


class BackgroundTransfer(BackgroundRun):
    """:func:`run` in a thread (:class:`services.correspond.BackgroundRun`)."""

    work = staticmethod(run)


def _positions(scene_job, result):
    """Every key to write: {name: (n_t, 3) positions}."""
    rest = scene_job.job.target.V
    by_key = dict(zip(scene_job.job.pose_names, result.vertices))
    out = {}
    for plan in scene_job.plans:
        X = by_key[plan.source_key]
        if len(plan.names) == 1:
            out[plan.names[0]] = X
        else:
            base = by_key[plan.relative] if plan.relative else rest
            left, right = split_displacement(base, X, scene_job.weights, plan.source_key)
            out[plan.names[0]], out[plan.names[1]] = left, right
    return out


def _remap(scene_job, source, target):
    """Driver targets: the source's object (by the name its drivers were read
    with), mesh and Key become the target's."""
    own = {('OBJECT', scene_job.source_name): ('OBJECT', target.name),
           ('MESH', source.data.name): ('MESH', target.data.name),
           ('KEY', source.data.shape_keys.name): ('KEY', target.data.shape_keys.name)}
    return lambda id_type, name: own.get((id_type, name), (id_type, name))


def write(scene_job, result):
    """Write every transferred key (and its drivers) on the target.

    Everything is checked before the first key is written: the objects are
    still there, the target still has its vertex count, no key of the user's
    took a name meanwhile, every position is finite.

    Returns
    -------
    dict
        ``keys`` (names written), ``created``, ``updated``, ``drivers``,
        ``seconds`` of the run, ``warnings`` and ``target`` (its name now).
    """
    source, target = job_objects(scene_job)
    check_objects(source, target)
    n = len(scene_job.job.target.V)
    if len(target.data.vertices) != n:
        raise TransferSceneError(f"'{target.name}' changed its vertex count during the run "
                                 f"({n} -> {len(target.data.vertices)}): nothing written")
    _refuse_clashes(target, scene_job.plans)
    positions = _positions(scene_job, result)
    if not all(np.isfinite(V).all() for V in positions.values()):
        raise TransferSceneError(f"the keys transferred onto '{target.name}' are not finite: "
                                 "nothing written")

    existing = set(shape_keys.key_names(target))
    had_keys = target.data.shape_keys is not None
    kept = {name: shape_keys.read_key(target, name) for name in positions if name in existing}
    try:
        drivers = _write_keys(scene_job, source, target, positions)
    except Exception:
        # Not expected once the checks above have passed; if it happens, put
        # the keys back as they were rather than leave half a transfer.
        shape_keys.remove_keys(target, lambda name: name in positions and name not in existing)
        for name, V in kept.items():
            shape_keys.write_key(target, name, V)
        if not had_keys:
            target.shape_key_clear()
        raise
    names = list(positions)
    return {"keys": names, "created": [k for k in names if k not in existing],
            "updated": [k for k in names if k in existing], "drivers": drivers,
            "seconds": float(result.report.get("run_seconds", 0.0)),
            "unpaired": int(result.report.get("unpaired", 0)),
            "warnings": list(scene_job.warnings) + list(result.report.get("warnings", [])),
            "target": target.name}


def _write_keys(scene_job, source, target, positions):
    """The keys, their settings and drivers, and the record; the drivers' count."""
    basis = shape_keys.ensure_basis(target)
    for name, V in positions.items():
        shape_keys.write_key(target, name, V, relative_key=basis)
    key_id = target.data.shape_keys
    blocks = key_id.key_blocks
    remap = _remap(scene_job, source, target)
    for prop, value in scene_job.copied_properties.items():
        if prop not in target.keys():
            target[prop] = value
            if prop in source.keys():  # its range and step, for the slider a user drags
                target.id_properties_ui(prop).update_from(source.id_properties_ui(prop))
    drivers = 0
    record = key_id[RECORD_PROPERTY].to_dict() if RECORD_PROPERTY in key_id.keys() else {}
    for plan in scene_job.plans:
        for name in plan.names:
            kb = blocks[name]
            kb.relative_key = blocks[plan.relative] if plan.relative else basis
            for setting in KEY_SETTINGS:
                setattr(kb, setting, plan.settings[setting])
            kb.vertex_group = plan.settings["vertex_group"]
            prefix = f'key_blocks["{name}"].'
            bm_drivers.remove_drivers(key_id, prefix)
            for described in plan.drivers:
                bm_drivers.write_driver(key_id, prefix, described, remap)
                drivers += 1
            record[name] = {"source": source.name, "key": plan.source_key,
                            "digest": _digest(target, name)}
    key_id[RECORD_PROPERTY] = record
    target.data.update()
    return drivers


def summary(written, source_name, target_name):
    """One line for a user."""
    updated = f" ({len(written['updated'])} updated)" if written["updated"] else ""
    return (f"'{source_name}' -> '{target_name}': {len(written['keys'])} keys{updated}, "
            f"{written['drivers']} drivers, in {written['seconds']:.1f} s")
