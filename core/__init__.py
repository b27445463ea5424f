# SPDX-License-Identifier: GPL-3.0-or-later
"""The method in plain numpy/scipy: arrays in, arrays out, no Blender.

One concept per module: ``mesh``, ``solve``, ``deformation``, ``reconstruct``,
``blend``, ``morph``, ``meshfile``. Importable from any Python.
"""
