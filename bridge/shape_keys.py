# SPDX-License-Identifier: GPL-3.0-or-later
"""Shape keys to and from numpy, through ``ShapeKey.points`` (memcpy speed)."""

import numpy as np

from .mesh import read_vertices

__all__ = ["BASIS_NAME", "key_blocks", "reference_key", "basis_name", "ensure_basis", "read_key",
           "read_rest", "write_key", "remove_keys", "key_names"]

BASIS_NAME = "Basis"  # the reference key ensure_basis makes


def key_blocks(ob):
    """The shape keys of a mesh object, or an empty tuple when it has none."""
    keys = ob.data.shape_keys
    return keys.key_blocks if keys is not None else ()


def key_names(ob):
    """Names of the object's shape keys, in order."""
    return [kb.name for kb in key_blocks(ob)]


def reference_key(ob):
    """The Basis (reference) key, or None."""
    keys = ob.data.shape_keys
    return keys.reference_key if keys is not None else None


def basis_name(ob):
    """The name of the object's reference key, or of the one :func:`ensure_basis`
    makes when it has none: a key of this name written would be its rest shape."""
    basis = reference_key(ob)
    return BASIS_NAME if basis is None else basis.name


def ensure_basis(ob):
    """The reference key, made from the mesh vertices if the object has no keys."""
    basis = reference_key(ob)
    if basis is None:
        basis = ob.shape_key_add(name=BASIS_NAME, from_mix=False)
    return basis


def _block(ob, name):
    block = key_blocks(ob).get(name) if key_blocks(ob) else None
    if block is None:
        raise KeyError(f"'{ob.name}' has no shape key '{name}'")
    return block


def read_key(ob, name):
    """Positions stored in a shape key (absolute, in the object's frame).

    Returns
    -------
    (n, 3) float64 array
    """
    block = _block(ob, name)
    n = len(ob.data.vertices)
    co = np.empty(3 * n, dtype=np.float32)
    block.points.foreach_get("co", co)
    return co.reshape(n, 3).astype(np.float64)


def read_rest(ob):
    """The rest shape: the Basis key's positions, or the mesh's vertices when
    the object has no keys.

    Returns
    -------
    (n, 3) float64 array
    """
    basis = reference_key(ob)
    if basis is None:
        return read_vertices(ob)
    return read_key(ob, basis.name)


def write_key(ob, name, V, relative_key=None, basis=False):
    """Create or overwrite a shape key with the positions ``V``.

    A new key starts at value 0; an existing key keeps its value. The
    reference key (the rest shape) is written only when ``basis`` says so:
    a result that takes its name by accident (an object with no keys yet and
    a key to write called "Basis") raises instead of replacing the rest.

    Parameters
    ----------
    ob : bpy.types.Object
        A mesh object; a Basis is made first if it has no shape keys.
    name : str
    V : (n, 3) float array
        Absolute positions in the object's local frame.
    relative_key : bpy.types.ShapeKey, optional
        What the key is relative to; the Basis by default.
    basis : bool
        Write the reference key when ``name`` is its name.

    Returns
    -------
    bpy.types.ShapeKey

    Raises
    ------
    ValueError
        ``name`` is the reference key's and ``basis`` is false (callers check
        the name first, :func:`basis_name`, and tell the user).
    """
    V = np.asarray(V, dtype=np.float32)
    n = len(ob.data.vertices)
    if V.shape != (n, 3):
        raise ValueError(f"'{ob.name}' has {n} vertices, got key positions of shape {V.shape}")
    if name == basis_name(ob) and not basis:
        raise ValueError(f"'{ob.name}': '{name}' is its Basis, the rest shape: not overwritten")
    reference = ensure_basis(ob)
    block = key_blocks(ob).get(name)
    if block is None:
        block = ob.shape_key_add(name=name, from_mix=False)
        # New keys can start at value 1 (Blender 5.0); a new key should not
        # change the shape until someone turns it up.
        block.value = 0.0
    if block != reference:
        block.relative_key = relative_key or reference
    block.points.foreach_set("co", V.ravel())
    ob.data.update()
    return block


def remove_keys(ob, predicate):
    """Remove every shape key whose name satisfies ``predicate(name)``, and
    the drivers on it. The reference key is never removed.

    Returns
    -------
    list of str
        Names of the removed keys.
    """
    keys = ob.data.shape_keys
    if keys is None:
        return []
    basis = keys.reference_key
    doomed = [kb.name for kb in keys.key_blocks if kb != basis and predicate(kb.name)]
    anim = keys.animation_data
    for name in doomed:
        if anim is not None:
            prefix = f'key_blocks["{name}"].'
            for fc in [fc for fc in anim.drivers if fc.data_path.startswith(prefix)]:
                anim.drivers.remove(fc)
        ob.shape_key_remove(keys.key_blocks[name])
    return doomed
