# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender data to and from numpy, and nothing else.

``mesh`` (vertices, polygons, object transforms), ``shape_keys``,
``vertex_groups`` and ``compat`` (every API that differs between the
Blender versions we support). Arrays are float64 / int64 at this boundary;
the foreach paths inside use the RNA's own float32 / int32 so Blender copies
memory instead of converting element by element.
"""
