# SPDX-License-Identifier: GPL-3.0-or-later
"""Mesh arguments given as file.blend:Object."""

import bpy
import numpy as np
import pytest

from deformation_morph.core.meshfile import MeshFileError
from deformation_morph.services.meshfiles import load_mesh
from dmtest import uv_sphere


def test_blend_object_specs(ext, tmp_path):
    from deformation_morph.bridge.mesh import new_mesh_object

    V, F = uv_sphere(8, 6)
    new_mesh_object("Ball", V, F)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    bpy.context.scene.collection.objects.link(cam)
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(use_empty=True)

    mesh = load_mesh(f"{path}:Ball")
    assert np.allclose(mesh.V, V, atol=1e-6)
    assert mesh.triangles()[0].tolist() == F.tolist()
    with pytest.raises(MeshFileError, match="not a mesh"):
        load_mesh(f"{path}:Camera")
    with pytest.raises(MeshFileError, match="no object named 'Nope'"):
        load_mesh(f"{path}:Nope")
    # the loads leave nothing behind in the current file
    assert len(bpy.data.objects) == 0 and len(bpy.data.meshes) == 0
    assert len(bpy.data.cameras) == 0


def test_file_axes_turn_a_file_as_blenders_own_importers_do():
    """core.axes' rotation is bpy_extras' axis_conversion(from_forward, from_up)
    to Blender's (Y forward, Z up), for all 24 pairs."""
    import itertools

    from bpy_extras.io_utils import axis_conversion

    from deformation_morph.core.axes import AXIS_NAMES, file_axes

    for forward, up in itertools.product(AXIS_NAMES, AXIS_NAMES):
        if forward[-1] == up[-1]:
            continue
        expected = np.array(axis_conversion(from_forward=forward, from_up=up,
                                            to_forward='Y', to_up='Z'))
        assert np.array_equal(file_axes(forward, up).matrix, expected), (forward, up)
