"""Vertex groups: FastICA on the windowed velocity matrix, k-means on the mixing matrix,
then clean-up on the mesh so that each group is one connected part of the object."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg, sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from motiongraph.analysis.params import AnalysisParams
from motiongraph.analysis.transitions import squared_distances

# Automatic choices (the paper leaves them open):
RANK_TOLERANCE = 1e-8  # principal variances below this share of the largest are noise
SILHOUETTE_SAMPLE = 2000


@dataclass(frozen=True)
class Segmentation:
    labels: np.ndarray  # (V,) int32 group of each vertex, groups numbered 0..G-1
    components: int  # ICA components used
    silhouettes: dict[int, float]  # k -> silhouette, when the group count was chosen


def segment_vertices(
    speed_matrix: np.ndarray,
    adjacency: sparse.csr_matrix,
    rest_points: np.ndarray,
    vertex_groups: int = 0,
    components: int = 0,
    seed: int = 0,
    params: AnalysisParams | None = None,
) -> Segmentation:
    """Split the vertices into groups that move independently.

    speed_matrix: (V, T) windowed velocity matrix. adjacency: (V, V) vertex neighbours.
    rest_points: (V, 3) positions, to join small separate pieces to the nearest group.
    vertex_groups, components: 0 chooses automatically.
    """
    params = params or AnalysisParams()
    vertices, samples = speed_matrix.shape
    # ICA sees time as samples and vertices as mixed signals: V^.T = S A.T. Whitening by
    # our own SVD (sklearn's divides by zero on low-rank clips, such as a pinned sheet).
    signals = speed_matrix.T - speed_matrix.T.mean(axis=0)
    u, sigma, vt = linalg.svd(signals, full_matrices=False, check_finite=False)
    variance = sigma**2
    rank = int(np.count_nonzero(variance > variance[0] * RANK_TOLERANCE)) if sigma.size else 0
    if components == 0:
        explained = np.cumsum(variance) / max(variance.sum(), 1e-300)
        components = max(2, int(np.searchsorted(explained, params.explained_variance)) + 1)
        components = min(components, params.max_components)
    # More components than the motion has independent patterns cannot be separated.
    components = min(components, rank)
    if components < 1:
        return Segmentation(np.zeros(vertices, dtype=np.int32), 0, {})
    whitened = u[:, :components] * np.sqrt(samples)  # unit-variance principal signals
    with warnings.catch_warnings():
        # Few distinct rows (vertices that move alike) and slow ICA convergence are normal.
        warnings.simplefilter("ignore", _sklearn().exceptions.ConvergenceWarning)
        unmixing = _unmixing(whitened, seed)
        # X = S A.T with S = Z W.T unit-variance sources, so A = V_c diag(sigma/sqrt(T)) W^-1.
        mixing = (vt[:components].T * (sigma[:components] / np.sqrt(samples))) @ linalg.pinv(
            unmixing
        )
        return _group(mixing, adjacency, rest_points, components, vertex_groups, seed, params)


def _sklearn():
    """scikit-learn, imported when first needed: its import takes half a second, and the
    commands and worker processes that only synthesize or write never need it."""
    import sklearn.cluster
    import sklearn.decomposition
    import sklearn.exceptions
    import sklearn.metrics

    return sklearn


def _unmixing(whitened: np.ndarray, seed: int) -> np.ndarray:
    """FastICA's rotation of whitened signals into independent ones."""
    if whitened.shape[1] == 1:
        return np.ones((1, 1))
    ica = _sklearn().decomposition.FastICA(whiten=False, max_iter=400, tol=1e-3, random_state=seed)
    return ica.fit(whitened).components_


def _group(
    mixing: np.ndarray,
    adjacency: sparse.csr_matrix,
    rest_points: np.ndarray,
    components: int,
    vertex_groups: int,
    seed: int,
    params: AnalysisParams,
) -> Segmentation:
    vertices = mixing.shape[0]
    # Cluster by which independent motions drive a vertex, not by how strongly: a blade's
    # tip and base share a motion at different amplitudes and belong together.
    norms = np.linalg.norm(mixing, axis=1, keepdims=True)
    mixing = mixing / np.where(norms > 0, norms, 1.0)
    silhouettes: dict[int, float] = {}
    if vertex_groups == 0:
        vertex_groups, silhouettes = _choose_groups(mixing, seed, params)
    vertex_groups = min(vertex_groups, vertices)
    if vertex_groups > 1:
        kmeans = _sklearn().cluster.KMeans(vertex_groups, n_init=4, random_state=seed)
        labels = kmeans.fit_predict(mixing)
    else:
        labels = np.zeros(vertices, dtype=np.int64)
    labels = make_coherent(labels, adjacency, rest_points, params)
    return Segmentation(labels.astype(np.int32), components, silhouettes)


def _choose_groups(
    mixing: np.ndarray, seed: int, params: AnalysisParams
) -> tuple[int, dict[int, float]]:
    vertices = mixing.shape[0]
    largest = min(params.max_groups, int(1 / max(params.min_group_share, 1e-9)), vertices - 1)
    scores: dict[int, float] = {}
    for k in range(2, largest + 1):
        labels = _sklearn().cluster.KMeans(k, n_init=4, random_state=seed).fit_predict(mixing)
        if len(np.unique(labels)) < 2:
            break
        scores[k] = float(
            _sklearn().metrics.silhouette_score(
                mixing,
                labels,
                sample_size=min(vertices, SILHOUETTE_SAMPLE),
                random_state=seed,
            )
        )
    if not scores:
        return 1, scores
    best = max(scores, key=scores.get)
    return (best if scores[best] >= params.min_silhouette else 1), scores


def make_coherent(
    labels: np.ndarray,
    adjacency: sparse.csr_matrix,
    rest_points: np.ndarray,
    params: AnalysisParams | None = None,
) -> np.ndarray:
    """Majority-smooth labels over mesh neighbours, then grow each group's largest part over
    every island too small to move alone and over the group's other parts, so that a group
    is one part of the object. A small group on a separate piece of the mesh joins the
    group nearest to it."""
    params = params or AnalysisParams()
    labels = np.asarray(labels, dtype=np.int64)
    vertices = labels.size
    adjacency = adjacency.tocsr()
    for _ in range(params.smoothing_passes):
        smoothed = _majority(adjacency @ _one_hot(labels) + _one_hot(labels))
        if np.array_equal(smoothed, labels):
            break
        labels = smoothed
    minimum = max(params.min_group_vertices, int(np.ceil(params.min_group_share * vertices)))
    rows, cols = adjacency.nonzero()
    for _ in range(vertices):  # each pass moves an island's border; bounded by its size
        same = labels[rows] == labels[cols]
        graph = sparse.csr_matrix(
            (np.ones(same.sum()), (rows[same], cols[same])), shape=(vertices, vertices)
        )
        count, parts = csgraph.connected_components(graph, directed=False)
        sizes = np.bincount(parts, minlength=count)
        # Each group keeps its largest part (the first, of equal ones): the rest go, as
        # does a part too small to move alone.
        owner = np.zeros(count, dtype=np.int64)
        owner[parts] = labels
        order = np.lexsort((np.arange(count), -sizes))
        _, first = np.unique(owner[order], return_index=True)
        keeper = np.full(labels.max() + 1, -1, dtype=np.int64)
        keeper[owner[order[first]]] = order[first]
        doomed = (sizes[parts] < minimum) | (keeper[labels] != parts)
        if not doomed.any():
            break
        kept = sparse.diags((~doomed).astype(np.float64))
        votes = adjacency @ kept @ _one_hot(labels)
        reached = doomed & (votes.sum(axis=1).A1 > 0)
        if not reached.any():  # what is left are separate pieces of the mesh
            break
        labels[reached] = _majority(votes)[reached]
    small = (np.bincount(labels) < minimum)[labels]
    if small.any() and not small.all():
        _, nearest = cKDTree(rest_points[~small]).query(rest_points[small])
        labels[small] = labels[~small][nearest]
    return _renumber(labels)


def _majority(votes: sparse.csr_matrix) -> np.ndarray:
    # Dense: a few labels a vertex; scipy's sparse argmax loops over the rows in Python.
    return votes.toarray().argmax(axis=1)


def _one_hot(labels: np.ndarray) -> sparse.csr_matrix:
    size = labels.size
    return sparse.csr_matrix(
        (np.ones(size), (np.arange(size), labels)), shape=(size, labels.max() + 1)
    )


def _renumber(labels: np.ndarray) -> np.ndarray:
    """Groups numbered in the order of their first vertex, so numbering is stable."""
    _, first = np.unique(labels, return_index=True)
    order = labels[np.sort(first)]
    mapping = np.empty(labels.max() + 1, dtype=np.int64)
    mapping[order] = np.arange(order.size)
    return mapping[labels]


def border_mismatch(
    points: np.ndarray, labels: np.ndarray, edges: np.ndarray
) -> dict[tuple[int, int], tuple[np.ndarray, int]]:
    """For each pair of groups g > h that share mesh edges: the (F, F) mean squared distance,
    in squared edge lengths, between the border vertices' pose at frame f and at frame f'
    (what the border suffers when g plays f while h plays f'), and the number of border
    vertices."""
    if edges.size == 0:
        return {}
    a, b = edges[:, 0], edges[:, 1]
    edge = float(np.linalg.norm(points[0, a] - points[0, b], axis=1).mean())
    frames = points.shape[0]
    result = {}
    for g in range(int(labels.max()) + 1):
        for h in range(g):
            across = ((labels[a] == g) & (labels[b] == h)) | ((labels[a] == h) & (labels[b] == g))
            if not across.any():
                continue
            band = np.unique(np.r_[a[across], b[across]])
            flat = points[:, band].reshape(frames, -1).astype(np.float64)
            mismatch = squared_distances(flat) / band.size / max(edge**2, 1e-24)
            result[g, h] = (mismatch, int(band.size))
    return result
