# SPDX-License-Identifier: GPL-3.0-or-later
"""Report what is wrong or unusual with each MESH.

Errors (the mesh cannot be used: no vertices or triangles, NaN or infinite
coordinates, face indices out of range, every triangle of zero area) and
warnings (degenerate triangles, non-manifold edges, boundary edges, several
disconnected pieces, vertices in no triangle, neighbours wound against each
other, normals that point inward), with the mesh's scale: its bounding-box
diagonal and mean edge length. Polygons are fan-triangulated as the other verbs do.

Which way the normals face is the sign of the mesh's signed volume: exact
for a closed surface, known for one with small holes when no way of closing
them could change it, unknown for a sheet (core.mesh.piece_orientations).
A wrap between a mesh facing outward and one facing inward matches almost
nothing, so 'dmorph correspond' refuses it.

It also says which axis looks up (where the mesh's lowest points spread
like feet) and warns when that is not Z, the up of Blender's frame: give
--up (and --forward) for a file from a Y-up package, here and to every verb.

Exit code 0 when no mesh has an error (warnings are allowed), 2 when one
has an error or cannot be read.

examples:
  dmorph check cat.obj horse.ply
  dmorph check scan.stl --json
  dmorph check scene.blend:Template
  dmorph check yup_horse.obj --up Y
"""

import json
import sys

from . import add_axes_arguments, axes_of

HELP = "report degenerate, non-manifold, boundary, pieces, winding and scale of meshes"

FACING = {"outward": "normals face outward", "inward": "normals face inward",
          "mixed": "its pieces face different ways",
          "unknown": "which way it faces is unknown (too open or flat)"}


def add_arguments(parser):
    parser.add_argument("meshes", nargs="+", metavar="MESH",
                        help="mesh files (OBJ, PLY, OFF, STL) or file.blend:Object")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON report (a list, one entry per mesh) on stdout")
    add_axes_arguments(parser)


def needs_blender(args):
    from ..services.meshfiles import is_blend_spec

    return any(is_blend_spec(spec) for spec in args.meshes)


def run(args):
    from ..services.meshfiles import check_file

    axes = axes_of(args)
    reports = [check_file(spec, axes) for spec in args.meshes]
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
                pieces = r["counts"]["components"]
                # Pieces are counted on a usable mesh only (the report's 0 otherwise).
                pieces = f" in {pieces} piece{'s' * (pieces != 1)}" if r["ok"] else ""
                up = f"; looks {r['up']} up" if r["up"] else ""
                facing = f"; {FACING[r['facing']]}" if r["facing"] else ""
                print(f"{r['mesh']}: {state}: {r['vertices']} vertices, {r['triangles']} "
                      f"triangles from {r['polygons']} polygons{pieces}{scale}{facing}{up}")
            for message in r["warnings"]:
                print(f"  warning: {message}")
    for r in reports:
        for message in r["errors"]:
            print(f"dmorph check: error: {message}", file=sys.stderr)
    return 0 if all(r["ok"] for r in reports) else 2
