# SPDX-License-Identifier: GPL-3.0-or-later
"""The one error base of the extension.

Every problem a user can fix (a bad file, a mesh with another vertex count, a
missing marker, an option out of range) is an :class:`InputError`; the
message names the object or file and the problem. The command line catches
it once and exits with code 2; the operator base catches it once and
reports it. Module-specific errors (``MeshError``, ``MeshFileError``, ...)
subclass it, so callers may catch either.
"""

__all__ = ["InputError", "MeshFileError"]


class InputError(ValueError):
    """Input the user can fix; the message names the object or file and the problem."""


class MeshFileError(InputError):
    """A mesh file that is missing, unreadable, damaged or not a mesh, or a
    mesh that cannot be written; the message names the file. Raised by
    :mod:`core.meshfile` and the format modules under it, so it lives here,
    below both."""
