# SPDX-License-Identifier: GPL-3.0-or-later
"""Part-aware morphs: pose and shape apart (eq. 8), the per-triangle
rotation-aware mode, size, merging, and the sampler a rig needs.

All of it produces per-triangle 3x3 matrices relative to the template; one
reconstruction (:func:`core.reconstruct.reconstructor_for`) turns them into
vertices: ``X = solve(Q @ E_template, reference)``.

* Linear (eq. 2): ``Q(ω) = I + ω (Q - I)``. Collapses a part that turns.
* Pose-separated (eq. 8): a rigid part's rotation ``R`` (Procrustes between
  the part on the template and on the model) is taken out of its matrices,
  ``Q' = Rᵀ Q``; the shape is blended linearly, ``I + ω (Q' - I)``, and
  rotated by ``q(ω) = slerp(identity, R, ω)``. Across a conjunction the
  rotation itself is ramped, so each face has its own ``R_face``; since
  ``R_face Q' = Q`` for any ``R_face``, both ends are reproduced exactly.
* Per-triangle: polar ``Q = R S`` per triangle, ``R`` slerped from the
  identity with signs made consistent across neighbours, ``S`` blended
  linearly (Alexa-style as-rigid-as-possible interpolation). Needs no parts.
* Both rotation-aware modes also run between two models (a start model
  other than the template): relative rotations slerped, shapes linear.
* Size: a part's matrices scaled through its ramp, ``Q ↦ s^w Q``, solved
  with the rest of the body held (:class:`core.reconstruct.PinnedReconstructor`).
* Merge: each face's matrix from the models by its part weights, one solve;
  the models first brought to one size (the paper's §3.1 normalisation, so a
  horse's head on a cat comes cat-sized) unless asked to keep their sizes.

The rotation-aware modes are not linear in ω, so a rig samples them
(:func:`sample_slider`) and plays the samples as in-between shape keys
driven by piecewise-linear hat functions of the slider. A rig's build step,
with arrays read from vertex groups (``part.*``, ``blend.*``)::

    names, Wv, Wf = regions.conjunction_weights(V, F, {"body": body, "ear": ear}, [neck])
    morpher = Morpher(V, F, V_model)
    f = morpher.blend_function("pose", field=Wf[1],              # the slider acts on the ear
                               rotation_weights=Wv, rotation_parts=np.stack([body, ear]))
    slider = sample_slider(f, n_samples)                         # one batched solve
    for delta, keys in zip(slider.deltas(V), slider.keyframes()):
        ...  # one shape key per sample (offsets delta); its driver F-curve through keys

Length: the rotation-aware blends, size, merge and the sampler all stand on
one :class:`Morpher` (the template's matrices, its cached factorisation),
which a rig asks for once per slider; kept together so that one object
carries them.
"""

from dataclasses import dataclass

import numpy as np

from .deformation import deformation_matrices, edge_matrices
from .mesh import face_adjacency, face_areas
from .morph import vertex_weights_from_faces
from .reconstruct import deformed_edges, pinned_reconstructor_for, reconstructor_for
from .rotation import (consistent_quaternions, kabsch, matrix_to_quaternion, polar,
                       quaternion_multiply, quaternion_power, quaternion_to_matrix)

__all__ = [
    "part_rotations",
    "face_rotation_field",
    "RotationAwareBlend",
    "pose_separated_blend",
    "per_triangle_blend",
    "linear_matrices",
    "scale_factors",
    "scale_matrices",
    "merge_matrices",
    "Morpher",
    "merge",
    "normalise_sizes",
    "resize_part",
    "hold_translation",
    "hat_weights",
    "hat_keyframes",
    "SampledSlider",
    "sample_values",
    "sample_slider",
]

_I = np.eye(3)


def part_rotations(V_template, V_model, vertex_weights, core_only=True):
    """Rotation of each rigid part from the template to the model (Kabsch).

    Parameters
    ----------
    V_template, V_model : (n, 3) float arrays
        In correspondence.
    vertex_weights : (p, n) float array
        Each part's vertex weights (a painted group or its ramp).
    core_only : bool
        Fit on each part's core only (vertices of weight 1) when it has
        one, so a bending conjunction does not bias the part's rotation;
        otherwise (or without a core) the fit is weighted by the weights.

    Returns
    -------
    R : (p, 3, 3) float64 array
        ``R[p] (x - c_template) ≈ (x' - c_model)`` over part p.
    """
    W = np.atleast_2d(np.asarray(vertex_weights, dtype=np.float64))
    out = np.empty((len(W), 3, 3))
    for p, w in enumerate(W):
        sel = w >= 1.0 - 1e-9 if core_only and np.any(w >= 1.0 - 1e-9) else w > 0
        if not sel.any():
            raise ValueError(f"part {p} has no vertex with positive weight")
        out[p], _ = kabsch(np.asarray(V_template)[sel], np.asarray(V_model)[sel], w[sel])
    return out


def face_rotation_field(R_parts, face_weights):
    """Per-face rotation ramped between the parts' rotations.

    Each face's quaternion is the normalised weighted sum of its parts'
    quaternions (all on the hemisphere of the heaviest part, which takes the
    short arc from the identity); what the weights leave (``1 - sum``) goes
    to the identity, i.e. to the parts that do not turn. Give every part
    (the body too) when the whole model is turned.

    Parameters
    ----------
    R_parts : (p, 3, 3) float array
    face_weights : (p, m) float array
        Non-negative, summing to at most 1 per face (e.g. the rows of
        :func:`core.regions.conjunction_weights` for the rigid parts).

    Returns
    -------
    q : (m, 4) float64 array
    """
    Wf = np.atleast_2d(np.asarray(face_weights, dtype=np.float64))
    qp = matrix_to_quaternion(np.asarray(R_parts, dtype=np.float64).reshape(-1, 3, 3))
    # Put every part on the heaviest part's hemisphere, so two parts that both
    # turn by nearly 180° (a model standing the other way round) ramp into
    # each other instead of cancelling; the heaviest keeps w >= 0 (short arc).
    lead = qp[int(np.argmax(Wf.sum(axis=1)))]
    qp = np.where((qp @ lead < 0)[:, None], -qp, qp)
    rest = np.clip(1.0 - Wf.sum(axis=0), 0.0, None)
    q = Wf.T @ qp + rest[:, None] * np.array([1.0, 0.0, 0.0, 0.0])
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    # Opposite rotations weighted equally cancel; fall back to the identity.
    return np.where(norm > 1e-12, q / np.maximum(norm, 1e-300), [1.0, 0.0, 0.0, 0.0])


def _omega_grid(omega, field, m):
    """Values (k,) times a per-face field (m,) -> (k, m), and whether the
    input was a single value."""
    omega = np.asarray(omega, dtype=np.float64)
    single = omega.ndim == 0
    values = np.atleast_1d(omega)
    if values.ndim != 1:
        raise ValueError(f"ω must be a value or a 1-d array of values, got shape {omega.shape}")
    f = np.ones(m) if field is None else np.asarray(field, dtype=np.float64)
    if f.shape != (m,):
        raise ValueError(f"ω field has shape {f.shape}, expected ({m},)")
    return values[:, None] * f[None, :], single


class RotationAwareBlend:
    """Matrices split into a rotation field and a shape field, ``Q = R S``,
    blended with the rotation slerped and the shape linear.

    From the template (identity) to a model: ``q^ω (I + ω (S - I))``. From a
    model A (``q0``, ``S0``) to a model B (``q``, ``S``):
    ``(q0 r^ω) (S0 + ω (S - S0))`` with ``r = q0⁻¹ q`` the relative rotation
    per face, whose sign picks the arc. Build with :func:`pose_separated_blend`
    or :func:`per_triangle_blend`.

    Parameters
    ----------
    q : (m, 4) float array
        Per-face rotation of the end model; with ``q0`` absent its sign picks
        the arc from the identity.
    S : (m, 3, 3) float array
        Per-face shape of the end model, rotation taken out.
    q0 : (m, 4) float array, optional
        Per-face rotation of the start model (identity when omitted).
    S0 : (m, 3, 3) float array, optional
        Per-face shape of the start model (identity when omitted).
    relative : (m, 4) float array, optional
        ``q0⁻¹ q`` with signs chosen (consistent across neighbours); computed
        when omitted.
    """

    def __init__(self, q, S, q0=None, S0=None, relative=None):
        self.q = np.asarray(q, dtype=np.float64)
        self.S = np.asarray(S, dtype=np.float64)
        m = len(self.S)
        if self.q.shape != (m, 4) or self.S.shape[1:] != (3, 3):
            raise ValueError(f"rotation field {self.q.shape} and shape field {self.S.shape} "
                             "do not fit one mesh")
        self.q0 = None if q0 is None else np.asarray(q0, dtype=np.float64)
        self.S0 = np.broadcast_to(_I, (m, 3, 3)) if S0 is None else np.asarray(S0, dtype=np.float64)
        if self.q0 is not None and self.q0.shape != (m, 4):
            raise ValueError(f"start rotation field {self.q0.shape} for {m} faces")
        if self.S0.shape != (m, 3, 3):
            raise ValueError(f"start shape field {self.S0.shape} for {m} faces")
        if relative is not None:
            self.relative = np.asarray(relative, dtype=np.float64)
        elif self.q0 is None:
            self.relative = self.q
        else:
            self.relative = quaternion_multiply(self.q0 * [1.0, -1.0, -1.0, -1.0], self.q)

    @property
    def n_faces(self):
        return len(self.S)

    def matrices(self, omega, field=None):
        """Blended matrices.

        Parameters
        ----------
        omega : float or (k,) float array
            Slider values (0 gives the start, 1 the end model's matrices).
        field : (m,) float array, optional
            The slider's spatial extent (its part's ramp); the effective
            weight of face j is ``omega * field[j]``.

        Returns
        -------
        (m, 3, 3) or (k, m, 3, 3) float64 array
        """
        W, single = _omega_grid(omega, field, self.n_faces)
        qw = quaternion_power(self.relative[None], W)  # (k, m, 4)
        if self.q0 is not None:
            qw = quaternion_multiply(self.q0[None], qw)
        R = quaternion_to_matrix(qw)
        shape = self.S0[None] + W[:, :, None, None] * (self.S[None] - self.S0[None])
        out = R @ shape
        return out[0] if single else out


def pose_separated_blend(Q, q_faces, Q_start=None, q_start=None):
    """Eq. 8 with given per-face rotation fields.

    Parameters
    ----------
    Q : (m, 3, 3) float array
        End model's matrices relative to the template.
    q_faces : (m, 4) float array
        Rotation of each face's part on the end model (:func:`face_rotation_field`).
    Q_start, q_start : optional
        The same for a start model other than the template (eq. 8 between
        two models: shapes ``ω Q'^m + (1 - ω) Q'^n``, rotation slerped from
        the start's to the end's).

    Returns
    -------
    RotationAwareBlend
        With ``S = R_faceᵀ Q`` (the shape change with the pose taken out).
    """
    Q = np.asarray(Q, dtype=np.float64)
    R = quaternion_to_matrix(q_faces)
    S = np.swapaxes(R, -1, -2) @ Q
    if Q_start is None:
        return RotationAwareBlend(q_faces, S)
    if q_start is None:
        raise ValueError("a start model needs its rotation field too")
    q_start = np.asarray(q_start, dtype=np.float64)
    S0 = np.swapaxes(quaternion_to_matrix(q_start), -1, -2) @ np.asarray(Q_start, dtype=np.float64)
    q_end = np.asarray(q_faces, dtype=np.float64)
    rel = quaternion_multiply(q_start * [1.0, -1.0, -1.0, -1.0], q_end)
    rel = np.where(rel[:, :1] < 0, -rel, rel)  # per part: the short way from start to end
    return RotationAwareBlend(q_faces, S, q_start, S0, rel)


def per_triangle_blend(Q, F, areas=None, pairs=None, Q_start=None):
    """The per-triangle rotation-aware mode: polar ``Q = R S`` per face, with
    quaternion signs made consistent over the face adjacency.

    Parameters
    ----------
    Q : (m, 3, 3) float array
        End model's matrices relative to the template.
    F : (m, 3) int array
    areas : (m,) float array, optional
        Weights of the per-piece sign vote (template triangle areas are best).
    pairs : (p, 2) int array, optional
        Precomputed :func:`core.mesh.face_adjacency`.
    Q_start : (m, 3, 3) float array, optional
        Start model's matrices (the template when omitted); then the relative
        rotation start → end per face is what is made consistent.

    Returns
    -------
    RotationAwareBlend
    """
    R, S = polar(Q)
    q = matrix_to_quaternion(R)
    if pairs is None:
        pairs = face_adjacency(np.asarray(F))
    if Q_start is None:
        return RotationAwareBlend(consistent_quaternions(q, pairs, areas), S)
    R0, S0 = polar(Q_start)
    q0 = matrix_to_quaternion(R0)
    rel = quaternion_multiply(q0 * [1.0, -1.0, -1.0, -1.0], q)
    return RotationAwareBlend(q, S, q0, S0, consistent_quaternions(rel, pairs, areas))


def linear_matrices(Q, omega, field=None):
    """Eq. 2 against the template: ``I + ω field (Q - I)``, (m,3,3) or (k,m,3,3)."""
    Q = np.asarray(Q, dtype=np.float64)
    W, single = _omega_grid(omega, field, len(Q))
    out = _I + W[:, :, None, None] * (Q[None] - _I)
    return out[0] if single else out


def scale_factors(weights, s, mode="power"):
    """Size factor per face from a ramp weight: ``s^w`` or ``1 + (s-1) w``.

    ``"power"`` interpolates the scale geometrically, so a neck running from
    scale 1 to ``s`` changes by the same ratio per step whether ``s`` is
    small or big; ``"linear"`` is the plain blend.
    """
    w = np.asarray(weights, dtype=np.float64)
    if s <= 0:
        raise ValueError(f"size factor must be positive, got {s}")
    if mode == "power":
        return np.power(float(s), w)
    if mode == "linear":
        return 1.0 + (float(s) - 1.0) * w
    raise ValueError(f"unknown scale mode {mode!r}: use 'power' or 'linear'")


def scale_matrices(Q, weights, s, mode="power"):
    """``Q ↦ factor Q`` per face (:func:`scale_factors`), (m, 3, 3)."""
    return np.asarray(Q, dtype=np.float64) * scale_factors(weights, s, mode)[:, None, None]


def merge_matrices(Q_models, face_weights, mode="linear"):
    """Each face's matrix from the models' by its part weights.

    Parameters
    ----------
    Q_models : (k, m, 3, 3) float array
        Matrices of k models relative to the template (identity for the
        template itself).
    face_weights : (k, m) float array
        Per-face share of each model: 1 where a part takes that model, a
        ramp across conjunctions; columns should sum to 1.
    mode : {"linear", "polar"}
        ``"linear"``: eq. 2, ``sum_k w_k Q_k``. ``"polar"``: rotations and
        stretches apart, ``nlerp(q_k; w) · sum_k w_k S_k``, for models whose
        parts differ in pose (quaternions aligned to each face's heaviest
        model first).

    Returns
    -------
    (m, 3, 3) float64 array
    """
    Qm = np.asarray(Q_models, dtype=np.float64)
    W = np.asarray(face_weights, dtype=np.float64)
    if W.shape != Qm.shape[:2]:
        raise ValueError(f"face weights of shape {W.shape} for {Qm.shape[0]} models of "
                         f"{Qm.shape[1]} faces")
    if mode == "linear":
        return np.einsum("km,kmij->mij", W, Qm)
    if mode != "polar":
        raise ValueError(f"unknown merge mode {mode!r}: use 'linear' or 'polar'")
    R, S = polar(Qm)
    q = matrix_to_quaternion(R)  # (k, m, 4)
    lead = q[np.argmax(W, axis=0), np.arange(W.shape[1])]
    q = np.where(np.sum(q * lead[None], axis=-1, keepdims=True) < 0, -q, q)
    qb = np.einsum("km,kmi->mi", W, q)
    qb /= np.maximum(np.linalg.norm(qb, axis=1, keepdims=True), 1e-300)
    return quaternion_to_matrix(qb) @ np.einsum("km,kmij->mij", W, S)


def hold_translation(X, reference, weights):
    """Shift shapes so the weighted centroid of ``X`` sits on the reference's.

    The reconstruction is exact up to a translation, so this changes no
    shape; it only says which vertices stay put (e.g. the body while the
    head grows).

    Parameters
    ----------
    X : (n, 3) or (k, n, 3) float array
    reference : (n, 3) or (k, n, 3) float array
    weights : (n,) float array

    Returns
    -------
    float64 array of X's shape
    """
    X = np.asarray(X, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if w.sum() <= 0:
        raise ValueError("hold weights are all zero")
    w = w / w.sum()
    shift = np.einsum("n,...ni->...i", w, np.asarray(reference, dtype=np.float64) - X)
    return X + shift[..., None, :]


class Morpher:
    """Everything fixed about one template and one model, ready to turn
    blended matrices into vertices many times.

    Parameters
    ----------
    V_template : (n, 3) float array
    F : (m, 3) int array
    V_model : (n, 3) float array, optional
        The model the slider goes to (it sets the reference translation).
    Q : (m, 3, 3) float array, optional
        Model matrices; computed with :func:`core.deformation.deformation_matrices`
        (``method``) when not given.
    method : str
        Deformation-matrix method when ``Q`` is computed.
    backend : str, optional
        Solver back-end.
    """

    def __init__(self, V_template, F, V_model=None, Q=None, method="normal", backend=None):
        self.V = np.asarray(V_template, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.n, self.m = len(self.V), len(self.F)
        self.model = None if V_model is None else np.asarray(V_model, dtype=np.float64)
        if Q is None and self.model is not None:
            Q = deformation_matrices(self.V, self.model, self.F, method)
        self.Q = None if Q is None else np.asarray(Q, dtype=np.float64)
        self.E = edge_matrices(self.V, self.F)
        self.backend = backend
        self.reconstructor = reconstructor_for(self.F, self.n, backend)
        self._pairs = None

    @property
    def pairs(self):
        if self._pairs is None:
            self._pairs = face_adjacency(self.F)
        return self._pairs

    def reference(self, omega, field=None):
        """Where the reconstruction puts each component's centroid: the
        vertex-wise linear blend template → model, (k, n, 3)."""
        values = np.atleast_1d(np.asarray(omega, dtype=np.float64))
        if self.model is None:
            return np.broadcast_to(self.V, (len(values), self.n, 3))
        fv = np.ones(self.n) if field is None else vertex_weights_from_faces(
            self.F, self.n, np.asarray(field, dtype=np.float64)[None], self.V)[0]
        return self.V + values[:, None, None] * fv[None, :, None] * (self.model - self.V)

    def solve(self, Q_blend, reference=None, hold_weights=None, fixed=None, face_weights=None):
        """Vertices from blended matrices.

        Parameters
        ----------
        Q_blend : (m, 3, 3) or (k, m, 3, 3) float array
        reference : (n, 3) or (k, n, 3) float array, optional
            Centroid placement (the template when omitted).
        hold_weights : (n,) float array, optional
            After the solve, translate so these vertices' weighted centroid
            matches the reference (:func:`hold_translation`).
        fixed : (n,) bool array, optional
            Vertices held exactly at the reference (:class:`core.reconstruct.PinnedReconstructor`).
        face_weights : (m,) float array, optional
            Weight of each triangle's edges in the least squares
            (:class:`core.reconstruct.PinnedReconstructor`); plain eq. 3 when omitted.

        Returns
        -------
        (n, 3) or (k, n, 3) float64 array
        """
        Q_blend = np.asarray(Q_blend, dtype=np.float64)
        single = Q_blend.ndim == 3
        Qb = Q_blend[None] if single else Q_blend
        ref = self.V if reference is None else np.asarray(reference, dtype=np.float64)
        if ref.ndim == 2:
            ref = np.broadcast_to(ref, (len(Qb), self.n, 3))
        has_fixed = fixed is not None and np.any(fixed)
        if has_fixed or face_weights is not None:
            rec = pinned_reconstructor_for(self.F, self.n, fixed if has_fixed else None,
                                           face_weights, self.backend)
            X = rec.solve(Qb @ self.E, ref)
        else:
            X = self.reconstructor.solve(deformed_edges(Qb, self.E), ref)
        if has_fixed:
            return X[0] if single else X
        if hold_weights is not None:
            X = hold_translation(X, ref, hold_weights)
        return X[0] if single else X

    def blend_function(self, mode="linear", field=None, rotation_weights=None,
                       rotation_parts=None, hold_weights=None, fixed=None):
        """A slider's ``f(ω) -> vertices`` for :func:`sample_slider`.

        Parameters
        ----------
        mode : {"linear", "pose", "triangle"}
            Linear (eq. 2), pose-separated (eq. 8) or per-triangle rigid.
        field : (m,) float array, optional
            The slider's spatial extent (1 everywhere when omitted).
        rotation_weights : (p, n) float array
            For ``"pose"``: vertex weights of the rigid parts whose rotation is
            taken out, ramped across their conjunctions: they spread each part's
            rotation over the faces. Faces outside them keep the identity.
        rotation_parts : (p, n) float array, optional
            The painted rigid parts the rotations are fitted on (Procrustes);
            ``rotation_weights`` when omitted.
        hold_weights : (n,) float array, optional
            Vertices whose centroid stays in place (see :meth:`solve`).
        fixed : (n,) bool array, optional
            Vertices held exactly at the reference (see :meth:`solve`).

        Returns
        -------
        callable
            ``f(omega)`` with ``omega`` a value or (k,) array, returning
            (n, 3) or (k, n, 3); k values are solved in one batched solve.
        """
        if self.Q is None:
            raise ValueError("the Morpher has no model matrices to blend")
        if mode == "linear":
            def matrices(omega):
                return linear_matrices(self.Q, omega, field)
        elif mode == "pose":
            if self.model is None:
                raise ValueError("pose-separated mode needs the model's vertices (V_model) for "
                                 "the parts' Procrustes rotations")
            if rotation_weights is None:
                raise ValueError("pose-separated mode needs the rigid parts' vertex weights")
            Wv = np.atleast_2d(np.asarray(rotation_weights, dtype=np.float64))
            fit = Wv if rotation_parts is None else np.atleast_2d(
                np.asarray(rotation_parts, dtype=np.float64))
            R_parts = part_rotations(self.V, self.model, fit)
            q = face_rotation_field(R_parts, Wv[:, self.F].mean(axis=2))
            blend = pose_separated_blend(self.Q, q)

            def matrices(omega):
                return blend.matrices(omega, field)
        elif mode == "triangle":
            blend = per_triangle_blend(self.Q, self.F, face_areas(self.V, self.F), self.pairs)

            def matrices(omega):
                return blend.matrices(omega, field)
        else:
            raise ValueError(f"unknown slider mode {mode!r}: use 'linear', 'pose' or 'triangle'")

        def f(omega):
            single = np.ndim(omega) == 0
            Qb = matrices(np.atleast_1d(omega))
            X = self.solve(Qb, self.reference(np.atleast_1d(omega), field), hold_weights, fixed)
            return X[0] if single else X

        return f


def normalise_sizes(models, F, weights):
    """The models scaled to one size before a merge (the paper's §3.1).

    The paper brings every model to the unit cube before blending, so a part
    keeps its size *relative to its own creature*: a horse's head merged on
    a cat comes cat-sized. The size here is the square root of the surface
    area rather than the bounding box, so that a model in another pose (legs
    raised, neck bent) is not rescaled: bending keeps area, it changes boxes.
    The common size is the body's: the model with the largest total weight
    keeps its size, every other model is scaled uniformly about its centroid
    to the body's area, and put on the body's centroid.

    Parameters
    ----------
    models : (k, n, 3) float array
    F : (m, 3) int array
    weights : (k, n) float array
        Per-vertex share of each model in the merge.

    Returns
    -------
    scaled : (k, n, 3) float64 array
    factors : (k,) float64 array
        The uniform scale of each model (its matrices scale by the same).
    """
    models = np.asarray(models, dtype=np.float64)
    area = np.array([face_areas(M, F).sum() for M in models])
    if not np.all(area > 0):
        raise ValueError("a model of the merge has no area: its size cannot be normalised")
    body = int(np.argmax(np.asarray(weights, dtype=np.float64).sum(axis=1)))
    factors = np.sqrt(area[body] / area)
    centre = models.mean(axis=1)
    scaled = centre[body] + factors[:, None, None] * (models - centre[:, None, :])
    return scaled, factors


def merge(V_template, F, models, weights, mode="linear", Q_models=None, method="normal",
          hold_weights=None, part_stiffness=1.0, backend=None, sizes="normalise"):
    """Merge any number of models: each part from its model, ramps between.

    Parameters
    ----------
    V_template : (n, 3) float array
    F : (m, 3) int array
    models : (k, n, 3) float array
        Unified models (the template may be one of them).
    weights : (k, n) float array
        Per-vertex share of each model (e.g. :func:`core.regions.conjunction_weights`
        with one part per model); columns sum to 1. Faces take their corners' mean.
    mode : {"linear", "polar"}
        See :func:`merge_matrices`.
    Q_models : (k, m, 3, 3) float array, optional
        Precomputed matrices of the models.
    method : str
        Deformation-matrix method when ``Q_models`` is computed.
    hold_weights : (n,) float array, optional
        Vertices whose weighted centroid is placed on the reference.
    part_stiffness : float
        Weight, in the least squares of eq. 3, of the edges of triangles
        that take a single model, against 1 in the middle of a conjunction
        (``1 + (s - 1) c²`` with ``c`` 1 for a face wholly from one model and
        0 for an even split, so the stiffness ramps with the blend). 1 is the
        paper's plain solve, where the mismatch of two models' parts (a
        horse's head on a cat's neck) spreads into both parts; larger keeps
        each part's own shape and lets the conjunction take the difference
        (horse head on cat body, sizes normalised: within 1.3% of the diagonal
        at 1, 0.9% at 5).
    sizes : {"normalise", "keep"}
        ``"normalise"`` (the paper's way): every model first scaled to the
        body's size (:func:`normalise_sizes`: the model of the largest
        total weight, sizes by surface area), so each part keeps its size
        relative to its own creature. ``"keep"``: the models as they are,
        so a part twice the body's scale stays so.

    Returns
    -------
    X : (n, 3) float64 array
        One reconstruction; the centroid is the vertex-wise weighted blend
        of the models'.
    """
    V = np.asarray(V_template, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    models = np.asarray(models, dtype=np.float64)
    W = np.asarray(weights, dtype=np.float64)
    if W.shape != models.shape[:2]:
        raise ValueError(f"merge weights of shape {W.shape} for {len(models)} models of "
                         f"{models.shape[1]} vertices")
    if part_stiffness <= 0:
        raise ValueError("part stiffness must be positive")
    if sizes not in ("normalise", "keep"):
        raise ValueError(f"unknown merge sizes {sizes!r}: use 'normalise' or 'keep'")
    if Q_models is None:
        Q_models = np.stack([deformation_matrices(V, M, F, method) for M in models])
    if sizes == "normalise" and len(models) > 1:
        # A uniform scale of a model scales its deformation matrices by the same factor.
        models, factors = normalise_sizes(models, F, W)
        Q_models = np.asarray(Q_models, dtype=np.float64) * factors[:, None, None, None]
    Wf = W[:, F].mean(axis=2)
    Qb = merge_matrices(Q_models, Wf, mode)
    reference = np.einsum("kn,kni->ni", W, models)
    face_weights = None
    if part_stiffness != 1.0 and len(models) > 1:
        k = len(models)
        certainty = np.clip((k * Wf.max(axis=0) - 1.0) / (k - 1.0), 0.0, 1.0)
        face_weights = 1.0 + (float(part_stiffness) - 1.0) * certainty ** 2
    morpher = Morpher(V, F, backend=backend)
    return morpher.solve(Qb, reference, hold_weights, face_weights=face_weights)


def resize_part(V, F, vertex_weights, s, mode="power", Q=None, hold="fixed", backend=None):
    """A part made ``s`` times bigger through its ramp.

    Parameters
    ----------
    V : (n, 3) float array
        The shape to resize (the template or any morph of it).
    F : (m, 3) int array
    vertex_weights : (n,) float array
        The part's weight, 1 inside it, a ramp across its conjunction.
    s : float
        Size factor (> 0).
    mode : {"power", "linear"}
        See :func:`scale_factors`.
    Q : (m, 3, 3) float array, optional
        Matrices to scale, relative to ``V`` (identity: resize ``V`` itself).
    hold : {"fixed", "centroid"}
        ``"fixed"``: vertices of weight 0 stay exactly where they are and
        the neck takes all the change. ``"centroid"``: plain eq. 3, then the
        weight-0 vertices' centroid is put back; the least-squares error
        of the ramp then spreads into the body too (about 1% of the
        diagonal on a made creature at s = 2).

    Returns
    -------
    X : (n, 3) float64 array
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    w = np.clip(np.asarray(vertex_weights, dtype=np.float64), 0.0, 1.0)
    Q = np.broadcast_to(_I, (len(F), 3, 3)) if Q is None else Q
    Qs = scale_matrices(Q, w[F].mean(axis=1), s, mode)
    morpher = Morpher(V, F, backend=backend)
    rest = w <= 0
    if not rest.any():
        return morpher.solve(Qs, V)
    if hold == "fixed":
        return morpher.solve(Qs, V, fixed=rest)
    if hold == "centroid":
        return morpher.solve(Qs, V, hold_weights=rest.astype(np.float64))
    raise ValueError(f"unknown hold {hold!r}: use 'fixed' or 'centroid'")


def hat_weights(omegas, omega):
    """Piecewise-linear hat weights of samples at ``omegas`` for slider value(s) ``omega``.

    Weight j is 1 at ``omegas[j]``, falls linearly to 0 at the neighbouring
    samples and is constant beyond the ends (the first hat stays 1 below the
    range, the last above it), so the weights always sum to 1.

    Parameters
    ----------
    omegas : (N,) float array, strictly increasing
    omega : float or (k,) float array

    Returns
    -------
    (N,) or (k, N) float64 array
    """
    om = np.asarray(omegas, dtype=np.float64)
    if om.ndim != 1 or len(om) < 1 or np.any(np.diff(om) <= 0):
        raise ValueError("sample values must be a strictly increasing 1-d array")
    w = np.atleast_1d(np.asarray(omega, dtype=np.float64))
    eye = np.eye(len(om))
    out = np.stack([np.interp(w, om, eye[j]) for j in range(len(om))], axis=1)
    return out[0] if np.ndim(omega) == 0 else out


def hat_keyframes(omegas):
    """Breakpoints ``(ω, weight)`` of each sample's hat (:func:`hat_weights`):
    the keyframes of a driver F-curve with linear interpolation and constant
    extrapolation, which needs no Python expression (so no script auto-run).

    Parameters
    ----------
    omegas : (N,) float array, strictly increasing

    Returns
    -------
    list of N (b, 2) float64 arrays
        Two points for the end samples, three for the inner ones.
    """
    om = np.asarray(omegas, dtype=np.float64)
    if om.ndim != 1 or np.any(np.diff(om) <= 0):
        raise ValueError("sample values must be a strictly increasing 1-d array")
    out = []
    for j in range(len(om)):
        pts = []
        if j > 0:
            pts.append((om[j - 1], 0.0))
        pts.append((om[j], 1.0))
        if j < len(om) - 1:
            pts.append((om[j + 1], 0.0))
        out.append(np.array(pts))
    return out


@dataclass
class SampledSlider:
    """A non-linear slider sampled at values ``omegas``, played as in-between
    shapes whose weights are piecewise-linear hat functions of the slider.

    ``x(ω) = sum_j h_j(ω) shapes[j]`` with ``h_j`` from :func:`hat_weights`:
    the exact shape at every sample, linear interpolation between. For a rig:
    one shape key per sample with offsets :meth:`deltas` from the basis
    (the sample at ω = 0 is usually the basis itself and can be left out),
    each driven by the slider through :meth:`keyframes`.

    Attributes
    ----------
    omegas : (N,) float array, increasing
    shapes : (N, n, 3) float array
    """

    omegas: np.ndarray
    shapes: np.ndarray

    def key_weights(self, omega):
        """Hat weights of the N samples at slider value(s) ``omega``,
        (N,) or (len(omega), N); see :func:`hat_weights`."""
        return hat_weights(self.omegas, omega)

    def keyframes(self):
        """Driver F-curve keyframes per sample; see :func:`hat_keyframes`."""
        return hat_keyframes(self.omegas)

    def deltas(self, basis):
        """Shape-key offsets ``shapes - basis``, (N, n, 3). Since the hat
        weights sum to one, ``basis + sum_j h_j(ω) deltas[j]`` equals
        :meth:`evaluate`."""
        return self.shapes - np.asarray(basis, dtype=np.float64)

    def evaluate(self, omega, basis=None):
        """The played shape at ``omega`` (what Blender's shape-key mix gives
        with ``basis`` as the basis key), (n, 3) or (k, n, 3)."""
        h = self.key_weights(omega)
        if basis is None:
            return np.einsum("...j,jni->...ni", h, self.shapes)
        basis = np.asarray(basis, dtype=np.float64)
        return basis + np.einsum("...j,jni->...ni", h, self.shapes - basis)


def sample_values(low, high, count):
    """N evenly spaced slider values over [low, high], with 0 among them when
    it lies inside (the nearest inner sample moves there; one is added when
    there is none), so the rest pose is a sample and played exactly.

    Returns
    -------
    (N,) or (N + 1,) float64 array, strictly increasing
    """
    omegas = np.linspace(float(low), float(high), int(count))
    if low < 0.0 < high and not np.any(omegas == 0.0):
        j = int(np.argmin(np.abs(omegas)))
        if 0 < j < len(omegas) - 1:
            omegas[j] = 0.0
        else:
            omegas = np.sort(np.r_[omegas, 0.0])
    return omegas


def sample_slider(blend, n_samples, low=0.0, high=1.0, batched=True):
    """Sample a slider's blend function at the values :func:`sample_values` gives.

    Parameters
    ----------
    blend : callable
        ``f(omega) -> vertices``; with ``batched`` it takes a (N,) array and
        returns (N, n, 3) (e.g. :meth:`Morpher.blend_function`), else one value.
    n_samples : int
        N >= 2, both ends included (one more when 0 had to be added).
    low, high : float
        The slider's range.

    Returns
    -------
    SampledSlider
    """
    if n_samples < 2:
        raise ValueError("a sampled slider needs at least 2 samples (both ends)")
    if not high > low:
        raise ValueError(f"slider range must increase, got {low}..{high}")
    omegas = sample_values(low, high, n_samples)
    shapes = blend(omegas) if batched else np.stack([blend(float(w)) for w in omegas])
    return SampledSlider(omegas, np.asarray(shapes, dtype=np.float64))
