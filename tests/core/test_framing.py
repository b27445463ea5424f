# SPDX-License-Identifier: GPL-3.0-or-later
"""Camera framing: the projected silhouette takes the asked share of the frame."""

import numpy as np
import pytest

from deformation_morph.core import framing
from deformation_morph.core.primitives import DOG, creature


def _subject():
    """The made dog turned to face -Y (Blender's front), walking along -Y over
    three frames: the union of its vertices is what one camera must hold."""
    V, _ = creature(DOG, resolution=1)
    turn = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # +x -> -y
    V = V @ turn.T
    return np.concatenate([V + (0.0, -0.3 * k, 0.05 * k) for k in range(3)])


@pytest.mark.parametrize("view", sorted(framing.VIEWS))
@pytest.mark.parametrize("size, fit", [((640, 360), "AUTO"), ((360, 640), "AUTO"),
                                       ((500, 500), "AUTO"), ((640, 360), "VERTICAL"),
                                       ((360, 640), "HORIZONTAL")])
@pytest.mark.parametrize("fill", [0.8, 0.35, 1.0])
def test_binding_extent_is_the_fill(view, size, fit, fill):
    P = _subject()
    tan_x, tan_y = framing.frame_tangents(40.0, 36.0, 24.0, fit, *size)
    R = framing.view_rotation(*framing.VIEWS[view])
    c = framing.place_camera(framing.hull_points(P), R, tan_x, tan_y, fill)
    share_x, share_y, centre = framing.projected_shares(P, c, R, tan_x, tan_y)
    assert max(share_x, share_y) == pytest.approx(fill, abs=1e-6)
    assert min(share_x, share_y) <= fill + 1e-9
    assert np.abs(centre).max() < 1e-6                   # centred both ways


def test_views_look_the_blender_way():
    """Front looks +Y with +X to the right, side looks -X with +Y to the right,
    top looks down with +Y up in the picture; the camera looks along local -Z."""
    look = {v: -framing.view_rotation(*framing.VIEWS[v])[:, 2] for v in framing.VIEWS}
    right = {v: framing.view_rotation(*framing.VIEWS[v])[:, 0] for v in framing.VIEWS}
    assert np.allclose(look["front"], (0, 1, 0)) and np.allclose(right["front"], (1, 0, 0))
    assert np.allclose(look["side"], (-1, 0, 0)) and np.allclose(right["side"], (0, 1, 0))
    assert np.allclose(look["back"], (0, -1, 0)) and np.allclose(right["back"], (-1, 0, 0))
    assert np.allclose(look["top"], (0, 0, -1))
    assert np.allclose(framing.view_rotation(*framing.VIEWS["top"])[:, 1], (0, 1, 0))
    three = look["three-quarter"]
    assert three[1] > 0 and three[0] < 0 and three[2] < 0   # from front-right, above
    for v in framing.VIEWS:
        R = framing.view_rotation(*framing.VIEWS[v])
        assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)


def test_side_view_of_a_dog_facing_minus_y_is_wider_than_tall():
    P = _subject()
    tan_x, tan_y = framing.frame_tangents(50.0, 36.0, 24.0, "AUTO", 640, 480)
    shares = {}
    for view in ("side", "front", "top"):
        R = framing.view_rotation(*framing.VIEWS[view])
        c = framing.place_camera(P, R, tan_x, tan_y, 0.8)
        sx, sy, _ = framing.projected_shares(P, c, R, tan_x, tan_y)
        shares[view] = (sx * tan_x, sy * tan_y)            # true proportions
    assert shares["side"][0] > shares["side"][1]          # its length across the frame
    assert shares["front"][0] < shares["side"][0]         # head-on it is narrow
    assert shares["top"][1] > shares["top"][0]            # from above, its length runs up


def test_frame_tangents_follow_the_sensor_fit():
    # AUTO: the sensor width along the longer side, whichever it is.
    assert framing.frame_tangents(50, 36, 24, "AUTO", 400, 200) == pytest.approx((0.36, 0.18))
    assert framing.frame_tangents(50, 36, 24, "AUTO", 200, 400) == pytest.approx((0.18, 0.36))
    assert framing.frame_tangents(50, 36, 24, "VERTICAL", 400, 200) == pytest.approx((0.48, 0.24))
    assert framing.frame_tangents(50, 36, 24, "HORIZONTAL", 200, 400) == pytest.approx(
        (0.36, 0.72))
    # Pixels twice as wide as tall make a 200x200 picture wide.
    assert framing.frame_tangents(50, 36, 24, "AUTO", 200, 200, (2, 1)) == pytest.approx(
        (0.36, 0.18))


def test_hull_keeps_the_extremes():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(2000, 3))
    H = framing.hull_points(P)
    assert len(H) < 200
    assert np.allclose(H.min(0), P.min(0)) and np.allclose(H.max(0), P.max(0))
    flat = np.c_[rng.normal(size=(50, 2)), np.zeros(50)]
    assert len(framing.hull_points(flat)) == 50


@pytest.mark.parametrize("P, message", [
    (np.zeros((0, 3)), "no vertices"),
    (np.ones((4, 3)), "at one point"),
    (np.array([[0, 0, 0], [1, np.nan, 0]]), "NaN"),
])
def test_unframeable_points(P, message):
    R = framing.view_rotation(*framing.VIEWS["front"])
    with pytest.raises(framing.FramingError, match=f"group 'x': .*{message}"):
        framing.place_camera(P, R, 0.3, 0.2, 0.8, what="group 'x'")
