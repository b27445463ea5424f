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
