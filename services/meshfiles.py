# SPDX-License-Identifier: GPL-3.0-or-later
"""Mesh files as the verbs take them: OBJ, PLY, OFF or STL files, or
``file.blend:Object`` read through Blender; unified models checked against
their template; results written in formats that keep the template's vertex
order; the check report of one mesh.

No Blender is imported for mesh files: a mesh-file verb starts without it.
Only a ``file.blend:Object`` argument reaches Blender, through
:func:`bridge.mesh.read_object_from_file`, which is imported then (the one
import inside a function in the services, for that reason). The command
line has enabled the extension by then (``cli.py``), so Blender came up
with a throwaway user folder.
"""

import os

import numpy as np

from ..core.atomic import check_target
from ..core.axes import axis_name, axis_vector, file_axes, guess_up
from ..core.errors import InputError
from ..core.mesh import (bounding_box_diagonal, edges, inspect_mesh, require_valid,
                         used_vertices)
from ..core.meshfile import MeshFileError, Polygons, read_mesh, write_mesh

__all__ = ["ORDER_KEEPING_SUFFIXES", "CHECK_KINDS", "split_blend_spec", "is_blend_spec",
           "load_mesh", "load_triangles", "load_checked", "load_unified", "check_output",
           "save_mesh", "save_atomic", "check_file", "file_axes"]

ORDER_KEEPING_SUFFIXES = (".obj", ".ply", ".off")
CHECK_KINDS = ("degenerate", "non-manifold", "boundary", "components", "loose", "winding",
               "inward")


def split_blend_spec(spec):
    """'scene.blend:Horse' -> ('scene.blend', 'Horse'); other paths -> (spec, None)."""
    head, sep, name = str(spec).rpartition(":")
    if sep and head.lower().endswith(".blend") and name:
        return head, name
    return str(spec), None


def is_blend_spec(spec):
    """True for a ``file.blend:Object`` argument (it needs Blender)."""
    return split_blend_spec(spec)[1] is not None


def load_mesh(spec, axes=None):
    """Read a mesh argument.

    Parameters
    ----------
    spec : str
        A mesh file path, or ``path.blend:ObjectName`` for a mesh object in a
        .blend file (its base mesh, in the object's local frame).
    axes : core.axes.FileAxes, optional
        The frame of mesh files (``--up``/``--forward``): a file's
        coordinates are turned into Blender's frame. An object of a .blend
        is in Blender's frame already and is left as it is.

    Returns
    -------
    core.meshfile.Polygons
    """
    path, object_name = split_blend_spec(spec)
    if object_name is None:
        mesh = read_mesh(path)
        if axes is not None and not axes.is_identity:
            mesh = Polygons(axes.to_blender(mesh.V), mesh.loop_vertices, mesh.loop_starts,
                            mesh.loop_totals)
        return mesh
    if not os.path.isfile(path):
        raise MeshFileError(f"{path}: no such file")
    from ..bridge.mesh import read_object_from_file

    arrays = read_object_from_file(path, object_name)
    return Polygons(arrays.V, arrays.loop_vertices, arrays.loop_starts, arrays.loop_totals)


def load_triangles(spec, axes=None):
    """A mesh argument and its triangles: (Polygons, (m, 3) int64 array)."""
    mesh = load_mesh(spec, axes)
    F, _ = mesh.triangles()
    return mesh, F


def load_checked(spec, axes=None):
    """:func:`load_triangles`, refusing a mesh that cannot be used (no
    vertices or faces, NaN coordinates) with a message naming the file."""
    mesh, F = load_triangles(spec, axes)
    require_valid(mesh.V, F, spec)
    return mesh, F


def load_unified(spec, template, F, template_spec, advice="run 'dmorph correspond' first",
                 axes=None):
    """A unified model of the template: same vertex count (and order), checked.

    Returns
    -------
    (n, 3) float64 array
    """
    model = load_mesh(spec, axes)
    if len(model.V) != len(template.V):
        raise InputError(f"{spec}: has {len(model.V)} vertices, the template {template_spec} "
                         f"has {len(template.V)}; models must be unified models of the template "
                         f"({advice})")
    if len(model.loop_totals):
        # The count alone does not make a unified model: the same mesh saved
        # in another vertex order (its faces then join other indices) passed
        # and morphed into a tangle at exit 0. Triangulated otherwise than the
        # template (another diagonal per quad) it still shares 2/3 of its edges.
        model_edges = edges(model.triangles()[0])
        shared = _shared_edge_share(model_edges, edges(F), len(model.V))
        if shared < UNIFIED_EDGE_SHARE:
            raise InputError(
                f"{spec}: its faces join other vertices than those of the template "
                f"{template_spec} (only {100 * shared:.1f}% of its edges are the template's): "
                "its vertices are not in the template's order, so it is not a unified model "
                f"of it ({advice})")
    require_valid(model.V, F, spec)
    return model.V


# A unified model's edges are the template's (all, or 2/3 of them when its
# quads were split along the other diagonals); a mesh in another vertex
# order shares almost none.
UNIFIED_EDGE_SHARE = 0.5


def _shared_edge_share(E, E_template, n):
    """Share of the edges ``E`` (e, 2) that are edges of ``E_template`` too."""
    if len(E) == 0:
        return 1.0
    return float(np.isin(E[:, 0] * n + E[:, 1], E_template[:, 0] * n + E_template[:, 1]).mean())


def check_output(path, what=None):
    """Refuse a mesh output before the work: a format that loses the
    template's vertex order, a missing or read-only folder, a folder in its
    place.

    Parameters
    ----------
    path : str
    what : str, optional
        How messages call it (``--out``); the path alone otherwise.

    Raises
    ------
    MeshFileError, core.atomic.OutputError
        Naming the path and the problem.
    """
    label = f"{what} {path}" if what else f"{path}"
    suffix = os.path.splitext(path)[1].lower()
    if suffix == ".stl":
        raise MeshFileError(f"{label}: STL stores no shared vertices, so it cannot keep the "
                            "template's vertex order; write OBJ, PLY or OFF")
    if suffix not in ORDER_KEEPING_SUFFIXES:
        raise MeshFileError(f"{label}: cannot write {suffix or 'a file without suffix'!r} "
                            f"(use one of {', '.join(ORDER_KEEPING_SUFFIXES)}, formats that "
                            "keep the template's vertex order)")
    check_target(path, what)


def save_mesh(path, V, template, axes=None):
    """Write ``V`` with the template's faces; formats that keep vertex order only.

    Written beside the destination under a unique name and renamed into
    place (:mod:`core.atomic`): a reader never sees half a file, and a
    failed or stopped run leaves nothing.

    Parameters
    ----------
    path : str
    V : (n, 3) float array
        In Blender's frame.
    template : core.meshfile.Polygons
    axes : core.axes.FileAxes, optional
        The mesh files' frame: ``V`` is written turned back into it, so a
        result lies where the user's own files do.
    """
    check_output(path)
    write_mesh(path, V if axes is None else axes.from_blender(V), template)


def save_atomic(path, V, template, axes=None):
    """:func:`save_mesh`, the name callers used before every save was atomic."""
    save_mesh(path, V, template, axes)


def check_file(spec, axes=None):
    """The check report of one mesh argument.

    Parameters
    ----------
    spec : str
    axes : core.axes.FileAxes, optional
        The frame the mesh file is in (``--up``/``--forward``); the up
        guess is made after turning it into Blender's.

    Returns
    -------
    dict
        ``mesh``, ``ok`` (no error), ``vertices``, ``triangles``, ``polygons``,
        ``counts`` (kind -> count: problems, 0 when clean; ``components`` is
        the number of pieces of a usable mesh, 1 for one piece, 0 for a mesh
        with an error), ``scale``
        (``diagonal``, ``mean_edge``), ``up`` (the axis that looks up in
        Blender's frame, :func:`core.axes.guess_up`, or None when none stands
        out), ``facing`` (which way the normals face,
        :meth:`core.mesh.Orientations.facing`: ``"outward"``, ``"inward"``,
        ``"mixed"`` or ``"unknown"``; None for a mesh with an error),
        ``errors`` and ``warnings`` (messages naming the mesh).
    """
    report = {"mesh": spec, "ok": False, "vertices": None, "triangles": None, "polygons": None,
              "counts": {}, "scale": None, "up": None, "facing": None, "errors": [],
              "warnings": []}
    try:
        mesh = load_mesh(spec, axes)
        F, _ = mesh.triangles() if len(mesh.loop_totals) else (np.zeros((0, 3), np.int64), None)
    except InputError as error:  # this mesh's problem: the batch goes on
        report["errors"].append(str(error) if spec in str(error) else f"{spec}: {error}")
        return report
    V = mesh.V
    report.update(vertices=int(len(V)), triangles=int(len(F)),
                  polygons=int(len(mesh.loop_totals)))
    problems, orientations = inspect_mesh(V, F, name=spec)
    report["counts"] = {kind: 0 for kind in CHECK_KINDS}
    for p in problems:
        report["counts"][p.kind] = p.count
        (report["errors"] if p.severity == "error" else report["warnings"]).append(p.message)
    report["ok"] = not report["errors"]
    if report["ok"] and not report["counts"]["components"]:
        # check_mesh names several pieces only; a usable mesh without that is one.
        report["counts"]["components"] = 1
    if report["ok"]:
        E = edges(F)
        lengths = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
        report["scale"] = {"diagonal": float(bounding_box_diagonal(V[used_vertices(F, len(V))])),
                           "mean_edge": float(lengths.mean())}
        report["facing"] = orientations.facing()
        up = guess_up(V, F).axis
        report["up"] = up
        if up is not None and up != "Z":
            given = ("" if axes is None or axes.is_identity
                     else f" after --up {axes.up} --forward {axes.forward}")
            report["warnings"].append(
                f"{spec}: looks {up} up{given} (its lowest points spread like feet along "
                f"{up}), not Z up as Blender's frame is; give {_axes_advice(up, axes)} so it "
                "stands upright")
    return report


def _axes_advice(up, axes):
    """The ``--up`` that stands a mesh upright that looks ``up`` up in
    Blender's frame after ``axes``: the file's axis that lands on ``up``."""
    file_up = axis_name((np.eye(3) if axes is None else axes.matrix).T @ axis_vector(up))
    return f"--up {file_up}"
