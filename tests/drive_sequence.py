# SPDX-License-Identifier: GPL-3.0-or-later
"""Depth sequences the depth-driving tests make themselves.

A skinned body is posed through a known animation, each pose is ray cast
through a pinhole camera by the numpy z-buffer (exact depths, no renderer
involved), and the frames are written as 16-bit PNGs in millimetres, so the
tests then read them back through the real reader, as the product does."""

import numpy as np

from deformation_morph.core import depth as core_depth

# A 320x240 depth camera 3.2 m in front of the body (on -Y), looking along +Y at hip height.
INTRINSICS = core_depth.Intrinsics(260.0, 260.0, 159.5, 119.5)
WIDTH, HEIGHT = 320, 240
CAMERA_POSITION = (0.0, -3.2, 1.0)


def camera_to_model(position=CAMERA_POSITION):
    """Camera axes (x right, y down, z forward) -> armature space (Z up, camera on -Y)."""
    M = np.eye(4)
    M[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    M[:3, 3] = position
    return M


def view():
    return core_depth.View(INTRINSICS, WIDTH, HEIGHT, camera_to_model())


def write_sequence(directory, model, poses, noise=0.0, dropout=0.0, seed=0, background=None):
    """Render the posed model and write frame_0001.png ... into ``directory``.

    Parameters
    ----------
    noise : float
        Standard deviation (m) of Gaussian depth noise.
    dropout : float
        Share of the body's pixels set to 0 (missing), plus a few holes.
    background : float or None
        Depth (m) of a wall behind the body, for the foreground threshold.

    Returns
    -------
    paths : list of str
    """
    rng = np.random.default_rng(seed)
    cam = view()
    paths = []
    for i, pose in enumerate(poses):
        d = cam.render(model.posed(pose), model.F)
        body = d > 0
        if noise:
            d[body] += rng.normal(0.0, noise, size=int(body.sum()))
        if dropout:
            d[body & (rng.random(d.shape) < dropout)] = 0.0
            for _ in range(3):  # a few square holes, as sensors drop dark or shiny patches
                r, c = rng.integers(20, HEIGHT - 20), rng.integers(20, WIDTH - 20)
                d[r - 4:r + 4, c - 4:c + 4] = 0.0
        if background is not None:
            d[d == 0] = background
        path = f"{directory}/frame_{i + 1:04d}.png"
        core_depth.write_depth_png(path, d)
        paths.append(path)
    return paths


def with_floor(view, d, height=0.0):
    """Depth of the floor plane z = height where the body leaves the frame empty."""
    M = view.camera_to_model
    v, u = np.mgrid[0:d.shape[0], 0:d.shape[1]]
    k = view.intrinsics
    ray = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, float)], -1) @ M[:3, :3].T
    t = (height - M[2, 3]) / np.where(np.abs(ray[..., 2]) > 1e-9, ray[..., 2], np.nan)
    floor = np.where(t > 0, t, 0.0)  # t is the camera depth since the ray has z_cam = 1
    return np.where((d == 0) & (floor < 8.0), floor, d)


SCAPE_LANDMARKS = {  # 0-based vertex ids of landmarks/1.pid with their names in 1.info
    "toe.R": 361, "toe.L": 459, "heel.R": 335, "heel.L": 375, "knee.R": 2707, "knee.L": 2854,
    "knee_in.R": 2776, "knee_in.L": 2694, "crotch": 12498, "finger.R": 4848, "finger.L": 5213,
    "elbow.R": 8437, "elbow.L": 8897, "elbow_in.R": 8269, "elbow_in.L": 8549,
    "shoulder_top.R": 10791, "shoulder_top.L": 10904, "shoulder_low.R": 9693,
    "shoulder_low.L": 9738, "neck_front": 10949, "neck_back": 11214, "nose": 11491,
    "head_top": 12470, "hip.R": 5102, "hip.L": 5126,
}


def scape_body(path):
    """SCAPE mesh000 rigged with the made humanoid's 16 bones placed from its landmarks.

    Joints are means of landmark pairs across a limb (knee outside/inside,
    elbow outside/inside, shoulder top/bottom, neck front/back); the body is
    turned to Z up facing -Y, feet on z = 0. Weights are the humanoid's
    distance-to-bone blend ("simple automatic weights"). No joint limits:
    the hinge axes of the made rig need not be SCAPE's.

    Returns
    -------
    SkinnedModel
    """
    from deformation_morph.core import humanoid
    from deformation_morph.core.meshfile import read_mesh
    from deformation_morph.core.skeleton import Skeleton, bone_matrix
    from deformation_morph.core.skinning import SkinnedModel

    mesh = read_mesh(str(path))
    V, (F, _) = mesh.V, mesh.triangles()
    L = {k: V[i] for k, i in SCAPE_LANDMARKS.items()}
    up = L["head_top"] - 0.5 * (L["heel.R"] + L["heel.L"])
    up /= np.linalg.norm(up)
    front = L["nose"] - L["neck_back"]
    front -= up * (front @ up)
    front /= np.linalg.norm(front)
    # Rows: new x = up x (-front) ... pick x so that (x, -front, up) is right-handed.
    y_new = -front
    x_new = np.cross(y_new, up)
    R = np.stack([x_new, y_new, up])
    V = V @ R.T
    L = {k: v @ R.T for k, v in L.items()}
    shift = np.array([V[:, 0].mean(), V[:, 1].mean(), V[:, 2].min()])
    V = V - shift
    L = {k: v - shift for k, v in L.items()}
    mid = lambda a, b, t=0.5: L[a] + t * (L[b] - L[a])  # noqa: E731
    hip = {s: 0.5 * (L[f"hip.{s}"] + L["crotch"]) for s in "LR"}
    pelvis = 0.5 * (hip["L"] + hip["R"])
    neck = mid("neck_front", "neck_back")
    shoulder = {s: mid(f"shoulder_top.{s}", f"shoulder_low.{s}") for s in "LR"}
    chest = np.array([pelvis[0], pelvis[1], 0.5 * (shoulder["L"][2] + shoulder["R"][2])])
    spine = pelvis + 0.3 * (chest - pelvis)
    knee = {s: mid(f"knee.{s}", f"knee_in.{s}") for s in "LR"}
    elbow = {s: mid(f"elbow.{s}", f"elbow_in.{s}") for s in "LR"}
    wrist = {s: elbow[s] + 0.72 * (L[f"finger.{s}"] - elbow[s]) for s in "LR"}
    ankle = {s: L[f"heel.{s}"] + np.array([0, -0.03, 0.07]) for s in "LR"}
    joints = {
        "pelvis": (pelvis, spine), "spine": (spine, chest), "neck": (chest, neck),
        "head": (neck, L["head_top"]),
    }
    for s in "LR":
        joints[f"upper_arm.{s}"] = (shoulder[s], elbow[s])
        joints[f"forearm.{s}"] = (elbow[s], wrist[s])
        joints[f"hand.{s}"] = (wrist[s], L[f"finger.{s}"])
        joints[f"thigh.{s}"] = (hip[s], knee[s])
        joints[f"shin.{s}"] = (knee[s], ankle[s])
        joints[f"foot.{s}"] = (ankle[s], L[f"toe.{s}"])
    names = [b[0] for b in humanoid.BONES]
    parents = [names.index(b[1]) if b[1] else -1 for b in humanoid.BONES]
    heads = np.array([joints[n][0] for n in names])
    tails = np.array([joints[n][1] for n in names])
    rotations = np.stack([bone_matrix(h, t)[:3, :3] for h, t in zip(heads, tails)])
    skeleton = Skeleton(names, parents, heads, tails, rotations)
    weights = humanoid.bone_distance_weights(V, heads, tails, blend=0.03)
    return SkinnedModel(V, F, weights, skeleton)
