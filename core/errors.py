# SPDX-License-Identifier: GPL-3.0-or-later
"""The one error base of the extension.

Every problem a user can fix (a bad file, a mesh with another vertex count, a
missing marker, an option out of range) is an :class:`InputError`; the
message names the object or file and the problem. The command line catches
it once and exits with code 2; the operator base catches it once and
reports it. Module-specific errors (``MeshError``, ``MeshFileError``, ...)
subclass it, so callers may catch either.
"""

__all__ = ["InputError"]


class InputError(ValueError):
    """Input the user can fix; the message names the object or file and the problem."""
