# SPDX-License-Identifier: GPL-3.0-or-later
"""A render-farm job for a .blend (``dmorph render RIG.blend --farm-job DIR``).

Writes into DIR everything a farm needs and nothing it must find elsewhere:

- ``<name>.blend``: a copy of the file (the user's file is not touched) set
  to render as ``dmorph render`` with the same options does (engine, size,
  PNG: ``bridge.render.configure_frames``; the camera and ground of a framed
  render: ``services.render.prepare_scene``), its external files made
  relative (``//files/...``);
- ``files/``: those external files (the PC2 caches of Mesh Cache
  modifiers, images, ...), copied;
- ``template.json``: an Open Job Description job template
  (``services.farm_templates.openjd_template``), ``flamenco_dmorph_render.js``: a
  Flamenco 3 job type, ``assemble_video.py``: the Blender script that makes
  the MP4;
- ``manifest.json``: what was copied from where, with sizes and SHA-256.

Nothing is rendered here. Every file is written whole under a temporary
name and moved into place (:mod:`core.atomic`): the external files first
(so Blender finds them when it evaluates the copy to save it), then the
.blend, the templates and the manifest together; a run that fails removes
the files it had added.

External files are found through ``bpy.utils.blend_paths``, Blender's own
list; a kind this module cannot rewrite (linked libraries, image sequences
and UDIM tiles, simulation caches on disk) is refused with its name rather
than left pointing off the farm.
"""

import contextlib
import hashlib
import json
import os
import shutil
from dataclasses import dataclass

import bpy

from ..bridge import render as bridge_render
from ..core.atomic import OutputError, staged
from ..core.checks import Number, check_numbers
from ..core.errors import InputError
from . import blendfile, farm_templates
from . import render as render_service

__all__ = ["FarmJobError", "FarmJobOptions", "write_farm_job", "TEMPLATE", "FLAMENCO",
           "ASSEMBLE", "MANIFEST", "FILES"]

TEMPLATE = "template.json"
FLAMENCO = "flamenco_dmorph_render.js"
ASSEMBLE = "assemble_video.py"
MANIFEST = "manifest.json"
FILES = "files"


class FarmJobError(InputError):
    """A farm job that cannot be written; the message names the file and why."""


_NUMBERS = {"chunk_size": Number(low=1, integer=True)}


@dataclass(frozen=True)
class FarmJobOptions:
    """How the farm renders.

    Attributes
    ----------
    render : services.render.RenderOptions
        Engine, samples, size, the frame range and fps (defaults: the file's).
    chunk_size : int
        Default frames per task (a job parameter the farm may change).
    output : str or None
        Default output folder of the job; None: ``frames`` beside the template.
    scene : str or None
        The scene to render; None: the file's active one.
    """

    render: render_service.RenderOptions = render_service.RenderOptions()
    chunk_size: int = 8
    output: str = None
    scene: str = None

    def check(self, name=str):
        """The options, or :class:`FarmJobError` naming the bad one."""
        self.render.check(name)
        return check_numbers(self, _NUMBERS, name)


@dataclass
class _External:
    """One external file and the datablocks that use it."""

    source: str                 # absolute path on this machine
    target: str = None          # relative to DIR (files/<name>)
    users: list = None          # (description, datablock, attribute holding the path)


def _image_users(path, found):
    for image in bpy.data.images:
        if image.packed_file is not None or image.source in {'GENERATED', 'VIEWER'}:
            continue
        if image.source in {'SEQUENCE', 'TILED'}:
            raise FarmJobError(f"{path}: image '{image.name}' is an image {image.source.lower()} "
                               f"({image.filepath}): --farm-job copies single files; pack it "
                               "or make it a single image")
        found.append((f"image '{image.name}'", image, "filepath"))


def _users(path):
    """Every datablock field of the open file ``path`` holding an external
    file's path: (description, datablock, attribute)."""
    found = []
    for ob in bpy.data.objects:
        for mod in ob.modifiers:
            if mod.type == 'MESH_CACHE':
                found.append((f"object '{ob.name}' modifier '{mod.name}' (Mesh Cache)", mod,
                              "filepath"))
    _image_users(path, found)
    for kind, collection in (("cache file", bpy.data.cache_files), ("sound", bpy.data.sounds),
                             ("movie clip", bpy.data.movieclips), ("font", bpy.data.fonts),
                             ("volume", bpy.data.volumes)):
        for block in collection:
            if getattr(block, "packed_file", None) is not None or block.filepath == "<builtin>":
                continue
            if getattr(block, "is_sequence", False):
                raise FarmJobError(f"{path}: {kind} '{block.name}' is a file sequence "
                                   f"({block.filepath}): --farm-job copies single files")
            found.append((f"{kind} '{block.name}'", block, "filepath"))
    return found


def _collect(path):
    """The external files of the open file ``path``, keyed by absolute source.

    Raises
    ------
    FarmJobError
        A linked library, a path of a kind not handled, or a missing file.
    """
    if len(bpy.data.libraries):
        names = ", ".join(lib.filepath for lib in bpy.data.libraries)
        raise FarmJobError(f"{path}: links other .blend files ({names}); --farm-job does not "
                           "carry linked libraries: make the data local first")
    externals = {}
    for description, owner, attribute in _users(path):
        raw = getattr(owner, attribute)
        if not raw:
            continue
        source = os.path.normpath(bpy.path.abspath(raw))
        if not os.path.isfile(source):
            raise FarmJobError(f"{path}: {description} refers to {raw}, which does not exist "
                               f"({source})")
        entry = externals.setdefault(source, _External(source, users=[]))
        entry.users.append((description, owner, attribute))
    handled = set(externals)
    others = [p for p in bpy.utils.blend_paths(absolute=True)
              if os.path.normpath(p) not in handled]
    if others:
        raise FarmJobError(f"{path}: refers to external file(s) of a kind --farm-job does not "
                           f"copy: {', '.join(sorted(others))}")
    used = set()
    for entry in externals.values():
        # files/<name>, numbered when two sources share a name.
        stem, suffix = os.path.splitext(os.path.basename(entry.source))
        name, k = stem + suffix, 1
        while name.lower() in used:
            k += 1
            name = f"{stem}-{k}{suffix}"
        used.add(name.lower())
        entry.target = f"{FILES}/{name}"
    return externals


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_directory(directory, blend_path):
    out = os.path.abspath(directory)
    if os.path.exists(out) and not os.path.isdir(out):
        raise FarmJobError(f"--farm-job {directory}: is a file, not a folder")
    copy = os.path.join(out, os.path.basename(blend_path))
    if os.path.exists(copy) and os.path.samefile(copy, blend_path):
        raise FarmJobError(f"--farm-job {directory}: is the folder of {blend_path}, whose copy "
                           "would replace it: give another folder")
    return out


def write_farm_job(blend_path, directory, options, name=str):
    """Write a farm job for ``blend_path`` into ``directory``.

    Parameters
    ----------
    blend_path : str
        The .blend; opened, never saved.
    directory : str
        The job's folder; made if missing.
    options : FarmJobOptions
    name : callable
        ``name(field)`` is what messages call an option (``--view``).

    Returns
    -------
    dict
        The manifest, with ``directory`` absolute.

    Raises
    ------
    FarmJobError, services.render.RenderError
        Naming the file or option and the problem (no camera, an external
        file that cannot be carried, a bad option); nothing is written then.
    core.atomic.OutputError
        DIR cannot be written.
    """
    options = options.check(name)
    out = _check_directory(directory, blend_path)
    blendfile.open_blend(blend_path)
    scene = blendfile.pick_scene(blend_path, options.scene)
    externals = _collect(blend_path)
    render = options.render
    try:
        # The camera and ground of a framed render stay in the copy.
        size, first, last = render_service.prepare_scene(scene, render, name)
    except InputError as error:
        raise FarmJobError(f"{blend_path}: {error}") from None
    r = scene.render
    fps = render.fps if render.fps is not None else max(1, round(r.fps / r.fps_base))
    try:
        os.makedirs(os.path.join(out, FILES) if externals else out, exist_ok=True)
    except OSError as error:
        raise OutputError(f"--farm-job {directory}: cannot make the folder: "
                          f"{error.strerror or type(error).__name__}") from None

    stem = os.path.splitext(os.path.basename(blend_path))[0]
    copy = os.path.join(out, stem + ".blend")
    video = stem + ".mp4"
    output = options.output or "frames"
    bridge_render.configure_frames(scene, render.engine, transparent=render.transparent,
                                   samples=render.samples, resolution=size)
    scene.frame_start, scene.frame_end = first, last
    # Opening the copy in Blender and rendering lands beside it too.
    r.filepath = "//frames/" + farm_templates.FRAME_PATTERN
    template = farm_templates.openjd_template(f"dmorph render {stem}", scene.name,
                                              os.path.basename(copy), video, (first, last),
                                              options.chunk_size, fps, output)
    flamenco = farm_templates.flamenco_job_type(scene.name, video, (first, last),
                                                options.chunk_size, fps)
    files, made = [], []
    # The external files go into place first: Blender then finds them when it
    # evaluates the copy to save it, and no .blend is ever there without them.
    # If the rest fails, the ones this run added are removed again.
    with staged() as stage:
        for entry in externals.values():
            target = os.path.join(out, *entry.target.split("/"))
            if not (os.path.exists(target) and os.path.samefile(target, entry.source)):
                if not os.path.exists(target):
                    made.append(target)
                _copy(entry.source, stage.path(target), target)
            files.append({"file": entry.target, "blend_path": "//" + entry.target,
                          "source": entry.source, "bytes": os.path.getsize(entry.source),
                          "sha256": _sha256(entry.source),
                          "users": [description for description, _, _ in entry.users]})
    try:
        return _write_job(out, copy, externals, template, flamenco, dict(
            format="dmorph farm job 1", source=os.path.abspath(blend_path),
            blend=os.path.basename(copy), scene=scene.name, engine=render.engine,
            size=list(size), frames=[first, last], chunk_size=options.chunk_size,
            chunks=farm_templates.chunks(first, last, options.chunk_size), fps=fps,
            output=output, video=video, view=render.view, openjd_template=TEMPLATE,
            flamenco_job_type=FLAMENCO, assemble_script=ASSEMBLE, files=files))
    except BaseException:
        for path in made:
            with contextlib.suppress(OSError):
                os.remove(path)
        raise


def _write_job(out, copy, externals, template, flamenco, manifest):
    """The .blend copy (its paths made relative), the templates and the manifest."""
    with staged() as stage:
        # Saved once to put the open file in DIR, then again with the paths
        # relative to it: no relative path has to be rebased across folders.
        for entry in externals.values():
            for _, owner, attribute in entry.users:
                setattr(owner, attribute, os.path.join(out, *entry.target.split("/")))
        blendfile.save_blend(copy, stage)
        for entry in externals.values():
            for _, owner, attribute in entry.users:
                setattr(owner, attribute, "//" + entry.target)
        blendfile.save_blend(copy, stage)
        _write_text(stage, os.path.join(out, TEMPLATE), _json(template))
        _write_text(stage, os.path.join(out, FLAMENCO), flamenco)
        _write_text(stage, os.path.join(out, ASSEMBLE), farm_templates.ASSEMBLE_VIDEO)
        _write_text(stage, os.path.join(out, MANIFEST), _json(manifest))
    return dict(manifest, directory=out)


def _copy(source, temporary, target):
    try:
        shutil.copyfile(source, temporary)
    except OSError as error:
        raise OutputError(f"{target}: cannot copy {source} there: "
                          f"{error.strerror or type(error).__name__}") from None


def _json(data):
    return json.dumps(data, indent=2) + "\n"


def _write_text(stage, path, text):
    with open(stage.path(path), "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
