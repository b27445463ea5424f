# SPDX-License-Identifier: GPL-3.0-or-later
"""``dmorph render --farm-job``, run as a farm runs it: the Open Job
Description template by ``openjd run`` (the real CLI, two chunks of two
frames and the assemble step), the Flamenco job type compiled by node
against a stand-in of Flamenco's ``author`` API and its commands run, each
with a stand-in ``blender`` (tests/blender_standin.py: the subset of
Blender's command line the jobs use, done with bpy). Their frames are
compared with ``dmorph render``'s: Workbench is deterministic, so they must
be pixel-identical."""

import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys

import bpy
import numpy as np
import pytest

from deformation_morph.core import meshfile, png
from deformation_morph.services import farm_templates
from deformation_morph.core.primitives import CAT, HORSE, creature
from dmtest import REPO, dmorph

SIZE = "48x32"


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """A baked rig (camera, PC2 cache beside it) morphing over frames 1-4,
    and ``dmorph render``'s frames of it."""
    d = tmp_path_factory.mktemp("farm")
    V, F = creature(CAT, resolution=1)
    meshfile.write_mesh(d / "cat.obj", V, F)
    meshfile.write_mesh(d / "horse.ply", creature(HORSE, resolution=1)[0], F)
    (d / "cat.toml").write_text(f'template = "{d / "cat.obj"}"\nobject = "Cat"\n'
                                'frames = [1, 4]\n[[sliders]]\nmodel = "Horse"\n'
                                'keyframes = [[1, 0.0], [4, 1.0]]\n')
    (d / "rig").mkdir()
    blend = d / "rig" / "cat.blend"
    r = dmorph("rig", "--spec", d / "cat.toml", "--models", f"Horse={d / 'horse.ply'}",
               "--out", blend, "--camera", "--light", "--bake")
    assert r.returncode == 0, r.stderr
    assert (d / "rig" / "cat.pc2").is_file()
    return d, blend


# The file's own camera; a camera and ground placed by the render (kept in the copy).
PLAIN, FRAMED = (), ("--view", "three-quarter", "--fill", "0.9", "--ground")


def local_frames(rig, options):
    """``dmorph render``'s frames 1-4 of the rig with ``options`` (made once)."""
    d, blend = rig
    local = d / ("local" + "".join(options).replace("-", "_").replace(".", ""))
    if not local.exists():
        r = dmorph("render", blend, "--out", local, "--size", SIZE, "--quiet", *options)
        assert r.returncode == 0, r.stderr
    return local


@pytest.fixture
def blender(tmp_path):
    """A ``blender`` executable (the stand-in) and the log of what it ran."""
    log = tmp_path / "blender.log"
    exe = tmp_path / "bin" / "blender"
    exe.parent.mkdir()
    exe.write_text("#!/bin/sh\n"
                   f"export DMORPH_STANDIN_LOG='{log}'\n"
                   f"export BLENDER_USER_RESOURCES='{os.environ['BLENDER_USER_RESOURCES']}'\n"
                   f"exec '{sys.executable}' -I '{REPO / 'tests' / 'blender_standin.py'}' \"$@\"\n")
    exe.chmod(0o755)
    return exe, log


def logged(log):
    return [json.loads(line) for line in log.read_text().splitlines()]


def pixels(path):
    image = bpy.data.images.load(str(path))
    try:
        return tuple(image.size), np.array(image.pixels[:])
    finally:
        bpy.data.images.remove(image)


def assert_frames_match_local(local, out):
    for frame in range(1, 5):
        name = f"frame_{frame:04d}.png"
        size, farm = pixels(out / name)
        local_size, local_pixels = pixels(local / name)
        assert size == local_size == (48, 32)
        assert np.array_equal(farm, local_pixels), \
            f"{name}: max difference {np.abs(farm - local_pixels).max()}"
    # The cache played: the creature morphs (an unplayed bake would be four rest poses).
    first, last = pixels(out / "frame_0001.png")[1], pixels(out / "frame_0004.png")[1]
    assert np.abs(first - last).mean() > 1e-3


def assert_video(path):
    assert path.read_bytes()[4:8] == b"ftyp"
    clip = bpy.data.movieclips.load(str(path))
    assert clip.frame_duration == 4 and tuple(clip.size) == (48, 32)


def write_job(rig, tmp_path, options=PLAIN):
    """The job of a private copy of the rig, then the copy deleted and the job
    folder moved: what the farm runs can only come from the job folder."""
    d, blend = rig
    private = tmp_path / "mine"
    shutil.copytree(blend.parent, private)
    before = hashlib.sha256((private / "cat.blend").read_bytes()).hexdigest()
    r = dmorph("render", private / "cat.blend", "--farm-job", tmp_path / "written",
               "--size", SIZE, "--json", *options)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert hashlib.sha256((private / "cat.blend").read_bytes()).hexdigest() == before
    shutil.rmtree(private)
    job = tmp_path / "job"
    (tmp_path / "written").rename(job)
    return job, report


@pytest.mark.parametrize("options", [PLAIN, FRAMED], ids=["file camera", "framed"])
def test_openjd_template_renders_the_frames_dmorph_render_does(rig, tmp_path, blender, options):
    job, report = write_job(rig, tmp_path, options)
    [pc2] = report["files"]
    assert pc2["file"] == "files/cat.pc2" and pc2["users"] == [
        "object 'Cat' modifier 'dmorph bake' (Mesh Cache)"]
    assert hashlib.sha256((job / "files" / "cat.pc2").read_bytes()).hexdigest() == pc2["sha256"]
    manifest = json.loads((job / "manifest.json").read_text())
    assert manifest["files"] == report["files"] and manifest["frames"] == [1, 4]
    assert (job / "assemble_video.py").read_text() == farm_templates.ASSEMBLE_VIDEO
    bpy.ops.wm.open_mainfile(filepath=str(job / "cat.blend"))
    assert bpy.data.objects["Cat"].modifiers["dmorph bake"].filepath == "//files/cat.pc2"
    # A framed render's camera and ground are in the copy (the user's file has neither).
    assert (bpy.context.scene.camera.name == "dmorph camera") == (options == FRAMED)
    assert ("Ground" in bpy.data.objects) == (options == FRAMED)

    openjd = [sys.executable, "-m", "openjd"]
    r = subprocess.run(openjd + ["check", job / "template.json"], capture_output=True, text=True)
    assert r.returncode == 0 and "passes validation" in r.stdout, r.stdout + r.stderr
    exe, log = blender
    out = tmp_path / "farm out"          # a space: the arguments are not split by a shell
    r = subprocess.run(openjd + ["run", job / "template.json", "-p", f"BlenderExecutable={exe}",
                                 "-p", f"OutputDir={out}", "-p", "FrameStart=1",
                                 "-p", "FrameEnd=4", "-p", "ChunkSize=2"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    runs = logged(log)
    renders = [run for run in runs if "render" in run]
    assert [run["render"] for run in renders] == [[1, 2], [3, 4]]       # two chunks
    assert {run["blend"] for run in renders} == {str(job / "cat.blend")}
    assert runs[-1]["python"].endswith("assemble_video.py")             # then the video
    assert runs[-1]["args"] == [str(out), "1", "4", "24", str(out / "cat.mp4")]
    assert sorted(p.name for p in out.iterdir()) == [
        "cat.mp4", "frame_0001.png", "frame_0002.png", "frame_0003.png", "frame_0004.png"]
    assert_frames_match_local(local_frames(rig, options), out)
    assert_video(out / "cat.mp4")


NODE_HARNESS = r"""
// Flamenco's job compiler, as far as a job type sees it: author.Task and
// author.Command, path, and the job it fills.
const fs = require("fs"), vm = require("vm"), path = require("path");
const tasks = [];
const author = {
    Task(name, type) {
        return {name, type, commands: [], dependencies: [],
                addCommand(command) { this.commands.push(command); },
                addDependency(task) { this.dependencies.push(task.name); }};
    },
    Command(name, parameters) { return {name, parameters}; },
};
const job = {name: "test", settings: JSON.parse(process.argv[3]),
             addTask(task) { tasks.push(task); }};
const context = vm.createContext({author, path: path.posix, print: console.log});
vm.runInContext(fs.readFileSync(process.argv[2], "utf8"), context, {filename: process.argv[2]});
const jobType = vm.runInContext("JOB_TYPE", context);
context.compileJob(job);
console.log(JSON.stringify({jobType, tasks: tasks.map(
    t => ({name: t.name, type: t.type, commands: t.commands, dependencies: t.dependencies}))}));
"""


def compile_flamenco(script, tmp_path, **settings):
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the Flamenco job type (JavaScript) cannot be run")
    harness = tmp_path / "harness.js"
    harness.write_text(NODE_HARNESS)
    return subprocess.run([node, harness, script, json.dumps(settings)], capture_output=True,
                          text=True, timeout=60)


def run_flamenco_command(command, exe):
    """A ``blender-render`` command as a Flamenco Worker runs it."""
    p = command["parameters"]
    assert command["name"] == "blender-render"
    assert (p["exe"], p["exeArgs"]) == ("{blender}", "{blenderArgs}")
    argv = [str(exe), "-b", *p["argsBefore"], *([p["blendfile"]] if p["blendfile"] else []),
            *p["args"]]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]


def test_flamenco_job_type_compiles_chunks_and_renders_them(rig, tmp_path, blender):
    job, _ = write_job(rig, tmp_path)
    script = job / "flamenco_dmorph_render.js"
    out = tmp_path / "flamenco out"
    settings = dict(frame_start=1, frame_end=5, chunk_size=2, fps=24, scene="Scene",
                    render_output_root=str(out), blendfile=str(job / "cat.blend"))
    r = compile_flamenco(script, tmp_path, **settings)
    assert r.returncode == 0, r.stderr
    compiled = json.loads(r.stdout)
    keys = [s["key"] for s in compiled["jobType"]["settings"]]
    assert {"frame_start", "frame_end", "chunk_size", "render_output_root",
            "blendfile"} <= set(keys)
    tasks = compiled["tasks"]
    assert [t["name"] for t in tasks] == ["render-1-2", "render-3-4", "render-5-5",
                                          "assemble-video"]
    for task, (start, end) in zip(tasks, [(1, 2), (3, 4), (5, 5)]):
        [command] = task["commands"]
        args = command["parameters"]["args"]
        assert args[args.index("-s") + 1] == str(start) and args[args.index("-e") + 1] == str(end)
        assert command["parameters"]["blendfile"] == settings["blendfile"]
        assert task["dependencies"] == []
    video = tasks[-1]
    assert video["dependencies"] == ["render-1-2", "render-3-4", "render-5-5"]
    [command] = video["commands"]
    args = command["parameters"]["args"]
    assert args[args.index("--python-expr") + 1] == farm_templates.ASSEMBLE_VIDEO
    assert args[args.index("--") + 1:] == [str(out), "1", "5", "24", str(out / "cat.mp4")]

    # The rig has frames 1-4: compile those in two chunks and run them as a Worker would.
    r = compile_flamenco(script, tmp_path, **dict(settings, frame_end=4))
    assert r.returncode == 0, r.stderr
    exe, log = blender
    for task in json.loads(r.stdout)["tasks"]:
        run_flamenco_command(task["commands"][0], exe)
    assert [run["render"] for run in logged(log) if "render" in run] == [[1, 2], [3, 4]]
    assert_frames_match_local(local_frames(rig, PLAIN), out)
    assert_video(out / "cat.mp4")

    r = compile_flamenco(script, tmp_path, **dict(settings, chunk_size=0))
    assert r.returncode != 0 and "chunk_size must be a whole number of at least 1" in r.stderr


@pytest.mark.parametrize("case, message", [
    ("missing cache", "refers to //cat.pc2, which does not exist"),
    ("own folder", "whose copy would replace it"),
    ("no camera", "has no camera"),
    ("bad frames", "the range is empty"),
    ("copy is a folder", "is a folder, not a file"),
    ("folder cannot be made", "cannot make the folder"),
])
def test_farm_job_bad_input_exits_2_and_writes_nothing(rig, tmp_path, case, message):
    private = tmp_path / "mine"
    shutil.copytree(rig[1].parent, private)
    blend, out = private / "cat.blend", tmp_path / "job"
    extra = []
    if case == "missing cache":
        (private / "cat.pc2").unlink()
    elif case == "own folder":
        out = private
    elif case == "no camera":
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        bpy.data.objects.remove(bpy.context.scene.camera)
        bpy.context.preferences.filepaths.save_version = 0      # no cat.blend1
        bpy.ops.wm.save_mainfile()
    elif case == "bad frames":
        extra = ["--frames", "4-2"]
    elif case == "folder cannot be made":
        out = "/proc/dmorph-farm-job"
    elif case == "copy is a folder":
        (out / "cat.blend").mkdir(parents=True)   # found only when the copy is saved
    r = dmorph("render", blend, "--farm-job", out, *extra)
    assert r.returncode == 2, r.stdout + r.stderr
    assert message in r.stderr
    left = [p for p in (tmp_path / "job").rglob("*") if not p.is_dir()] \
        if (tmp_path / "job").exists() else []
    assert left == []             # the PC2 copied before the failed save is gone again
    assert sorted(p.name for p in private.iterdir()) == sorted(
        ["cat.blend"] + (["cat.pc2"] if case != "missing cache" else []))


def test_images_are_copied_relative_and_listed_apart_from_packed_ones(rig, tmp_path):
    private = tmp_path / "mine"
    shutil.copytree(rig[1].parent, private)
    for k, folder in enumerate(("a", "b", "c")):
        (tmp_path / folder).mkdir()
        png.write_png(tmp_path / folder / "skin.png", np.full((4, 4, 3), 60 * k, np.uint8))
    bpy.ops.wm.open_mainfile(filepath=str(private / "cat.blend"))
    for k, folder in enumerate(("a", "b", "c")):
        image = bpy.data.images.load(str(tmp_path / folder / "skin.png"))
        image.name, image.use_fake_user = f"skin {folder}", True
        if folder == "c":
            image.pack()
    bpy.data.images["skin b"].filepath = bpy.path.relpath(str(tmp_path / "b" / "skin.png"))
    bpy.context.preferences.filepaths.save_version = 0
    bpy.ops.wm.save_mainfile()
    r = dmorph("render", private / "cat.blend", "--farm-job", tmp_path / "job", "--json")
    assert r.returncode == 0, r.stderr
    files = {f["file"]: f for f in json.loads(r.stdout)["files"]}
    assert sorted(files) == ["files/cat.pc2", "files/skin-2.png", "files/skin.png"]
    sources = {f["source"]: name for name, f in files.items()}
    assert sources[str(tmp_path / "a" / "skin.png")] == "files/skin.png"
    assert sources[str(tmp_path / "b" / "skin.png")] == "files/skin-2.png"
    for name, f in files.items():
        assert (tmp_path / "job" / name).read_bytes() == pathlib.Path(f["source"]).read_bytes()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "job" / "cat.blend"))
    images = bpy.data.images
    assert images["skin a"].filepath == "//files/skin.png"
    assert images["skin b"].filepath == "//files/skin-2.png"
    assert images["skin c"].packed_file is not None
