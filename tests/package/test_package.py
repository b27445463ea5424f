# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension package: the manifest's wheel list, the built zip, and an
install from the zip into a clean bpy whose Python has no scipy.

The install test builds the linux zip (scripts/build_extension.py; pip
downloads the linux wheels into wheels/ the first time), makes a venv that
sees only bpy, numpy and bpy's own dependencies, and runs
tests/package/install_child.py there with BLENDER_USER_RESOURCES in a temp
folder.
"""

import importlib.metadata
import importlib.util
import json
import os
import pathlib
import re
import subprocess
import sys
import time
import zipfile

import pytest

from dmtest import REPO

HERE = pathlib.Path(__file__).resolve().parent
PLATFORM = "linux-x64"


def load_script():
    spec = importlib.util.spec_from_file_location("build_extension", REPO / "scripts" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def be():
    return load_script()


@pytest.fixture(scope="module")
def bext(be):
    return be.load_blender_ext(be.find_blender_ext())


# ---------------------------------------------------------------------------
# The manifest's wheels (offline, whatever wheels/ holds)

def test_manifest_wheels_match_the_requirements(be, bext):
    """Each (requirement, platform, Python) has exactly one listed wheel (an
    optional one may have none), and every listed wheel is one of those."""
    listed = be.manifest_wheels(be.read_manifest())
    used = set()
    for name, version, optional in be.read_requirements():
        for platform in be.PLATFORMS:
            for python in be.PYTHONS:
                suits = [f for f in listed if be.wheel_suits(bext, f, name, version, platform, python)]
                assert len(suits) <= 1, (name, platform, python, suits)
                assert suits or optional, f"no {name}=={version} wheel listed for {platform} / {python}"
                used.update(suits)
    assert sorted(used) == sorted(listed), f"listed but wanted by nothing: {set(listed) - used}"
    assert sorted(be.read_manifest()["platforms"]) == sorted(be.PLATFORMS)
    assert not any(f.startswith("numpy-") for f in listed)


def _pip_tags(platform, python):
    """The tags pip/packaging accept on an oldest supported system of each
    platform (glibc 2.28, macOS 11 / 12 on arm64, as in PLATFORMS)."""
    from packaging import tags

    major, minor = (int(x) for x in python.split("."))
    plats = {
        "linux-x64": [f"manylinux_2_{y}_x86_64" for y in range(28, 16, -1)] + ["manylinux2014_x86_64"],
        "windows-x64": ["win_amd64"],
        "macos-x64": list(tags.mac_platforms((11, 0), "x86_64")),
        "macos-arm64": list(tags.mac_platforms((12, 0), "arm64")),
    }[platform]
    return set(tags.cpython_tags((major, minor), abis=[f"cp{major}{minor}", "abi3", "none"], platforms=plats))


def test_each_platform_zip_gets_one_loadable_wheel_per_package(be, bext):
    """Independently of the script's rules: what Blender's --split-platforms
    puts in each zip holds, for each Python, exactly one wheel per package
    that pip's tag rules (packaging.tags) accept there (an optional package,
    cvxopt on macOS, at most one)."""
    from packaging.utils import parse_wheel_filename

    listed = be.manifest_wheels(be.read_manifest())
    requirements = be.read_requirements()
    names = {be.normal_name(n) for n, _, _ in requirements}
    required = {be.normal_name(n) for n, _, optional in requirements if not optional}
    for platform in be.PLATFORMS:
        in_zip = be.wheels_for_platform(bext, listed, platform)
        for python in be.PYTHONS:
            ok = _pip_tags(platform, python)
            loadable = [f for f in in_zip if parse_wheel_filename(f)[3] & ok]
            got = sorted(be.normal_name(parse_wheel_filename(f)[0]) for f in loadable)
            assert len(got) == len(set(got)), (platform, python, loadable)
            assert required <= set(got) <= names, (platform, python, loadable)
    # Where the wheels exist (linux, windows), every package is there.
    for platform in ("linux-x64", "windows-x64"):
        in_zip = be.wheels_for_platform(bext, listed, platform)
        assert {be.normal_name(parse_wheel_filename(f)[0]) for f in in_zip} == names


def test_requirements_pin_the_test_venv_scipy(be):
    """The bundled scipy is the one the suite runs with (requirements/blender-*.txt)."""
    pins = {be.normal_name(n): v for n, v, _ in be.read_requirements()}
    assert pins["scipy"] == importlib.metadata.version("scipy")


def test_wheel_rules(be, bext):
    linux311 = "scipy-1.15.3-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl"
    assert be.wheel_suits(bext, linux311, "scipy", "1.15.3", "linux-x64", "3.11")
    assert not be.wheel_suits(bext, linux311, "scipy", "1.15.3", "linux-x64", "3.13")
    assert not be.wheel_suits(bext, linux311, "scipy", "1.15.3", "windows-x64", "3.11")
    assert not be.wheel_suits(bext, linux311, "scipy", "1.16.0", "linux-x64", "3.11")
    abi3 = "cholespy-2.2.0-cp312-abi3-win_amd64.whl"
    assert be.wheel_suits(bext, abi3, "cholespy", "2.2.0", "windows-x64", "3.13")
    assert not be.wheel_suits(bext, abi3, "cholespy", "2.2.0", "windows-x64", "3.11")
    # Newer than the platform floor: Blender 4.2+ needs only glibc 2.28 / macOS 12 on arm64.
    assert not be.wheel_suits(bext, "scipy-1.15.3-cp311-cp311-manylinux_2_34_x86_64.whl",
                              "scipy", "1.15.3", "linux-x64", "3.11")
    assert not be.wheel_suits(bext, "scipy-1.15.3-cp311-cp311-macosx_14_0_arm64.whl",
                              "scipy", "1.15.3", "macos-arm64", "3.11")


def test_out_of_sync_manifest_fails_loudly(be, bext, tmp_path):
    """A manifest listing a wheel nobody wants, or missing one, stops the build."""
    manifest = be.read_manifest()
    listed = be.manifest_wheels(manifest)
    with pytest.raises(be.BuildError, match="wanted but not listed"):
        be.check_manifest(bext, manifest, sorted(be.PLATFORMS), listed + ["scipy-9.9.9-cp311-cp311-win_amd64.whl"])
    with pytest.raises(be.BuildError, match="listed but not wanted"):
        be.check_manifest(bext, manifest, sorted(be.PLATFORMS), listed[1:])
    # Everything in sync but the files absent (a fresh checkout).
    (tmp_path / be.WHEELS_DIR).mkdir()
    with pytest.raises(be.BuildError, match="missing from wheels/"):
        be.check_manifest(bext, manifest, sorted(be.PLATFORMS), listed, repo=tmp_path)


def test_write_manifest_round_trip(be, tmp_path):
    (tmp_path / be.MANIFEST).write_text((REPO / be.MANIFEST).read_text())
    before = be.read_manifest(tmp_path)
    wanted = sorted(be.manifest_wheels(before))[:3]
    be.write_manifest_wheels(wanted, repo=tmp_path)
    after = be.read_manifest(tmp_path)
    assert be.manifest_wheels(after) == wanted
    assert {k: v for k, v in after.items() if k != "wheels"} == {k: v for k, v in before.items() if k != "wheels"}


def test_offline_build_without_wheels_fails_loudly(be, tmp_path):
    """A fresh checkout with no wheels/: --offline names the missing wheel."""
    for name in (be.MANIFEST, "__init__.py"):
        (tmp_path / name).write_text((REPO / name).read_text())
    (tmp_path / "requirements").mkdir()
    (tmp_path / be.REQUIREMENTS).write_text((REPO / be.REQUIREMENTS).read_text())
    with pytest.raises(be.BuildError, match=r"no wheel of scipy==1\.15\.3 for linux-x64"):
        be.build([PLATFORM], out=tmp_path / "dist", offline=True, repo=str(tmp_path))


def test_manifest_validates_and_names_licence_and_contact(be):
    """Blender's own validator accepts the source manifest; it gives the
    licence the SPDX headers give and a maintainer with a contact."""
    cli = be.find_blender_ext()
    tags = be.find_valid_tags(cli)
    out = be.run_cli(cli, "validate", *([f"--valid-tags={tags}"] if tags else []), str(REPO))
    assert "Success" in out, out
    manifest = be.read_manifest()
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert re.fullmatch(r"Deformation Morph developers <\S+>", manifest["maintainer"]), manifest
    header = "# SPDX-License-Identifier: GPL-3.0-or-later"
    for sub in ("", "core", "bridge", "properties", "services", "operators", "panels", "verbs"):
        for py in (REPO / sub).glob("*.py"):
            assert py.read_text(encoding="utf-8").startswith(header), py


def test_license_is_the_gpl_3_text():
    """LICENSE is the GPL v3 as the FSF publishes it (copied from Debian's
    /usr/share/common-licenses/GPL-3, not retyped)."""
    text = (REPO / "LICENSE").read_text(encoding="utf-8")
    lines = text.splitlines()
    assert lines[0].strip() == "GNU GENERAL PUBLIC LICENSE"
    assert lines[1].strip() == "Version 3, 29 June 2007"
    assert "END OF TERMS AND CONDITIONS" in text
    assert len(lines) == 674 and lines[-1].strip() == "<https://www.gnu.org/licenses/why-not-lgpl.html>."
    for section in range(18):
        assert re.search(rf"^  {section}\. ", text, re.M), section


# ---------------------------------------------------------------------------
# The linux zip

@pytest.fixture(scope="module")
def linux_zips(tmp_path_factory):
    """Build the linux zips with the script, as `make extension` does (one platform)."""
    out = tmp_path_factory.mktemp("dist")
    report = out / "report.json"
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "build",
                           "--platform", PLATFORM, "--out", str(out), "--report", str(report)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"build failed:\n{proc.stdout}\n{proc.stderr}"
    summary = json.loads(report.read_text())
    summary["wall_seconds"] = time.perf_counter() - t
    print(f"\nlinux zips built in {summary['wall_seconds']:.1f} s: " + ", ".join(
        f"{name} {z['bytes'] / 1e6:.1f} MB" for name, z in summary["zips"].items()))
    return summary


@pytest.fixture(scope="module")
def linux_zip(linux_zips):
    """The zip for the Python running the suite (py311 for Blender 4.2-5.0)."""
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}"
    (name,) = [n for n in linux_zips["zips"] if f"-{tag}-" in n]
    return pathlib.Path(linux_zips["zips"][name]["path"]), linux_zips


def zip_manifest_and_names(path):
    import tomllib

    with zipfile.ZipFile(path) as zf:
        return tomllib.loads(zf.read("blender_manifest.toml").decode()), zf.namelist()


def test_zip_holds_the_add_on_and_only_its_wheels(linux_zips):
    (name,) = [n for n in linux_zips["zips"] if "-py311-" in n]
    path, summary = pathlib.Path(linux_zips["zips"][name]["path"]), linux_zips
    manifest, names = zip_manifest_and_names(path)
    tops = {n.split("/")[0] for n in names}
    assert {"__init__.py", "blender_manifest.toml", "cli.py", "commands.py", "extension.py", "core",
            "verbs", "services", "properties", "wheels"} <= tops
    assert not tops & {"tests", "benchmarks", "scripts", "docs", "requirements", "dist", "out", "Makefile",
                       "dmorph", "pytest.ini", ".venv", ".git", ".gitignore", "WORKING-TOGETHER.md"}
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    # The licence goes with every copy; the development helper stays home.
    with zipfile.ZipFile(path) as zf:
        assert zf.read("LICENSE") == (REPO / "LICENSE").read_bytes()
    assert "develop.py" not in names and (REPO / "develop.py").exists()
    wheels = sorted(n.split("/", 1)[1] for n in names if n.startswith("wheels/"))
    assert wheels == sorted(summary["zips"][path.name]["wheels"])
    assert all("manylinux" in w for w in wheels)
    assert {w.split("-")[0] for w in wheels} == {"scipy", "cholespy", "cvxopt"}
    assert {w.split("-")[2] for w in wheels} == {"cp311"}
    # What Blender will install from: only this Python's wheels, this Blender range.
    assert sorted(manifest["wheels"]) == [f"./wheels/{w}" for w in wheels]
    assert manifest["build"]["generated"]["platforms"] == [PLATFORM]
    assert (manifest["blender_version_min"], manifest["blender_version_max"]) == ("4.2.0", "5.1.0")
    # Every .py of the add-on is in: nothing silently excluded.
    for sub in ("core", "verbs", "bridge", "services", "properties", "operators", "panels"):
        for py in (REPO / sub).glob("*.py"):
            assert f"{sub}/{py.name}" in names


def test_python_313_zip_is_for_blender_5_1_on(linux_zips):
    (name,) = [n for n in linux_zips["zips"] if "-py313-" in n]
    manifest, names = zip_manifest_and_names(linux_zips["zips"][name]["path"])
    wheels = sorted(n.split("/", 1)[1] for n in names if n.startswith("wheels/"))
    assert [w.split("-")[0] for w in wheels] == ["cholespy", "cvxopt", "scipy"]
    assert {tuple(w.split("-")[2:4]) for w in wheels} == {("cp312", "abi3"), ("cp313", "cp313")}
    assert manifest["blender_version_min"] == "5.1.0" and "blender_version_max" not in manifest


def test_zip_check_rejects_stray_and_development_files(be, linux_zip, tmp_path):
    """The zip check is an allow-list: a new folder or data file that the
    [build] excludes do not name fails the build instead of shipping."""
    path, summary = linux_zip
    entry = summary["zips"][path.name]
    vmin, vmax = entry["blender"].split("..")
    be.check_zip(str(path), PLATFORM, entry["wheels"], vmin, vmax or None)  # the real one passes
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            if not name.startswith("wheels/"):
                dst.writestr(name, src.read(name))
        dst.writestr("notes.txt", "stray")
        dst.writestr("core/cache.npy", b"\0")
        dst.writestr("bench_out/fig.png", b"\0")
        dst.writestr("tests/test_x.py", "")
        dst.writestr("develop.py", "")
    with pytest.raises(be.BuildError) as err:
        be.check_zip(str(bad), PLATFORM, entry["wheels"], vmin, vmax or None)
    message = str(err.value)
    for name in ("notes.txt", "core/cache.npy", "bench_out/fig.png", "development file in the zip: tests/test_x.py",
                 "development file in the zip: develop.py", "wheels in the zip []"):
        assert name in message, message
    with pytest.raises(be.BuildError, match="Blender range"):
        be.check_zip(str(path), PLATFORM, entry["wheels"], "1.0.0", None)


def test_combined_layout_keeps_both_pythons(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "build", "--combined",
                           "--platform", PLATFORM, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Blender 4.2.0 installs the cp313" in proc.stderr  # the warning is loud
    manifest, names = zip_manifest_and_names(tmp_path / "deformation_morph-0.1.0-linux_x64.zip")
    assert {n.split("-")[2] for n in names if n.startswith("wheels/")} == {"cp311", "cp312", "cp313"}


@pytest.fixture(scope="module")
def minenv(tmp_path_factory):
    """A venv that sees bpy, numpy and bpy's dependencies only (no scipy,
    no cholespy or cvxopt, no link to this checkout): symlinks in one folder that a
    .pth puts on sys.path."""
    root = tmp_path_factory.mktemp("minenv")
    subprocess.run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", "--without-pip",
                    str(root / "venv")], check=True, timeout=120)
    links = root / "links"
    links.mkdir()
    from packaging.requirements import Requirement

    wanted, todo = set(), ["bpy"]
    while todo:  # bpy's Requires-Dist closure for this Python, without extras
        name = todo.pop()
        key = name.lower().replace("-", "_")
        if key in wanted:
            continue
        wanted.add(key)
        for text in importlib.metadata.distribution(name).requires or []:
            req = Requirement(text)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                todo.append(req.name)
    assert not wanted & {"scipy", "cholespy", "cvxopt"}, wanted
    for key in sorted(wanted):
        dist = importlib.metadata.distribution(key)
        base = pathlib.Path(dist.locate_file(""))
        tops = {pathlib.PurePath(f).parts[0] for f in dist.files or []}
        for top in tops:
            if top in ("..", "__pycache__", "bin") or top.endswith(".pth"):
                continue
            src = base / top
            if src.exists() and not (links / top).exists():
                (links / top).symlink_to(src)
    site = next((root / "venv" / "lib").glob("python3.*")) / "site-packages"
    (site / "dmorph_minimal.pth").write_text(f"{links}\n")
    return root / "venv" / "bin" / "python", sorted(wanted)


def test_install_from_zip_into_a_clean_bpy(linux_zip, minenv, tmp_path):
    path, build_summary = linux_zip
    python, dists = minenv
    user = tmp_path / "user"
    user.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "BLENDER_", "VIRTUAL_ENV"))}
    env.update(BLENDER_USER_RESOURCES=str(user), PYTHONNOUSERSITE="1")
    report_path = tmp_path / "report.json"
    t = time.perf_counter()
    proc = subprocess.run([str(python), "-s", str(HERE / "install_child.py"), str(path), str(report_path)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t
    assert proc.returncode == 0, f"child failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    r = json.loads(report_path.read_text())
    if os.environ.get("DMORPH_SHOW_REPORT"):
        print(json.dumps(r, indent=1))
    print(f"\ninstall test: child {wall:.1f} s (install {r['seconds']['install']:.1f} s, rig "
          f"{r['seconds']['rig']:.1f} s, correspondence {r['seconds']['correspondence']:.1f} s); "
          f"zip build {build_summary['wall_seconds']:.1f} s; {path.name}")
    for stage in ("before", "import_bpy", "install", "rig", "correspondence", "command", "shipped"):
        assert "error" not in (r[stage] if isinstance(r[stage], dict) else {}), f"{stage}:\n{r[stage]['error']}"

    # The clean interpreter really had none of it.
    assert r["before"] == {"scipy": False, "cholespy": False, "cvxopt": False,
                           "deformation_morph": False}, r["before"]
    python_dir = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    assert r["python"].startswith(python_dir[len("python"):])

    inst = r["install"]
    assert inst["result"] == ["FINISHED"] and inst["enabled"]
    site = pathlib.Path(inst["site_packages"]).resolve()
    assert str(site).startswith(str(user.resolve()))
    assert site.parts[-4:] == (".local", "lib", python_dir, "site-packages")
    # scipy, cholespy and cvxopt come from the bundled wheels, extracted by Blender.
    assert pathlib.Path(inst["scipy_file"]).resolve().is_relative_to(site)
    assert pathlib.Path(inst["cholespy_file"]).resolve().is_relative_to(site)
    assert pathlib.Path(inst["cvxopt_file"]).resolve().is_relative_to(site)
    assert inst["scipy_version"] == "1.15.3"
    assert inst["backend"] == "cholespy" and inst["refactoring_backend"] == "cvxopt"
    assert pathlib.Path(inst["module_file"]).resolve().is_relative_to(user.resolve())
    # Only this Python's wheels were extracted.
    extracted = sorted(p.name for p in site.glob("*.dist-info"))
    assert extracted == ["cholespy-2.2.0.dist-info", "cvxopt-1.3.3.dist-info",
                         "scipy-1.15.3.dist-info"], extracted

    rig = r["rig"]
    assert rig["slider_add"] == ["FINISHED"] and rig["rig_build"] == ["FINISHED"]
    assert any(k.startswith("dmorph:") for k in rig["keys"]), rig["keys"]
    assert rig["moved_rel"] > 1e-2  # the slider moved the mesh ...
    assert rig["error_rel"] < 1e-5  # ... to where the morph core puts it

    corr = r["correspondence"]
    assert corr["finite"]
    assert corr["report"]["mean_distance_rel"] < 0.01, corr["report"]

    cmd = r["command"]
    assert cmd == {"exit": 0, "help_exit": 0, "bad_exit": 2, "out_matches": True}, cmd

    assert r["shipped"] == {"object_menu": True, "submenu": True, "license": True,
                            "develop_file": False, "develop_loaded": []}, r["shipped"]


def test_dev_enable_with_wheels_missing(tmp_path):
    """A fresh checkout has no wheels/ yet: enabling the extension from a dev
    repo (as tests/blender/conftest.py does, and as Blender's own
    addon_enable operator does, which also syncs wheels) must still work;
    Blender skips listed wheels whose files are absent."""
    repo = tmp_path / "repo"
    ext = repo / "deformation_morph"
    ext.mkdir(parents=True)
    for entry in REPO.iterdir():  # the checkout, minus wheels/
        if entry.name not in ("wheels", ".git") and not entry.name.startswith(".venv"):
            (ext / entry.name).symlink_to(entry)
    script = f"""
import os, sys, bpy, addon_utils
bpy.context.preferences.extensions.repos.new(name="dev", module="dev", custom_directory={str(repo)!r})
print("op", sorted(bpy.ops.preferences.addon_enable(module="bl_ext.dev.deformation_morph")))
import bl_ext.dev.deformation_morph as m
local = os.path.join(bpy.utils.user_resource('EXTENSIONS'), ".local")
print("enabled", "bl_ext.dev.deformation_morph" in {{a.module for a in bpy.context.preferences.addons}})
print("local", os.path.exists(local) and sorted(os.listdir(local)))
print("dmorph_ops", hasattr(bpy.types, "DMORPH_OT_rig_build"))
"""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if line.startswith(
        ("op ", "enabled ", "local ", "dmorph_ops ")))
    assert lines["op"] == "['FINISHED']", proc.stdout + proc.stderr
    assert lines["enabled"] == "True" and lines["dmorph_ops"] == "True", proc.stdout + proc.stderr
    assert lines["local"] == "False", lines  # nothing to extract, nothing extracted
