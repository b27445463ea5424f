# SPDX-License-Identifier: GPL-3.0-or-later
"""Blend unified models through their deformation matrices (eq. 1-3) and
write the reconstructed mesh: the ``morph`` verb's workflow on mesh files.

(In Blender the same morph is played by the rig's shape keys,
:mod:`services.rig`.)
"""

import time
from dataclasses import dataclass

import numpy as np

from ..core.checks import Number, check_numbers
from ..core.errors import InputError
from ..core.morph import morph
from . import meshfiles

__all__ = ["MorphOptions", "parse_weights", "morph_files"]


@dataclass(frozen=True)
class MorphOptions:
    """How models are blended.

    Attributes
    ----------
    method : {"normal", "smooth"}
        The deformation matrices: Sumner's exact closed form or the
        smoothness-regularised eq. 1.
    smoothness : float
        ``w_s`` of eq. 1.
    normalize : bool
        Compare shapes in the unit-cube frame (:func:`core.blend.normalization`).
    up : {"X", "Y", "Z"}
        Up axis of that frame.
    """

    method: str = "normal"
    smoothness: float = 1.0
    normalize: bool = False
    up: str = "Z"

    def check(self, name=str):
        """The options, or :class:`InputError` naming the bad one as ``name(field)`` gives it."""
        if self.method not in ("normal", "smooth"):
            raise InputError(f"{name('method')} must be 'normal' or 'smooth', got {self.method!r}")
        if self.up not in ("X", "Y", "Z"):
            raise InputError(f"{name('up')} must be X, Y or Z, got {self.up!r}")
        return check_numbers(self, {"smoothness": Number(low=0, low_open=True)}, name)


def parse_weights(text, count):
    """'0.2,0.8' -> (count,) float64 array; the count must match the models."""
    try:
        weights = np.array([float(w) for w in text.split(",")])
    except ValueError:
        raise InputError(f"--weights {text!r}: not a comma-separated list of numbers") from None
    if len(weights) != count:
        raise InputError(f"--weights has {len(weights)} values for {count} models")
    if not np.all(np.isfinite(weights)):
        raise InputError(f"--weights {text!r}: weights must be finite")
    return weights


def morph_files(template_spec, model_specs, weights, out, options=MorphOptions(), axes=None):
    """Morph the unified models of a template file with ``weights`` into ``out``.

    ``axes`` (:class:`core.axes.FileAxes`) is the mesh files' frame: they are
    read into Blender's (Z up, where ``options.up`` points after it) and the
    result written back into it.

    Returns
    -------
    dict
        ``out``, ``vertices``, ``triangles``, ``weights``, ``method``,
        ``normalize``, ``seconds``.
    """
    start = time.perf_counter()
    options = options.check()
    meshfiles.check_output(out)
    template, F = meshfiles.load_checked(template_spec, axes)
    models = np.stack([meshfiles.load_unified(spec, template, F, template_spec, axes=axes)
                       for spec in model_specs])
    method_options = {"w_s": options.smoothness} if options.method == "smooth" else {}
    X = morph(template.V, F, models, np.asarray(weights, dtype=np.float64), method=options.method,
              normalize=options.normalize, up=options.up, **method_options)
    meshfiles.save_mesh(out, X, template, axes)
    return {"out": out, "vertices": len(X), "triangles": len(F),
            "weights": np.asarray(weights, dtype=float).tolist(), "method": options.method,
            "normalize": options.normalize, "seconds": round(time.perf_counter() - start, 4)}
