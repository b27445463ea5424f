# SPDX-License-Identifier: GPL-3.0-or-later
"""The live wrap: with *Live* on, a template whose marker pairs change is
wrapped again onto its target from the previous result, and its shape key
updated, while the user places markers.

A change is seen after the depsgraph update that follows it (a marker
added, removed, renamed or moved with the marker buttons, a vertex group
edited, Edit Mode left): :func:`refresh` reads the template, the target and
their pairs as the Wrap button does (:func:`services.correspond_scene.prepare`),
and when the pairs differ from the last wrap's, wraps again with the core's
warm start (``start=``: the alignment, the target's closest-point search,
the system's matrices and the factorisation are kept; one iteration of
the last closest-point level runs, from the last solve, and the last fold
repair is carried over; the closest points are tracked from one update to
the next, :mod:`core.closest_tracking`). Correspondence settings that
differ from the last wrap's also make :func:`refresh` wrap again, at the
next update it runs on, cold when the core sees them (a warm start keeps
the old settings' matrices; a setting changed from Python updates nothing
by itself, so it waits for the next marker change). The first wrap of a pair, or one after a mesh
changed, is cold, and prepares that tracking. The result is written as the Wrap button
writes it (same key, same stored report), so the key is the same whichever
made it; the status line says what the warm start saved.

The previous results are held here, in memory, by the objects' identity
(``session_uid``: a renamed object keeps its wrap, an object that takes
another's name does not). They are not saved with the .blend: after a file
load the first change wraps cold.

The wrap runs in the handler, so the interface waits for it (measured on
SCAPE in ``benchmarks/bench_live_wrap.py``).
"""

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from . import correspond, correspond_scene

__all__ = ["LiveWrap", "refresh", "forget", "live_templates", "after_depsgraph_update"]


@dataclass
class LiveWrap:
    """The last live wrap of one template onto one target.

    Attributes
    ----------
    markers : (k, 2) int64 array
        The pairs it was wrapped with.
    result : core.correspond.Correspondence
        Its result (``state`` is what a warm start reuses).
    job : services.correspond.WrapJob
        What it ran: its mesh checks stand while the meshes are these.
    """

    markers: np.ndarray
    result: object
    job: object


_WRAPS = {}


def _key(template, target):
    return (template.session_uid, target.session_uid)


def forget(template=None):
    """Drop the held wraps of ``template`` (all of them with None)."""
    for key in [k for k in _WRAPS if template is None or k[0] == template.session_uid]:
        del _WRAPS[key]


def refresh(template, target, force=False):
    """Wrap ``template`` onto ``target`` again if their pairs or its
    correspondence settings changed since the last wrap (warm when only the
    pairs did, or the settings the core does not see: Frame, Min Matched).

    Parameters
    ----------
    template, target : bpy.types.Object
    force : bool
        Wrap even when the pairs and settings are the ones of the last wrap.

    Returns
    -------
    dict or None
        The stored fit report and, after a warm start, ``warm_start`` (the
        core's: levels, solves, cold and saved seconds); None when nothing
        changed.

    Raises
    ------
    InputError
        As the Wrap button's (the object named); nothing is written then.
    """
    options = correspond_scene.options_from_settings(template.dmorph_correspond)
    held = _WRAPS.get(_key(template, target))
    job = correspond_scene.prepare(template, target, options,
                                   checked=None if held is None else held.job)
    if (held is not None and not force and held.job.options == options
            and np.array_equal(held.markers, job.markers)):
        return None
    start = None
    # The warm start reuses the system's matrices and factorisation, made
    # with the settings of the wrap it starts from: under other settings
    # (Rigidity, the schedule) it lands where neither settings would.
    if (held is not None and held.job.options.core_options() == options.core_options()
            and held.result.state.problem.same_inputs(job.template.V, job.template.F,
                                                      job.target.V, job.target.F)):
        start = held.result
    # A cold wrap here is followed by warm ones: it prepares their tracking.
    result = correspond.run(job, start=start, track=start is None)
    report = correspond_scene.write(job, result)
    _WRAPS[_key(template, target)] = LiveWrap(job.markers.copy(), result, job)
    warm = result.report.get("warm_start")
    return dict(report, warm_start=warm) if warm else report


def live_templates(scene):
    """The scene's mesh objects with *Live* on."""
    return [ob for ob in scene.objects
            if ob.type == 'MESH' and ob.dmorph_correspond.live]


def _status(report):
    line = correspond_scene.summary(report)
    warm = report.get("warm_start")
    if warm:
        line += (f"; warm start, {warm['solves']} solves, "
                 f"{max(0.0, warm['saved_seconds']):.1f} s saved")
    return "Live: " + line


def _set_status(settings, text):
    # Only a change is written: a written property updates the depsgraph,
    # which calls the handler again.
    if settings.status != text:
        settings.status = text


def after_depsgraph_update(scene, depsgraph):
    """The depsgraph handler's work: refresh every live template whose
    template or target was updated. Errors go to the template's status line
    (a handler must not raise); a template in Edit Mode waits for Object
    Mode, where its vertex groups are written."""
    templates = live_templates(scene)
    if not templates:
        return
    updated = {u.id.original.session_uid for u in depsgraph.updates
               if hasattr(u.id, "original") and u.id.original is not None}
    for template in templates:
        settings = template.dmorph_correspond
        target = settings.target
        if target is None:
            _set_status(settings, "Live: set a target")
            continue
        # Turning Live on updates the template too: its first wrap. Our own
        # key write updates it again, after this handler: that refresh
        # finds the pairs unchanged and writes nothing.
        watched = {template.session_uid, target.session_uid,
                   template.data.session_uid, target.data.session_uid}
        if not watched & updated or template.mode == 'EDIT' or target.mode == 'EDIT':
            continue
        try:
            report = refresh(template, target)
        except InputError as exc:
            _set_status(settings, f"Error: {exc}")
            continue
        if report is not None:
            _set_status(settings, _status(report))
