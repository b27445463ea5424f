# SPDX-License-Identifier: GPL-3.0-or-later
"""``make demo``: a cat that morphs into a horse, a dog whose ears turn, and a
cat that takes a horse's head; rigged, keyframed, rendered.

Everything comes from meshes the project makes itself
(:func:`core.primitives.creature`; creatures of one resolution are in
correspondence by construction). The extension is enabled the way Blender
does it and the rigs are built with its operators:

* **Cat** (middle): the horse is one of its shape keys; one linear slider
  ("Horse", one exact shape key).
* **Dog** (left): ears hanging (115°) on the template, pricked (5°) on the
  model; the ears are made parts (``part.ear_l``, ``part.ear_r``) and their
  roots a conjunction (``blend.ear_root``) from Edit-Mode selections, and a
  pose-separated slider ("Ears", eq. 8) plays the turn as in-between shape
  keys, so the ears swing up whole instead of shrinking through the head as
  a linear blend would.
* **Chimera** (right): a cat with the horse as a shape key, parts
  ``part.head`` / ``part.body`` and the conjunction ``blend.neck``
  (geodesic rings from the nose), and a merge slider ("Horse head") that
  takes the head from the horse and the rest from the cat.

Each slider is keyframed from 0 to 1 over the animation, which is rendered
to PNG frames and an MP4.

Run it in the project's venv (``make demo`` does)::

    .venv/5.0/bin/python scripts/demo.py --out out [--engine CYCLES] [--frames 48]
"""

import argparse
import functools
import os
import pathlib
import sys
import time

REPO = pathlib.Path(__file__).resolve().parent.parent


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--engine", default="WORKBENCH", choices=["WORKBENCH", "CYCLES"])
    p.add_argument("--samples", type=int, default=12, help="Cycles samples per pixel")
    p.add_argument("--frames", type=int, default=48, help="animation length in frames")
    p.add_argument("--size", default="480x270", help="frame size WxH (default 480x270)")
    p.add_argument("--resolution", type=int, default=2,
                   help="creature subdivision level (2: about 3k vertices)")
    p.add_argument("--no-video", action="store_true", help="PNG frames only")
    p.add_argument("--sheet", default=None,
                   help="also write a contact sheet PNG here (e.g. docs/demo.png)")
    p.add_argument("--collapse", default=None,
                   help="also write a still of the dog's ears at ω = 0.5, linear against "
                        "pose-separated, here (e.g. docs/collapse.png)")
    return p.parse_args(argv)


@functools.cache
def enable_extension():
    """The checkout enabled as ``bl_ext.dev.deformation_morph`` in a throwaway
    user folder, as Blender would from a local extensions repository, with
    every module imported (``ext.services.sliders``, ...); the one already
    enabled when there is one (the tests)."""
    from deformation_morph.develop import enable_checkout
    from deformation_morph.extension import import_all

    try:
        return import_all(enable_checkout(prefix="dmorph-demo-"))
    except RuntimeError as error:
        raise SystemExit(str(error)) from None


def _material(bpy, name, rgb, roughness=0.6):
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = (*rgb, 1.0)          # what Workbench shows
    mat.roughness = roughness
    from deformation_morph.bridge.compat import node_tree

    bsdf = node_tree(mat).nodes.get("Principled BSDF")  # what Cycles shows
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*rgb, 1.0)
        bsdf.inputs["Roughness"].default_value = roughness
    return mat


def frame_points(P, target, direction, right, half_width, height_share, margin=0.9):
    """Camera position looking along ``-direction`` that frames the points P.

    Parameters
    ----------
    P : (k, 3) float array
    target : (3,) float array
        A first guess of what to look at.
    direction, right : (3,) unit vectors
        From the target towards the camera, and the picture's horizontal.
    half_width : float
        tan of half the horizontal field of view.
    height_share : float
        Frame height over width.

    Returns
    -------
    (3,) float array
    """
    import numpy as np

    forward = -direction
    up = np.cross(right, forward)
    half = np.array([half_width, half_width * height_share]) * margin
    eye = target + direction * np.linalg.norm(P.max(axis=0) - P.min(axis=0))
    for _ in range(6):
        q = P - eye
        depth = q @ forward
        image = np.stack([q @ right, q @ up], axis=1) / depth[:, None]
        lo, hi = image.min(axis=0), image.max(axis=0)
        mid, scale = 0.5 * (lo + hi), (0.5 * (hi - lo) / half).max()
        d = float(np.median(depth))
        # Shift so the picture's middle is on the axis; then move along the
        # axis so the wider side just fits (about right for shallow scenes).
        eye = eye + (right * mid[0] + up * mid[1]) * d
        eye = eye + forward * d * (1.0 - scale)
    return eye


def height_share(args):
    """Frame height over width."""
    width, height = (int(v) for v in args.size.lower().split("x"))
    return height / width


def _rig(bpy, ob):
    """Build the rig of ``ob`` with the extension's operator; returns the status."""
    bpy.context.view_layer.objects.active = ob
    with bpy.context.temp_override(object=ob, active_object=ob):
        start = time.perf_counter()
        result = bpy.ops.dmorph.rig_build()
        seconds = time.perf_counter() - start
    if result != {'FINISHED'}:
        raise SystemExit(f"building the rig on '{ob.name}' failed: {ob.dmorph.status}")
    print(f"rig of '{ob.name}' built in {seconds:.2f} s: {ob.dmorph.status}")
    return ob.dmorph.status


def _group_from(bpy, ob, mask, kind, name):
    """Select ``mask`` in Edit Mode and make it part.<name> / blend.<name>
    with the extension's operator, as a user would."""
    bpy.context.view_layer.objects.active = ob
    with bpy.context.temp_override(object=ob, active_object=ob):
        enable_extension().bridge.vertex_groups.select_vertices(ob, mask)
        result = bpy.ops.dmorph.group_from_selection(kind=kind, name=name)
        bpy.ops.object.mode_set(mode='OBJECT')
    if result != {'FINISHED'}:
        raise SystemExit(f"could not make the {kind.lower()} '{name}' on '{ob.name}'")


def _keyframe(ob, prop, frames):
    ob[prop] = 0.0
    ob.keyframe_insert(f'["{prop}"]', frame=1)
    ob[prop] = 1.0
    ob.keyframe_insert(f'["{prop}"]', frame=frames)


def _creature_object(bpy, name, V, Q, material, location):
    import numpy as np

    mesh_io = enable_extension().bridge.mesh
    ob = mesh_io.new_mesh_object(name, V, Q)
    ob.data.polygons.foreach_set("use_smooth", np.ones(len(Q), dtype=bool))
    ob.data.materials.append(material)
    ob.location = location
    return ob


def add_dog(bpy, args, location, mode='POSE', name="Dog"):
    """The dog with an ear slider (pose-separated unless ``mode`` says
    otherwise). Returns (object, prop, end shapes)."""
    import numpy as np

    prims = enable_extension().core.primitives
    shape_keys = enable_extension().bridge.shape_keys
    sliders = enable_extension().services.sliders
    V, Q = prims.creature_quads(prims.DOG, resolution=args.resolution)
    V_up, _ = prims.creature_quads(prims.DOG, ear_angle=5.0, resolution=args.resolution)
    dog = _creature_object(bpy, name, V, Q, _material(bpy, name, (0.45, 0.32, 0.24)),
                           location)
    shape_keys.ensure_basis(dog)
    shape_keys.write_key(dog, "Ears up", V_up)
    # The ears are what moves when only the ear angle changes; where they
    # join the head moves a little (subdivision spreads the change): the root.
    moved = np.linalg.norm(V_up - V, axis=1)
    ears = moved > 0.25 * moved.max()
    _group_from(bpy, dog, ears & (V[:, 1] > 0), 'PART', "ear_l")
    _group_from(bpy, dog, ears & (V[:, 1] < 0), 'PART', "ear_r")
    _group_from(bpy, dog, (moved > 1e-9) & ~ears, 'BLEND', "ear_root")
    # The rest of the dog is the implicit part "rest".
    slider = sliders.add_slider(dog, "Ears", model_key="Ears up", mode=mode)
    _rig(bpy, dog)
    return dog, slider.prop_name, (V, V_up)


def add_chimera(bpy, args, location):
    """A cat whose merge slider takes the horse's head. Returns (object, prop, end shapes)."""
    import numpy as np

    prims = enable_extension().core.primitives
    regions = enable_extension().core.regions
    shape_keys = enable_extension().bridge.shape_keys
    sliders = enable_extension().services.sliders
    V, Q = prims.creature_quads(prims.CAT, resolution=args.resolution)
    V_horse, _ = prims.creature_quads(prims.HORSE, resolution=args.resolution)
    ob = _creature_object(bpy, "Chimera", V, Q, _material(bpy, "Chimera", (0.86, 0.62, 0.34)),
                          location)
    shape_keys.ensure_basis(ob)
    shape_keys.write_key(ob, "Horse", V_horse)
    # Head and neck as rings of geodesic distance from the nose (the cat's
    # front-most point), in units of the cat's head size.
    F = prims.quads_to_triangles(Q)
    nose = int(np.argmax(V[:, 0]))
    d = regions.geodesic_distance(V, F, [nose]) / prims.CAT.head_size
    # A long conjunction (the whole neck) lets each part keep its model's
    # shape: on a resolution-2 chimera the head is within 0.09% and the body
    # within 0.08% of the cat's diagonal of the horse's head (brought to the
    # cat's size, as every merge does) and the cat's body after rigid
    # alignment (0.7% and 0.4% with sizes kept; with sizes kept and the neck
    # ending at 2.4, 1.6% and 1.0%).
    _group_from(bpy, ob, d < 1.75, 'PART', "head")
    _group_from(bpy, ob, (d >= 1.75) & (d < 3.0), 'BLEND', "neck")
    _group_from(bpy, ob, d >= 3.0, 'PART', "body")
    slider = sliders.add_slider(ob, "Horse head", kind='MERGE')
    sliders.add_merge_part(slider, "part.head", 'SHAPE_KEY', "Horse")
    sliders.add_merge_part(slider, "part.body", 'TEMPLATE')
    _rig(bpy, ob)
    merged = shape_keys.read_key(ob, f"dmorph:{slider.name}")
    return ob, slider.prop_name, (V, merged)


def _light_and_world(bpy, scene):
    """Sun, sky colour and a plain sRGB view."""
    sun_data = bpy.data.lights.new("Sun", 'SUN')
    sun_data.energy = 4.0
    sun_data.angle = 0.2
    sun = bpy.data.objects.new("Sun", sun_data)
    sun.rotation_euler = (0.75, 0.2, 0.6)
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("World")
    from deformation_morph.bridge.compat import node_tree

    bg = node_tree(world).nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = (0.62, 0.72, 0.85, 1.0)
        bg.inputs["Strength"].default_value = 0.35
    world.color = (0.62, 0.72, 0.85)
    scene.world = world
    # Plain sRGB: AgX/Filmic would wash the few colours of this scene out.
    scene.view_settings.view_transform = 'Standard'


def build_scene(args):
    """The rigged creatures, camera, light and ground.

    Returns (scene, template, prop): the cat and its slider's property (the
    other creatures' sliders are keyframed here too)."""
    import bpy
    import numpy as np
    from mathutils import Vector

    prims = enable_extension().core.primitives
    mesh_io = enable_extension().bridge.mesh
    shape_keys = enable_extension().bridge.shape_keys

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    V_cat, Q = prims.creature_quads(prims.CAT, resolution=args.resolution)
    V_horse, Q_horse = prims.creature_quads(
        prims.HORSE, resolution=args.resolution)
    assert np.array_equal(Q, Q_horse), "creature presets must share their topology"

    cat = mesh_io.new_mesh_object("Cat", V_cat, Q)
    cat.data.polygons.foreach_set("use_smooth", np.ones(len(Q), dtype=bool))
    cat.data.materials.append(_material(bpy, "Fur", (0.80, 0.48, 0.22)))
    shape_keys.ensure_basis(cat)
    shape_keys.write_key(cat, "Horse", V_horse)
    for ob in list(scene.objects):
        ob.select_set(False)
    bpy.context.view_layer.objects.active = cat
    cat.select_set(True)

    with bpy.context.temp_override(object=cat, active_object=cat):
        bpy.ops.dmorph.slider_add(name="Horse", model_key="Horse")
    _rig(bpy, cat)
    slider = cat.dmorph.sliders[0]
    prop = slider.prop_name

    # The camera looks along -direction; the other creatures stand beside
    # the cat along the picture's horizontal.
    direction = Vector((0.5, -1.0, 0.16)).normalized()
    right = Vector((-direction.y, direction.x, 0.0)).normalized()
    dog, dog_prop, dog_shapes = add_dog(bpy, args, tuple(-2.0 * right))
    chimera, chimera_prop, chimera_shapes = add_chimera(bpy, args, tuple(2.6 * right))

    # Keyframes on the sliders' custom properties: 0 at frame 1, 1 at the end.
    scene.frame_start, scene.frame_end = 1, args.frames
    for ob, p in ((cat, prop), (dog, dog_prop), (chimera, chimera_prop)):
        _keyframe(ob, p, args.frames)

    # Ground under the lowest point of any shape; camera framing them all.
    placed = [V_cat, V_horse]
    for ob, shapes in ((dog, dog_shapes), (chimera, chimera_shapes)):
        placed += [S + np.array(ob.location) for S in shapes]
    both = np.concatenate(placed)
    lo, hi = both.min(axis=0), both.max(axis=0)
    centre = 0.5 * (lo + hi)
    ground_V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float) * 40.0
    ground_V[:, 2] = lo[2]
    ground = mesh_io.new_mesh_object("Ground", ground_V, [[0, 1, 2, 3]])
    ground.data.materials.append(_material(bpy, "Ground", (0.78, 0.8, 0.72), roughness=0.9))

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 40
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    # Looking along -direction, moved sideways and back until the shapes'
    # picture box is centred and fills the frame (40 mm lens on the 36 mm
    # sensor width) but for a margin.
    target = Vector((centre[0], centre[1], lo[2] + 0.45 * (hi[2] - lo[2])))
    cam.location = frame_points(both, np.array(target), np.array(direction), np.array(right),
                                0.5 * 36.0 / cam_data.lens, height_share(args))
    cam.rotation_euler = (-direction).to_track_quat('-Z', 'Y').to_euler()
    scene.camera = cam

    _light_and_world(bpy, scene)
    return scene, cat, prop


def collapse_picture(args, path):
    """One still: the dog's ears half-way up (ω = 0.5) on a linear slider
    (left: they shrink into the head) and on a pose-separated one (right:
    they turn whole). Replaces the open scene."""
    import bpy
    import numpy as np
    from mathutils import Vector

    render = enable_extension().bridge.render
    mesh_io = enable_extension().bridge.mesh
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    # From in front of the dogs, where the ears turn in the picture's plane.
    direction = Vector((1.0, -0.5, 0.7)).normalized()
    right = Vector((-direction.y, direction.x, 0.0)).normalized()
    points = []
    labels = []
    ink = _material(bpy, "Ink", (0.08, 0.08, 0.1))
    for mode, name, offset, text in (('LINEAR', "Linear", -0.5, "linear"),
                                     ('POSE', "Pose", 0.5, "pose-separated")):
        dog, prop, (V, V_up) = add_dog(bpy, args, tuple(offset * right), mode, name)
        dog[prop] = 0.5
        dog.update_tag()
        # Frame the heads: everything within a head's reach of the ears.
        moved = np.linalg.norm(V_up - V, axis=1) > 1e-9
        near = np.linalg.norm(V - V[moved].mean(axis=0), axis=1) < 0.32
        points += [S[near] + np.array(dog.location) for S in (V, V_up)]
        curve = bpy.data.curves.new(f"{name} label", 'FONT')
        curve.body, curve.size, curve.align_x = text, 0.085, 'CENTER'
        curve.materials.append(ink)
        label = bpy.data.objects.new(f"{name} label", curve)
        scene.collection.objects.link(label)
        label.location = Vector(V[moved].mean(axis=0) + np.array(dog.location)) + Vector(
            (0.0, 0.0, 0.36))
        labels.append(label)
        # The label's ends are in the picture too.
        points.append(np.array([label.location + right * w for w in (-0.25, 0.25)]))
    P = np.concatenate(points)
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 40
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = frame_points(P, P.mean(axis=0), np.array(direction), np.array(right),
                                0.5 * 36.0 / cam_data.lens, height_share(args), margin=0.85)
    cam.rotation_euler = (-direction).to_track_quat('-Z', 'Y').to_euler()
    scene.camera = cam
    for label in labels:
        label.rotation_euler = cam.rotation_euler  # facing the camera
    # Workbench shadows every object (labels too, across the dogs): this
    # close-up goes without cast shadows.
    scene.display.shading.shadow_intensity = 0.0
    ground_V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float) * 40.0
    ground = mesh_io.new_mesh_object("Ground", ground_V, [[0, 1, 2, 3]])
    ground.data.materials.append(_material(bpy, "Ground", (0.78, 0.8, 0.72), roughness=0.9))
    _light_and_world(bpy, scene)
    width, height = (int(v) for v in args.size.lower().split("x"))
    return render.render_still(scene, path, args.engine, samples=args.samples,
                               resolution=(width, height))


def contact_sheet(frames, path, columns=3, scale=0.5):
    """Tile some PNG frames into one small PNG (for the README)."""
    import bpy
    import numpy as np

    tiles = []
    for p in frames:
        img = bpy.data.images.load(p)
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
        bpy.data.images.remove(img)
        px = px.reshape(h, w, 4)
        # Box filter to the wanted size (scale 1/k for an integer k).
        k = max(1, int(round(1 / scale)))
        h2, w2 = h // k, w // k
        tiles.append(px[:h2 * k, :w2 * k].reshape(h2, k, w2, k, 4).mean(axis=(1, 3)))
    th, tw = tiles[0].shape[:2]
    rows = (len(tiles) + columns - 1) // columns
    sheet = np.ones((rows * th, columns * tw, 4), dtype=np.float32)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, columns)
        # Blender's pixel rows go bottom-up: the first tile belongs at the top.
        y0 = (rows - 1 - r) * th
        sheet[y0:y0 + th, c * tw:(c + 1) * tw] = tile
    out = bpy.data.images.new("sheet", columns * tw, rows * th, alpha=False)
    out.pixels.foreach_set(sheet.ravel())
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    # save_render applies the scene's output settings: 8-bit RGB, best compression.
    settings = bpy.context.scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = 'IMAGE'
    settings.file_format = 'PNG'
    settings.color_mode = 'RGB'
    settings.color_depth = '8'
    settings.compression = 100
    out.save_render(os.path.abspath(path), scene=bpy.context.scene)
    bpy.data.images.remove(out)
    return os.path.abspath(path)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    t0 = time.perf_counter()
    width, height = (int(v) for v in args.size.lower().split("x"))
    render = enable_extension().bridge.render
    import bpy

    scene, _, _ = build_scene(args)
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    blend_path = os.path.join(out, "demo.blend")
    bpy.context.preferences.filepaths.save_version = 0  # no demo.blend1 backups
    bpy.ops.wm.save_as_mainfile(filepath=blend_path, check_existing=False)
    options = dict(samples=args.samples, resolution=(width, height))
    t_render = time.perf_counter()
    frames = render.render_frames(scene, os.path.join(out, "frames"), args.engine, **options)
    print(f"{len(frames)} frames rendered in {time.perf_counter() - t_render:.1f} s "
          f"({args.engine.lower()}, {width}x{height})")
    video = None
    if not args.no_video:
        video = render.render_video(scene, os.path.join(out, "demo.mp4"), args.engine,
                                    **options)
    if args.sheet:
        picks = sorted({0, len(frames) // 3, (2 * len(frames)) // 3, len(frames) - 1})
        picks = [frames[i] for i in picks]
        sheet = contact_sheet(picks, args.sheet, columns=2, scale=1.0)
        print(f"contact sheet: {sheet}")
    if args.collapse:
        print(f"collapse still: {collapse_picture(args, args.collapse)}")
    print(f"scene:  {blend_path}")
    print(f"frames: {os.path.dirname(frames[0])}/frame_0001..{len(frames):04d}.png")
    if video:
        print(f"video:  {video}")
    print(f"demo done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
