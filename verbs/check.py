# SPDX-License-Identifier: GPL-3.0-or-later
"""Report what is wrong or unusual with each MESH.

Errors (the mesh cannot be used: no vertices or triangles, NaN or infinite
coordinates, face indices out of range) and warnings (degenerate triangles,
non-manifold edges, boundary edges, several disconnected pieces, vertices
in no triangle), with the mesh's scale: its bounding-box diagonal and mean
edge length. Polygons are fan-triangulated as the other verbs do.

Exit code 0 when no mesh has an error (warnings are allowed), 2 when one
has an error or cannot be read.

examples:
  dmorph check cat.obj horse.ply
  dmorph check scan.stl --json
  dmorph check scene.blend:Template
"""

import json
import sys

import numpy as np

HELP = "report degenerate, non-manifold, boundary, pieces and scale of meshes"

KINDS = ("degenerate", "non-manifold", "boundary", "components", "loose")


def add_arguments(parser):
    parser.add_argument("meshes", nargs="+", metavar="MESH",
                        help="mesh files (OBJ, PLY, OFF, STL) or file.blend:Object")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON report (a list, one entry per mesh) on stdout")


def check_one(spec):
    """The report of one mesh argument.

    Returns
    -------
    dict
        ``mesh``, ``ok`` (no error), ``vertices``, ``triangles``, ``polygons``,
        ``counts`` (kind -> count, 0 when clean), ``scale`` (``diagonal``,
        ``mean_edge``), ``errors`` and ``warnings`` (messages naming the mesh).
    """
    from ..core.errors import InputError
    from ..core.mesh import bounding_box_diagonal, check_mesh, edges, used_vertices
    from .meshio import load_mesh

    report = {"mesh": spec, "ok": False, "vertices": None, "triangles": None, "polygons": None,
              "counts": {}, "scale": None, "errors": [], "warnings": []}
    try:
        mesh = load_mesh(spec)
        F, _ = mesh.triangles() if len(mesh.loop_totals) else (np.zeros((0, 3), np.int64), None)
    except InputError as error:  # this mesh's problem: the batch goes on
        report["errors"].append(str(error) if spec in str(error) else f"{spec}: {error}")
        return report
    V = mesh.V
    report.update(vertices=int(len(V)), triangles=int(len(F)),
                  polygons=int(len(mesh.loop_totals)))
    problems = check_mesh(V, F, name=spec)
    report["counts"] = {kind: 0 for kind in KINDS}
    for p in problems:
        report["counts"][p.kind] = p.count
        (report["errors"] if p.severity == "error" else report["warnings"]).append(p.message)
    report["ok"] = not report["errors"]
    if report["ok"]:
        E = edges(F)
        lengths = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
        report["scale"] = {"diagonal": float(bounding_box_diagonal(V[used_vertices(F, len(V))])),
                           "mean_edge": float(lengths.mean())}
    return report


def run(args):
    reports = [check_one(spec) for spec in args.meshes]
    if args.json:
        json.dump(reports, sys.stdout, indent=1)
        print()
    else:
        for r in reports:
            if r["vertices"] is None:
                print(f"{r['mesh']}: unreadable")
            else:
                scale = (f"; diagonal {r['scale']['diagonal']:.4g}, mean edge "
                         f"{r['scale']['mean_edge']:.4g}") if r["scale"] else ""
                state = "ok" if r["ok"] and not r["warnings"] else (
                    f"{len(r['warnings'])} warning(s)" if r["ok"] else
                    f"{len(r['errors'])} error(s)")
                print(f"{r['mesh']}: {state}: {r['vertices']} vertices, {r['triangles']} "
                      f"triangles from {r['polygons']} polygons{scale}")
            for message in r["warnings"]:
                print(f"  warning: {message}")
    for r in reports:
        for message in r["errors"]:
            print(f"dmorph check: error: {message}", file=sys.stderr)
    return 0 if all(r["ok"] for r in reports) else 2
