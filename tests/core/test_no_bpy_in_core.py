# SPDX-License-Identifier: GPL-3.0-or-later
"""core/ is plain numpy/scipy: it must import, and work, where bpy cannot."""

import pathlib
import re
import subprocess
import sys
import textwrap

from dmtest import REPO

CORE = REPO / "core"
BLENDER_MODULES = ("bpy", "mathutils", "bmesh", "bpy_extras", "gpu", "bl_math", "idprop")


def core_modules():
    return sorted(p.stem for p in CORE.glob("*.py") if p.stem != "__init__")


def test_every_core_module_imports_with_blender_blocked():
    # None in sys.modules makes any import of that name raise ImportError,
    # also from inside third-party code.
    script = textwrap.dedent(f"""
        import importlib, importlib.util, sys
        for name in {BLENDER_MODULES!r}:
            sys.modules[name] = None
        sys.path.insert(0, {str(REPO.parent)!r})
        package = importlib.util.spec_from_file_location(
            "dm_core_probe", {str(CORE / "__init__.py")!r},
            submodule_search_locations=[{str(CORE)!r}])
        module = importlib.util.module_from_spec(package)
        sys.modules["dm_core_probe"] = module
        package.loader.exec_module(module)
        for name in {core_modules()!r}:
            importlib.import_module("dm_core_probe." + name)
        loaded = [m for m in {BLENDER_MODULES!r} if sys.modules.get(m) is not None]
        assert not loaded, loaded
        # Smoke: the morph runs end to end without Blender.
        import numpy as np
        morph = sys.modules["dm_core_probe.morph"]
        V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
        F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
        X = morph.morph(V, F, [V * 2], [1.0])
        assert np.allclose(X - X.mean(0), 2 * (V - V.mean(0)))
        print("imported", len({core_modules()!r}))
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"imported {len(core_modules())}" in done.stdout


def test_no_blender_import_in_core_sources():
    pattern = re.compile(
        r"^\s*(import|from)\s+(" + "|".join(BLENDER_MODULES) + r")\b", re.MULTILINE)
    offenders = {}
    for path in CORE.rglob("*.py"):
        hits = pattern.findall(path.read_text())
        if hits:
            offenders[str(path.relative_to(REPO))] = hits
    assert not offenders, f"core imports Blender modules: {offenders}"
    assert core_modules(), "no core modules found"


def test_core_does_not_import_the_blender_side():
    # bridge/operators/panels/properties need bpy; core must not reach them.
    pattern = re.compile(r"^\s*from\s+\.\.(bridge|operators|panels|properties)\b|"
                         r"^\s*from\s+\.\.\s+import", re.MULTILINE)
    offenders = [str(p.relative_to(REPO)) for p in CORE.rglob("*.py")
                 if pattern.search(p.read_text())]
    assert not offenders, offenders
