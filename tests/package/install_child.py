# SPDX-License-Identifier: GPL-3.0-or-later
"""Run by tests/package/test_package.py in a clean interpreter (bpy and numpy
only, no scipy, no cholespy, no checkout on sys.path) with
BLENDER_USER_RESOURCES pointing at an empty folder:

    python install_child.py ZIP REPORT.json

Installs the zip the way a user does, then uses the installed extension: a
rig through its operators, a correspondence and the CLI command callback.
Writes what it saw to REPORT.json for the test to judge; it asserts nothing
itself, so a failure shows up as a missing or wrong figure, not a crash here.
"""

import importlib
import importlib.util
import json
import os
import sys
import tempfile
import time
import traceback

MODULE = "bl_ext.user_default.deformation_morph"


def installed():
    """The installed extension with every module imported: ``installed().core.solve``."""
    extension = importlib.import_module(f"{MODULE}.extension")
    return extension.import_all(importlib.import_module(MODULE))


def step(report, name, fn):
    """Run one stage; record its result or its traceback, keep going."""
    t = time.perf_counter()
    try:
        report[name] = fn()
    except Exception:  # noqa: BLE001 - the parent test reports it
        report[name] = {"error": traceback.format_exc()}
    report.setdefault("seconds", {})[name] = round(time.perf_counter() - t, 3)


def before():
    return {name: importlib.util.find_spec(name) is not None
            for name in ("scipy", "cholespy", "cvxopt", "deformation_morph")}


def install(zip_path):
    import bpy

    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True)
    ext = importlib.import_module(MODULE)
    import cholespy
    import cvxopt
    import scipy

    site = os.path.join(bpy.utils.user_resource('EXTENSIONS'), ".local", "lib",
                        f"python{sys.version_info[0]}.{sys.version_info[1]}", "site-packages")
    solve = installed().core.solve
    return {
        "result": sorted(result),
        "enabled": MODULE in {a.module for a in bpy.context.preferences.addons},
        "module_file": ext.__file__,
        "site_packages": site,
        "scipy_file": scipy.__file__,
        "scipy_version": scipy.__version__,
        "cholespy_file": cholespy.__file__,
        "cvxopt_file": cvxopt.__file__,
        "backend": solve.default_backend(),
        "refactoring_backend": solve.default_backend(refactoring=True),
        "has_rig_operators": all(hasattr(bpy.types, c) for c in ("DMORPH_OT_slider_add", "DMORPH_OT_rig_build")),
    }


def evaluated_vertices(ob):
    import bpy
    import numpy as np

    bpy.context.view_layer.update()
    evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = evaluated.to_mesh()
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64)


def rig():
    """A sphere with one model key, a slider, the rig built by the operators;
    the slider at 0.5 must play the morph core computes independently."""
    import bpy
    import numpy as np

    mesh_io = installed().bridge.mesh
    keys = installed().bridge.shape_keys
    sliders = installed().services.sliders
    morph = installed().core.morph

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=1.0)
    ob = bpy.context.object
    data = mesh_io.read_mesh(ob)
    x, y, z = data.V.T
    model = np.stack([x * (1 + 0.3 * z) + 0.2 * z ** 2, y * (1 - 0.15 * z) + 0.4 * x * y,
                      1.3 * z + 0.25 * np.sin(2 * x)], axis=1)
    keys.ensure_basis(ob)
    keys.write_key(ob, "Bent", model)
    added = bpy.ops.dmorph.slider_add(model_key="Bent")
    built = bpy.ops.dmorph.rig_build()
    slider = ob.dmorph.sliders[0].name
    sliders.set_slider_value(ob, slider, 0.5)
    played = evaluated_vertices(ob)
    expected = morph.morph(data.V, data.F, model[None], [0.5])
    diag = float(np.linalg.norm(data.V.max(0) - data.V.min(0)))
    return {
        "slider_add": sorted(added), "rig_build": sorted(built),
        "keys": [k.name for k in ob.data.shape_keys.key_blocks],
        "error_rel": float(np.abs(played - expected).max() / diag),
        "moved_rel": float(np.abs(played - data.V).max() / diag),
    }


def correspondence():
    """The template wrapped onto a bent, re-tessellated copy of itself."""
    import numpy as np

    correspond = installed().core.correspond
    primitives = installed().core.primitives
    V, F = primitives.icosphere(level=2)
    W, G = primitives.uv_sphere(n_u=32, n_v=16)

    def bend(P):
        return P * [1.3, 0.8, 1.0] + 0.15 * np.sin(2 * P[:, [1, 2, 0]])

    target = bend(W)
    # Markers: the template vertex nearest to each of a few target vertices.
    picks = np.linspace(0, len(W) - 1, 8).astype(int)
    nearest = np.argmin(((W[picks][:, None] - V[None]) ** 2).sum(-1), axis=1)
    markers = np.stack([nearest, picks], axis=1)
    result = correspond.correspond(V, F, target, G, markers)
    report = {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
              for k, v in result.report.items() if np.isscalar(v)}
    return {"n_template": len(V), "n_target": len(W), "finite": bool(np.isfinite(result.vertices).all()),
            "report": report}


def command(tmp):
    """The callback Blender runs for ``blender --command dmorph morph ...``."""
    import numpy as np

    commands = installed().commands
    meshfile = installed().core.meshfile
    primitives = installed().core.primitives
    V, F = primitives.icosphere(level=1)
    template, model, out = (os.path.join(tmp, n) for n in ("t.obj", "m.obj", "out.obj"))
    meshfile.write_mesh(template, V, F)
    meshfile.write_mesh(model, V * [1.5, 1.0, 0.7], F)
    code = commands.execute(["morph", template, model, "--weights", "0.5", "--out", out])
    written = meshfile.read_mesh(out).V if os.path.exists(out) else None
    return {"exit": code, "help_exit": commands.execute(["--help"]),
            "bad_exit": commands.execute(["morph", os.path.join(tmp, "missing.obj"), model,
                                          "--weights", "1", "--out", out]),
            "out_matches": None if written is None else bool(np.allclose(written, V * [1.25, 1.0, 0.85],
                                                                          atol=1e-5))}


def shipped():
    """What the user sees of the installed copy: its menus, its LICENSE, and
    no development helper (develop.py is not shipped, and nothing needs it)."""
    import bpy

    ext = installed()
    draws = bpy.types.VIEW3D_MT_object._dyn_ui_initialize()
    return {
        "object_menu": any(getattr(f, "__module__", "").startswith(MODULE + ".") for f in draws),
        "submenu": hasattr(bpy.types, "DMORPH_MT_object"),
        "license": os.path.isfile(os.path.join(os.path.dirname(ext.__file__), "LICENSE")),
        "develop_file": os.path.exists(os.path.join(os.path.dirname(ext.__file__), "develop.py")),
        "develop_loaded": sorted(m for m in sys.modules if m.endswith(".develop")),
    }


def main():
    zip_path, report_path = sys.argv[1], sys.argv[2]
    report = {"python": sys.version.split()[0], "executable": sys.executable,
              "user_resources": os.environ.get("BLENDER_USER_RESOURCES")}
    t0 = time.perf_counter()
    step(report, "before", before)
    step(report, "import_bpy", lambda: __import__("bpy").app.version_string)
    step(report, "install", lambda: install(zip_path))
    step(report, "rig", rig)
    step(report, "correspondence", correspondence)
    with tempfile.TemporaryDirectory() as tmp:
        step(report, "command", lambda: command(tmp))
    step(report, "shipped", shipped)
    report["seconds_total"] = round(time.perf_counter() - t0, 3)
    with open(report_path, "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=2, default=str)


if __name__ == "__main__":
    main()
