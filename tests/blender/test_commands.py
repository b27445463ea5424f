# SPDX-License-Identifier: GPL-3.0-or-later
"""``blender --command dmorph VERB ...``: the command registration.

The bpy module never parses ``--command`` (only a real ``blender`` binary
does), so these check what can be checked here: that the command is handed
to Blender and taken back, and that the callback Blender would call runs the
verbs with their exit codes.
"""

import bpy
import numpy as np
import pytest

from deformation_morph.core import meshfile, primitives


@pytest.fixture
def commands(ext):
    module = ext.commands
    registered_by_extension = module._handle is not None
    yield module
    # Leave it as the extension had it.
    if registered_by_extension:
        module.register()
    else:
        module.unregister()


def duplicate_warning(capfd):
    """Register a probe under the same id: Blender warns when the id is taken."""
    capfd.readouterr()
    probe = bpy.utils.register_cli_command("dmorph", lambda argv: 0)
    bpy.utils.unregister_cli_command(probe)
    captured = capfd.readouterr()
    return 'duplicate command "dmorph"' in captured.out + captured.err


def test_enabling_the_extension_registers_the_command(ext, capfd):
    if "commands" not in getattr(ext, "_MODULE_NAMES", ()):
        pytest.skip("the extension's __init__ does not register the commands module yet")
    module = ext.commands
    assert module._handle is not None
    assert duplicate_warning(capfd)


def test_register_then_unregister(commands, capfd):
    commands.unregister()
    assert not duplicate_warning(capfd)  # the id is free
    commands.register()
    handle = commands._handle
    assert handle is not None
    assert duplicate_warning(capfd)  # now it is ours
    commands.register()  # a second register is a no-op, not a duplicate
    assert commands._handle is handle
    commands.unregister()
    assert commands._handle is None
    assert not duplicate_warning(capfd)
    with pytest.raises(ValueError, match="already been removed"):
        bpy.utils.unregister_cli_command(handle)


def test_callback_runs_a_verb(commands, tmp_path):
    V, F = primitives.icosphere(level=1)
    meshfile.write_mesh(tmp_path / "t.obj", V, F)
    meshfile.write_mesh(tmp_path / "m.obj", V * [1.5, 1.0, 0.7], F)
    out = tmp_path / "out.obj"
    code = commands.execute(["morph", str(tmp_path / "t.obj"), str(tmp_path / "m.obj"),
                             "--weights", "0.5", "--out", str(out)])
    assert code == 0
    # A global weight blends the (exact) edges linearly, so the morph of a
    # linear map is the halfway linear map.
    assert np.allclose(meshfile.read_mesh(out).V, V * [1.25, 1.0, 0.85], atol=1e-5)


def test_callback_exit_codes(commands, tmp_path, capsys):
    assert commands.execute(["--help"]) == 0
    assert "morph" in capsys.readouterr().out
    assert commands.execute(["no-such-verb"]) == 2  # argparse usage error, not a traceback
    assert commands.execute(["morph", str(tmp_path / "missing.obj"), str(tmp_path / "missing.obj"),
                             "--weights", "1", "--out", str(tmp_path / "o.obj")]) == 2
    err = capsys.readouterr().err
    assert "missing.obj" in err


def test_callback_takes_any_sequence(commands):
    # Blender passes a list; a tuple must work the same.
    assert commands.execute(("--help",)) == 0
