# SPDX-License-Identifier: GPL-3.0-or-later
"""One module per mesh file format (OBJ, OFF, PLY, STL) and the bulk text
helpers they share. Read and write through :mod:`core.meshfile`."""
