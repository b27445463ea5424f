# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the extension zips with Blender's own extension CLI: per platform and
per Python, each carrying only the wheels it needs.

    python scripts/build_extension.py build                  # all zips -> dist/
    python scripts/build_extension.py build --platform linux-x64 --python 3.11 --out DIR
    python scripts/build_extension.py wheels [--platform P] [--refresh] [--write-manifest]
    python scripts/build_extension.py check                  # offline: manifest, files

Run it with the venv's Python (``make extension`` does): Blender's CLI,
``bpy/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py``, is found under
that interpreter's site-packages whatever the Blender version is.

Wheels come from ``requirements/wheels.txt`` and are downloaded with pip into
``wheels/`` (git-ignored) for every platform of ``PLATFORMS`` and every Python
of ``PYTHONS``. The manifest's ``wheels = [...]`` list must name exactly those
files: ``wheels --write-manifest`` writes it, every other command fails when
it disagrees or when a listed file is missing.

Why one zip per Python, not one zip with cp311 and cp313 wheels: Blender 4.2
(checked on bpy 4.2.0) extracts one wheel per package whatever its Python tag,
the one whose file name sorts last, so a zip with both installs the cp313
scipy and the cp312-abi3 cholespy into Python 3.11: scipy fails to import and
the process segfaults. Blender 5.0 picks by Python tag and would cope. So:

    <id>-<version>-py311-<platform>.zip   cp311 wheels, Blender 4.2 .. 5.1 (exclusive)
    <id>-<version>-py313-<platform>.zip   cp313/abi3 wheels, Blender 5.1 and later

Each is ``blender_ext.py build --split-platforms`` of a staging copy of the
source whose manifest lists that Python's wheels and that Blender range (the
source manifest keeps the full wheel list and is never changed by a build).
``--combined`` builds the single zip per platform (``blender_ext.py build
--split-platforms --source-dir .``) for Blender versions that filter wheels
by Python. Every zip is checked with ``blender_ext.py validate`` and by
listing its files.
"""

import argparse
import glob
import importlib.util
import json
import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import time
import tomllib
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = "blender_manifest.toml"
REQUIREMENTS = os.path.join("requirements", "wheels.txt")
WHEELS_DIR = "wheels"

# Blender platform -> the pip --platform tags to resolve wheels for, newest
# first (the first is the ceiling: a wheel for a newer glibc or macOS is never
# accepted). pip widens a macOS tag to older macOS versions itself, but takes
# a manylinux_2_Y tag literally, so every glibc from 2.28 down is listed.
#   linux: glibc 2.28, the VFX reference platform Blender 4.2+ builds on.
#   macOS: 11, Blender 4.2's stated minimum (11.2). Both are from blender.org's
#   requirements, not checked here. scipy 1.15.3 has no arm64 wheel older than
#   macOS 12, so on Apple Silicon the extension needs macOS 12 or newer.
PLATFORMS = {
    "linux-x64": tuple(f"manylinux_2_{y}_x86_64" for y in range(28, 16, -1)) + ("manylinux2014_x86_64",),
    "windows-x64": ("win_amd64",),
    "macos-x64": ("macosx_11_0_x86_64",),
    "macos-arm64": ("macosx_12_0_arm64",),
}
# CPython of Blender 4.2-5.0, and of Blender 5.1+.
PYTHONS = ("3.11", "3.13")
# The Blender releases built with each: (first, first not) as in the manifest.
BLENDER_FOR_PYTHON = {"3.11": ("4.2.0", "5.1.0"), "3.13": ("5.1.0", None)}

# Left out of every zip whatever [build] in the manifest says; checked on the
# zip listing so a change of the exclude patterns cannot ship them by mistake.
FORBIDDEN_PREFIXES = (
    "tests/", "benchmarks/", "scripts/", "docs/", "requirements/", ".venv", "dist/",
    "out/", ".git", ".pytest_cache/", ".ci/",
)
# develop.py enables a checkout (a repository in the preferences, a link to it):
# development only, and nothing shipped needs it.
FORBIDDEN_NAMES = ("Makefile", "dmorph", "pytest.ini", "WORKING-TOGETHER.md", ".gitignore",
                   "develop.py")
# The GPL asks for its text to go with every copy.
REQUIRED_FILES = ("__init__.py", MANIFEST, "LICENSE", "cli.py", "commands.py", "core/__init__.py")
# Everything else in a zip must be one of these: the exclude list is a deny
# list, so a new stray folder (benchmark output, a test mesh) would otherwise
# ship without anyone noticing.
ALLOWED_ROOT_FILES = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\.py|blender_manifest\.toml|LICENSE(\.[a-z]+)?")
ALLOWED_PACKAGE_SUFFIXES = (".py", ".json", ".toml", ".png", ".svg")


class BuildError(Exception):
    """A problem the user must fix; the message says what and where."""


def log(*args):
    print("build_extension:", *args, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------
# Blender's extension CLI

def find_blender_ext():
    """Path of ``blender_ext.py`` inside the bpy package of this interpreter.

    ``BLENDER_EXT_CLI`` overrides the search. The newest Blender version wins
    when a site-packages somehow holds several.
    """
    if os.environ.get("BLENDER_EXT_CLI"):
        return os.environ["BLENDER_EXT_CLI"]
    # Where this interpreter imports bpy from, too: a venv may see another's
    # site-packages through a .pth (site.addsitedir), which the rest do not list.
    spec = importlib.util.find_spec("bpy")
    bpy_root = ([os.path.dirname(os.path.dirname(spec.origin))]
                if spec is not None and spec.origin else [])
    roots = list(dict.fromkeys(
        [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages(),
         *bpy_root]))
    found = []
    for root in roots:
        found += glob.glob(os.path.join(root, "bpy", "*", "scripts", "addons_core", "bl_pkg", "cli",
                                        "blender_ext.py"))
    if not found:
        raise BuildError(
            f"Blender's extension CLI (bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py) is not under "
            f"{', '.join(roots)}: run this with the venv's Python ({sys.executable} has no bpy), e.g. make extension")

    def version(path):
        v = os.path.basename(path.split(os.sep + "scripts" + os.sep)[0])
        return tuple(int(x) for x in re.findall(r"\d+", v))

    return max(found, key=version)


def find_valid_tags(cli_path):
    """Blender's tag list next to the CLI (what ``blender --command extension`` passes)."""
    version_dir = cli_path.split(os.sep + "scripts" + os.sep)[0]
    path = os.path.join(version_dir, "scripts", "modules", "_bpy_internal", "extensions", "tags.py")
    return path if os.path.exists(path) else ""


def load_blender_ext(cli_path):
    """Import the CLI as a module, to reuse its wheel-name rules (stdlib only)."""
    spec = importlib.util.spec_from_file_location("_blender_ext", cli_path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_cli(cli_path, *args):
    """Run a ``blender_ext.py`` subcommand; BuildError with its output on failure."""
    proc = subprocess.run([sys.executable, cli_path, *args], capture_output=True, text=True)
    out = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0 or "FATAL_ERROR" in out or "\nERROR" in out:
        raise BuildError(f"blender_ext.py {' '.join(args)} failed (exit {proc.returncode}):\n{out}")
    return out


# ---------------------------------------------------------------------------
# Requirements, wheel names, the manifest

def read_requirements(repo=REPO):
    """``[(name, version, optional)]`` from requirements/wheels.txt."""
    path = os.path.join(repo, REQUIREMENTS)
    reqs = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            spec, _, comment = line.partition("#")
            spec = spec.strip()
            if not spec:
                continue
            m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([A-Za-z0-9_.+\-]+)", spec)
            if m is None:
                raise BuildError(f"{path}:{lineno}: expected NAME==VERSION (pinned), got {spec!r}")
            name = m.group(1)
            if normal_name(name) == "numpy":
                raise BuildError(f"{path}:{lineno}: numpy must never be bundled (Blender ships its own)")
            reqs.append((name, m.group(2), "optional" in comment))
    return reqs


def normal_name(name):
    """Distribution name as it appears in wheel filenames (PEP 427/503)."""
    return re.sub(r"[-_.]+", "_", name).lower()


def parse_wheel(filename):
    """``(name, version, python_tag, abi_tag, platform_tag)`` of a wheel filename."""
    parts = filename[:-len(".whl")].split("-")
    if not filename.endswith(".whl") or len(parts) not in (5, 6):
        raise BuildError(f"not a wheel filename: {filename}")
    return normal_name(parts[0]), parts[1], parts[-3], parts[-2], parts[-1]


def python_compatible(python_tag, abi_tag, python):
    """Whether CPython ``python`` ("3.13") loads a wheel with these tags, by
    the rule Blender's installer applies (exact cpXY, or abi3 from an older XY)."""
    want = tuple(int(x) for x in python.split("."))
    for tag in python_tag.split("."):
        m = re.fullmatch(r"cp(\d)(\d+)", tag)
        if m is None:
            continue
        have = (int(m.group(1)), int(m.group(2)))
        if have == want or ("abi3" in abi_tag.split(".") and have[0] == want[0] and have <= want):
            return True
    return False


def _glibc(tag):
    legacy = {"manylinux1": (2, 5), "manylinux2010": (2, 12), "manylinux2014": (2, 17)}
    for prefix, v in legacy.items():
        if tag.startswith(prefix + "_"):
            return v
    m = re.match(r"manylinux_(\d+)_(\d+)_", tag)
    return (int(m.group(1)), int(m.group(2))) if m else None


def _macos(tag):
    m = re.match(r"macosx_(\d+)_(\d+)_", tag)
    return (int(m.group(1)), int(m.group(2))) if m else None


def platform_compatible(bext, platform_tag, platform):
    """Whether a wheel platform tag (maybe compressed: ``a.b``) suits the
    Blender ``platform`` and is no newer than the pip target of PLATFORMS."""
    target = PLATFORMS[platform][0]
    for tag in platform_tag.split("."):
        if tag == "any":
            return True
        # Blender's own mapping (present in the 4.2 and 5.0 CLI alike).
        if not bext.blender_platform_compatible_with_wheel_platform(platform, tag):
            continue
        if target.startswith("manylinux"):
            v = _glibc(tag)
            if v is not None and v <= _glibc(target):
                return True
        elif target.startswith("macosx"):
            v = _macos(tag)
            if v is not None and v <= _macos(target):
                return True
        else:
            return True
    return False


def wheel_suits(bext, filename, name, version, platform, python):
    wname, wversion, py_tag, abi_tag, plat_tag = parse_wheel(filename)
    return (wname == normal_name(name) and wversion == version
            and python_compatible(py_tag, abi_tag, python)
            and platform_compatible(bext, plat_tag, platform))


def read_manifest(repo=REPO):
    path = os.path.join(repo, MANIFEST)
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def manifest_wheels(manifest):
    """Wheel filenames listed in the manifest (``./wheels/`` prefix removed)."""
    out = []
    for entry in manifest.get("wheels", []):
        if not entry.startswith(f"./{WHEELS_DIR}/"):
            raise BuildError(f"{MANIFEST}: wheel {entry!r} must be under ./{WHEELS_DIR}/")
        out.append(entry[len(f"./{WHEELS_DIR}/"):])
    return out


def format_wheels_block(filenames):
    lines = ["wheels = ["] + [f'  "./{WHEELS_DIR}/{f}",' for f in sorted(filenames)] + ["]"]
    return "\n".join(lines)


def write_manifest_wheels(filenames, repo=REPO):
    """Replace the top-level ``wheels = [...]`` of the manifest (or add it
    before the first table), leaving every other line as it is."""
    path = os.path.join(repo, MANIFEST)
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    block = format_wheels_block(filenames)
    pattern = re.compile(r"^wheels\s*=\s*\[.*?^\]", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text, count=1)
    else:
        m = re.search(r"^\[", text, re.M)
        at = m.start() if m else len(text)
        text = text[:at] + block + "\n\n" + text[at:]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    read_manifest(repo)  # still valid TOML


# ---------------------------------------------------------------------------
# Wheels

def pip_download(name, version, platform, python, dest):
    """Download the one wheel pip picks; its filename, or None when PyPI has none."""
    with tempfile.TemporaryDirectory(prefix="dmorph-wheel-") as tmp:
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
               "--no-deps", "--only-binary=:all:", "--implementation", "cp",
               *[f"--platform={tag}" for tag in PLATFORMS[platform]], "--python-version", python,
               "--dest", tmp, f"{name}=={version}"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        got = [f for f in os.listdir(tmp) if f.endswith(".whl")]
        if proc.returncode != 0 or not got:
            if "No matching distribution" in proc.stderr or "Could not find a version" in proc.stderr:
                return None
            raise BuildError(f"pip download {name}=={version} for {platform} / Python {python} failed "
                             f"(exit {proc.returncode}):\n{proc.stderr.strip()}")
        if len(got) != 1:
            raise BuildError(f"pip download {name}=={version} gave several wheels: {got}")
        os.makedirs(dest, exist_ok=True)
        shutil.move(os.path.join(tmp, got[0]), os.path.join(dest, got[0]))
        return got[0]


def resolve_wheels(bext, platforms, refresh=False, offline=False, repo=REPO):
    """The wheel files for every (platform, Python, requirement).

    A matching wheel already in ``wheels/`` is used as it is (no network);
    otherwise pip downloads it (``refresh`` always asks pip). Returns
    ``(files, missing_optional)`` with files a sorted list of filenames and
    missing_optional a list of ``(name, platform, python)`` left out.
    """
    dest = os.path.join(repo, WHEELS_DIR)
    present = sorted(f for f in os.listdir(dest) if f.endswith(".whl")) if os.path.isdir(dest) else []
    files, missing_optional = set(), []
    for name, version, optional in read_requirements(repo):
        for platform in platforms:
            for python in PYTHONS:
                have = [f for f in present if wheel_suits(bext, f, name, version, platform, python)]
                if len(have) > 1:
                    raise BuildError(f"{dest}: several wheels of {name}=={version} suit {platform} / Python "
                                     f"{python}: {have}; delete the stale ones")
                if have and not refresh:
                    files.add(have[0])
                    continue
                if offline:
                    raise BuildError(f"{dest}: no wheel of {name}=={version} for {platform} / Python {python}; "
                                     f"run: python scripts/build_extension.py wheels")
                log(f"pip download {name}=={version} for {platform} / Python {python}")
                got = pip_download(name, version, platform, python, dest)
                if got is None:
                    if not optional:
                        raise BuildError(f"PyPI has no wheel of {name}=={version} for {platform} / "
                                         f"Python {python}, and it is required (requirements/wheels.txt)")
                    log(f"note: no {name}=={version} wheel for {platform} / Python {python}: left out "
                        f"(optional)")
                    missing_optional.append((name, platform, python))
                    continue
                if not wheel_suits(bext, got, name, version, platform, python):
                    raise BuildError(f"pip picked {got} for {platform} / Python {python}, which this script "
                                     f"does not recognise as suitable; check PLATFORMS")
                files.add(got)
                present = sorted(set(present) | {got})
    return sorted(files), missing_optional


def wheels_for_platform(bext, filenames, platform):
    return sorted(f for f in filenames
                  if bext.blender_platform_compatible_with_wheel_platform_from_filepath(platform, f))


def check_manifest(bext, manifest, platforms, resolved, repo=REPO):
    """Fail loudly unless the manifest lists exactly the resolved wheels of
    ``platforms`` (and, for the full set, nothing else) and all exist."""
    if sorted(manifest.get("platforms", [])) != sorted(PLATFORMS):
        raise BuildError(f"{MANIFEST}: platforms = {manifest.get('platforms')} but this script builds "
                         f"{sorted(PLATFORMS)}; make them agree")
    listed = manifest_wheels(manifest)
    if any(normal_name(parse_wheel(f)[0]) == "numpy" for f in listed):
        raise BuildError(f"{MANIFEST}: lists a numpy wheel; Blender ships numpy, never bundle it")
    listed_here = sorted({f for p in platforms for f in wheels_for_platform(bext, listed, p)})
    extra = sorted(set(listed_here) - set(resolved))
    lacking = sorted(set(resolved) - set(listed_here))
    if extra or lacking:
        raise BuildError(
            f"{MANIFEST} is out of sync with {REQUIREMENTS}:\n"
            + "".join(f"  listed but not wanted: {f}\n" for f in extra)
            + "".join(f"  wanted but not listed: {f}\n" for f in lacking)
            + "fix: python scripts/build_extension.py wheels --write-manifest")
    missing = [f for f in listed_here if not os.path.isfile(os.path.join(repo, WHEELS_DIR, f))]
    if missing:
        raise BuildError("wheels listed in the manifest are missing from wheels/:\n"
                         + "".join(f"  {f}\n" for f in missing)
                         + "fix: python scripts/build_extension.py wheels")
    return listed_here


# ---------------------------------------------------------------------------
# Build and check

def zip_name(manifest, platform, python=None):
    """``deformation_morph-0.1.0-py311-linux_x64.zip`` (without ``python``:
    the combined layout, ``deformation_morph-0.1.0-linux_x64.zip``)."""
    stem = f"{manifest['id']}-{manifest['version']}"
    if python:
        stem += "-py" + python.replace(".", "")
    return f"{stem}-{platform.replace('-', '_')}.zip"


def _semver(text):
    return tuple(int(x) for x in text.split("."))


def blender_range(manifest, python):
    """``(blender_version_min, blender_version_max or None)`` for a zip that
    carries only ``python``'s wheels: the manifest's range narrowed to the
    Blender releases built with that CPython."""
    lo, hi = BLENDER_FOR_PYTHON[python]
    lo = max(manifest["blender_version_min"], lo, key=_semver)
    if manifest.get("blender_version_max"):
        hi = min(manifest["blender_version_max"], hi, key=_semver) if hi else manifest["blender_version_max"]
    if hi is not None and _semver(lo) >= _semver(hi):
        raise BuildError(f"{MANIFEST}: Blender {manifest['blender_version_min']}"
                         f"..{manifest.get('blender_version_max', '')} has no release with Python {python}")
    return lo, hi


def rewrite_manifest(text, platforms, wheels, version_min=None, version_max=None):
    """The manifest text with ``platforms`` and ``wheels`` replaced and, when
    given, the Blender version range; every other line kept."""
    def sub(pattern, repl, text, what):
        new, n = re.subn(pattern, lambda _: repl, text, count=1, flags=re.S | re.M)
        if n != 1:
            raise BuildError(f"{MANIFEST}: cannot find the top-level {what} to rewrite")
        return new

    text = sub(r"^platforms\s*=\s*\[.*?\]", "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]",
               text, "platforms")
    text = sub(r"^wheels\s*=\s*\[.*?^\]", format_wheels_block(wheels), text, "wheels")
    if version_min:
        text = sub(r'^blender_version_min\s*=\s*"[^"]*"', f'blender_version_min = "{version_min}"', text,
                   "blender_version_min")
    if version_max:
        if re.search(r"^blender_version_max\s*=", text, re.M):
            text = sub(r'^blender_version_max\s*=\s*"[^"]*"', f'blender_version_max = "{version_max}"', text,
                       "blender_version_max")
        else:
            text = sub(r'^(blender_version_min\s*=\s*"[^"]*")',
                       f'{re.search(r"^blender_version_min.*$", text, re.M).group(0)}\n'
                       f'blender_version_max = "{version_max}"', text, "blender_version_min")
    return text


def stage_source(repo, dest, manifest_text, wheels):
    """A copy of the source to build a variant from: ``manifest_text`` as its
    manifest and only ``wheels`` in wheels/ (hard links, or copies). The
    manifest's [build] excludes still decide what goes in the zip."""
    skip = {".git", WHEELS_DIR, "dist", "out", ".pytest_cache", MANIFEST}

    def ignore(directory, names):
        if os.path.samefile(directory, repo):
            return [n for n in names if n in skip or n.startswith(".venv")]
        return [n for n in names if n == "__pycache__"]

    shutil.copytree(repo, dest, ignore=ignore, symlinks=True)
    os.makedirs(os.path.join(dest, WHEELS_DIR))
    for f in wheels:
        src, dst = os.path.join(repo, WHEELS_DIR, f), os.path.join(dest, WHEELS_DIR, f)
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)
    with open(os.path.join(dest, MANIFEST), "w", encoding="utf-8") as fh:
        fh.write(manifest_text)


def check_zip(path, platform, expected_wheels, version_min, version_max):
    """Fail unless the zip holds the add-on, exactly the wanted wheels, the
    wanted Blender range, and none of the development files."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read(MANIFEST).decode("utf-8"))
    generated = manifest["build"]["generated"]
    problems = []
    for n in names:
        if n.startswith(FORBIDDEN_PREFIXES) or n in FORBIDDEN_NAMES or "__pycache__" in n or n.endswith(".pyc"):
            problems.append(f"development file in the zip: {n}")
    for n in REQUIRED_FILES:
        if n not in names:
            problems.append(f"missing from the zip: {n}")
    packages = {n.rsplit("/", 1)[0] for n in names if n.endswith("/__init__.py")}
    for n in names:
        folder, _, base = n.rpartition("/")
        if n.endswith("/"):
            continue
        if not folder:
            ok = ALLOWED_ROOT_FILES.fullmatch(base) is not None
        elif folder == WHEELS_DIR:
            ok = base.endswith(".whl")
        else:
            ok = folder in packages and base.endswith(ALLOWED_PACKAGE_SUFFIXES)
        if not ok:
            problems.append(f"unexpected file in the zip (not add-on code; exclude it in [build] or "
                            f"allow it in scripts/build_extension.py): {n}")
    wheels = sorted(n[len(WHEELS_DIR) + 1:] for n in names if n.startswith(WHEELS_DIR + "/"))
    if wheels != sorted(expected_wheels):
        problems.append(f"wheels in the zip {wheels} != wanted for {platform} {sorted(expected_wheels)}")
    if any(normal_name(parse_wheel(w)[0]) == "numpy" for w in wheels):
        problems.append("a numpy wheel is in the zip")
    if generated.get("platforms") != [platform]:
        problems.append(f"[build.generated] platforms = {generated.get('platforms')}, expected [{platform!r}]")
    if manifest.get("blender_version_min") != version_min or manifest.get("blender_version_max") != version_max:
        problems.append(f"Blender range {manifest.get('blender_version_min')}..{manifest.get('blender_version_max')}"
                        f" != wanted {version_min}..{version_max}")
    if problems:
        raise BuildError(f"{path}:\n" + "".join(f"  {p}\n" for p in problems))
    return names


def uncommitted_files(repo, names):
    """Those of ``names`` (zip paths) that git reports as modified or
    untracked in ``repo``; empty when git is unavailable."""
    try:
        proc = subprocess.run(["git", "-C", repo, "status", "--porcelain", "--untracked-files=all"],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return []
    if proc.returncode != 0:
        return []
    dirty = {line[3:].split(" -> ")[-1].strip('"') for line in proc.stdout.splitlines()}
    return sorted(n for n in names if n in dirty)


def build(platforms=None, pythons=None, out=None, offline=False, combined=False, repo=REPO, report=None):
    """Build, validate and check the zips; returns a summary dict.

    By default one zip per platform and per Python (``pythons``, default
    PYTHONS), each holding only that Python's wheels and the Blender range
    built with it. ``combined`` builds one zip per platform with every
    Python's wheels instead (see the module docstring for why that is not
    the default).
    """
    t0 = time.perf_counter()
    platforms = sorted(platforms or PLATFORMS)
    pythons = sorted(pythons or PYTHONS)
    unknown = (set(platforms) - set(PLATFORMS)) | (set(pythons) - set(PYTHONS))
    if unknown:
        raise BuildError(f"unknown platform(s)/Python(s) {sorted(unknown)}; known: {sorted(PLATFORMS)}, "
                         f"{list(PYTHONS)}")
    out = os.path.abspath(out or os.path.join(repo, "dist"))
    cli = find_blender_ext()
    tags = find_valid_tags(cli)
    bext = load_blender_ext(cli)
    manifest = read_manifest(repo)
    with open(os.path.join(repo, MANIFEST), encoding="utf-8") as fh:
        manifest_text = fh.read()

    t_wheels = time.perf_counter()
    resolved, missing_optional = resolve_wheels(bext, platforms, offline=offline, repo=repo)
    t_wheels = time.perf_counter() - t_wheels
    listed = check_manifest(bext, manifest, platforms, resolved, repo)

    os.makedirs(out, exist_ok=True)
    tag_args = [f"--valid-tags={tags}"] if tags else []
    run_cli(cli, "validate", *tag_args, repo)

    # (python or None, wheels, blender min, blender max) per variant.
    if combined:
        log("warning: --combined zips carry cp311 and cp313 wheels; Blender 4.2.0 installs the cp313 ones "
            "into Python 3.11 (broken scipy, segfault). Use them only for Blender versions that filter "
            "wheels by Python (5.0 does).")
        variants = [(None, listed, manifest["blender_version_min"], manifest.get("blender_version_max"))]
    else:
        variants = []
        for python in pythons:
            wheels = [f for f in listed if python_compatible(*parse_wheel(f)[2:4], python)]
            variants.append((python, wheels, *blender_range(manifest, python)))

    t_build = time.perf_counter()
    zips = {}
    for python, wheels, vmin, vmax in variants:
        names = {p: os.path.join(out, zip_name(manifest, p, python)) for p in platforms}
        for stale in names.values():  # a stale zip must never pass for a fresh one
            if os.path.exists(stale):
                os.remove(stale)
        if combined and platforms == sorted(PLATFORMS):
            # The plain `blender_ext.py build --split-platforms --source-dir .`.
            run_cli(cli, "build", "--split-platforms", "--source-dir", repo, "--output-dir", out, *tag_args)
        else:
            text = rewrite_manifest(manifest_text, platforms, wheels,
                                    vmin if python else None, vmax if python else None)
            with tempfile.TemporaryDirectory(prefix="dmorph-stage-") as tmp:
                stage = os.path.join(tmp, manifest["id"])
                stage_source(repo, stage, text, wheels)
                # With --split-platforms the platform goes before ".zip".
                target = os.path.join(out, zip_name(manifest, "x", python)[:-len("-x.zip")] + ".zip")
                run_cli(cli, "build", "--split-platforms", "--source-dir", stage,
                        "--output-filepath", target, *tag_args)
        for p, path in names.items():
            if not os.path.isfile(path):
                raise BuildError(f"blender_ext.py build did not write {path}")
            run_cli(cli, "validate", *tag_args, path)
            expected = wheels_for_platform(bext, wheels, p)
            files = check_zip(path, p, expected, vmin, vmax)
            zips[os.path.basename(path)] = {
                "path": path, "platform": p, "python": python or "+".join(PYTHONS),
                "blender": f"{vmin}..{vmax or ''}", "bytes": os.path.getsize(path), "files": len(files),
                "wheels": expected}
    t_build = time.perf_counter() - t_build
    uncommitted = uncommitted_files(repo, {n for z in zips.values() for n in zipfile.ZipFile(z["path"]).namelist()})
    if uncommitted:
        log(f"note: {len(uncommitted)} file(s) in the zips are not committed (a release should be built "
            f"from a clean checkout): " + ", ".join(uncommitted[:8]) + (" ..." if len(uncommitted) > 8 else ""))

    summary = {
        "uncommitted": uncommitted,
        "blender_ext": cli,
        "platforms": platforms,
        "combined": combined,
        "zips": zips,
        "missing_optional": [list(m) for m in missing_optional],
        "seconds_wheels": round(t_wheels, 2),
        "seconds_build": round(t_build, 2),
        "seconds_total": round(time.perf_counter() - t0, 2),
    }
    if report:
        with open(report, "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2)
    return summary


def print_summary(summary):
    print(f"{'zip':<52} {'Blender':<14} {'MB':>6}  wheels")
    for name, z in summary["zips"].items():
        print(f"{name:<52} {z['blender']:<14} {z['bytes'] / 1e6:6.2f}  "
              + ", ".join(w.split("-")[0] + "-" + w.split("-")[2] for w in z["wheels"]))
    for name, p, py in summary["missing_optional"]:
        print(f"note: {name} has no wheel for {p} / Python {py}; the solver falls back to scipy there")
    print(f"wheels {summary['seconds_wheels']:.1f} s, build+validate {summary['seconds_build']:.1f} s, "
          f"total {summary['seconds_total']:.1f} s")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="build_extension.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build, validate and check the zips")
    b.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                   help="only this platform (repeatable); default all")
    b.add_argument("--python", action="append", choices=list(PYTHONS),
                   help="only the zips for this Python (repeatable); default all")
    b.add_argument("--combined", action="store_true",
                   help="one zip per platform with the wheels of every Python (breaks Blender 4.2.0, "
                        "see the module docstring)")
    b.add_argument("--out", default=None, help="output folder (default dist/)")
    b.add_argument("--offline", action="store_true", help="never call pip; fail if a wheel is missing")
    b.add_argument("--report", default=None, help="write a JSON summary here")
    w = sub.add_parser("wheels", help="download the wheels and check the manifest lists them")
    w.add_argument("--platform", action="append", choices=sorted(PLATFORMS))
    w.add_argument("--refresh", action="store_true", help="ask pip even for wheels already present")
    w.add_argument("--write-manifest", action="store_true",
                   help="write the manifest's wheels list (all platforms only)")
    sub.add_parser("check", help="offline: the manifest lists exactly the wanted wheels and they exist")
    args = parser.parse_args(argv)
    try:
        if args.command == "build":
            print_summary(build(args.platform, args.python, args.out, args.offline, args.combined,
                                report=args.report))
        else:
            bext = load_blender_ext(find_blender_ext())
            platforms = sorted((getattr(args, "platform", None) or PLATFORMS))
            offline = args.command == "check"
            resolved, missing = resolve_wheels(bext, platforms, refresh=getattr(args, "refresh", False),
                                               offline=offline)
            if getattr(args, "write_manifest", False):
                if platforms != sorted(PLATFORMS):
                    raise BuildError("--write-manifest needs all platforms (no --platform)")
                write_manifest_wheels(resolved)
                log(f"wrote {len(resolved)} wheels to {MANIFEST}")
            check_manifest(bext, read_manifest(), platforms, resolved)
            for f in resolved:
                print(f)
            for name, p, py in missing:
                print(f"note: no {name} wheel for {p} / Python {py}", file=sys.stderr)
    except BuildError as exc:
        print(f"build_extension: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
