# SPDX-License-Identifier: GPL-3.0-or-later
"""The files a render farm reads to render a baked rig: an Open Job
Description job template, a Flamenco job type, and the Blender script that
assembles the frames into an MP4.

Plain text and JSON; this module imports no Blender (the templates can be
made and checked anywhere): :mod:`services.farm_job` writes them beside the
.blend copy it makes. Both jobs render frame chunks with ``blender -b``
and then, after every chunk is done, assemble ``frame_####.png`` into an
H.264 MP4 with Blender's own FFmpeg (:data:`ASSEMBLE_VIDEO`), so a farm
needs Blender and nothing else: not the extension, not an ``ffmpeg``.

The commands use only Blender's documented command-line flags (``-b FILE``,
``-S``, ``-o``, ``-F PNG``, ``-s``, ``-e``, ``-a``, ``-P``, ``--python-expr``,
``--python-exit-code``, ``--``), in the order Blender applies them, so the
same template runs on any farm with any Blender from 4.2 on.

The Open Job Description template is ``jobtemplate-2023-09`` without
extensions (what AWS Deadline Cloud and ``openjd run`` accept). That version
has no arithmetic in its format strings, so a chunk is a task parameter
``ChunkStart`` (``FrameStart-FrameEnd:ChunkSize``) and the last chunk's end
is clamped by a one-line ``--python-expr`` before ``-a`` renders.
"""

import json

__all__ = ["ASSEMBLE_VIDEO", "FRAME_PATTERN", "openjd_template", "flamenco_job_type",
           "chunks"]

# Blender replaces the #### with the frame number and adds the .png.
FRAME_PATTERN = "frame_####"

ASSEMBLE_VIDEO = '''\
# Assemble frame_####.png into an H.264 MP4 with Blender's own FFmpeg (written by
# Deformation Morph's `dmorph render --farm-job`; needs only Blender 4.2 or later):
#   blender -b --python-exit-code 1 -P assemble_video.py -- FRAMES FIRST LAST FPS VIDEO
import glob
import os
import sys

import bpy


def assemble(frames, first, last, fps, video):
    names = [f"frame_{frame:04d}.png" for frame in range(first, last + 1)]
    missing = [n for n in names if not os.path.isfile(os.path.join(frames, n))]
    if missing:
        raise RuntimeError(f"assemble_video: {len(missing)} of {len(names)} frame(s) missing "
                           f"in {frames}, first {missing[0]}")
    first_image = bpy.data.images.load(os.path.join(frames, names[0]))
    width, height = first_image.size
    bpy.data.images.remove(first_image)
    scene = bpy.data.scenes.new("assemble_video")
    editor = scene.sequence_editor_create()
    # Blender 5.0 renamed the strips collection (sequences -> strips).
    strips = editor.strips if hasattr(editor, "strips") else editor.sequences
    strip = strips.new_image(name="frames", filepath=os.path.join(frames, names[0]),
                             channel=1, frame_start=1)
    for name in names[1:]:
        strip.elements.append(name)
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    r.fps, r.fps_base = fps, 1.0
    scene.frame_start, scene.frame_end = 1, len(names)
    r.use_sequencer, r.use_compositing = True, False
    # The frames are display-ready sRGB: pass them through unchanged.
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure, scene.view_settings.gamma = 0.0, 1.0
    settings = r.image_settings
    if hasattr(settings, "media_type"):     # Blender 5.0 split video from image output
        settings.media_type = "VIDEO"
    settings.file_format = "FFMPEG"
    r.ffmpeg.format, r.ffmpeg.codec = "MPEG4", "H264"
    r.ffmpeg.constant_rate_factor, r.ffmpeg.audio_codec = "MEDIUM", "NONE"
    stem = os.path.join(os.path.dirname(os.path.abspath(video)), ".assemble_video_")
    r.filepath, r.use_file_extension = stem, True
    bpy.ops.render.render(animation=True, scene=scene.name)
    # Blender names the file after the frame range: <stem>0001-0048.mp4.
    written = sorted(glob.glob(glob.escape(stem) + "*.mp4"), key=os.path.getmtime)
    if not written:
        raise RuntimeError(f"assemble_video: Blender wrote no .mp4 beside {video}")
    os.replace(written[-1], video)
    print(f"assemble_video: {len(names)} frame(s) -> {video}")


def main(argv):
    if "--" not in argv or len(argv[argv.index("--") + 1:]) != 5:
        raise RuntimeError("assemble_video: give -- FRAMES FIRST LAST FPS VIDEO")
    frames, first, last, fps, video = argv[argv.index("--") + 1:]
    assemble(frames, int(first), int(last), int(fps), video)


main(sys.argv)
'''


def _clamp_expression(scene):
    # -s/-e set the chunk's start and the job's end; this cuts it to one chunk.
    return (f"import bpy; s = bpy.data.scenes[{scene!r}]; "
            "s.frame_end = min(s.frame_end, s.frame_start + {{Param.ChunkSize}} - 1)")


def openjd_template(name, scene, blend, video, frames, chunk_size, fps, output="frames"):
    """An Open Job Description job template (a dict ready for ``json.dump``).

    Parameters
    ----------
    name : str
        The job's name.
    scene : str
        The scene the chunks render (``-S``).
    blend : str
        Default of the ``BlendFile`` parameter: relative to the template's
        folder (the copy beside it), or absolute.
    video : str
        File name of the MP4 the Assemble step writes into ``OutputDir``.
    frames : (int, int)
        Default first and last frame.
    chunk_size : int
        Default frames per task.
    fps : int
        Default frame rate of the video.
    output : str
        Default of ``OutputDir`` (relative to the template's folder).

    Returns
    -------
    dict
        Steps ``Render`` (one task per chunk) and ``Assemble`` (depends on it).
    """
    blender = "{{Param.BlenderExecutable}}"
    frame_path = "{{Param.OutputDir}}/" + FRAME_PATTERN
    parameters = [
        {"name": "BlendFile", "type": "PATH", "objectType": "FILE", "dataFlow": "IN",
         "default": blend, "description": "The .blend to render (its external files made "
                                          "relative, beside it)."},
        {"name": "OutputDir", "type": "PATH", "objectType": "DIRECTORY", "dataFlow": "OUT",
         "default": output, "description": "Where frame_####.png and the MP4 go."},
        {"name": "FrameStart", "type": "INT", "default": int(frames[0]),
         "description": "First frame."},
        {"name": "FrameEnd", "type": "INT", "default": int(frames[1]),
         "description": "Last frame (at least FrameStart)."},
        {"name": "ChunkSize", "type": "INT", "default": int(chunk_size), "minValue": 1,
         "description": "Frames one task renders."},
        {"name": "Fps", "type": "INT", "default": int(fps), "minValue": 1,
         "description": "Frame rate of the assembled video."},
        {"name": "BlenderExecutable", "type": "STRING", "default": "blender", "minLength": 1,
         "description": "The Blender to run (a name on PATH or a full path)."},
    ]
    render = {
        "name": "Render",
        "parameterSpace": {"taskParameterDefinitions": [
            {"name": "ChunkStart", "type": "INT",
             "range": "{{Param.FrameStart}}-{{Param.FrameEnd}}:{{Param.ChunkSize}}"}]},
        "script": {"actions": {"onRun": {"command": blender, "args": [
            "-b", "{{Param.BlendFile}}", "-S", scene, "-o", frame_path, "-F", "PNG",
            "-s", "{{Task.Param.ChunkStart}}", "-e", "{{Param.FrameEnd}}",
            "--python-exit-code", "1", "--python-expr", _clamp_expression(scene), "-a"]}}},
    }
    assemble = {
        "name": "Assemble",
        "dependencies": [{"dependsOn": "Render"}],
        "script": {
            "embeddedFiles": [{"name": "AssembleVideo", "type": "TEXT",
                               "filename": "assemble_video.py", "data": ASSEMBLE_VIDEO}],
            "actions": {"onRun": {"command": blender, "args": [
                "-b", "--python-exit-code", "1", "-P", "{{Task.File.AssembleVideo}}", "--",
                "{{Param.OutputDir}}", "{{Param.FrameStart}}", "{{Param.FrameEnd}}",
                "{{Param.Fps}}", "{{Param.OutputDir}}/" + video]}}},
    }
    return {"specificationVersion": "jobtemplate-2023-09", "name": name,
            "description": "Renders a baked Deformation Morph rig in frame chunks with "
                           "blender -b, then assembles the MP4 with Blender's FFmpeg.",
            "parameterDefinitions": parameters, "steps": [render, assemble]}


def chunks(first, last, size):
    """The (start, end) frame pairs of consecutive chunks of ``size`` frames.

    The same split both templates make (Open Job Description's range
    ``first-last:size``, the Flamenco script's loop); for checks and reports.
    """
    return [(start, min(start + size - 1, last)) for start in range(first, last + 1, size)]


_FLAMENCO = '''\
// SPDX-License-Identifier: GPL-3.0-or-later
// Flamenco 3 job type written by Deformation Morph's `dmorph render --farm-job`:
// renders a baked rig in frame chunks with Blender, then assembles the MP4
// with Blender's own FFmpeg (no ffmpeg needed on the Workers). Put this file
// in the Manager's scripts/ folder; submit the .blend beside it.

const JOB_TYPE = {
    label: "Deformation Morph Render",
    description: "Frame chunks with blender -b, then an MP4 from the frames",
    settings: [
        { key: "frame_start", type: "int32", required: true, default: @FIRST@,
          eval: "C.scene.frame_start", description: "First frame" },
        { key: "frame_end", type: "int32", required: true, default: @LAST@,
          eval: "C.scene.frame_end", description: "Last frame" },
        { key: "chunk_size", type: "int32", required: true, default: @CHUNK@,
          propargs: {min: 1}, visible: "submission", description: "Frames per render task" },
        { key: "render_output_root", type: "string", subtype: "dir_path", required: true,
          visible: "submission", description: "Folder for frame_####.png and the MP4" },
        { key: "scene", type: "string", required: true, default: @SCENE@,
          eval: "C.scene.name", visible: "hidden", description: "Scene to render" },
        { key: "fps", type: "int32", required: true, default: @FPS@,
          eval: "round(C.scene.render.fps / C.scene.render.fps_base)", visible: "hidden",
          description: "Frame rate of the video" },
        { key: "blendfile", type: "string", required: true, visible: "web",
          description: "The .blend to render" },
    ]
};

const VIDEO_NAME = @VIDEO@;
const FRAME_PATTERN = @PATTERN@;
// The same script as assemble_video.py beside the .blend, run by --python-expr
// so a Worker needs no file but the .blend.
const ASSEMBLE_VIDEO = @ASSEMBLE@;

function wholeNumber(settings, key, low) {
    const value = settings[key];
    if (!Number.isInteger(value) || value < low) {
        throw `${key} must be a whole number of at least ${low}, got ${value}`;
    }
    return value;
}

function compileJob(job) {
    const settings = job.settings;
    const first = wholeNumber(settings, "frame_start", -1048574);
    const last = wholeNumber(settings, "frame_end", first);
    const size = wholeNumber(settings, "chunk_size", 1);
    const fps = wholeNumber(settings, "fps", 1);
    const out = settings.render_output_root;
    if (!out) {
        throw "render_output_root: give the folder for the frames and the video";
    }
    const renderTasks = [];
    for (let start = first; start <= last; start += size) {
        const end = Math.min(start + size - 1, last);
        const task = author.Task(`render-${start}-${end}`, "blender");
        task.addCommand(author.Command("blender-render", {
            exe: "{blender}",
            exeArgs: "{blenderArgs}",
            argsBefore: [],
            blendfile: settings.blendfile,
            args: ["-S", settings.scene, "-o", path.join(out, FRAME_PATTERN), "-F", "PNG",
                   "-s", `${start}`, "-e", `${end}`, "-a"],
        }));
        job.addTask(task);
        renderTasks.push(task);
    }
    const video = author.Task("assemble-video", "blender");
    video.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: "",
        args: ["--python-exit-code", "1", "--python-expr", ASSEMBLE_VIDEO, "--",
               out, `${first}`, `${last}`, `${fps}`, path.join(out, VIDEO_NAME)],
    }));
    for (const task of renderTasks) {
        video.addDependency(task);
    }
    job.addTask(video);
}
'''


def flamenco_job_type(scene, video, frames, chunk_size, fps):
    """A Flamenco 3 job type (JavaScript: ``JOB_TYPE`` and ``compileJob``).

    Parameters
    ----------
    scene, video, frames, chunk_size, fps
        As for :func:`openjd_template` (the settings' defaults; ``frames``,
        ``scene`` and ``fps`` are read from the submitted file by the add-on).

    Returns
    -------
    str
    """
    values = {"@FIRST@": int(frames[0]), "@LAST@": int(frames[1]), "@CHUNK@": int(chunk_size),
              "@FPS@": int(fps), "@SCENE@": scene, "@VIDEO@": video,
              "@PATTERN@": FRAME_PATTERN, "@ASSEMBLE@": ASSEMBLE_VIDEO}
    text = _FLAMENCO
    for mark, value in values.items():
        # JSON strings and numbers are JavaScript literals.
        text = text.replace(mark, json.dumps(value))
    return text
