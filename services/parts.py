# SPDX-License-Identifier: GPL-3.0-or-later
"""Parts and conjunctions as vertex groups, and their ramps.

A user marks rigid parts as vertex groups ``part.<name>`` and the
conjunctions between them as ``blend.<name>``, from the Edit-Mode selection
(selected vertices get weight 1, the others are left as they are; there are
no paint operators here, Blender's own weight painting works on the same
groups). :func:`read_parts` turns the groups into each part's ramped weight
(:func:`core.regions.conjunction_weights`), which the rig's pose-separated,
size and merge sliders use; :func:`write_ramps` writes those weights to
``ramp.<name>`` groups to look at in Weight Paint mode.

Vertices in no part and no conjunction form one more, implicit part called
``rest`` (the body, when only the ears are painted).
"""

from dataclasses import dataclass

import bpy
import numpy as np

from ..bridge import vertex_groups
from ..core import regions
from ..core.errors import InputError
from ..properties.template import BLEND_PREFIX, PART_PREFIX, RAMP_PREFIX
from .progress import reporter
from .template import RigError, read_template

__all__ = ["PartsError", "PartSetup", "part_group_names", "read_parts", "group_name",
           "group_from_selection", "write_ramps", "REST"]

REST = "rest"


class PartsError(InputError):
    """Painted parts the ramps cannot be made from; the message names the object."""


@dataclass
class PartSetup:
    """The painted parts of a template and their ramps.

    Attributes
    ----------
    names : list of str
        Part names (``"head"`` for ``part.head``; ``"rest"`` for the implicit part).
    groups : list of str
        The vertex group of each part (``""`` for the implicit rest).
    painted : (p, n) float64 array
        The painted weights, clipped to [0, 1] (the rest: 1 on its vertices).
    regions : list of str
        Conjunction groups (``blend.*``).
    vertex_weights : (p, n) float64 array
        Each part's weight with the ramps across the conjunctions; columns sum to 1.
    face_weights : (p, m) float64 array
        The same per triangle (mean of the corners).
    """

    names: list
    groups: list
    painted: np.ndarray
    regions: list
    vertex_weights: np.ndarray
    face_weights: np.ndarray

    def index(self, group):
        """Row of the part painted as vertex group ``group`` (or named so), or None."""
        if group in self.groups:
            return self.groups.index(group)
        if group in self.names:
            return self.names.index(group)
        return None


def part_group_names(ob):
    """The ``part.*`` and ``blend.*`` vertex groups of ``ob``, in group order."""
    names = [g.name for g in ob.vertex_groups]
    return ([n for n in names if n.startswith(PART_PREFIX) and len(n) > len(PART_PREFIX)],
            [n for n in names if n.startswith(BLEND_PREFIX) and len(n) > len(BLEND_PREFIX)])


def read_parts(ob, V, F, method=None):
    """Read the painted parts of ``ob`` and ramp them across the conjunctions.

    Parameters
    ----------
    ob : bpy.types.Object
        The template.
    V : (n, 3) float array
        Its Basis positions (distances are measured on them).
    F : (m, 3) int array
    method : {"dijkstra", "heat"}, optional
        Geodesics of the ramps; ``ob.dmorph.geodesic`` when omitted.

    Returns
    -------
    PartSetup

    Raises
    ------
    PartsError
        No ``part.*`` group, or ramps that cannot be made; names the object.
    """
    part_groups, blend_groups = part_group_names(ob)
    if not part_groups:
        raise PartsError(f"'{ob.name}' has no part.* vertex groups: select a part's vertices "
                         "in Edit Mode and make it a part (part.<name>)")
    if method is None:
        method = ob.dmorph.geodesic.lower()
    W = vertex_groups.read_group_weights(ob, part_groups + blend_groups)
    painted = np.clip(W[:len(part_groups)], 0.0, 1.0)
    masks = [w > 0 for w in W[len(part_groups):]]
    names = [g[len(PART_PREFIX):] for g in part_groups]
    groups = list(part_groups)
    used = np.zeros(len(V), dtype=bool)
    used[np.asarray(F).ravel()] = True
    in_region = np.any(masks, axis=0) if masks else np.zeros(len(V), dtype=bool)
    rest = used & ~in_region & (painted.max(axis=0) <= 0)
    if rest.any():
        if REST in names:
            raise PartsError(f"'{ob.name}': {int(rest.sum())} vertices are in no part and no "
                             f"conjunction, and a part is already called '{REST}': paint them")
        names.append(REST)
        groups.append("")
        painted = np.vstack([painted, rest[None] * 1.0])
    try:
        _, Wv, Wf = regions.conjunction_weights(V, F, painted, masks, method=method)
    except ValueError as error:
        raise PartsError(f"'{ob.name}': the part ramps could not be made: {error}") from None
    return PartSetup(names, groups, painted, list(blend_groups), Wv, Wf)


def group_name(kind, name):
    """``part.<name>`` or ``blend.<name>``; a name already carrying the prefix is kept."""
    prefix = {'PART': PART_PREFIX, 'BLEND': BLEND_PREFIX}[kind]
    name = name.strip()
    if not name:
        raise PartsError("a part or conjunction needs a name")
    return name if name.startswith(prefix) else prefix + name


def group_from_selection(ob, kind, name, remove=False):
    """Put the selected vertices of ``ob`` into ``part.<name>`` or
    ``blend.<name>`` with weight 1 (or take them out); other vertices keep
    their weights. Works in Edit Mode (it steps out and back in) and in
    Object Mode (the stored selection).

    Returns
    -------
    group : str
        The vertex group's name.
    count : int
        Selected vertices.
    """
    if ob is None or ob.type != 'MESH':
        raise PartsError("select a mesh object")
    group = group_name(kind, name)
    editing = ob.mode == 'EDIT'
    if editing:
        # Vertex groups cannot be written in Edit Mode; the selection is
        # flushed to the mesh on the way out.
        bpy.ops.object.mode_set(mode='OBJECT')
    try:
        selected = vertex_groups.selected_vertices(ob)
        if not len(selected):
            raise PartsError(f"'{ob.name}': no vertex is selected")
        if remove:
            if ob.vertex_groups.get(group) is None:
                raise PartsError(f"'{ob.name}' has no vertex group '{group}'")
            vertex_groups.remove_from_group(ob, group, selected)
        else:
            vertex_groups.assign_weight(ob, group, selected, 1.0)
    finally:
        if editing:
            bpy.ops.object.mode_set(mode='EDIT')
    ob.vertex_groups.active_index = ob.vertex_groups[group].index
    return group, len(selected)


def write_ramps(ob, method=None, progress=None):
    """Compute the parts' ramps and write them to ``ramp.<part>`` groups.

    ``progress(fraction, message)``, when given, is called once the ramps are
    computed (the geodesics, most of the time) and after each group written.

    Returns
    -------
    list of str
        The groups written (one per painted part; the implicit rest too).
    """
    if ob is not None and ob.mode == 'EDIT':
        raise PartsError(f"'{ob.name}' is in Edit Mode: leave it to compute the ramps")
    try:
        V, F, _ = read_template(ob)
    except RigError as error:
        raise PartsError(str(error)) from None
    progress = reporter(progress)
    progress(0.0, "geodesic ramps across the conjunctions")
    setup = read_parts(ob, V, F, method)
    progress(0.8, f"ramps of {len(setup.names)} part(s) computed")
    written = []
    for name, w in zip(setup.names, setup.vertex_weights):
        group = RAMP_PREFIX + name
        vertex_groups.write_weights(ob, group, w)
        written.append(group)
        progress(0.8 + 0.2 * len(written) / len(setup.names), f"'{group}' written")
    return written
