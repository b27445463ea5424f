# SPDX-License-Identifier: GPL-3.0-or-later
"""Depth driving: seconds per frame of the articulated fit, beside a plain nearest-point query.

The model is SCAPE mesh000 (12,500 vertices) rigged from its landmarks with
distance-to-bone weights (tests/drive_sequence.scape_body) when
../shared/data is present, else the made humanoid at 12,584 vertices
(core.humanoid, resolution 1.7); --made forces the latter. The frames are a
known motion ray cast by the numpy z-buffer at 640x480 through Kinect-like
intrinsics (fx = fy = 525) and written/read as 16-bit PNGs in mm,
as the tests do. The reference is what every fitting iteration cannot do
without: one cKDTree build on the posed vertices and one query of all the
frame's points (and the reverse pair), the same sizes; the fit runs up to 30
such iterations a frame, plus the Jacobian, the z-buffer for visibility every
4th iteration and the LM trials.

Run: .venv/5.0/bin/python benchmarks/bench_drive.py [--frames N] [--made]
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from deformation_morph.core import depth as core_depth  # noqa: E402
from deformation_morph.core import humanoid, skinning  # noqa: E402

INTRINSICS = core_depth.Intrinsics(525.0, 525.0, 319.5, 239.5)
WIDTH, HEIGHT = 640, 480


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--made", action="store_true",
                        help="the made humanoid even with SCAPE present")
    args = parser.parse_args()
    import drive_sequence
    from dmtest import SHARED_DATA

    scape = SHARED_DATA / "scape" / "mesh000.off"
    if scape.exists() and not args.made:
        model, name = drive_sequence.scape_body(scape), "SCAPE mesh000 (landmark rig)"
    else:
        model, name = humanoid.humanoid(1.7), "made humanoid"
    poses = humanoid.walk_animation(model.skeleton, args.frames)
    M = np.eye(4)
    M[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    M[:3, 3] = (0.0, -3.2, 1.0)
    view = core_depth.View(INTRINSICS, WIDTH, HEIGHT, M)
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        for i, pose in enumerate(poses):
            path = os.path.join(tmp, f"frame_{i:04d}.png")
            core_depth.write_depth_png(path, view.render(model.posed(pose), model.F))
        t_render = (time.perf_counter() - t0) / len(poses)
        t0 = time.perf_counter()
        for i in range(len(poses)):
            frame = view.frame(core_depth.read_depth_png(os.path.join(tmp, f"frame_{i:04d}.png")),
                               near=0.5, far=6.0)
            frame["visibility"] = view.visibility(model.F)
            frames.append(frame)
        t_read = (time.perf_counter() - t0) / len(poses)
    points = int(np.mean([len(f["points"]) for f in frames]))

    times = []
    t_last = [time.perf_counter()]

    def progress(done, report):
        now = time.perf_counter()
        times.append(now - t_last[0])
        t_last[0] = now

    fitted, reports = skinning.fit_sequence(model, frames, progress=progress)
    iterations = np.array([r.iterations for r in reports])
    angle = [np.degrees(skinning.joint_angle_errors(p, t)).mean() for p, t in zip(fitted, poses)]

    # Reference: cKDTree build on the model + query of the points, and the reverse pair.
    V = model.posed(poses[-1])
    P = frames[-1]["points"]
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        cKDTree(V).query(P)
    t_nn = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        cKDTree(P).query(V)
    t_nn_rev = (time.perf_counter() - t0) / reps

    per_frame = float(np.mean(times))
    per_iteration = float(np.sum(times) / iterations.sum())
    print(f"model: {name}, {len(model.V_rest)} vertices, {len(model.F)} triangles, "
          f"{model.skeleton.count} bones")
    print(f"frames: {len(poses)} at {WIDTH}x{HEIGHT}, {points} depth points on average "
          f"(render {t_render:.3f} s, PNG read + back-project + normals {t_read:.3f} s per frame)")
    print(f"fit: {per_frame:.3f} s per frame, {iterations.mean():.1f} iterations per frame, "
          f"{per_iteration * 1000:.1f} ms per iteration; mean joint-angle error "
          f"{np.mean(angle):.2f} deg (max frame {np.max(angle):.2f})")
    print(f"plain nearest-point query, same sizes: cKDTree({len(V)} vertices) build + query of "
          f"{len(P)} points {t_nn * 1000:.1f} ms; reverse (points tree, vertex query) "
          f"{t_nn_rev * 1000:.1f} ms; both {1000 * (t_nn + t_nn_rev):.1f} ms")
    print(f"ratio: one fit iteration = {per_iteration / (t_nn + t_nn_rev):.1f} x the two queries; "
          f"one frame = {per_frame / (t_nn + t_nn_rev):.0f} x")


if __name__ == "__main__":
    main()
