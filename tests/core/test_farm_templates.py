# SPDX-License-Identifier: GPL-3.0-or-later
"""The farm job's templates without Blender: they are made where bpy cannot
be imported, Open Job Description's own parser accepts the template, and its
chunk range splits frames as the Flamenco script's loop does
(``services.farm_templates.chunks``). Rendering them is
tests/blender/test_farm_job.py."""

import json
import subprocess
import sys
import textwrap

import pytest

from deformation_morph.services import farm_templates
from dmtest import REPO


def test_made_with_blender_blocked():
    script = textwrap.dedent("""
        import sys
        for name in ("bpy", "bmesh", "mathutils"):
            sys.modules[name] = None
        import deformation_morph.services.farm_templates as t
        t.openjd_template("job", "Scene", "cat.blend", "cat.mp4", (1, 4), 2, 24)
        t.flamenco_job_type("Scene", "cat.mp4", (1, 4), 2, 24)
        print("made")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and "made" in done.stdout, done.stderr


def test_openjd_accepts_the_template_and_its_chunks_are_the_loops(tmp_path):
    model = pytest.importorskip("openjd.model", reason="openjd-cli is not installed "
                                                       "(requirements/bench.txt)")
    template = farm_templates.openjd_template("dmorph render cat", "Scene", "cat.blend",
                                              "cat.mp4", (1, 48), 8, 24)
    path = tmp_path / "template.json"
    path.write_text(json.dumps(template))
    done = subprocess.run([sys.executable, "-m", "openjd", "check", path], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "passes validation" in done.stdout, done.stdout + done.stderr
    render, assemble = template["steps"]
    assert assemble["dependencies"] == [{"dependsOn": render["name"]}]
    [chunk] = render["parameterSpace"]["taskParameterDefinitions"]
    for first, last, size in [(1, 48, 8), (1, 4, 2), (1, 5, 2), (7, 7, 3), (-3, 2, 4),
                              (10, 12, 100)]:
        expression = (chunk["range"].replace("{{Param.FrameStart}}", str(first))
                      .replace("{{Param.FrameEnd}}", str(last))
                      .replace("{{Param.ChunkSize}}", str(size)))
        starts = list(model.IntRangeExpr.from_str(expression))
        expected = farm_templates.chunks(first, last, size)
        assert starts == [start for start, _ in expected]
        # Every frame once, in order.
        assert [f for a, b in expected for f in range(a, b + 1)] == list(range(first, last + 1))
