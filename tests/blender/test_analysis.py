# SPDX-License-Identifier: GPL-3.0-or-later
"""The Analyze operator on a made family of shape keys: table, scatter
objects that render, CSV and PNG files."""

import csv

import bpy
import numpy as np
import pytest

PARAMS = {"wide": (1.3, 0.0), "wider": (1.6, 0.0), "bulge": (1.0, 0.25),
          "wide bulge": (1.3, 0.25), "round": (1.05, 0.02)}


def shape(V, stretch, bulge):
    out = V.copy()
    out[:, 0] *= stretch
    out[:, :2] *= (1 + bulge * (1 - V[:, 2:3] ** 2))
    return out


def family(ext, name="Template"):
    """A UV sphere with one shape key per PARAMS entry."""
    shape_keys = ext.bridge.shape_keys
    mesh_io = ext.bridge.mesh
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=1.0)
    ob = bpy.context.object
    ob.name = name
    V = mesh_io.read_vertices(ob)
    shape_keys.ensure_basis(ob)
    for key, (a, b) in PARAMS.items():
        shape_keys.write_key(ob, key, shape(V, a, b))
    return ob, V


def run(ob, **settings):
    for key, value in settings.items():
        setattr(ob.dmorph_analysis, key, value)
    with bpy.context.temp_override(object=ob, active_object=ob, selected_objects=[ob]):
        return bpy.ops.dmorph.analysis_run()


def test_operator_writes_table_scatter_and_files(ext, tmp_path):
    ob, V = family(ext)
    result = run(ob, directory=str(tmp_path), groups=2)
    assert result == {'FINISHED'}
    settings = ob.dmorph_analysis
    names = [r.name for r in settings.rows]
    assert names == ["Template", *PARAMS]
    assert settings.used_components == 5 and settings.explained > 0.99

    # The same numbers as the core on the same arrays.
    core = ext.core.analysis
    mesh_io = ext.bridge.mesh
    F = mesh_io.read_mesh(ob).F
    models = np.stack([V] + [shape(V, a, b) for a, b in PARAMS.values()])
    expected = core.analyze(V, F, models, names, groups=2)
    D = np.array([list(r["distances"]) for r in settings.rows])
    assert np.allclose(D, expected.distances, rtol=1e-4, atol=1e-6)   # float32 keys
    assert [r.group for r in settings.rows] == expected.groups.tolist()
    assert settings.rows["round"].nearest == "Template"

    # Reference 0 (the template); picking another row re-measures without a rerun.
    assert settings.rows[0].distance == 0
    settings.active_row = 2
    assert settings.reference == 2 and settings.rows[2].distance == 0
    assert settings.rows[0].distance == pytest.approx(D[2, 0])

    coll = bpy.data.collections["DM Analysis"]
    points = [o for o in coll.objects if o.get("dm_analysis") == "point"]
    labels = [o for o in coll.objects if o.get("dm_analysis") == "label"]
    assert sorted(o["dm_model"] for o in points) == sorted(names)
    assert sorted(o.data.body for o in labels) == sorted(names)
    assert all(o.type == 'FONT' for o in labels)
    # Points sit at a common scale times the first three β.
    by_name = {o["dm_model"]: o for o in points}
    P = np.array([tuple(by_name[n].location) for n in names])
    beta3 = expected.beta[:, :3]
    scale = np.linalg.norm(P) / np.linalg.norm(beta3)
    assert np.allclose(P, scale * beta3, atol=1e-3 * np.abs(P).max())
    # Group colours differ between the groups.
    colours = {o["dm_group"]: tuple(o.material_slots[0].material.diffuse_color) for o in points}
    assert len(set(colours.values())) == len(colours) == 2

    with open(tmp_path / "distances.csv", newline="") as fh:
        table = list(csv.reader(fh))
    assert table[0] == ["model", *names] and [r[0] for r in table[1:]] == names
    for png in ("distance_bars.png", "beta_scatter.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png in bpy.data.images


def test_rerun_replaces_the_scatter_and_export_writes_csv(ext, tmp_path):
    ob, V = family(ext)
    assert run(ob, write_files=False) == {'FINISHED'}
    first = len(bpy.data.collections["DM Analysis"].objects)
    meshes = len(bpy.data.meshes)
    assert run(ob, write_files=False, descriptor='MATRIX') == {'FINISHED'}
    assert len(bpy.data.collections["DM Analysis"].objects) == first
    assert len(bpy.data.meshes) == meshes        # the old sphere and axes were removed
    assert ob.dmorph_analysis.used_descriptor == "matrix"
    with bpy.context.temp_override(object=ob, active_object=ob):
        assert bpy.ops.dmorph.analysis_export(directory=str(tmp_path)) == {'FINISHED'}
    with open(tmp_path / "beta.csv", newline="") as fh:
        beta = list(csv.reader(fh))
    assert beta[0][:2] == ["model", "beta1"] and len(beta) == 1 + 1 + len(PARAMS)
    with bpy.context.temp_override(object=ob, active_object=ob):
        assert bpy.ops.dmorph.analysis_clear() == {'FINISHED'}
    assert not [o for o in bpy.data.objects if "dm_analysis" in o.keys()]
    assert len(ob.dmorph_analysis.rows) == 0


def test_selected_objects_of_the_template_topology(ext, tmp_path):
    ob, V = family(ext)
    mesh_io = ext.bridge.mesh
    F = mesh_io.read_mesh(ob).F
    others = [mesh_io.new_mesh_object(f"obj{i}", shape(V, 1 + 0.2 * i, 0.1 * i), F)
              for i in range(3)]
    settings = ob.dmorph_analysis
    settings.source = 'OBJECTS'
    settings.write_files = False
    with bpy.context.temp_override(object=ob, active_object=ob, selected_objects=[ob, *others]):
        assert bpy.ops.dmorph.analysis_run() == {'FINISHED'}
    assert [r.name for r in settings.rows] == ["Template", "obj0", "obj1", "obj2"]
    assert settings.used_components == 3     # 4 models: clamped from 5
    # An object of another topology is refused, naming it.
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.object
    with bpy.context.temp_override(object=ob, active_object=ob, selected_objects=[ob, cube]):
        with pytest.raises(RuntimeError, match="'Cube' has 8 vertices"):
            bpy.ops.dmorph.analysis_run()
    assert settings.status.startswith("Error")


def test_too_few_models_is_an_error(ext):
    bpy.ops.mesh.primitive_uv_sphere_add()
    ob = bpy.context.object
    with bpy.context.temp_override(object=ob, active_object=ob, selected_objects=[ob]):
        with pytest.raises(RuntimeError, match="found 1"):
            bpy.ops.dmorph.analysis_run()


def test_scatter_renders(ext, tmp_path):
    ob, V = family(ext)
    assert run(ob, write_files=False) == {'FINISHED'}
    ob.hide_render = True     # only the scatter in the picture
    render = ext.bridge.render
    chart = ext.core.chart
    scene = bpy.context.scene
    assert scene.camera is not None and scene.camera.name == "DM Analysis camera"
    path = tmp_path / "scatter.png"
    render.render_still(scene, str(path), engine="WORKBENCH", resolution=(320, 180))
    img = bpy.data.images.load(str(path))
    pixels = np.array(img.pixels[:]).reshape(img.size[1], img.size[0], img.channels)[..., :3]
    # Every group's colour shows up (Workbench, material colours, flat-ish lighting):
    # look for pixels near each group's hue, i.e. clearly non-grey ones.
    saturation = pixels.max(axis=2) - pixels.min(axis=2)
    assert (saturation > 0.2).mean() > 0.002, "no coloured scatter points in the render"
    assert chart.PALETTE.shape[1] == 3


class CheckingLayout:
    """Stands in for the UI layout a panel draws into (headless Blender draws
    no UI): every property, operator and icon the panel names must exist."""

    ICONS = set(bpy.types.UILayout.bl_rna.functions['label'].parameters['icon'].enum_items.keys())

    def __init__(self, log):
        self.log = log

    def _sub(self, *args, **kwargs):
        return CheckingLayout(self.log)

    row = column = box = split = _sub

    def _icon(self, kwargs):
        icon = kwargs.get("icon", "NONE")
        assert icon in self.ICONS, f"unknown icon {icon}"

    def prop(self, data, name, **kwargs):
        self._icon(kwargs)
        assert name in data.bl_rna.properties, f"{data} has no property {name!r}"
        self.log.append(("prop", name))

    def operator(self, idname, **kwargs):
        self._icon(kwargs)
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        getattr(getattr(bpy.ops, module), name).get_rna_type()   # raises if unregistered
        self.log.append(("operator", idname))

    def label(self, text="", **kwargs):
        self._icon(kwargs)
        self.log.append(("label", text))

    def template_list(self, listtype, list_id, data, propname, active_data, active_propname,
                      **kwargs):
        assert hasattr(bpy.types, listtype), listtype
        assert propname in data.bl_rna.properties and active_propname in \
            active_data.bl_rna.properties
        self.log.append(("list", propname))


def test_panel_draws_the_table_and_the_list_sorts(ext, tmp_path):
    import types

    ob, V = family(ext)
    assert run(ob, write_files=False) == {'FINISHED'}
    panels = ext.panels.analysis
    log = []
    fake_panel = types.SimpleNamespace(layout=CheckingLayout(log))
    with bpy.context.temp_override(object=ob, active_object=ob):
        panels.VIEW3D_PT_dmorph_analysis.draw(fake_panel, bpy.context)
    assert ("list", "rows") in log and ("operator", "dmorph.analysis_run") in log
    assert any(kind == "label" and text.startswith("Distances to: Template")
               for kind, text in log)

    settings = ob.dmorph_analysis
    ul = panels.DMORPH_UL_analysis
    lister = types.SimpleNamespace(filter_name="", sort_key='DISTANCE', bitflag_filter_item=1)
    flags, order = ul.filter_items(lister, bpy.context, settings, "rows")
    drawn = sorted(range(len(order)), key=lambda i: order[i])
    distances = [settings.rows[i].distance for i in drawn]
    assert distances == sorted(distances) and drawn[0] == 0     # the reference first
    lister.sort_key = 'NAME'
    _, order = ul.filter_items(lister, bpy.context, settings, "rows")
    drawn = [settings.rows[i].name for i in sorted(range(len(order)), key=lambda i: order[i])]
    assert drawn == sorted(drawn, key=str.lower)
