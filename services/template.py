# SPDX-License-Identifier: GPL-3.0-or-later
"""The template object as the rig, its bake and the parts see it: its Basis
positions and triangles, checked, and which shape keys are the rig's own."""

from ..bridge import mesh as mesh_io
from ..bridge import shape_keys
from ..core.errors import InputError
from ..core.mesh import MeshError, require_valid
from ..properties.template import RIG_KEY_PREFIX

__all__ = ["RigError", "WARN_KINDS", "is_rig_key", "read_template"]

# Warnings worth a user's attention; boundaries and several pieces are normal.
WARN_KINDS = ("degenerate", "non-manifold")


class RigError(InputError):
    """An input the rig cannot be built from; the message names the object."""


def is_rig_key(name):
    """True for the shape keys the rig owns (``dmorph:...``)."""
    return name.startswith(RIG_KEY_PREFIX)


def read_template(ob):
    """Basis positions and triangles of the template, checked.

    Returns
    -------
    V : (n, 3) float64 array
        The Basis shape key if there is one, else the mesh vertices.
    F : (m, 3) int64 array
    warnings : list of str
    """
    if ob is None:
        raise RigError("no template object: select a mesh object")
    if ob.type != 'MESH':
        raise RigError(f"'{ob.name}' is a {ob.type.lower()} object, the template must be a mesh")
    arrays = mesh_io.read_mesh(ob)
    if len(arrays.V) == 0:
        raise RigError(f"template '{ob.name}' has no vertices")
    if len(arrays.F) == 0:
        raise RigError(f"template '{ob.name}' has no faces")
    basis = shape_keys.reference_key(ob)
    V = shape_keys.read_key(ob, basis.name) if basis is not None else arrays.V
    try:
        problems = require_valid(V, arrays.F, name=f"template '{ob.name}'")
    except MeshError as error:
        raise RigError(str(error)) from None
    warnings = [p.message for p in problems if p.kind in WARN_KINDS]
    return V, arrays.F, warnings
