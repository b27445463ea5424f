# SPDX-License-Identifier: GPL-3.0-or-later
"""Whether a depth sequence agrees with the rig it drives, beyond what a fit
can mend: points at another scale than the model, or a first frame far from
where the rig stands.

A depth image whose values are off by a factor (an EXR holding sRGB-encoded
values under no colour tag, as Blender 4.2's plain ``image.save()`` of a
float image writes them; centimetres read as metres) back-projects to a
point cloud shrunk or grown about the camera: the articulated fit cannot
scale the model, so it lands somewhere between, with a small residual on
the points it pairs, and exits as if all went well. Both signs are cheap
to see after the fit:

- :func:`extent_ratio`: the frame's points span another size than the
  fitted model's visible surface (a ratio outside ``SCALE_RANGE``);
- :func:`root_jump`: the first frame put the root much farther from where
  the rig stood than a subject standing where the rig does could explain
  (more than ``MAX_ROOT_JUMP`` of the model's height).
"""

import numpy as np

__all__ = ["SCALE_RANGE", "MAX_ROOT_JUMP", "extent_ratio", "root_jump"]

# Generous on purpose: a subject partly hidden or partly out of the image and the vertex
# sampling against the pixel sampling move the ratio by ~10-20 %; and a fit to points of the
# wrong size bends the model towards their size (0.61 measured for a factor of 0.52).
SCALE_RANGE = (0.67, 1.5)
MAX_ROOT_JUMP = 0.5


def _spans(X, axes):
    """Extent (2nd to 98th percentile) of points X (k, 3) along each of ``axes`` (3, 3)."""
    projected = X @ axes.T
    lo, hi = np.percentile(projected, [2.0, 98.0], axis=0)
    return hi - lo


def extent_ratio(points, V, visible):
    """How large a frame's depth points are against the fitted model.

    Parameters
    ----------
    points : (k, 3) float array
        The frame's depth points (model space) after the near/far cut, the
        foreground threshold and the floor's removal: what is taken for the
        subject. (Points far from the model are kept on purpose: a cut that
        kept only what lies near the model could never show points larger
        than it.)
    V : (n, 3) float array
        The fitted, posed model vertices.
    visible : (n,) bool array
        The vertices the camera sees at that pose.

    Returns
    -------
    float or None
        The points' largest extent over the visible vertices' along the
        visible surface's principal axes (near 1 for points that are the
        model's surface; above 1 also when the cut leaves a wall or the
        floor in); None when either side has fewer than 10 points.
    """
    V = np.asarray(V, dtype=np.float64)
    seen = V[np.asarray(visible, dtype=bool)]
    points = np.asarray(points, dtype=np.float64)
    if len(seen) < 10 or len(points) < 10:
        return None
    axes = np.linalg.svd(seen - seen.mean(axis=0), full_matrices=False)[2]
    return float(_spans(points, axes).max() / max(_spans(seen, axes).max(), 1e-12))


def root_jump(start_translation, fitted_translation, height):
    """How far the first frame moved the root from where the rig stood, in model heights."""
    moved = np.asarray(fitted_translation, float) - np.asarray(start_translation, float)
    return float(np.linalg.norm(moved) / height)
