# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive by Depth in real bpy: a made humanoid rig posed through a known
animation by Blender's own Armature modifier, its depth frames ray cast by
the numpy z-buffer and written as 16-bit PNGs (one as EXR), then fitted by
the operator and by ``dmorph drive``; the keyed armature must replay the
motion (mean joint-angle error under 5°, mean point-to-surface distance
under 1% of the height on every frame)."""

import math

import bpy
import numpy as np
import pytest

import drive_sequence
from deformation_morph.core import humanoid, skinning
from deformation_morph.bridge.mesh import evaluated_vertices
from deformation_morph.core.skeleton import Pose
from deformation_morph.core.closest import SurfaceQuery

FRAMES = 6


def _bridge(ext, name):
    return getattr(ext.bridge, name)


def _make_rig(ext, resolution=0.6):
    """Armature + bound capsule mesh + depth camera, as a user's rig would be."""
    arm, body = _bridge(ext, "armature").new_humanoid_rig(humanoid.humanoid(resolution))
    cam_data = bpy.data.cameras.new("Depth")
    cam_data.lens, cam_data.sensor_width = 260.0 * 36.0 / 320.0, 36.0
    cam = bpy.data.objects.new("DepthCam", cam_data)
    bpy.context.scene.collection.objects.link(cam)
    cam.location = drive_sequence.CAMERA_POSITION
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)
    scene = bpy.context.scene
    scene.camera = cam
    scene.render.resolution_x = drive_sequence.WIDTH
    scene.render.resolution_y = drive_sequence.HEIGHT
    scene.render.resolution_percentage = 100
    bpy.context.view_layer.update()
    return arm, body, cam


def _truth(ext, arm, body, directory, floor=False):
    """Pose the rig through the known motion in Blender; write the depth frames it shows."""
    armature_io, depth_io = _bridge(ext, "armature"), _bridge(ext, "depth_io")
    model = depth_io.skinned_model(body, arm)
    poses = humanoid.walk_animation(model.skeleton, FRAMES)
    view = drive_sequence.view()
    seen = []
    for i, pose in enumerate(poses):
        armature_io.apply_pose(arm, pose.rotations, pose.translation)
        V = evaluated_vertices(body)  # Blender's own skinning
        seen.append(V)
        from deformation_morph.core import depth as core_depth
        d = view.render(V, model.F)
        if floor:
            d = drive_sequence.with_floor(view, d)
        core_depth.write_depth_png(f"{directory}/frame_{i + 1:04d}.png", d)
    armature_io.reset_pose(arm)
    return model, poses, seen


def _check_replay(ext, arm, body, model, poses, directory, frame_start=1):
    armature_io = _bridge(ext, "armature")
    from deformation_morph.core import depth as core_depth
    view = drive_sequence.view()
    angles, distances = [], []
    for i, truth in enumerate(poses):
        bpy.context.scene.frame_set(frame_start + i)
        pose = Pose(armature_io.read_pose(arm))
        angles.append(np.degrees(skinning.joint_angle_errors(pose, truth)).mean())
        d = core_depth.read_depth_png(f"{directory}/frame_{i + 1:04d}.png")
        points = view.frame(d, remove_floor=True)["points"]
        distances.append(SurfaceQuery(evaluated_vertices(body), model.F).distances(points).mean()
                         / model.height)
    return np.array(angles), np.array(distances)


def test_rig_reads_back_as_the_core_model(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    depth_io, armature_io = _bridge(ext, "depth_io"), _bridge(ext, "armature")
    model = depth_io.skinned_model(body, arm)
    made = humanoid.humanoid_skeleton()
    # Blender's rest frames are the core's bone_matrix (roll 0), so limits mean the same axes.
    np.testing.assert_allclose(model.skeleton.rest, made.rest, atol=1e-5)
    np.testing.assert_allclose(model.skeleton.limits, made.limits, atol=1e-6, equal_nan=True)
    # Core LBS equals Blender's Armature modifier on a posed frame.
    pose = humanoid.walk_animation(model.skeleton, 4)[-1]
    armature_io.apply_pose(arm, pose.rotations, pose.translation)
    np.testing.assert_allclose(evaluated_vertices(body), model.posed(pose), atol=2e-5)
    # The Blender camera is the test's pinhole camera.
    view = depth_io.camera_view(arm, bpy.context.scene, cam)
    k = view.intrinsics
    np.testing.assert_allclose([k.fx, k.fy, k.cx, k.cy], [260, 260, 159.5, 119.5], atol=1e-4)
    np.testing.assert_allclose(view.camera_to_model, drive_sequence.camera_to_model(), atol=1e-6)


def test_exr_frames_read_in_metres(ext, tmp_path):
    depth_io = _bridge(ext, "depth_io")
    rng = np.random.default_rng(0)
    d = rng.uniform(0.5, 4.0, size=(24, 32))
    d[3, 5] = 0.0
    path = str(tmp_path / "frame.exr")
    depth_io.write_depth_exr(path, d)
    back = depth_io.read_depth_image(path)
    assert back.shape == d.shape
    np.testing.assert_allclose(back, d, rtol=1e-6, atol=0)  # full float, top row first


def test_png_frames_through_blender_match_the_python_decoder(ext, tmp_path):
    """Blender's loader reads the 16-bit millimetres exactly, from the core's
    unfiltered files and from libpng's filtered ones; 8-bit PNGs are refused."""
    from deformation_morph.core import png
    from dmtest import libpng_depth_png

    depth_io = _bridge(ext, "depth_io")
    rng = np.random.default_rng(3)
    v, u = np.mgrid[0:48, 0:64]
    mm = (1500 + 7 * u + 5 * v + rng.integers(0, 90, size=u.shape)).astype(np.uint16)
    mm[10:20, 5:30] = 0
    ours = tmp_path / "ours.png"
    png.write_png(ours, mm)
    filtered = tmp_path / "libpng.png"
    libpng_depth_png(filtered, mm)
    assert np.array_equal(png.read_png(filtered), mm)      # a real 16-bit grey PNG
    for path in (ours, filtered):
        np.testing.assert_array_equal(depth_io.read_depth_image(str(path)), mm * 0.001)
    png.write_png(tmp_path / "eight.png", mm.astype(np.uint8))
    with pytest.raises(ext.core.depth.DepthError, match="8-bit PNG cannot hold millimetre"):
        depth_io.read_depth_image(str(tmp_path / "eight.png"))


def _with_chunks(path, chunks):
    """The PNG at ``path`` with ancillary chunks (type, data) inserted after IHDR."""
    import struct
    import zlib

    data = path.read_bytes()
    at = 8 + 8 + 13 + 4  # signature, IHDR length/type, IHDR data, CRC
    extra = b"".join(struct.pack(">I", len(body)) + kind + body
                     + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)
                     for kind, body in chunks)
    path.write_bytes(data[:at] + extra + data[at:])
    return path


@pytest.mark.parametrize("tag", ["untagged", "sRGB", "gAMA", "cICP"])
def test_png_frames_are_read_as_stored_whatever_colour_tag(ext, tmp_path, tag):
    """A 16-bit PNG tagged sRGB, gamma 1/2.2 or cICP sRGB is read as its stored
    millimetres: no colour conversion on the way."""
    import struct
    from deformation_morph.core import png

    v, u = np.mgrid[0:24, 0:40]
    mm = (800 + 97 * u + 131 * v).astype(np.uint16)   # 0.8 .. 4.6 m, where curves bend most
    png.write_png(tmp_path / "frame.png", mm)
    chunks = {"untagged": [], "sRGB": [(b"sRGB", b"\0")],
              "gAMA": [(b"gAMA", struct.pack(">I", 45455))],
              "cICP": [(b"cICP", bytes([1, 13, 0, 1]))]}[tag]
    _with_chunks(tmp_path / "frame.png", chunks)
    assert np.array_equal(png.read_png(tmp_path / "frame.png"), mm)
    np.testing.assert_array_equal(
        _bridge(ext, "depth_io").read_depth_image(str(tmp_path / "frame.png")), mm * 0.001)


def test_operator_keys_the_armature_and_the_mesh_replays_the_motion(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    model, poses, _ = _truth(ext, arm, body, tmp_path)
    bpy.context.view_layer.objects.active = arm
    result = bpy.ops.dmorph.drive_depth(directory=str(tmp_path), camera="DepthCam",
                                        near=0.5, far=6.0, frame_start=1)
    assert result == {'FINISHED'}
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, max(250, FRAMES))
    angles, distances = _check_replay(ext, arm, body, model, poses, tmp_path)
    print("operator: angle (deg)", np.round(angles, 2),
          "distance (%)", np.round(100 * distances, 3))
    assert np.all(angles < 5.0)
    assert np.all(distances < 0.01)


def test_operator_errors_leave_no_keys(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    bpy.context.view_layer.objects.active = arm
    (tmp_path / "empty").mkdir()
    with pytest.raises(RuntimeError, match="holds no .png or .exr"):
        bpy.ops.dmorph.drive_depth(directory=str(tmp_path / "empty"), camera="DepthCam")
    assert arm.animation_data is None or arm.animation_data.action is None
    bpy.context.view_layer.objects.active = cam
    assert not bpy.ops.dmorph.drive_depth.poll()


def _event(kind, value='NOTHING'):
    import types
    return types.SimpleNamespace(type=kind, value=value)


def _drive_modal(run, events):
    """The operator's modal() on a stand-in for the operator instance (headless
    Blender makes none: it runs no invoke), fed ``events`` then timer ticks."""
    from dmtest import modal_stand_in

    cls = bpy.types.DMORPH_OT_drive_depth
    fake, reports = modal_stand_in(cls, _run=run)
    bpy.context.window_manager.progress_begin(0, run.total)
    results = []
    for event in list(events) + [_event('TIMER')] * (run.total + 2):
        results.append(cls.modal(fake, bpy.context, event))
        if results[-1] not in ({'RUNNING_MODAL'}, {'PASS_THROUGH'}):
            break
    return results, reports


def _start(ext, arm, body, tmp_path):
    """What invoke() makes before its first tick: a DriveRun, nothing fitted."""
    drive = ext.services.drive
    return drive.start_drive(arm, body, bpy.context.scene, str(tmp_path),
                             drive.DriveOptions(near=0.5, far=6.0, frame_start=1),
                             camera=bpy.data.objects["DepthCam"])


def test_modal_fits_a_frame_per_tick_and_keys_at_the_end(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    model, poses, _ = _truth(ext, arm, body, tmp_path)
    bpy.context.view_layer.objects.active = arm
    run = _start(ext, arm, body, tmp_path)
    assert arm.animation_data is None  # made, nothing fitted or written yet
    results, reports = _drive_modal(run, [_event('MOUSEMOVE')])
    assert results[0] == {'PASS_THROUGH'}                    # the viewport stays usable
    assert results[1:FRAMES + 1] == [{'RUNNING_MODAL'}] * FRAMES   # one frame per tick
    assert results[-1] == {'FINISHED'}, reports
    assert len(run.poses) == FRAMES and any("keyed 6 frames" in t for _, t in reports)
    angles, distances = _check_replay(ext, arm, body, model, poses, tmp_path)
    assert np.all(angles < 5.0) and np.all(distances < 0.01)


def test_modal_escape_between_frames_keys_nothing(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    _truth(ext, arm, body, tmp_path)
    bpy.context.view_layer.objects.active = arm
    run = _start(ext, arm, body, tmp_path)
    tick = _event('TIMER')
    results, reports = _drive_modal(run, [tick, tick, _event('ESC', 'PRESS')])
    assert results == [{'RUNNING_MODAL'}, {'RUNNING_MODAL'}, {'CANCELLED'}]
    assert len(run.poses) == 2
    assert any("cancelled after 2 of 6 frames: nothing keyed on 'Body'" in t for _, t in reports)
    assert arm.animation_data is None or arm.animation_data.action is None


def test_modal_reports_an_armature_deleted_meanwhile(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    _truth(ext, arm, body, tmp_path)
    bpy.context.view_layer.objects.active = body
    run = _start(ext, arm, body, tmp_path)
    bpy.data.objects.remove(arm)
    results, reports = _drive_modal(run, [])
    assert results[-1] == {'CANCELLED'}
    assert any("the armature 'Body' is gone: nothing keyed" in t for _, t in reports)


def test_verb_drives_a_saved_rig(ext, tmp_path):
    from deformation_morph import cli
    arm, body, cam = _make_rig(ext)
    model, poses, _ = _truth(ext, arm, body, tmp_path, floor=True)  # the feet stand on a floor
    rig = str(tmp_path / "rig.blend")
    bpy.ops.wm.save_as_mainfile(filepath=rig, check_existing=False)
    out = str(tmp_path / "out" / "driven.blend")
    code = cli.main(["drive", rig, str(tmp_path), "--intrinsics", "260,260,159.5,119.5",
                     "--near", "0.5", "--far", "6", "--remove-floor", "--frame-start", "10",
                     "--out", out, "--json"])
    assert code == 0
    bpy.ops.wm.open_mainfile(filepath=out, load_ui=False)
    arm, body = bpy.data.objects["Body"], bpy.data.objects["BodyMesh"]
    angles, distances = _check_replay(ext, arm, body, model, poses, tmp_path, frame_start=10)
    print("verb: angle (deg)", np.round(angles, 2), "distance (%)", np.round(100 * distances, 3))
    assert np.all(angles < 5.0)
    assert np.all(distances < 0.01)
    # Bad input is exit code 2, naming the problem.
    assert cli.main(["drive", rig, str(tmp_path / "nowhere"), "--camera", "DepthCam",
                     "--out", out]) == 2
    assert cli.main(["drive", rig, str(tmp_path), "--camera", "NoCam", "--out", out]) == 2


def test_rig_standing_off_the_subject_is_aligned_then_fitted(ext, tmp_path):
    arm, body, cam = _make_rig(ext)
    model, poses, _ = _truth(ext, arm, body, tmp_path)
    # The rig starts 25 cm to the side of and 15 cm behind where the subject stands.
    root = arm.pose.bones["pelvis"]
    root.location = (np.array(root.bone.matrix_local)[:3, :3].T @ [0.25, 0.15, 0.0]).tolist()
    bpy.context.view_layer.objects.active = body  # a bound mesh finds its armature too
    assert bpy.ops.dmorph.drive_depth(directory=str(tmp_path), near=0.5, far=6.0) == {'FINISHED'}
    angles, distances = _check_replay(ext, arm, body, model, poses, tmp_path)
    print("offset start: angle (deg)", np.round(angles, 2),
          "distance (%)", np.round(100 * distances, 3))
    assert np.all(angles < 5.0)
    assert np.all(distances < 0.01)


@pytest.mark.parametrize("fit, shift", [('AUTO', (0.0, 0.0)), ('HORIZONTAL', (0.1, -0.05)),
                                        ('VERTICAL', (-0.07, 0.12))])
def test_camera_intrinsics_project_like_blender(ext, fit, shift):
    from bpy_extras.object_utils import world_to_camera_view
    from deformation_morph.core import depth as core_depth
    depth_io = _bridge(ext, "depth_io")
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 400, 300
    scene.render.resolution_percentage = 100
    data = bpy.data.cameras.new("C")
    data.lens, data.sensor_width, data.sensor_height, data.sensor_fit = 35.0, 36.0, 20.0, fit
    data.shift_x, data.shift_y = shift
    cam = bpy.data.objects.new("C", data)
    scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = (0.5, -4.0, 1.2), (1.4, 0.1, 0.3)
    arm = bpy.data.objects.new("A", bpy.data.armatures.new("A"))
    scene.collection.objects.link(arm)
    arm.location = (0.2, 0.1, -0.3)
    bpy.context.view_layer.update()
    view = depth_io.camera_view(arm, scene, cam)
    rng = np.random.default_rng(1)
    P_model = rng.uniform(-0.8, 0.8, size=(20, 3)) + [0, 0, 1]
    uv = core_depth.project(view.to_camera(P_model), view.intrinsics)
    from mathutils import Vector
    for p, (u, v) in zip(P_model, uv):
        world = np.array(arm.matrix_world) @ np.append(p, 1.0)
        ndc = world_to_camera_view(scene, cam, Vector(world[:3]))
        # Blender: 0..1 from the bottom-left corner; ours: pixel centres at integers, rows down.
        assert u == pytest.approx(ndc.x * 400 - 0.5, abs=1e-3)
        assert v == pytest.approx((1 - ndc.y) * 300 - 0.5, abs=1e-3)
