# SPDX-License-Identifier: GPL-3.0-or-later
"""A saved rig plays without the extension.

The slider values are plain custom properties and the drivers are AVERAGE
drivers, so a fresh Blender with the extension *not* installed and script
auto-run off must evaluate exactly the mesh the building process evaluated.
"""

import bpy
import numpy as np
from dmtest import assert_plays_without_extension, key_values
from deformation_morph.bridge.mesh import evaluated_vertices

FRAMES = (1, 12, 24, 37, 48)


def test_saved_rig_plays_in_a_fresh_process_without_the_extension(ext, tmp_path):
    mesh_io, keys, sliders = ext.bridge.mesh, ext.bridge.shape_keys, ext.services.sliders

    bpy.ops.mesh.primitive_uv_sphere_add(segments=20, ring_count=10)
    ob = bpy.context.object
    ob.name = "Template"
    V = mesh_io.read_vertices(ob)
    x, y, z = V.T
    keys.ensure_basis(ob)
    keys.write_key(ob, "Stretch", np.stack([x * (1 + 0.4 * z), y, 1.5 * z + 0.2 * x * x], 1))
    keys.write_key(ob, "Lean", np.stack([x + 0.5 * z * z, y - 0.2 * x, z], 1))
    sliders.add_slider(ob, model_key="Stretch")
    lean = sliders.add_slider(ob, model_key="Lean")
    lean.field, lean.axis, lean.ramp_low, lean.ramp_high = 'AXIS', 'Z', 0.2, 0.8
    bpy.ops.dmorph.rig_build()

    key_values(ob, {"dm_Stretch": ((1, 0.0), (48, 1.0)), "dm_Lean": ((1, 1.0), (48, 0.0))},
               bpy.context.scene)
    here = {frame: evaluated_vertices(ob, frame) for frame in FRAMES}
    # The frames differ, so equal results cannot come from a rig that does nothing.
    assert np.abs(here[1] - here[48]).max() > 0.1
    assert np.abs(here[24] - here[1]).max() > 0.01

    assert_plays_without_extension(tmp_path, ob, FRAMES, here)
