# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared test helpers: where the repository and the shared data are, and
meshes the project makes itself."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
SHARED_DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))


def dmorph(*args, timeout=600):
    """Run ``dmorph ARGS`` as a user does: a separate process, from the checkout."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "deformation_morph.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, timeout=timeout)


def wait_for(condition, timeout, what):
    """Poll ``condition()`` until it gives a true value, and return that; an
    AssertionError naming ``what`` after ``timeout`` seconds."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def shared_data(*parts):
    """Path inside ../shared/data, or skip the test saying why it cannot run."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared research data not present at {path} "
                    "(the meshes are not redistributable, so they are not in the repository)")
    return path


def uv_sphere(n_u=24, n_v=16, radius=1.0):
    """A closed UV sphere: (V (n,3), F (m,3)); poles are single vertices."""
    import numpy as np

    u = np.linspace(0, 2 * np.pi, n_u, endpoint=False)
    v = np.linspace(0, np.pi, n_v + 1)[1:-1]
    U, W = np.meshgrid(u, v)
    V = np.stack([np.cos(U) * np.sin(W), np.sin(U) * np.sin(W), np.cos(W)], -1).reshape(-1, 3)
    V = np.vstack([V, [0, 0, 1], [0, 0, -1]]) * radius
    top, bottom = len(V) - 2, len(V) - 1
    i, j = np.meshgrid(np.arange(n_v - 2), np.arange(n_u), indexing="ij")
    a, b = i * n_u + j, i * n_u + (j + 1) % n_u
    c, d = a + n_u, b + n_u
    quads = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),
                            np.stack([b, c, d], -1).reshape(-1, 3)])
    ring = np.arange(n_u)
    last = (n_v - 2) * n_u
    caps = np.concatenate([np.stack([np.full(n_u, top), ring, (ring + 1) % n_u], -1),
                           np.stack([np.full(n_u, bottom), last + (ring + 1) % n_u, last + ring], -1)])
    return V, np.concatenate([quads, caps]).astype(np.int64)


def farthest_points(V, k):
    """Markers for the correspondence tests: :func:`core.mesh.farthest_points`."""
    from deformation_morph.core.mesh import farthest_points as sample

    return sample(V, k)


def bumpy(V, amount=0.3, seed=0):
    """A smooth non-rigid deformation of V: anisotropic scale plus low-frequency waves."""
    import numpy as np

    rng = np.random.default_rng(seed)
    k = rng.normal(size=(3, 3))
    return V * [1.3, 0.8, 1.1] + amount * np.sin(V @ k) + [0.5, -0.2, 0.1]


class RecordingLayout:
    """Stands in for a UILayout (panels cannot be drawn headless): every
    property, search and operator a panel names must exist."""

    def __init__(self, log):
        self.log = log

    def _sub(self, *args, **kwargs):
        return RecordingLayout(self.log)

    row = column = box = split = _sub

    def separator(self, **kwargs):
        pass

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def menu(self, idname, **kwargs):
        import bpy

        assert hasattr(bpy.types, idname), idname
        self.log.append(("menu", idname))

    def prop(self, data, name, **kwargs):
        if not name.startswith('["'):
            assert name in data.bl_rna.properties, (type(data).__name__, name)
        elif name[2:-2] not in data.keys():
            raise AssertionError(f"no custom property {name}")
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        assert name in data.bl_rna.properties, name
        assert search_name in search_data.bl_rna.properties, search_name
        self.log.append(("prop", name))

    def template_list(self, list_type, list_id, data, name, active_data, active_name, **kwargs):
        import bpy

        assert hasattr(bpy.types, list_type), list_type
        assert name in data.bl_rna.properties and active_name in active_data.bl_rna.properties
        self.log.append(("list", name))

    def operator(self, idname, **kwargs):
        import bpy

        category, name = idname.split(".")
        assert hasattr(bpy.types, f"DMORPH_OT_{name}"), idname
        self.log.append(("operator", idname))
        allowed = set(getattr(getattr(bpy.ops, category), name).get_rna_type().properties.keys())

        class Props:
            def __setattr__(self, key, value):
                assert key in allowed, (idname, key)
                object.__setattr__(self, key, value)

        return Props()


class RecordingWindowManager:
    """Forwards the progress calls to Blender's window manager, recording them."""

    def __init__(self, wm):
        self.wm = wm
        self.calls = []

    def progress_begin(self, low, high):
        self.calls.append(("begin", low, high))
        self.wm.progress_begin(low, high)

    def progress_update(self, value):
        self.calls.append(("update", value))
        self.wm.progress_update(value)

    def progress_end(self):
        self.calls.append(("end",))
        self.wm.progress_end()


def assert_progress_shown(calls, at_least=2):
    """begin(0, 100), updates rising within it, end; returns the updates."""
    assert calls[0] == ("begin", 0, 100) and calls[-1] == ("end",), calls
    assert [c for c in calls if c[0] in ("begin", "end")] == [calls[0], calls[-1]], calls
    values = [c[1] for c in calls[1:-1]]
    assert len(values) >= at_least, calls
    assert values == sorted(values) and 0 <= values[0] and values[-1] <= 100, values
    return values


_PLAY_CHILD = '''
import json, sys
import bpy
import numpy as np

path, out, name, frames = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
bpy.ops.wm.open_mainfile(filepath=path)
ob = bpy.data.objects[name]
report = {
    "extension_enabled": any("deformation_morph" in a.module
                             for a in bpy.context.preferences.addons),
    "dmorph_registered": hasattr(bpy.types.Object, "dmorph"),
    "auto_exec": bpy.context.preferences.filepaths.use_scripts_auto_execute,
    "frames": {},
}
for frame in frames:
    bpy.context.scene.frame_set(frame)
    evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = evaluated.to_mesh()
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    report["frames"][str(frame)] = co.tolist()
with open(out, "w") as f:
    json.dump(report, f)
'''


def play_without_extension(tmp_path, blend, object_name, frames):
    """Open ``blend`` in a fresh Python with an empty Blender user folder (so
    the extension is not installed and scripts may not auto-run) and evaluate
    ``object_name`` at ``frames``.

    Returns
    -------
    report : dict
        ``extension_enabled``, ``dmorph_registered``, ``auto_exec`` as the child saw them.
    vertices : dict of frame -> (n, 3) float32 array
    """
    import json
    import os
    import subprocess
    import sys

    import numpy as np

    script, out = tmp_path / "play_child.py", tmp_path / "play_child.json"
    script.write_text(_PLAY_CHILD)
    user = tmp_path / "empty-user-resources"
    user.mkdir(exist_ok=True)
    run = subprocess.run([sys.executable, str(script), str(blend), str(out), object_name,
                          json.dumps(list(frames))], capture_output=True, text=True, timeout=180,
                         env=dict(os.environ, BLENDER_USER_RESOURCES=str(user)))
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(out.read_text())
    vertices = {int(f): np.array(v, dtype=np.float32).reshape(-1, 3)
                for f, v in report.pop("frames").items()}
    return report, vertices


def assert_plays_without_extension(tmp_path, ob, frames, here):
    """Save the file and play it in a fresh process without the extension
    (scripts not allowed to run): every frame in ``frames`` evaluates to
    ``here[frame]`` exactly."""
    import bpy
    import numpy as np

    path = tmp_path / "played.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    child, there = play_without_extension(tmp_path, path, ob.name, frames)
    assert not child["extension_enabled"] and not child["dmorph_registered"]
    assert child["auto_exec"] is False
    for frame in frames:
        assert np.array_equal(there[frame], np.asarray(here[frame], dtype=np.float32)), frame


def tube(n_around=24, n_along=65, radius=0.2, length=3.2):
    """Open tube along z, (V, F): the limb of the rotation-aware tests."""
    import numpy as np

    t = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0, length, n_along)
    V = np.stack([np.tile(radius * np.cos(t), n_along), np.tile(radius * np.sin(t), n_along),
                  np.repeat(z, n_around)], 1)
    i = np.arange(n_along - 1)[:, None] * n_around
    j = np.arange(n_around)[None]
    a, b = (i + j).ravel(), (i + (j + 1) % n_around).ravel()
    return V, np.concatenate([np.stack([a, b, b + n_around], 1),
                              np.stack([a, b + n_around, a + n_around], 1)])


def bend(V, z0, rho, theta):
    """Bend a z-tube at height z0 round an arc of radius rho by angle theta
    (about the x axis); above the arc the tube is carried rigidly."""
    import numpy as np

    y, z = V[:, 1], V[:, 2]
    s, L = z - z0, rho * theta
    out = V.copy()
    arc = (s > 0) & (s <= L)
    phi = s[arc] / rho
    out[arc, 1] = -rho + (rho + y[arc]) * np.cos(phi)
    out[arc, 2] = z0 + (rho + y[arc]) * np.sin(phi)
    end = s > L
    r = s[end] - L
    out[end, 1] = -rho + (rho + y[end]) * np.cos(theta) - r * np.sin(theta)
    out[end, 2] = z0 + (rho + y[end]) * np.sin(theta) + r * np.cos(theta)
    return out


def modal_stand_in(cls, **state):
    """A stand-in for an instance of the modal operator class ``cls``: headless
    Blender runs no invoke, so it makes no operator instance whose ``modal()``
    a test could feed events. ``state`` becomes its attributes (what invoke
    would have set); its helper methods are ``cls``'s, bound to it; its
    ``report`` records ``(kind, text)`` pairs.

    Returns
    -------
    fake : types.SimpleNamespace
        Pass it as ``self``: ``cls.modal(fake, context, event)``.
    reports : list of (set, str)
    """
    import functools
    import types

    reports = []
    fake = types.SimpleNamespace(
        _timer=None, report=lambda kind, text: reports.append((kind, text)), **state)
    for name in ("_status", "_cleanup", "_finish", "_cancelled", "_set_status", "done", "refuse",
                 "guarded", "step", "_service", "_doing"):
        if hasattr(cls, name):
            setattr(fake, name, functools.partial(getattr(cls, name), fake))
    fake.status_owner = getattr(cls, "status_owner", None)
    return fake, reports


def write_obj_unchecked(path, V, F):
    """An OBJ of V and F written without ``write_mesh``'s checks (it refuses
    NaN and infinite coordinates), for tests of what reading such a file does."""
    import numpy as np

    with open(path, "w") as fh:
        fh.writelines(f"v {x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(V, float).tolist())
        fh.writelines("f " + " ".join(str(i + 1) for i in f) + "\n"
                      for f in np.asarray(F).tolist())


def key_values(ob, keyframes, scene=None):
    """Keyframe custom properties of ``ob`` (the sliders' ``dm_<name>``):
    ``keyframes`` maps a property to its ``(frame, value)`` pairs. With
    ``scene``, its frame range becomes the keyframes' span."""
    frames = []
    for prop, pairs in keyframes.items():
        for frame, value in pairs:
            ob[prop] = value
            ob.keyframe_insert(f'["{prop}"]', frame=frame)
            frames.append(frame)
    if scene is not None:
        scene.frame_start, scene.frame_end = min(frames), max(frames)


def made_dog(ext):
    """The made dog (Blender object "Dog", quads) with its ears pricked and
    the made cat as shape keys "Ears up" and "Cat", the ears as parts
    ``part.ear_l``/``part.ear_r`` and their roots as ``blend.ear_root``.

    Returns
    -------
    ob : bpy.types.Object
    V, V_up, V_cat : (n, 3) float64 arrays
    """
    import numpy as np

    prims = ext.core.primitives
    V, Q = prims.creature_quads(prims.DOG, resolution=1)
    V_up, _ = prims.creature_quads(prims.DOG, resolution=1, ear_angle=5.0)
    V_cat, _ = prims.creature_quads(prims.CAT, resolution=1)
    ob = ext.bridge.mesh.new_mesh_object("Dog", V, Q)
    keys, groups = ext.bridge.shape_keys, ext.bridge.vertex_groups
    keys.ensure_basis(ob)
    keys.write_key(ob, "Ears up", V_up)
    keys.write_key(ob, "Cat", V_cat)
    moved = np.linalg.norm(V_up - V, axis=1)
    ears = moved > 0.25 * moved.max()
    groups.write_weights(ob, "part.ear_l", (ears & (V[:, 1] > 0)) * 1.0)
    groups.write_weights(ob, "part.ear_r", (ears & (V[:, 1] < 0)) * 1.0)
    groups.write_weights(ob, "blend.ear_root", ((moved > 1e-9) & ~ears) * 1.0)
    return ob, V, V_up, V_cat


def libpng_depth_png(path, mm):
    """Write (h, w) uint16 millimetres as a 16-bit greyscale PNG through
    Blender's writer (libpng, with its row filters), as a sensor's tools
    write them (``core.png`` writes none)."""
    import bpy
    import numpy as np

    h, w = mm.shape
    image = bpy.data.images.new("libpng", w, h, float_buffer=True)
    image.colorspace_settings.is_data = True
    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = (mm[::-1] / 65535.0)[..., None]
    image.pixels.foreach_set(rgba.ravel())
    settings = bpy.context.scene.render.image_settings
    settings.file_format, settings.color_depth, settings.color_mode = 'PNG', '16', 'BW'
    # save_render puts pixels through a view transform; 4.2 does it even to
    # data images (AgX by default), so the millimetres are asked for raw.
    settings.color_management = 'OVERRIDE'
    settings.view_settings.view_transform = 'Raw'
    image.save_render(str(path), scene=bpy.context.scene)
    bpy.data.images.remove(image)


def thin_defect(V, F, kind, face=0):
    """``(V, F)`` with one thin triangle as real meshes have them.

    The edge (a, b) of triangle ``face`` is split at a new vertex p on this
    side only and the crack closed with the triangle (a, b, p):

    * ``"t-junction"``: p at the middle of the edge, the fill has zero area
      with distinct corners (a T-junction's fill);
    * ``"sliver"``: p a millionth of the edge off the middle;
    * ``"needle"``: p a millionth of the edge from a, on the edge (then the
      triangle (a, p, c) that replaces ``face`` is a needle too);
    * ``"zero-edge"``: p exactly at a (a zero-length edge; (a, p, c) too).

    Returns
    -------
    V : (n + 1, 3) float array
    F : (m + 2, 3) int array
        The fill is the last triangle.
    """
    import numpy as np

    V = np.asarray(V, dtype=np.float64)
    a, b, c = F[face]
    t, lift = {"t-junction": (0.5, 0.0), "sliver": (0.5, 1e-6), "needle": (1e-6, 0.0),
               "zero-edge": (0.0, 0.0)}[kind]
    normal = np.cross(V[b] - V[a], V[c] - V[a])
    normal /= np.linalg.norm(normal)
    p = (1 - t) * V[a] + t * V[b] + lift * np.linalg.norm(V[b] - V[a]) * normal
    n = len(V)
    F2 = np.array(F, copy=True)
    F2[face] = [a, n, c]
    return np.vstack([V, p]), np.vstack([F2, [n, b, c], [a, b, n]])


# Markers of the made creatures: every fourth cage vertex (cage vertex i is
# vertex i at every resolution).
CAGE = range(0, 196, 4)
NECK = (0.55, 0.0, 0.75)


def nod(V, degrees=-35.0):
    """The head (beyond the neck) turned about the y axis, smoothly from x = 0.5."""
    import numpy as np

    s = np.clip((V[:, 0] - 0.5) / 0.25, 0, 1)
    a = np.radians(degrees) * s * s * (3 - 2 * s)
    d = V - np.array(NECK)
    x = np.cos(a) * d[:, 0] + np.sin(a) * d[:, 2]
    z = -np.sin(a) * d[:, 0] + np.cos(a) * d[:, 2]
    return np.stack([x, d[:, 1], z], 1) + np.array(NECK)


def bump(V):
    """A bump raised on the back (around x = 0, z = 1)."""
    import numpy as np

    return V + np.exp(-np.sum((V - [0.0, 0.0, 1.0]) ** 2, axis=1) / 0.05)[:, None] * [0, 0, 0.1]


def _add_driver(ext, key_id, name, var_type, id_type, id_, path, expression=None, **target):
    fc = key_id.driver_add(f'key_blocks["{name}"].value')
    ext.bridge.compat.clear_driver_curve(fc)
    driver = fc.driver
    driver.type = 'SCRIPTED' if expression else 'AVERAGE'
    if expression:
        driver.expression = expression
    var = driver.variables.new()
    var.name, var.type = "v", var_type
    t = var.targets[0]
    if var_type == 'SINGLE_PROP':
        t.id_type = id_type
    t.id = id_
    if path:
        t.data_path = path
    for k, v in target.items():
        setattr(t, k, v)
    return fc


def made_cat_and_dog_keys(ext):
    """A made cat (778 vertices, quads) with shape keys and drivers, and a made
    dog of another topology (3,106 vertices: one more subdivision) placed
    elsewhere, with a Basis and a key of its own ("Own"); both carry the
    cage's vertices as ``marker.*`` groups (cage vertex i is vertex i on
    both) and a "head" group; the dog is active, both selected, its
    transfer settings on the fast wrap.

    The cat's keys: "Nod" (:func:`nod`; range -1..2, linear, limited to
    "head") driven by the cat's custom property ``["nod"]`` (``v * 2``);
    "Blink" (:func:`bump`, muted, limited to "back", which only the cat has)
    driven by the empty "Control"'s height through a driver curve; "Fix"
    (relative to "Nod") driven by Nod's own value.

    Returns
    -------
    cat, dog : bpy.types.Object
    """
    import bpy
    import numpy as np

    from deformation_morph.core.primitives import CAT, DOG, creature_quads

    mesh, keys, markers = ext.bridge.mesh, ext.bridge.shape_keys, ext.bridge.markers
    Vc, Qc = creature_quads(CAT, resolution=1)
    Vd, Qd = creature_quads(DOG, resolution=2)
    cat = mesh.new_mesh_object("Cat", Vc, Qc)
    dog = mesh.new_mesh_object("Dog", Vd, Qd)
    dog.location = (3.0, 1.0, 0.0)   # elsewhere: the keys are in the dog's own frame
    bpy.context.view_layer.update()
    for i in CAGE:
        markers.add_marker(cat, f"marker.{i:03d}", i)
        markers.add_marker(dog, f"marker.{i:03d}", i)
    for ob, V in ((cat, Vc), (dog, Vd)):
        ext.bridge.vertex_groups.write_weights(ob, "head", (V[:, 0] > 0.5) * 1.0)
    ext.bridge.vertex_groups.write_weights(cat, "back", (Vc[:, 2] > 0.9) * 1.0)
    keys.ensure_basis(cat)
    kb = keys.write_key(cat, "Nod", nod(Vc))
    kb.slider_min, kb.slider_max, kb.value = -1.0, 2.0, 0.25
    kb.interpolation, kb.vertex_group = 'KEY_LINEAR', "head"
    kb = keys.write_key(cat, "Blink", bump(Vc))
    kb.mute, kb.vertex_group = True, "back"
    keys.write_key(cat, "Fix", nod(Vc) + [0.0, 0.0, 0.02],
                   relative_key=cat.data.shape_keys.key_blocks["Nod"])
    cat["nod"] = 0.5
    cat.id_properties_ui("nod").update(min=0.0, max=3.0)
    control = bpy.data.objects.new("Control", None)
    bpy.context.scene.collection.objects.link(control)
    key_id = cat.data.shape_keys
    _add_driver(ext, key_id, "Nod", 'SINGLE_PROP', 'OBJECT', cat, '["nod"]', "v * 2")
    fc = _add_driver(ext, key_id, "Blink", 'TRANSFORMS', 'OBJECT', control, None,
                    transform_type='LOC_Z', transform_space='WORLD_SPACE')
    fc.keyframe_points.add(2)
    fc.keyframe_points[0].co, fc.keyframe_points[1].co = (0.0, 0.0), (2.0, 1.0)
    _add_driver(ext, key_id, "Fix", 'SINGLE_PROP', 'KEY', key_id, 'key_blocks["Nod"].value')
    keys.ensure_basis(dog)
    keys.write_key(dog, "Own", Vd * 1.1)
    for ob in (cat, dog):
        ob.select_set(True)
    bpy.context.view_layer.objects.active = dog
    dog.dmorph_transfer.quality = 'FAST'
    return cat, dog


def made_batch(folder, n, resolution=1, levels=1, k_markers=40):
    """A batch of wraps the project makes itself: the cat as template and
    ``n`` creatures between the dog and the horse as targets, each
    re-tessellated by ``levels`` midpoint subdivisions (its first vertices
    are the coarse ones, so markers ``i -> i`` are true pairs), with its
    marker file ``<stem>.txt`` beside it.

    Returns
    -------
    template : pathlib.Path
    targets : list of pathlib.Path
        ``t00.off``, ``t01.off``, ...
    truth : dict
        stem -> (n, 3) array: where each template vertex truly lands.
    """
    import dataclasses

    import numpy as np

    from deformation_morph.core import meshfile
    from deformation_morph.core.primitives import (CAT, DOG, HORSE, CreatureParams, creature,
                                                   subdivide)

    folder = pathlib.Path(folder)
    Vc, Fc = creature(CAT, resolution=resolution)
    template = folder / "cat.obj"
    meshfile.write_mesh(template, Vc, Fc)
    picked = np.linspace(0, len(Vc) - 1, k_markers).astype(int)
    markers = "".join(f"{i} {i}\n" for i in picked)
    targets, truth = [], {}
    for j in range(n):
        t = j / max(n - 1, 1)
        mix = {f.name: (1 - t) * getattr(DOG, f.name) + t * getattr(HORSE, f.name)
               for f in dataclasses.fields(CreatureParams) if f.name != "resolution"}
        V, F = creature(dataclasses.replace(CAT, resolution=resolution, **mix))
        Vt, Ft = subdivide(V, F, levels, method="midpoint")
        path = folder / f"t{j:02d}.off"
        meshfile.write_mesh(path, Vt, Ft)
        (folder / f"t{j:02d}.txt").write_text(markers)
        targets.append(path)
        truth[path.stem] = V
    return template, targets, truth
