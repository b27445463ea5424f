# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 18, as a new user would meet it: a rig made by plain bpy outside the
project (an armature of three bones in a bent tube, weights by distance along
it), depth frames ray cast by Blender's BVHTree from a known pose sequence and
saved every way a user or another tool saves them — Blender's plain
``image.save()`` with the default colour settings, as Non-Color, through
``save_render`` (tagged linear, half and full float, ZIP and PIZ), and by the
tests' own EXR writer (NONE/RLE/ZIPS/ZIP, half and full float, untagged, tagged
linear or sRGB). Every frame is read back as the true depth, and ``dmorph drive``
fits every frame, the first included, within 1 % of the true mesh's height.

Blender 4.2's plain save stores sRGB-encoded values with no colour tag: no
reader can tell them from a data file, so there the drive must say the points
disagree with the rig (its warnings), not fit silently."""

import json
import math

import bpy
import numpy as np
import pytest
from mathutils import Euler, Vector
from mathutils.bvhtree import BVHTree

from exr_files import srgb_encode, write_exr

W, H = 320, 240
LENS, SENSOR = 29.25, 36.0  # fx = 260 px
CAMERA = (0.15, -3.0, 0.95)
FRAMES = 6
BONES = ("root", "mid", "tip")
JOINTS_AT = (0.0, 0.6, 1.2, 1.8)  # arc length of each bone's head, and the last tail
RADIUS = 0.11
ENCODES_ON_42 = ("plain", "plain_linear")  # 4.2: sRGB-encoded values, no tag


def _centreline(s):
    """A tube bent twice in the XZ plane: points (len(s), 3) at arc lengths s."""
    ds = np.diff(s, prepend=0.0)
    smooth = lambda t: np.clip(t, 0, 1) ** 2 * (3 - 2 * np.clip(t, 0, 1))  # noqa: E731
    theta = 0.5 * smooth((s - 0.45) / 0.3) - 0.8 * smooth((s - 1.05) / 0.3)
    step = np.stack([np.sin(theta), np.zeros_like(s), np.cos(theta)], 1) * ds[:, None]
    return np.cumsum(step, axis=0)


def _plain_rig():
    """Armature "Tube" of three chained bones + mesh "TubeMesh" bound by distance
    along the tube, and camera "Cam", made with bpy alone."""
    n_around, n_along = 24, 73
    s = np.linspace(0.0, JOINTS_AT[-1], n_along)
    c = _centreline(s)
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    side = np.cross(t, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    a = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    ring = np.cos(a)[None, :, None] * side[:, None] + np.sin(a)[None, :, None] * np.array([0, 1.0, 0])
    V = (c[:, None] + RADIUS * ring).reshape(-1, 3)
    V = np.vstack([V, c[0], c[-1]])  # cap centres
    faces = [((i + 1) * n_around + j, (i + 1) * n_around + (j + 1) % n_around,
              i * n_around + (j + 1) % n_around, i * n_around + j)
             for i in range(n_along - 1) for j in range(n_around)]
    bottom, top = len(V) - 2, len(V) - 1
    last = (n_along - 1) * n_around
    faces += [(bottom, j, (j + 1) % n_around) for j in range(n_around)]
    faces += [(top, last + (j + 1) % n_around, last + j) for j in range(n_around)]
    me = bpy.data.meshes.new("TubeMesh")
    me.from_pydata(V.tolist(), [], faces)
    me.update()
    # Outward normals, as a modeller's closed mesh has them: the volume is positive.
    tri = np.array([(f[0], f[k], f[k + 1]) for f in faces for k in range(1, len(f) - 1)])
    assert np.einsum("ij,ij->i", V[tri[:, 0]], np.cross(V[tri[:, 1]], V[tri[:, 2]])).sum() > 0
    mesh = bpy.data.objects.new("TubeMesh", me)
    arm = bpy.data.objects.new("Tube", bpy.data.armatures.new("Tube"))
    scene = bpy.context.scene
    scene.collection.objects.link(mesh)
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode='EDIT')
    points = _centreline(np.linspace(0, JOINTS_AT[-1], 1801))[[0, 600, 1200, 1800]]
    parent = None
    for k, name in enumerate(BONES):
        bone = arm.data.edit_bones.new(name)
        bone.head, bone.tail = Vector(points[k]), Vector(points[k + 1])
        bone.parent, bone.use_connect = parent, parent is not None
        parent = bone
    bpy.ops.object.mode_set(mode='OBJECT')
    # Weights by distance along the tube: each bone its stretch, 12 cm blends at the joints.
    ring_s = np.concatenate([np.repeat(s, n_around), [0.0, JOINTS_AT[-1]]])
    ramp = [np.clip((ring_s - j + 0.06) / 0.12, 0, 1) for j in JOINTS_AT[1:3]]
    weights = np.stack([1 - ramp[0], ramp[0] * (1 - ramp[1]), ramp[1]], 1)
    for k, name in enumerate(BONES):
        group = mesh.vertex_groups.new(name=name)
        for value in np.unique(weights[:, k]):
            if value > 0:
                group.add(np.nonzero(weights[:, k] == value)[0].tolist(), float(value), 'REPLACE')
    mod = mesh.modifiers.new("Armature", 'ARMATURE')
    mod.object = arm
    cam_data = bpy.data.cameras.new("Cam")
    cam_data.lens, cam_data.sensor_width = LENS, SENSOR
    cam = bpy.data.objects.new("Cam", cam_data)
    scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = CAMERA, (math.pi / 2, 0.0, 0.0)
    scene.camera = cam
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    for pb in arm.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    bpy.context.view_layer.update()
    return arm, mesh, cam


def _pose(arm, i):
    """Frame i of the known motion (frame 0 already well off the rest pose)."""
    t = i / (FRAMES - 1)
    angles = {"root": (0.10 * math.sin(2 * t), 0.25 * t, 0.15),
              "mid": (0.35 - 0.5 * t, 0.0, -0.30 + 0.4 * t),
              "tip": (-0.45 + 0.6 * t, 0.2 * t, 0.35 * math.cos(3 * t))}
    for name, euler in angles.items():
        arm.pose.bones[name].rotation_quaternion = Euler(euler, 'XYZ').to_quaternion()
    arm.pose.bones["root"].location = (0.04 * t, 0.0, -0.06 * t)  # bone axes: x, along, z
    bpy.context.view_layer.update()


def _world_vertices(ob):
    evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = evaluated.to_mesh()
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    M = np.array(ob.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def _ray_cast_depth(V, polygons, cam):
    """Depth along the optical axis of every pixel centre, by Blender's BVHTree; 0 = no hit."""
    tree = BVHTree.FromPolygons(V.tolist(), polygons)
    R = np.array(cam.matrix_world)[:3, :3]
    origin = Vector(cam.matrix_world.translation)
    forward = -R[:, 2]
    f = LENS / SENSOR * W
    depth = np.zeros((H, W))
    for v in range(H):
        for u in range(W):
            d = R @ [(u - (W - 1) / 2) / f, -(v - (H - 1) / 2) / f, -1.0]
            hit = tree.ray_cast(origin, Vector(d))[0]
            if hit is not None:
                depth[v, u] = (np.array(hit) - np.array(origin)) @ forward
    return depth


# --- the ways a depth frame gets saved -------------------------------------------------


def _blender_image(depth, colorspace=None):
    image = bpy.data.images.new("depth", W, H, float_buffer=True)
    if colorspace:
        image.colorspace_settings.name = colorspace
    rgba = np.ones((H, W, 4), np.float32)
    rgba[..., :3] = depth[::-1, :, None]
    image.pixels.foreach_set(rgba.ravel())
    return image


def _plain_save(path, depth, colorspace=None):
    image = _blender_image(depth, colorspace)
    image.filepath_raw, image.file_format = path, 'OPEN_EXR'
    image.save()
    bpy.data.images.remove(image)


def _render_save(path, depth, bits, codec):
    image = _blender_image(depth, 'Non-Color')
    settings = bpy.context.scene.render.image_settings
    settings.file_format, settings.color_depth, settings.exr_codec = 'OPEN_EXR', bits, codec
    image.save_render(path, scene=bpy.context.scene)
    bpy.data.images.remove(image)


def _other(compression, dtype, tag=None, channel="RGB", encode=False):
    def save(path, depth):
        values = (srgb_encode(depth) if encode else depth).astype(dtype)
        write_exr(path, {c: values for c in channel},
                  compression, tag)
    return save


WAYS = {
    "plain": _plain_save,                                                 # the way
    "plain_linear": lambda p, d: _plain_save(p, d, 'Linear Rec.709'),
    "plain_noncolor": lambda p, d: _plain_save(p, d, 'Non-Color'),
    "render_half_zip": lambda p, d: _render_save(p, d, '16', 'ZIP'),     # tagged linear in 5.0
    "render_float_piz": lambda p, d: _render_save(p, d, '32', 'PIZ'),    # Blender's loader reads it
    "other_float_zip": _other("ZIP", np.float32),
    "other_half_none_z": _other("NONE", np.float16, channel="Z"),
    "other_float_rle_srgb": _other("RLE", np.float32, "srgb_rec709_display", encode=True),
    "other_half_zips_linear": _other("ZIPS", np.float16, "lin_rec709_scene"),
    # What Blender 4.2's plain save writes, on any Blender: sRGB-encoded values, no tag.
    "other_srgb_untagged": _other("ZIP", np.float32, encode=True),
}
HALF = ("render_half_zip", "other_half_none_z", "other_half_zips_linear")


def _wrong_on_this_blender(way):
    return way == "other_srgb_untagged" or (bpy.app.version < (5, 0, 0) and way in ENCODES_ON_42)


@pytest.fixture(scope="module")
def sequence(ext, tmp_path_factory):
    """rig.blend (at rest), the true vertices and depths of every frame, a folder per way."""
    bpy.ops.wm.read_homefile(use_empty=True)
    root = tmp_path_factory.mktemp("issue18")
    arm, mesh, cam = _plain_rig()
    polygons = [tuple(p.vertices) for p in mesh.data.polygons]
    truth, depths = [], []
    for i in range(FRAMES):
        _pose(arm, i)
        truth.append(_world_vertices(mesh))
        depths.append(_ray_cast_depth(truth[-1], polygons, cam))
    for pb in arm.pose.bones:
        pb.rotation_quaternion, pb.location = (1, 0, 0, 0), (0, 0, 0)
    bpy.context.view_layer.update()
    rig = str(root / "rig.blend")
    bpy.ops.wm.save_as_mainfile(filepath=rig, check_existing=False)
    for way, save in WAYS.items():
        (root / way).mkdir()
        for i, depth in enumerate(depths):
            save(str(root / way / f"frame_{i + 1:04d}.exr"), depth)
    return {"root": root, "rig": rig, "truth": truth, "depths": depths}


@pytest.mark.parametrize("way", WAYS)
def test_every_way_reads_back_the_true_depth(ext, sequence, way):
    read = ext.bridge.depth_io.read_depth_image
    for i, truth in enumerate(sequence["depths"]):
        depth = read(str(sequence["root"] / way / f"frame_{i + 1:04d}.exr"))
        assert depth.shape == truth.shape
        assert np.array_equal(depth > 0, truth > 0)
        hit = truth > 0
        error = np.abs(depth[hit] / truth[hit] - 1).max()
        if _wrong_on_this_blender(way):
            # What 4.2 stored: the sRGB encoding of the depth, under no tag.
            np.testing.assert_allclose(depth[hit], srgb_encode(truth[hit]), rtol=1e-4)
            continue
        # Half floats keep 11 bits (at most 2^-11 relative); Blender's sRGB encoding
        # round-trips to 2e-5.
        assert error < (5e-4 if way in HALF else 3e-5), (way, i, error)


def _drive(ext, sequence, way, tmp_path, capsys):
    from deformation_morph import cli

    out = str(tmp_path / f"{way}.blend")
    capsys.readouterr()
    code = cli.main(["drive", sequence["rig"], str(sequence["root"] / way), "--camera", "Cam",
                     "--near", "0.5", "--far", "8", "--out", out, "--json"])
    assert code == 0
    out_text = capsys.readouterr().out
    report = json.loads(out_text[out_text.index("{"):])  # in-process: Blender's "Info: Saved" first
    bpy.ops.wm.open_mainfile(filepath=out, load_ui=False)
    mesh = bpy.data.objects["TubeMesh"]
    errors = []
    for i, truth in enumerate(sequence["truth"]):
        bpy.context.scene.frame_set(1 + i)
        V = _world_vertices(mesh)
        height = np.ptp(truth, axis=0).max()
        errors.append(np.linalg.norm(V - truth, axis=1).mean() / height)
    return report, np.array(errors)


@pytest.mark.parametrize("way", WAYS)
def test_drive_fits_every_frame_within_one_percent_of_the_height(ext, sequence, way, tmp_path,
                                                                 capsys):
    report, errors = _drive(ext, sequence, way, tmp_path, capsys)
    print(f"{bpy.app.version_string} {way}: mean vertex error per frame (% of height)",
          np.round(100 * errors, 3), "scale", [round(f["scale"], 3) for f in report["per_frame"]],
          "root jump", round(report["first_frame_root_jump"], 3), "warnings:", report["warnings"])
    if _wrong_on_this_blender(way):
        assert any("times the size of 'TubeMesh'" in w for w in report["warnings"])
        assert any("from where the rig stands" in w for w in report["warnings"])
        assert errors.min() > 0.1  # what the warnings are for: the fit is far off
        return
    assert report["warnings"] == []
    assert np.all(errors < 0.01), errors
    # The first frame, which starts from the rig's rest pose, as well as the later ones
    # (one fit from rest left it at 0.90 % against 0.17-0.59 %).
    assert errors[0] <= 1.5 * np.median(errors[1:]), errors


def test_the_operator_reports_the_warnings_in_its_status(ext, sequence):
    """The operator (its modal run, fed timer ticks) keys the frames and ends on a
    warning report whose text, the status bar's last line, starts with it."""
    from dmtest import modal_stand_in

    bpy.ops.wm.open_mainfile(filepath=sequence["rig"], load_ui=False)
    drive = ext.services.drive
    run = drive.start_drive(bpy.data.objects["Tube"], bpy.data.objects["TubeMesh"],
                            bpy.context.scene, str(sequence["root"] / "other_srgb_untagged"),
                            drive.DriveOptions(near=0.5, far=8.0, frame_start=1),
                            camera=bpy.data.objects["Cam"])
    cls = bpy.types.DMORPH_OT_drive_depth
    fake, reports = modal_stand_in(cls, _run=run)
    bpy.context.window_manager.progress_begin(0, run.total)
    tick = type("Event", (), {"type": 'TIMER', "value": 'NOTHING'})()
    result = None
    for _ in range(run.total + 2):
        result = cls.modal(fake, bpy.context, tick)
        if result != {'RUNNING_MODAL'}:
            break
    assert result == {'FINISHED'}
    warnings = [text for kind, text in reports if kind == {'WARNING'}]
    assert any("times the size of 'TubeMesh'" in w for w in warnings)
    assert reports[-1][0] == {'INFO'} and reports[-1][1].startswith("Warning: ")
    assert "keyed 6 frames of 'Tube'" in reports[-1][1]
