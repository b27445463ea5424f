# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake Point Cache: per-frame positions of a rig's exact morph to a PC2 file.

Shape keys hold a linear slider exactly (eq. 2 and 3 are linear in ω), but a
sampled slider (pose-separated, per-triangle, size, refined) only at its
samples: between them the rig's hat functions mix two in-betweens linearly.
When such sliders move during an animation, this bake computes, for every
frame f of the range, what the core solves at the sliders' exact values:

    X(f) = V + sum over sliders s of  D_s(omega_s(f))

* ``V`` is the template's Basis.
* ``omega_s(f)`` is the slider's custom property ``ob["dm_<name>"]`` at frame
  f as the rig's drivers read it: its keyframe F-curve evaluated there (the
  constant property value when it is not animated), or, when a driver, NLA
  strips or a blended action set it, the scene evaluated at f
  (:mod:`bridge.animated`); clamped to the slider's [Min, Max] as the rig's
  keys are.
* ``D_s(omega)`` is the slider's offset from the Basis at that exact value:
  ``omega * Delta_s`` for a linear slider (its rig key, computed again through
  :func:`core.morph.slider_deltas`), and ``f_s(omega) - V`` for a sampled one,
  where ``f_s`` is the slider's blend function solved at ``omega`` itself
  (:meth:`services.rig.SliderSolver.shapes`: the blend function, the size
  solve, the merge model and the interpenetration refinement, just as Build
  Rig computes its samples), *not* the hat-function mix of the neighbouring
  in-betweens. ``D_s(0) = 0``: the rest pose, as the rig treats it.

Sliders are summed, as the rig's shape keys are; there is no joint solve of
several sliders. Other shape keys of the object (the models, the user's own)
do not enter (a warning names those that move it). A slider whose rig keys
the user has muted is at rest in the rig, and is left out of the bake
(:func:`switched_off`). The positions are
written to a PC2 file, a Mesh Cache modifier (first in the stack,
overwriting the positions, one sample a frame) plays it, and the rig's own
keys are muted, so the file renders the baked animation in any Blender,
with or without this extension. The keys the bake muted are recorded on the
Key ID (:data:`BAKE_MUTED`): :func:`clear_bake` unmutes those, and a key the
user had muted stays muted.
"""

import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..bridge import animated, compat, pointcache
from ..bridge.mesh import not_kept
from ..properties.template import BAKE_MUTED, ensure_slider_prop, slider_key_names
from .mesh_pair import check_keys_writable
from .progress import part_of, reporter
from .rig import SOLVE_SHARE, RigError, SliderSolver, is_rig_key, is_sampled, solving

__all__ = ["BAKE_MUTED", "BakeResult", "slider_values", "switched_off", "exact_positions",
           "bake_point_cache", "clear_bake"]


@dataclass
class BakeResult:
    """What :func:`bake_point_cache` wrote.

    Attributes
    ----------
    path : str
        The PC2 file (absolute).
    frames : (k,) int array
    positions : (k, n, 3) float64 array
        The baked positions (the file holds them as float32).
    omegas : dict str -> (k,) float array
        Each slider's value per frame.
    muted : list of str
        The rig keys muted.
    seconds : float
    warnings : list of str
        The template's and the solves' (a refinement that did not converge).
    """

    path: str
    frames: np.ndarray
    positions: np.ndarray
    omegas: dict
    muted: list
    seconds: float
    warnings: list = field(default_factory=list)


def slider_values(ob, frames):
    """Each slider's ω at each frame, as the rig's drivers read it (its
    keyframes, a driver on it, NLA strips: :func:`bridge.animated.property_values`),
    clamped to its range.

    Parameters
    ----------
    ob : bpy.types.Object
    frames : (k,) int or float array

    Returns
    -------
    dict str -> (k,) float64 array
        Slider name to its values.
    """
    props = {slider.name: ensure_slider_prop(ob, slider) for slider in ob.dmorph.sliders}
    read = animated.property_values(ob, list(props.values()), frames)
    values = {}
    for slider in ob.dmorph.sliders:
        omega = read[props[slider.name]]
        values[slider.name] = np.clip(omega, slider.minimum, slider.maximum)
    return values


def _bake_muted(keys):
    """The rig keys a bake muted, recorded on the Key ID (a set of names)."""
    return set(keys[BAKE_MUTED].keys()) if BAKE_MUTED in keys.keys() else set()


def switched_off(ob):
    """The sliders whose rig keys the user has muted (not a bake): the rig
    plays them at rest, and so does the bake.

    Returns
    -------
    set of str
        Slider names.

    Raises
    ------
    RigError
        A slider of which some rig keys are muted and some not (the rig then
        plays a mix of its in-betweens that no value of the slider gives).
    """
    keys = ob.data.shape_keys if ob is not None and ob.type == 'MESH' else None
    if keys is None:
        return set()
    ours = _bake_muted(keys)
    names = [kb.name for kb in keys.key_blocks]
    off = set()
    for slider in ob.dmorph.sliders:
        own = slider_key_names(slider.name, names)
        muted = [k for k in own if keys.key_blocks[k].mute and k not in ours]
        if muted and len(muted) < len(own):
            raise RigError(f"slider '{slider.name}' of '{ob.name}': its rig keys "
                           f"{', '.join(muted[:4])} are muted and the others not: unmute them, "
                           "or mute them all to leave the slider out of the bake")
        if muted:
            off.add(slider.name)
    return off


def _other_keys_in_effect(ob):
    """The shape keys not of the rig that move ``ob`` now or may over the
    range (a value off 0, an F-curve or a driver on it), unmuted: the bake
    holds the sliders alone, and its cache overwrites what those keys add."""
    keys = ob.data.shape_keys if ob is not None and ob.type == 'MESH' else None
    if keys is None or not keys.use_relative:
        return []
    # Not "animated": that is the bridge module this one reads sliders with.
    driven = {fc.data_path for fc in compat.action_fcurves(keys)}
    if keys.animation_data is not None:
        driven |= {fc.data_path for fc in keys.animation_data.drivers}
    return [kb.name for kb in keys.key_blocks
            if kb != keys.reference_key and not kb.mute and not is_rig_key(kb.name)
            and (kb.value != 0.0 or f'key_blocks["{kb.name}"].value' in driven)]


def exact_positions(ob, frames, backend=None, progress=None):
    """The exact morph of the rig at each frame (see the module docstring).

    Parameters
    ----------
    ob : bpy.types.Object
        A template with sliders (the rig need not be built).
    frames : (k,) int array
    backend : str, optional
        Sparse solver back-end.
    progress : callable, optional
        ``progress(fraction, message)``: after the linear sliders' solve and
        after each sampled slider's.

    Returns
    -------
    X : (k, n, 3) float64 array
        Local positions per frame.
    omegas : dict str -> (k,) float64 array
    warnings : list of str
    """
    if ob is not None and ob.mode == 'EDIT':
        raise RigError(f"'{ob.name}' is in Edit Mode: leave it before baking")
    frames = np.asarray(frames)
    solver = SliderSolver(ob, backend)
    V = solver.V
    omegas = slider_values(ob, frames)
    off = switched_off(ob)
    warnings = [f"'{ob.name}': slider '{name}' is left out of the bake: its rig keys are muted"
                for name in sorted(off)]
    others = _other_keys_in_effect(ob)
    if others:
        warnings.append(f"'{ob.name}': its shape keys {', '.join(others[:6])} (not the rig's) "
                        "move it now or are animated: the bake holds the sliders alone, and "
                        "its cache overwrites what those keys add")
    X = np.repeat(V[None], len(frames), axis=0)
    progress = reporter(progress)
    with solving(ob):
        # A slider at rest over the whole range adds nothing; nor does one
        # whose keys are muted, as the rig plays it.
        moving = [slider for slider in solver.sliders
                  if slider.name not in off and np.any(omegas[slider.name] != 0.0)]
        progress(0.0, f"solving {len(moving)} moving slider(s) over {len(frames)} frame(s)")
        items = solver.inputs(moving)
        sampled_count = sum(is_sampled(item.slider) for item in items)
        done = 0
        progress(1 / (1 + sampled_count), f"{len(moving) - sampled_count} linear slider(s) "
                                          "solved")
        for item in items:
            omega = omegas[item.slider.name]
            if not is_sampled(item.slider):
                X += omega[:, None, None] * item.delta[None]
                continue
            # One batched solve over the distinct non-zero values the animation visits.
            values, inverse = np.unique(omega, return_inverse=True)
            at_rest = values == 0.0
            offsets = np.zeros((len(values), len(V), 3))
            offsets[~at_rest] = solver.shapes(item, values[~at_rest]) - V
            X += offsets[inverse]
            done += 1
            progress((1 + done) / (1 + sampled_count),
                     f"slider '{item.slider.name}' solved at {int((~at_rest).sum())} value(s)")
    if not np.isfinite(X).all():
        raise RigError(f"'{ob.name}': the bake gave non-finite positions")
    return X, omegas, solver.warnings + warnings


def _check_writable(ob):
    """Refuse a template whose bake would not be saved (the object linked:
    its Mesh Cache modifier; its mesh or Key linked or overridden: the rig
    keys the bake mutes), or would stop other objects: the keys it mutes
    are on the mesh, which every object sharing it plays."""
    if ob.library is not None:
        raise RigError(f"the template '{ob.name}' is {not_kept(ob)}, where the bake's modifier "
                       "is not saved: make it local first")
    check_keys_writable(ob, "template", RigError)
    others = [o.name for o in bpy.data.objects if o.data == ob.data and o != ob]
    if others:
        raise RigError(f"the template '{ob.name}' shares its mesh '{ob.data.name}' with "
                       f"{', '.join(others[:4])}{' ...' if len(others) > 4 else ''}: the bake "
                       "mutes the rig's keys of that mesh, which would stop them playing the rig "
                       "too; make the mesh single-user first (Object > Relations > Make Single "
                       "User > Object & Data)")


def _absolute(path):
    if path.startswith("//") and not bpy.data.filepath:
        raise RigError(f"'{path}' is relative to the .blend, which is not saved yet: save it "
                       "or give an absolute path")
    return os.path.abspath(bpy.path.abspath(path))


def bake_point_cache(ob, path, frame_start, frame_end, backend=None, stage=None, progress=None):
    """Bake the exact morph of ``ob`` over a frame range to a PC2 file and play it.

    Parameters
    ----------
    ob : bpy.types.Object
    path : str
        The .pc2 to write; a ``//`` path is kept relative in the modifier.
    frame_start, frame_end : int
        Inclusive range, one sample a frame.
    stage : core.atomic.Stage, optional
        Write the cache to its temporary for ``path``, moved into place when
        the stage is committed (with the .blend that plays it); without one
        the file is in place on return (written whole, :mod:`core.atomic`).
    progress : callable, optional
        ``progress(fraction, message)``, fraction 0 to 1: the solves take
        ``rig.SOLVE_SHARE`` of it, then the cache is written.

    Returns
    -------
    BakeResult

    Raises
    ------
    RigError
        Naming the object and the problem; nothing has been written then.
    """
    start = time.perf_counter()
    frame_start, frame_end = int(frame_start), int(frame_end)
    if frame_end < frame_start:
        raise RigError(f"'{ob.name}': frame range {frame_start}..{frame_end} is empty")
    target = _absolute(path)
    if not os.path.isdir(os.path.dirname(target)):
        raise RigError(f"'{path}': folder {os.path.dirname(target)} does not exist")
    frames = np.arange(frame_start, frame_end + 1)
    if ob is not None and ob.type == 'MESH':
        _check_writable(ob)
    progress = reporter(progress)
    X, omegas, warnings = exact_positions(ob, frames, backend, part_of(progress, 0.0, SOLVE_SHARE))
    progress(SOLVE_SHARE, f"writing {len(frames)} frame(s) to {os.path.basename(target)}")
    pointcache.write_pc2(target if stage is None else stage.path(target), X,
                         start_frame=frame_start, sample_rate=1.0)
    pointcache.add_mesh_cache(ob, path, frame_start)
    muted = []
    keys = ob.data.shape_keys
    if keys is not None:
        ours = _bake_muted(keys)
        for block in keys.key_blocks:
            if is_rig_key(block.name) and not block.mute:
                block.mute = True
                ours.add(block.name)
                muted.append(block.name)
        keys[BAKE_MUTED] = {name: 1 for name in sorted(ours)}
    ob.data.update()
    progress(1.0, f"baked {len(frames)} frame(s)")
    return BakeResult(target, frames, X, omegas, muted, time.perf_counter() - start, warnings)


def clear_bake(ob):
    """Remove the bake's Mesh Cache modifier and unmute the rig keys the bake
    muted (a key the user had muted stays muted).

    Returns
    -------
    bool
        True when there was a bake to remove.
    """
    mod = ob.modifiers.get(pointcache.MODIFIER_NAME)
    if mod is not None:
        ob.modifiers.remove(mod)
    keys = ob.data.shape_keys if ob.type == 'MESH' else None
    if keys is not None:
        # A bake before the record was kept muted every rig key.
        ours = _bake_muted(keys) if BAKE_MUTED in keys.keys() else None
        for block in keys.key_blocks:
            if is_rig_key(block.name) and (ours is None or block.name in ours):
                block.mute = False
        if ours is not None:
            del keys[BAKE_MUTED]
    ob.data.update()
    return mod is not None
