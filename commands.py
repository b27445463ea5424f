# SPDX-License-Identifier: GPL-3.0-or-later
"""The headless verbs inside a real Blender:
``blender --background --command dmorph VERB ...``.

``register()`` hands Blender one command, ``dmorph``, whose callback runs the
same dispatcher as the ``./dmorph`` wrapper (``cli.main``), so both take the
same arguments and give the same exit codes (0 done, 2 bad input, 1 failure).
Blender only runs commands of extensions that are installed and enabled.
"""

COMMAND = "dmorph"

_handle = None


def execute(argv):
    """Blender's callback: ``argv`` is every argument after ``--command dmorph``.

    Returns the exit code. argparse ends ``--help`` and usage errors with
    SystemExit; that is turned into its code here so Blender exits with it
    instead of printing a traceback.
    """
    from .cli import main

    try:
        return int(main(list(argv)) or 0)
    except SystemExit as exc:
        code = exc.code
        if code is None:
            return 0
        if isinstance(code, int):
            return code
        print(code)  # argparse passes ints; anything else is a message
        return 1


def register():
    global _handle
    import bpy

    if _handle is None:
        _handle = bpy.utils.register_cli_command(COMMAND, execute)


def unregister():
    global _handle
    import bpy

    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None
