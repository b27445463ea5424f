# SPDX-License-Identifier: GPL-3.0-or-later
"""The workflows, one module per capability, that the operators, the verbs
and the panels all stand on: read and check the inputs, run the method
(:mod:`core`), write the results, with Blender data reached through
:mod:`bridge`. No ``bpy.types`` classes here (they are :mod:`properties`,
:mod:`operators` and :mod:`panels`).

A capability's options are one object (``CorrespondOptions``,
``AnalysisOptions``, ``RenderOptions``, ``DriveOptions``, ``MorphOptions``)
that the verb builds from its arguments and the operator from its settings,
so their checks cannot drift. Where a capability runs on mesh files too,
its module is free of Blender (``correspond``, ``analysis``, ``morph``,
``meshfiles``) and its scene side is a module of its own
(``correspond_scene``, ``analysis_scene``).
"""
