# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's application handlers of the extension: the live wrap watches
every depsgraph update for changed marker pairs (:mod:`services.live_wrap`).

``persistent``: the handler stays through file loads (Blender drops the
others), and the held wraps of the old file are dropped on load.
"""

import bpy
from bpy.app.handlers import persistent

__all__ = ["register", "unregister"]


@persistent
def _depsgraph_updated(scene, depsgraph):
    from .services import live_wrap

    live_wrap.after_depsgraph_update(scene, depsgraph)


@persistent
def _file_loaded(_path):
    from .services import live_wrap

    live_wrap.forget()


_HANDLERS = ((bpy.app.handlers.depsgraph_update_post, _depsgraph_updated),
             (bpy.app.handlers.load_post, _file_loaded))


def register():
    for handlers, handler in _HANDLERS:
        if handler not in handlers:
            handlers.append(handler)


def unregister():
    for handlers, handler in _HANDLERS:
        if handler in handlers:
            handlers.remove(handler)
