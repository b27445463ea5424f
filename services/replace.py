# SPDX-License-Identifier: GPL-3.0-or-later
"""Replace a person in a photograph by a character posed like them.

The photograph is a reference-image empty in the scene (or the background
image of an orthographic camera: its view plane is then the image plane,
and marks anywhere in its view project onto it). The user marks the
armature's joints on it with objects (usually empties) named
``joint.<bone>.head`` and ``joint.<bone>.tail``; a bone whose head sits on
its parent's tail shares that joint, so either name marks it
(``joint.upper_arm.L.head`` or ``joint.shoulder.L.tail``). Marks need not
lie exactly on the image: they are projected onto its plane along its
normal. :func:`missing_marks` says which joints still lack one (the panel
lists them) and :func:`add_missing_marks` drops empties for them on the
image.

:func:`pose_from_marks` reads the marks, recovers the 3D joints with
:mod:`core.pose` (Taylor's scaled orthographic reconstruction, per-bone
depth signs from the pose bones' ``dmorph_flip_depth`` /
``dmorph_flip_head_depth``), turns them into pose-bone rotations and writes
them (the rest pose and the bind are untouched; the root head stays where
it is). :func:`place_camera` puts an orthographic camera looking along the
image's normal whose frame is the photograph: a model point lands on the
pixel of the mark it was posed to. :func:`render_over_image` renders the
scene from it with a transparent film (``bridge.render.render_rgba``) and
lays the render over the photograph's pixels.

Why numpy and not compositor nodes for that last step: the compositor's
node-tree API changed in Blender 5.0 (``Scene.node_tree`` gave way to node
groups), while an alpha-over of a rendered RGBA PNG onto an image's pixels
is three lines that behave the same on every supported version and need no
node setup to undo afterwards. Both images are taken as stored (display
sRGB, straight alpha): the render uses the Standard view transform so
its PNG holds the colours Blender shows.

Marking error: Taylor's smallest scale ``max d/l`` is set by the worst
segment, and with noisy marks that is a short one (neck, hips) looking too
long, which flattens the whole pose. With a "Mark Tolerance" (pixels; best
about twice the marks' RMS error) the scale is the likeliest one for all
image lengths at once (``core.pose.likeliest_scale``), and Taylor's pose is
then refined by least squares over the rigid skeleton (``core.pose.refine``,
bone lengths exact, the chosen depth signs kept). Depth stays ill-conditioned
for segments near the image plane whatever the method
(``tests/blender/test_replace.py`` measures how far off it is).

Everything runs headless from the functions; the operators only call them.
"""

import os
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix

from ..bridge import armature as arm_io
from ..bridge import render as render_io
from ..bridge.images import image_pixels, save_png
from ..core import pose as core_pose
from ..core.errors import InputError
from ..core.skeleton import pose_rotations
from .progress import reporter

__all__ = ["JOINT_PREFIX", "CAMERA_NAME", "ReplaceError", "ImageFrame", "image_frame",
           "joint_tree_of", "joint_marks", "missing_marks", "add_missing_marks", "PoseResult",
           "set_flips_from_signs", "pose_from_marks", "place_camera", "alpha_over",
           "render_over_image", "replace_in_image", "joints_panel", "bind_meshes"]

JOINT_PREFIX = "joint."
CAMERA_NAME = "DM Replace Camera"


class ReplaceError(InputError):
    """Inputs the replacement cannot use; the message names the object or joint."""


# ---------------------------------------------------------------------------
# The image plane


@dataclass
class ImageFrame:
    """Where a reference image lies in the world.

    Attributes
    ----------
    origin : (3,) float64 array
        World position of the empty's origin.
    axes : (3, 3) float64 array
        Columns: image x (right), image y (up), normal (toward the viewer), unit length.
    unit : float
        World units per local unit of the empty (its uniform scale).
    corner : (2,) float64 array
        Plane coordinates of the image's lower-left corner.
    extent : (2,) float64 array
        Width and height of the image on the plane, world units.
    pixels : (2,) int
        Width and height in pixels.
    image : bpy.types.Image
        The photograph.
    mark_height : float
        Where along the normal new marks go (0 on an image empty; in front
        of a camera whose view plane is the image).
    """

    origin: np.ndarray
    axes: np.ndarray
    unit: float
    corner: np.ndarray
    extent: np.ndarray
    pixels: tuple
    image: object = None
    mark_height: float = 0.0

    def to_plane(self, P):
        """Plane coordinates (n, 2), world units, of world points P (n, 3)."""
        return (np.asarray(P, dtype=np.float64).reshape(-1, 3) - self.origin) @ self.axes[:, :2]

    def to_world(self, Q, height=0.0):
        """World points (n, 3) of plane coordinates Q (n, 2), ``height`` along the normal."""
        Q = np.asarray(Q, dtype=np.float64).reshape(-1, 2)
        return self.origin + Q @ self.axes[:, :2].T + height * self.axes[:, 2]

    def to_pixels(self, Q):
        """Pixel coordinates (n, 2) (x right, y up from the lower-left corner) of plane points."""
        return (np.asarray(Q, dtype=np.float64) - self.corner) / self.extent * np.array(self.pixels)

    def from_pixels(self, px):
        """Plane coordinates (n, 2) of pixel coordinates (n, 2)."""
        return self.corner + np.asarray(px, dtype=np.float64) / np.array(self.pixels) * self.extent

    @property
    def center(self):
        return self.corner + 0.5 * self.extent


def _image_size(image, owner):
    if image is None:
        raise ReplaceError(f"'{owner}' shows no image")
    w, h = (int(x) for x in image.size)
    if w == 0 or h == 0:
        raise ReplaceError(f"image '{image.name}' of '{owner}' has no pixels "
                           f"(missing file {image.filepath!r}?)")
    return w, h


def _unscaled_axes(ob):
    M = np.array(ob.matrix_world, dtype=np.float64)
    lengths = np.linalg.norm(M[:3, :3], axis=0)
    if not np.allclose(lengths, lengths[0], rtol=1e-4):
        raise ReplaceError(f"'{ob.name}' is scaled unevenly {lengths.round(4)}; "
                           "use one scale on all axes")
    return M, M[:3, :3] / lengths, float(lengths[0])


def _camera_background_frame(cam_ob, scene):
    cam = cam_ob.data
    bg = next((b for b in cam.background_images
               if b.source == 'IMAGE' and b.image is not None and b.show_background_image), None)
    if bg is None:
        raise ReplaceError(f"camera '{cam_ob.name}' has no background image shown")
    if cam.type != 'ORTHO':
        raise ReplaceError(f"camera '{cam_ob.name}' is {cam.type.lower()}: the pose is read "
                           "under orthographic projection, use an orthographic camera "
                           "or an image empty")
    if (tuple(bg.offset) != (0.0, 0.0) or bg.rotation != 0.0 or bg.scale != 1.0
            or bg.use_flip_x or bg.use_flip_y or bg.frame_method not in ('FIT', 'STRETCH')):
        raise ReplaceError(f"camera '{cam_ob.name}': the background image must be unmoved "
                           "(no offset, rotation, scale or flip) and fit or stretched "
                           "to the frame")
    w, h = _image_size(bg.image, cam_ob.name)
    r = scene.render
    rw, rh = r.resolution_x * r.pixel_aspect_x, r.resolution_y * r.pixel_aspect_y
    # Placing the camera sets the render size to the photo's; were the aspects to
    # differ, the background would move in the view and the marks with it.
    if abs(rw / rh - w / h) > 0.01 * (w / h):
        raise ReplaceError(f"camera '{cam_ob.name}': the render size {r.resolution_x}x"
                           f"{r.resolution_y} has not the shape of the photo ({w}x{h}); "
                           "set it to the photo's size before marking")
    _, axes, unit = _unscaled_axes(cam_ob)
    # sensor_fit AUTO: ortho_scale spans the larger side of the frame, which the
    # background fills (fit or stretched, same aspect). The camera's object scale
    # does not enter its view.
    extent = cam.ortho_scale * np.array([w, h], dtype=np.float64) / max(w, h)
    shift = np.array([cam.shift_x, cam.shift_y]) * extent.max()
    origin = np.array(cam_ob.matrix_world.translation, dtype=np.float64)
    # New marks go half-way into the view, where the camera sees them.
    front = -0.5 * (cam.clip_start + min(cam.clip_end, 20.0))
    return ImageFrame(origin=origin, axes=axes, unit=1.0, corner=shift - 0.5 * extent,
                      extent=extent, pixels=(w, h), image=bg.image, mark_height=front)


def image_frame(image_ob, scene=None):
    """The plane, size and pixels of the photograph.

    Parameters
    ----------
    image_ob : bpy.types.Object
        A reference-image empty, or an orthographic camera showing the
        photograph as its (unmoved, fitted) background image: its view
        plane is then the image plane.
    scene : bpy.types.Scene, optional
        For a camera, whose render size shapes its frame; default the
        context's scene.

    Raises
    ------
    ReplaceError
        If there is no image with pixels, or the object is scaled unevenly,
        or the camera is not orthographic.
    """
    if image_ob is not None and image_ob.type == 'CAMERA':
        return _camera_background_frame(image_ob, scene or bpy.context.scene)
    if image_ob is None or image_ob.type != 'EMPTY' or image_ob.empty_display_type != 'IMAGE':
        what = "nothing" if image_ob is None else f"'{image_ob.name}'"
        raise ReplaceError("an image empty (Add > Image > Reference) or an orthographic camera "
                           f"with a background image is needed, got {what}")
    w, h = _image_size(image_ob.data, image_ob.name)
    M, axes, unit = _unscaled_axes(image_ob)
    size = float(image_ob.empty_display_size) * unit
    extent = size * np.array([w, h], dtype=np.float64) / max(w, h)
    offset = np.array(image_ob.empty_image_offset, dtype=np.float64)
    return ImageFrame(origin=M[:3, 3].copy(), axes=axes, unit=unit,
                      corner=offset * extent, extent=extent, pixels=(w, h), image=image_ob.data)


# ---------------------------------------------------------------------------
# Skeleton, marks, signs


def _world_skeleton(arm_ob):
    skel = arm_io.read_skeleton(arm_ob)
    M = np.array(arm_ob.matrix_world, dtype=np.float64)
    heads = skel.heads @ M[:3, :3].T + M[:3, 3]
    tails = skel.tails @ M[:3, :3].T + M[:3, 3]
    return skel, M, heads, tails


def joint_tree_of(arm_ob):
    """The :class:`core.pose.JointTree` of an armature, world units."""
    skel, _, heads, tails = _world_skeleton(arm_ob)
    try:
        return core_pose.joint_tree(skel.names, skel.parents, heads, tails)
    except core_pose.PoseError as exc:
        raise ReplaceError(f"armature '{arm_ob.name}': {exc}") from None


def joint_marks(objects=None, prefix=JOINT_PREFIX):
    """World positions of the marks: objects named ``<prefix><joint>``.

    Returns
    -------
    dict of str to (3,) float64 array
        Joint name (without the prefix) to position.
    """
    objects = bpy.context.scene.objects if objects is None else objects
    return {ob.name[len(prefix):]: np.array(ob.matrix_world.translation, dtype=np.float64)
            for ob in objects if ob.name.startswith(prefix)}


def missing_marks(arm_ob, objects=None):
    """Primary names of the joints of ``arm_ob`` that have no mark yet."""
    return core_pose.missing_joints(joint_tree_of(arm_ob), joint_marks(objects).keys())


def add_missing_marks(arm_ob, image_ob, collection=None, size=None):
    """Empties for the joints still unmarked, laid on the image in the rest layout.

    The rest skeleton, seen along the image normal, is scaled to 80% of the
    image height and centred on it, so every new mark starts near where it
    belongs and shows which joint it is.

    Returns
    -------
    list of bpy.types.Object
    """
    frame = image_frame(image_ob)
    tree = joint_tree_of(arm_ob)
    missing = set(missing_marks(arm_ob))
    _, _, heads, tails = _world_skeleton(arm_ob)
    joints = np.zeros((tree.n_joints, 3))
    joints[tree.head_joint] = heads
    joints[tree.tail_joint] = tails
    flat = frame.to_plane(joints)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    fit = 0.8 * frame.extent[1] / max(hi[1] - lo[1], 1e-9)
    placed = frame.center + (flat - 0.5 * (lo + hi)) * fit
    collection = collection or bpy.context.scene.collection
    made = []
    for j, aliases in enumerate(tree.joint_names):
        if aliases[0] not in missing:
            continue
        ob = bpy.data.objects.new(JOINT_PREFIX + aliases[0], None)
        ob.empty_display_type = 'SPHERE'
        ob.empty_display_size = size or 0.01 * frame.extent[1]
        ob.location = frame.to_world(placed[j], frame.mark_height)[0].tolist()
        collection.objects.link(ob)
        made.append(ob)
    return made


def _segment_signs(arm_ob, tree):
    pose = arm_ob.pose
    signs = np.ones(len(tree.segment_length))
    for i, (b, offset) in enumerate(zip(tree.segment_bone, tree.segment_is_offset)):
        pb = pose.bones[tree.bone_names[b]]
        flip = pb.dmorph_flip_head_depth if offset else pb.dmorph_flip_depth
        signs[i] = -1.0 if flip else 1.0
    return signs


def set_flips_from_signs(arm_ob, tree, signs):
    """Write per-segment signs (+1 = end toward the viewer) to the pose bones' flip toggles."""
    pose = arm_ob.pose
    for b, offset, sign in zip(tree.segment_bone, tree.segment_is_offset, signs):
        pb = pose.bones[tree.bone_names[b]]
        if offset:
            pb.dmorph_flip_head_depth = bool(sign < 0)
        else:
            pb.dmorph_flip_depth = bool(sign < 0)


# ---------------------------------------------------------------------------
# Posing


@dataclass
class PoseResult:
    """What :func:`pose_from_marks` did.

    Attributes
    ----------
    tree : core.pose.JointTree
    reconstruction : core.pose.Reconstruction
        Joints in world units, image axes (z toward the viewer), root at 0.
    frame : ImageFrame
    marks : (J, 2) float64 array
        Plane coordinates of the marks, per joint.
    joints_world : (J, 3) float64 array
        Where the posed joints are meant to be.
    root_world : (3,) float64 array
    local_rotations : (b, 3, 3) float64 array
        Written to the pose bones, armature bone order.
    image : bpy.types.Image
        The photograph.
    """

    tree: object
    reconstruction: object
    frame: ImageFrame
    marks: np.ndarray
    joints_world: np.ndarray
    root_world: np.ndarray
    local_rotations: np.ndarray
    image: object = None

    @property
    def scale(self):
        """Image-plane units per world unit of the model."""
        return self.reconstruction.scale


def pose_from_marks(arm_ob, image_ob, scale=None, objects=None, signs=None, tolerance_px=0.0):
    """Pose ``arm_ob`` like the person marked on ``image_ob``.

    Parameters
    ----------
    arm_ob : bpy.types.Object
        The character's armature (uniformly scaled).
    image_ob : bpy.types.Object
        Reference-image empty holding the photograph.
    scale : float, optional
        Image-plane units per world unit of the model; default Taylor's
        smallest feasible scale.
    objects : iterable of bpy.types.Object, optional
        Where to look for marks; default the scene's objects.
    signs : (k,) array of ±1, optional
        Per-segment depth signs; default from the pose bones' flip toggles.
    tolerance_px : float
        How far off (pixels) a mark may be: see ``tolerance`` of
        :func:`core.pose.reconstruct`; 0 is Taylor's method exactly.

    Returns
    -------
    PoseResult

    Raises
    ------
    ReplaceError
        Missing marks, zero-length bones, infeasible scale, bad objects.
    """
    frame = image_frame(image_ob)
    if arm_ob is None or arm_ob.type != 'ARMATURE':
        raise ReplaceError("the character's armature is needed (select it)")
    if arm_ob.mode == 'EDIT':
        raise ReplaceError(f"armature '{arm_ob.name}' is in Edit Mode: leave it to pose it")
    axis_scale = np.linalg.norm(np.array(arm_ob.matrix_world)[:3, :3], axis=0)
    if not np.allclose(axis_scale, axis_scale[0], rtol=1e-4):
        raise ReplaceError(f"armature '{arm_ob.name}' is scaled unevenly {axis_scale.round(4)}: "
                           "bone directions would not survive it; apply the scale first")
    skel, M, heads_w, tails_w = _world_skeleton(arm_ob)
    tree = joint_tree_of(arm_ob)
    world_marks = joint_marks(objects)
    plane_marks = {name: frame.to_plane(p)[0] for name, p in world_marks.items()}
    try:
        marks = core_pose.gather_points(tree, plane_marks)
    except core_pose.MissingJointsError as exc:
        raise ReplaceError(f"'{arm_ob.name}' on '{image_ob.name}': {exc} "
                           f"(add objects named '{JOINT_PREFIX}<joint>')") from None
    signs = _segment_signs(arm_ob, tree) if signs is None else np.asarray(signs, dtype=float)
    try:
        per_pixel = float(frame.extent[0] / frame.pixels[0])
        rec = core_pose.reconstruct(tree, marks, signs, scale,
                                    tolerance=float(tolerance_px) * per_pixel)
    except core_pose.PoseError as exc:
        raise ReplaceError(f"'{arm_ob.name}': {exc}") from None
    # The root head stays where the rest pose has it; directions come from the image frame.
    rest_joints = np.zeros((tree.n_joints, 3))
    rest_joints[tree.head_joint] = heads_w
    rest_joints[tree.tail_joint] = tails_w
    root_world = rest_joints[tree.root_joint]
    joints_world = root_world + rec.joints @ frame.axes.T
    Minv = np.linalg.inv(M)
    joints_arm = joints_world @ Minv[:3, :3].T + Minv[:3, 3]
    # tree's bone order is the armature's (read_skeleton), so indices match.
    posed_heads, posed_tails = core_pose.bone_joint_positions(tree, joints_arm)
    local, _ = pose_rotations(skel, posed_heads, posed_tails)
    arm_io.apply_pose(arm_ob, local, root_translation=np.zeros(3), names=skel.names)
    return PoseResult(tree=tree, reconstruction=rec, frame=frame, marks=marks,
                      joints_world=joints_world, root_world=root_world, local_rotations=local,
                      image=frame.image)


def place_camera(scene, result, name=CAMERA_NAME, distance=None):
    """An orthographic camera whose view is the photograph, made the scene camera.

    It looks along the image's normal (its axes are the image's), its
    ortho_scale is the image's larger side in model units (plane size / s),
    it is centred on the model point that projects to the image centre, and
    the render resolution becomes the image's pixel size. A model point then
    renders on the pixel of the mark it was posed to.

    Returns
    -------
    bpy.types.Object
    """
    frame, s = result.frame, result.scale
    root_plane = result.marks[result.tree.root_joint]
    offset = np.append((frame.center - root_plane) / s, 0.0)
    center_model = result.root_world + frame.axes @ offset
    if distance is None:
        spread = np.ptp(result.joints_world, axis=0).max()
        distance = 10.0 * max(spread, frame.extent.max() / s)
    cam = bpy.data.objects.get(name)
    if cam is None or cam.type != 'CAMERA':
        cam = bpy.data.objects.new(name, bpy.data.cameras.new(name))
        scene.collection.objects.link(cam)
    elif cam.name not in scene.objects:
        scene.collection.objects.link(cam)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = float(frame.extent.max() / s)
    cam.data.sensor_fit = 'AUTO'
    cam.data.shift_x = cam.data.shift_y = 0.0
    cam.data.clip_start = distance * 1e-3
    cam.data.clip_end = 2.0 * distance
    M = np.eye(4)
    M[:3, :3] = frame.axes
    M[:3, 3] = center_model + distance * frame.axes[:, 2]
    cam.matrix_world = Matrix(M.tolist())
    # The photograph behind the camera view too, so the viewport shows the overlay;
    # the camera's frame is the image, so fitting it aligns it.
    cam.data.show_background_images = True
    backgrounds = cam.data.background_images
    bg = next((b for b in backgrounds if b.image == result.image), None) or backgrounds.new()
    bg.image = result.image
    bg.frame_method = 'FIT'
    scene.camera = cam
    scene.render.resolution_x, scene.render.resolution_y = frame.pixels
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    return cam


# ---------------------------------------------------------------------------
# Rendering and compositing


def alpha_over(foreground, background):
    """Straight-alpha "over" of two (h, w, 4) arrays of one size; result opaque where either is."""
    fg = np.asarray(foreground, dtype=np.float32)
    bg = np.asarray(background, dtype=np.float32)
    if fg.shape != bg.shape:
        raise ReplaceError(f"render {fg.shape[1]}x{fg.shape[0]} and image "
                           f"{bg.shape[1]}x{bg.shape[0]} differ in size")
    a = fg[..., 3:4]
    out = np.empty_like(bg)
    out[..., 3:4] = a + bg[..., 3:4] * (1.0 - a)
    safe = np.maximum(out[..., 3:4], 1e-6)
    out[..., :3] = (fg[..., :3] * a + bg[..., :3] * bg[..., 3:4] * (1.0 - a)) / safe
    return out


def render_over_image(scene, image_ob, path, engine="WORKBENCH", samples=16):
    """Render the scene camera's view and lay it over the image's pixels; write a PNG.

    The camera should come from :func:`place_camera` (render size = image size).

    Returns
    -------
    composite : (h, w, 4) float32 array
        What was written, bottom row first.
    render : (h, w, 4) float32 array
        The transparent render alone.
    """
    photo = image_pixels(image_frame(image_ob, scene).image)
    render = render_io.render_rgba(scene, engine=engine, samples=samples)
    composite = alpha_over(render, photo)
    save_png(composite, path)
    return composite, render


def replace_in_image(scene, arm_ob, image_ob, path, scale=None, engine="WORKBENCH", samples=16,
                     tolerance_px=0.0, progress=None):
    """Pose from the marks, place the camera, render over the photograph to ``path``.

    ``progress(fraction, message)``, when given, is called before the pose,
    before the render (most of the time) and when the PNG is written.

    Returns
    -------
    PoseResult
    """
    progress = reporter(progress)
    progress(0.0, "posing from the marks")
    result = pose_from_marks(arm_ob, image_ob, scale=scale, objects=scene.objects,
                             tolerance_px=tolerance_px)
    place_camera(scene, result)
    progress(0.2, f"rendering with {engine.title()}")
    render_over_image(scene, image_ob, path, engine=engine, samples=samples)
    progress(1.0, f"{os.path.basename(path)} written")
    return result


# ---------------------------------------------------------------------------
# What the panel and the bind button need


@dataclass
class JointsPanel:
    """The joints of an armature as the panel lists them.

    Attributes
    ----------
    tree : core.pose.JointTree
    missing : set of str
        Primary names of the joints with no mark yet.
    offset_bones : set of str
        Bones whose head is offset from their parent (a second depth sign).
    """

    tree: object
    missing: set
    offset_bones: set


def joints_panel(arm_ob, objects):
    """What the Replace panel shows of ``arm_ob``'s joints and their marks among ``objects``."""
    tree = joint_tree_of(arm_ob)
    missing = set(core_pose.missing_joints(tree, joint_marks(objects).keys()))
    offset_bones = {tree.bone_names[b] for b, off in
                    zip(tree.segment_bone, tree.segment_is_offset) if off}
    return JointsPanel(tree, missing, offset_bones)


def bind_meshes(arm_ob, meshes, method='AUTO'):
    """Bind each mesh to the armature (:func:`bridge.armature.bind_mesh`).

    Returns
    -------
    str
        What was used for each, for a report.
    """
    used = [arm_io.bind_mesh(m, arm_ob, method) for m in meshes]
    return ", ".join(f"'{m.name}': {u.lower()} weights" for m, u in zip(meshes, used))
