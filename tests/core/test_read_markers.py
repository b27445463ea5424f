# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker files (core.correspond.read_markers): a line that starts with a
number is a pair of non-negative whole numbers, or an error naming the file
and the line (issue 12, item 9: '-41 541' was read as (41, 541) and
'11 -541' dropped without a word)."""

import subprocess
import sys

import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.correspond import read_markers
from deformation_morph.core.mesh import MeshError
from deformation_morph.core.primitives import CAT, creature
from dmtest import REPO


@pytest.mark.parametrize("body, line, problem", [
    ("1 2\n-41 541\n", 3, "negative vertex index -41"),
    ("1 2\n11 -541\n", 3, "negative vertex index -541"),
    ("  - \"7:-8\"\n", 2, "negative vertex index -8"),
    ("1 2\n3 4 5\n", 3, "3 values, not a pair"),
    ("1 2\n3\n", 3, "1 number, not a pair"),
    ("1 2\n12.5 3\n", 3, "'12.5' is not a whole number"),
    ("1 2\n12 abc\n", 3, "'abc' is not a whole number"),
    ("1 2\n4, 1e3\n", 3, "'1e3' is not a whole number"),
    ("1 2\n\"5:6\n", 3, "'\"5' is not a whole number"),
])
def test_malformed_marker_lines_name_file_and_line(tmp_path, body, line, problem):
    path = tmp_path / "pairs.txt"
    path.write_text("# template target\n" + body)
    with pytest.raises(MeshError) as info:
        read_markers(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {line}: "), message
    assert problem in message, message


def test_lines_without_numbers_are_skipped_and_pairs_read(tmp_path):
    path = tmp_path / "m.yml"
    path.write_text("source:\n  reference: a.obj\n  poses:\n    - 001.obj\n    - poses/b.obj\n"
                    "markers:\n  - \"12:345\"  # nose\n  - '7:8'\n  - 0, 9\n  - +3 4\n")
    assert read_markers(path).tolist() == [[12, 345], [7, 8], [0, 9], [3, 4]]


def test_the_correspond_verb_refuses_a_negative_marker_with_exit_2(tmp_path):
    V, F = creature(CAT, resolution=0)
    meshfile.write_mesh(tmp_path / "cat.obj", V, F)
    (tmp_path / "pairs.txt").write_text("0 0\n5 5\n-41 9\n20 20\n")
    r = subprocess.run([sys.executable, "-m", "deformation_morph.cli", "correspond",
                        str(tmp_path / "cat.obj"), str(tmp_path / "cat.obj"), "--markers",
                        str(tmp_path / "pairs.txt"), "--out", str(tmp_path / "out.obj")],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2, r.stderr
    assert "pairs.txt: line 3: " in r.stderr and "negative vertex index -41" in r.stderr
    assert not (tmp_path / "out.obj").exists()
