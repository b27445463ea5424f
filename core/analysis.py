# SPDX-License-Identifier: GPL-3.0-or-later
"""Quantifying differences between models (the paper's eq. 10-11).

Every model is a unified model of one template (same vertices, same order).
Its deformation matrices ``Q_k`` (template → model, one 3x3 per triangle)
are stacked into one vector of ``9 m`` numbers; PCA over those vectors gives
each model a low-dimensional ``β`` (eq. 10), and the difference between two
models is ``D_ij = ||β_i - β_j||`` (eq. 11).

Two descriptors:

* ``"matrix"``: ``Q`` itself, as in the paper. A model turned as a whole, or
  an animal in another pose, differs by rotations of its parts, and those
  count as difference.
* ``"stretch"``: the symmetric factor ``S`` of the polar decomposition
  ``Q = R S`` (:func:`core.rotation.polar`). The rotation of every triangle
  is dropped, so a pose (parts turning) does not pass for a shape.
* ``"logstretch"``: the matrix logarithm ``log S`` (the log-Euclidean metric
  on stretches), with eigenvalues clamped at :data:`LOG_FLOOR`. Also
  rotation-free; doubling and halving weigh alike, and the few wildly
  stretched or flipped triangles a marker-guided fit leaves behind no longer
  dominate the distances (on TOSCA/SHREC wraps one model had 73% of its
  squared stretch deviation in 1% of its triangles).

Size: with ``scale="area"`` (the default) each model is first scaled so its
surface area equals the template's. That is the unit-cube normalisation made
pose-independent: a bounding box changes when a leg lifts, the area of a
near-isometric pose does not.

Nothing here knows Blender.
"""

import csv
import os
from dataclasses import dataclass, field

import numpy as np

from .atomic import open_replacing
from .deformation import deformation_matrices, invert_frames, normal_frames
from .errors import InputError
from .mesh import face_areas
from .morph import checked_method_options
from .rotation import polar

__all__ = [
    "DESCRIPTORS",
    "AnalysisError",
    "PCAResult",
    "Analysis",
    "scale_to_area",
    "model_matrices",
    "descriptor_vectors",
    "pca",
    "distance_matrix",
    "nearest_neighbours",
    "linkage",
    "grouping",
    "analyze",
    "write_tables",
]

DESCRIPTORS = ("matrix", "stretch", "logstretch")
# Stretch factors below this are clamped before the logarithm: a collapsed or
# flipped triangle of a poor fit then counts like a strong compression
# instead of an unbounded one.
LOG_FLOOR = 0.05
DEFAULT_COMPONENTS = 5  # the paper's Fig. 3: "each β have 5 degrees of freedom"


class AnalysisError(InputError):
    """An input the analysis cannot work with; the message says which and why."""


@dataclass
class PCAResult:
    """A PCA of ``s`` descriptor vectors of length ``d``.

    Attributes
    ----------
    mean : (d,) float64 array
        The paper's μ.
    components : (n, d) float64 array
        Orthonormal rows, the paper's U (transposed); signs fixed so that each
        row's largest-magnitude entry is positive.
    beta : (s, n) float64 array
        Coordinates of the models, ``(X - mean) @ components.T``.
    singular_values : (n,) float64 array
    explained_variance : (n,) float64 array
        Variance along each component, ``σ² / (s - 1)``.
    explained_ratio : (n,) float64 array
        Share of the total variance of the data each component carries.
    total_variance : float
        Sum of the variances of all ``d`` coordinates.
    requested : int
        The number of components asked for (before clamping).
    notes : list of str
        Messages for a user, e.g. that the count was clamped.
    """

    mean: np.ndarray
    components: np.ndarray
    beta: np.ndarray
    singular_values: np.ndarray
    explained_variance: np.ndarray
    explained_ratio: np.ndarray
    total_variance: float
    requested: int
    notes: list = field(default_factory=list)

    @property
    def n_components(self):
        return self.components.shape[0]

    def reconstruct(self, beta):
        """Descriptor vectors of coordinates ``beta`` (k, n): eq. 10's ``U β + μ``, (k, d)."""
        return np.atleast_2d(beta) @ self.components + self.mean


@dataclass
class Analysis:
    """Everything :func:`analyze` found about a set of models.

    Attributes
    ----------
    names : list of str
    descriptor : str
    pca : PCAResult
    distances : (s, s) float64 array
        Eq. 11 over the kept components.
    neighbours : (s,) int64 array
        Index of each model's nearest other model.
    groups : (s,) int64 array
        Group number of each model, 1-based, numbered in order of first
        appearance in ``names``.
    linkage : (s - 1, 4) float64 array
        The scipy hierarchy the groups were cut from.
    """

    names: list
    descriptor: str
    pca: PCAResult
    distances: np.ndarray
    neighbours: np.ndarray
    groups: np.ndarray
    linkage: np.ndarray

    @property
    def beta(self):
        return self.pca.beta

    def distances_to(self, reference):
        """Distances from every model to one, (s,); ``reference`` a name or index."""
        return self.distances[self.index(reference)]

    def index(self, name_or_index):
        if isinstance(name_or_index, (int, np.integer)):
            if not -len(self.names) <= name_or_index < len(self.names):
                raise AnalysisError(f"model index {name_or_index} out of range "
                                    f"({len(self.names)} models)")
            return int(name_or_index) % len(self.names)
        try:
            return self.names.index(name_or_index)
        except ValueError:
            raise AnalysisError(f"no model named {name_or_index!r} (models: "
                                f"{', '.join(self.names)})") from None

    def group_lists(self):
        """The groups as lists of names, in group-number order."""
        return [[n for n, g in zip(self.names, self.groups) if g == k]
                for k in range(1, int(self.groups.max()) + 1)]


def scale_to_area(V_template, F, V_model):
    """``V_model`` scaled about its centroid so its area equals the template's.

    Parameters
    ----------
    V_template, V_model : (n, 3) float arrays
    F : (m, 3) int array

    Returns
    -------
    (n, 3) float64 array
    """
    V_model = np.asarray(V_model, dtype=np.float64)
    a_template = float(face_areas(V_template, F).sum())
    a_model = float(face_areas(V_model, F).sum())
    if not (a_model > 0 and np.isfinite(a_model)):
        raise AnalysisError("a model has zero or non-finite surface area; cannot scale it")
    centre = V_model.mean(axis=0)
    return (V_model - centre) * np.sqrt(a_template / a_model) + centre


def model_matrices(V_template, F, models, method="normal", scale="area", **method_options):
    """Deformation matrices template → each model, the paper's ``Q^i``.

    Parameters
    ----------
    V_template : (n, 3) float array
    F : (m, 3) int array
    models : (s, n, 3) float array
        Unified models of the template.
    method : {"normal", "smooth"}
        See :func:`core.deformation.deformation_matrices`.
    scale : {"area", "none"}
        Scale each model to the template's surface area first (see the
        module notes), or take it as it is.
    **method_options
        Passed to :func:`core.deformation.deformation_matrices`.

    Returns
    -------
    Q : (s, m, 3, 3) float64 array
    """
    models = np.asarray(models, dtype=np.float64)
    V_template = np.asarray(V_template, dtype=np.float64)
    if models.ndim != 3 or models.shape[1:] != V_template.shape:
        raise AnalysisError(f"models of shape {models.shape} are not unified models of a "
                            f"template with {len(V_template)} vertices")
    if scale not in ("area", "none"):
        raise AnalysisError(f"unknown scale {scale!r} (use 'area' or 'none')")
    method_options = checked_method_options(method, method_options)
    Q = np.empty((len(models), len(F), 3, 3))
    # The closed form is normal_frames(model) @ inverse(normal_frames(template)):
    # the template's inverse is the same for every model, so it is made once.
    template_inverse = invert_frames(normal_frames(V_template, F)) \
        if method == "normal" and not method_options else None
    for i, V in enumerate(models):
        if scale == "area":
            V = scale_to_area(V_template, F, V)
        if template_inverse is not None:
            Q[i] = normal_frames(V, F) @ template_inverse
        else:
            Q[i] = deformation_matrices(V_template, V, F, method=method, **method_options)
    return Q


def descriptor_vectors(Q, descriptor="matrix", face_weights=None):
    """One row per model: its stacked matrices, or their stretches.

    Parameters
    ----------
    Q : (s, m, 3, 3) float array
    descriptor : {"matrix", "stretch", "logstretch"}
        ``Q`` itself (the paper), ``S`` of ``Q = R S`` (rotation-free), or
        ``log S`` (rotation-free, robust to outlier triangles).
    face_weights : (m,) float array, optional
        Per-triangle weights (e.g. template areas over their sum); each
        triangle's nine numbers are multiplied by the square root, so squared
        distances become weighted sums. Uniform (the paper) when omitted.

    Returns
    -------
    X : (s, 9 m) float64 array
    """
    Q = np.asarray(Q, dtype=np.float64)
    if descriptor not in DESCRIPTORS:
        raise AnalysisError(f"unknown descriptor {descriptor!r} (use one of "
                            f"{', '.join(DESCRIPTORS)})")
    if descriptor in ("stretch", "logstretch"):
        _, Q = polar(Q)
    if descriptor == "logstretch":
        lam, W = np.linalg.eigh(Q)
        Q = (W * np.log(np.maximum(lam, LOG_FLOOR))[..., None, :]) @ np.swapaxes(W, -1, -2)
    if face_weights is not None:
        w = np.sqrt(np.asarray(face_weights, dtype=np.float64))
        Q = Q * w[None, :, None, None]
    return Q.reshape(len(Q), -1)


def _fix_signs(components):
    """Each row's largest-magnitude entry made positive; returns the signs (n,)."""
    if components.size == 0:
        return np.ones(0)
    pick = np.argmax(np.abs(components), axis=1)
    signs = np.sign(components[np.arange(len(components)), pick])
    return np.where(signs == 0, 1.0, signs)


def pca(X, n_components=DEFAULT_COMPONENTS, method="auto"):
    """Centred PCA of the rows of ``X`` through an SVD.

    With ``s`` rows of length ``d`` and ``s < d`` (a few models, many
    triangles) the SVD of ``X_c`` comes from the eigen-decomposition of the
    ``s x s`` Gram matrix ``X_c X_cᵀ``: ``O(s² d)`` time and no ``d x d`` or
    ``d x s`` work array beyond the components kept.

    Parameters
    ----------
    X : (s, d) float array
    n_components : int
        Components to keep (>= 1). Centred data of ``s`` models has at most
        ``s - 1`` directions, so more are clamped, with a note.
    method : {"auto", "gram", "svd"}
        ``"auto"`` takes the Gram route when ``s < d``.

    Returns
    -------
    PCAResult
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise AnalysisError(f"PCA needs a (models, features) array, got shape {X.shape}")
    s, d = X.shape
    if s < 2:
        raise AnalysisError(f"PCA needs at least 2 models, got {s}")
    if not np.all(np.isfinite(X)):
        raise AnalysisError("the descriptors hold NaN or infinite values")
    requested = int(n_components)
    if requested < 1:
        raise AnalysisError(f"the number of components must be at least 1, got {requested}")
    notes = []
    n = min(requested, s - 1, d)
    if n < requested:
        notes.append(f"{requested} components asked for, but {s} models span at most "
                     f"{min(s - 1, d)} directions after centring; using {n}")
    mean = X.mean(axis=0)
    Xc = X - mean
    if method == "auto":
        method = "gram" if s < d else "svd"
    if method == "gram":
        G = Xc @ Xc.T
        lam, W = np.linalg.eigh(G)
        order = np.argsort(lam)[::-1][:n]
        lam, W = np.maximum(lam[order], 0.0), W[:, order]
        sigma = np.sqrt(lam)
        # Components for σ ≈ 0 (repeated models) are undefined; leave them zero.
        tiny = sigma <= 1e-12 * max(sigma[0] if n else 0.0, 1e-300)
        inv = np.divide(1.0, sigma, out=np.zeros_like(sigma), where=~tiny)
        components = (W * inv).T @ Xc
        # Unit length again: round-off in small σ shows up as a norm off 1.
        norms = np.linalg.norm(components, axis=1)
        components = np.divide(components, norms[:, None], out=np.zeros_like(components),
                               where=norms[:, None] > 0)
        total = float(np.trace(G))
    elif method == "svd":
        _, sigma, Vt = np.linalg.svd(Xc, full_matrices=False)
        sigma, components = sigma[:n], Vt[:n]
        total = float(np.sum(Xc * Xc))
    else:
        raise AnalysisError(f"unknown PCA method {method!r}")
    components = components * _fix_signs(components)[:, None]
    beta = Xc @ components.T
    variance = sigma ** 2 / (s - 1)
    ratio = sigma ** 2 / total if total > 0 else np.zeros_like(sigma)
    return PCAResult(mean=mean, components=components, beta=beta, singular_values=sigma,
                     explained_variance=variance, explained_ratio=ratio,
                     total_variance=total / (s - 1), requested=requested, notes=notes)


def distance_matrix(beta):
    """Eq. 11: ``D_ij = ||β_i - β_j||``.

    Parameters
    ----------
    beta : (s, n) float array

    Returns
    -------
    D : (s, s) float64 array
        Symmetric, zero diagonal.
    """
    beta = np.asarray(beta, dtype=np.float64)
    diff = beta[:, None, :] - beta[None, :, :]
    D = np.sqrt(np.sum(diff * diff, axis=2))
    np.fill_diagonal(D, 0.0)
    return D


def nearest_neighbours(D, k=1):
    """The ``k`` nearest other models of each model.

    Parameters
    ----------
    D : (s, s) float array
    k : int

    Returns
    -------
    (s, k) int64 array
        Ties go to the lower index (a stable sort).
    """
    D = np.asarray(D, dtype=np.float64).copy()
    s = len(D)
    if not 1 <= k <= s - 1:
        raise AnalysisError(f"cannot take {k} nearest neighbours among {s} models")
    np.fill_diagonal(D, np.inf)
    return np.argsort(D, axis=1, kind="stable")[:, :k].astype(np.int64)


def linkage(beta, method="average"):
    """Agglomerative hierarchy over the β (scipy.cluster.hierarchy.linkage).

    Parameters
    ----------
    beta : (s, n) float array
    method : str
        ``"average"`` (UPGMA, the default), ``"single"``, ``"complete"``,
        ``"ward"``…, any scipy linkage method.

    Returns
    -------
    Z : (s - 1, 4) float64 array
    """
    from scipy.cluster import hierarchy

    beta = np.asarray(beta, dtype=np.float64)
    if len(beta) < 2:
        raise AnalysisError("grouping needs at least 2 models")
    return hierarchy.linkage(beta, method=method, metric="euclidean")


def _renumber(labels):
    """Group numbers 1.. in order of first appearance (so they do not depend
    on scipy's internal numbering)."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(1, len(first) + 1)
    return rank[inverse]


def grouping(Z, groups=None, distance=None):
    """Cut a hierarchy into groups.

    Parameters
    ----------
    Z : (s - 1, 4) float array
        From :func:`linkage`.
    groups : int, optional
        Exactly this many groups (scipy ``maxclust``), clamped to 1..s.
    distance : float, optional
        Cut where merges happen farther apart than this (scipy ``distance``).
        With neither given, the cut goes into the widest gap between
        successive merge heights (the most clear-cut grouping), with at
        least two groups when there are three or more models.

    Returns
    -------
    labels : (s,) int64 array
        1-based, numbered in order of first appearance.
    """
    from scipy.cluster import hierarchy

    Z = np.asarray(Z, dtype=np.float64)
    s = len(Z) + 1
    if groups is not None and distance is not None:
        raise AnalysisError("give the number of groups or a cut distance, not both")
    if groups is not None:
        groups = int(groups)
        if groups < 1:
            raise AnalysisError(f"the number of groups must be at least 1, got {groups}")
        labels = hierarchy.fcluster(Z, t=min(groups, s), criterion="maxclust")
    elif distance is not None:
        labels = hierarchy.fcluster(Z, t=float(distance), criterion="distance")
    elif s <= 2:
        labels = np.arange(1, s + 1)
    else:
        heights = Z[:, 2]
        # Gap after merge i: cutting there leaves s - 1 - i groups; the last
        # gap (one group) is not a candidate.
        gaps = np.diff(heights)
        i = int(np.argmax(gaps))
        labels = hierarchy.fcluster(Z, t=0.5 * (heights[i] + heights[i + 1]),
                                    criterion="distance")
    return _renumber(np.asarray(labels))


def analyze(V_template, F, models, names=None, n_components=DEFAULT_COMPONENTS,
            descriptor="stretch", method="normal", scale="area", area_weighted=False,
            groups=None, group_distance=None, linkage_method="average", **method_options):
    """The whole analysis of a set of unified models (the paper's Differences Quantifying).

    Parameters
    ----------
    V_template : (n, 3) float array
    F : (m, 3) int array
    models : (s, n, 3) float array
        Unified models (s >= 2).
    names : list of str, optional
        One per model; ``model 1``… when omitted.
    n_components : int
        β dimension (the paper's 5), clamped to ``s - 1``.
    descriptor : {"matrix", "stretch", "logstretch"}
        See :func:`descriptor_vectors`.
    method : {"normal", "smooth"}
        How the matrices are computed.
    scale : {"area", "none"}
        See :func:`model_matrices`.
    area_weighted : bool
        Weight triangles by their template area (resolution-independent),
        instead of the paper's uniform stacking.
    groups, group_distance :
        See :func:`grouping`.
    linkage_method : str
        See :func:`linkage`.

    Returns
    -------
    Analysis
    """
    models = np.asarray(models, dtype=np.float64)
    names = list(names) if names is not None else [f"model {i + 1}" for i in range(len(models))]
    if len(names) != len(models):
        raise AnalysisError(f"{len(names)} names for {len(models)} models")
    if len(set(names)) != len(names):
        raise AnalysisError(f"model names must be unique: {names}")
    if len(models) < 2:
        raise AnalysisError(f"the analysis compares models: it needs at least 2, got {len(models)}")
    Q = model_matrices(V_template, F, models, method=method, scale=scale, **method_options)
    weights = None
    if area_weighted:
        a = face_areas(V_template, F)
        weights = a / a.sum()
    X = descriptor_vectors(Q, descriptor, weights)
    del Q
    result = pca(X, n_components)
    D = distance_matrix(result.beta)
    Z = linkage(result.beta, linkage_method)
    return Analysis(names=names, descriptor=descriptor, pca=result, distances=D,
                    neighbours=nearest_neighbours(D)[:, 0], groups=grouping(Z, groups,
                                                                             group_distance),
                    linkage=Z)


def _write_square_csv(path, names, matrix):
    with open_replacing(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["model", *names])
        for name, row in zip(names, matrix):
            w.writerow([name, *(f"{v:.9g}" for v in row)])


def write_tables(directory, analysis, reference=0):
    """The analysis as CSV files in ``directory`` (which must exist).

    * ``distances.csv``: the square table, header row and first column the names;
    * ``beta.csv``: one row per model, ``beta1..betaN``;
    * ``groups.csv``: group, nearest model and the distances to it and to
      ``reference``.

    Parameters
    ----------
    directory : str
    analysis : Analysis
    reference : str or int
        Model the last column of ``groups.csv`` measures from.

    Returns
    -------
    dict
        File name -> path written.
    """
    names = analysis.names
    paths = {name: os.path.join(directory, name) for name in
             ("distances.csv", "beta.csv", "groups.csv")}
    _write_square_csv(paths["distances.csv"], names, analysis.distances)
    with open_replacing(paths["beta.csv"], "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["model", *(f"beta{k + 1}" for k in range(analysis.beta.shape[1]))])
        for name, row in zip(names, analysis.beta):
            w.writerow([name, *(f"{v:.9g}" for v in row)])
    ref = analysis.index(reference)
    with open_replacing(paths["groups.csv"], "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "group", "nearest", "distance_to_nearest",
                    f"distance_to_{names[ref]}"])
        for i, name in enumerate(names):
            j = int(analysis.neighbours[i])
            w.writerow([name, int(analysis.groups[i]), names[j],
                        f"{analysis.distances[i, j]:.9g}", f"{analysis.distances[ref, i]:.9g}"])
    return paths
