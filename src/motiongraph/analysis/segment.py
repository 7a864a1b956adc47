"""Vertex groups: FastICA on the windowed velocity matrix, k-means on the mixing matrix,
then clean-up on the mesh so that each group is one connected part of the object."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg, sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from motiongraph.analysis.transitions import squared_distances

# Automatic choices (the paper leaves them open):
EXPLAINED_VARIANCE = 0.9  # components: fewest that explain this share of V^'s variance
MAX_COMPONENTS = 10
RANK_TOLERANCE = 1e-8  # principal variances below this share of the largest are noise
MAX_GROUPS = 3  # groups: the k in [2, MAX_GROUPS] with the best silhouette of A's rows
MIN_SILHOUETTE = 0.25  # below this no split is convincing, and the template is one group
SILHOUETTE_SAMPLE = 2000
MIN_GROUP_SHARE = 0.05  # smaller groups merge into a neighbour: too small to move alone
SMOOTHING_PASSES = 4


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
) -> Segmentation:
    """Split the vertices into groups that move independently.

    speed_matrix: (V, T) windowed velocity matrix. adjacency: (V, V) vertex neighbours.
    rest_points: (V, 3) positions, to join small separate pieces to the nearest group.
    vertex_groups, components: 0 chooses automatically.
    """
    vertices, samples = speed_matrix.shape
    # ICA sees time as samples and vertices as mixed signals: V^.T = S A.T. Whitening by
    # our own SVD (sklearn's divides by zero on low-rank clips, such as a pinned sheet).
    signals = speed_matrix.T - speed_matrix.T.mean(axis=0)
    u, sigma, vt = linalg.svd(signals, full_matrices=False, check_finite=False)
    variance = sigma**2
    rank = int(np.count_nonzero(variance > variance[0] * RANK_TOLERANCE)) if sigma.size else 0
    if components == 0:
        explained = np.cumsum(variance) / max(variance.sum(), 1e-300)
        components = max(2, int(np.searchsorted(explained, EXPLAINED_VARIANCE)) + 1)
        components = min(components, MAX_COMPONENTS)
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
        return _group(mixing, adjacency, rest_points, components, vertex_groups, seed)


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
) -> Segmentation:
    vertices = mixing.shape[0]
    # Cluster by which independent motions drive a vertex, not by how strongly: a blade's
    # tip and base share a motion at different amplitudes and belong together.
    norms = np.linalg.norm(mixing, axis=1, keepdims=True)
    mixing = mixing / np.where(norms > 0, norms, 1.0)
    silhouettes: dict[int, float] = {}
    if vertex_groups == 0:
        vertex_groups, silhouettes = _choose_groups(mixing, seed)
    vertex_groups = min(vertex_groups, vertices)
    if vertex_groups > 1:
        kmeans = _sklearn().cluster.KMeans(vertex_groups, n_init=4, random_state=seed)
        labels = kmeans.fit_predict(mixing)
    else:
        labels = np.zeros(vertices, dtype=np.int64)
    labels = make_coherent(labels, adjacency, rest_points)
    return Segmentation(labels.astype(np.int32), components, silhouettes)


def _choose_groups(mixing: np.ndarray, seed: int) -> tuple[int, dict[int, float]]:
    vertices = mixing.shape[0]
    largest = min(MAX_GROUPS, int(1 / MIN_GROUP_SHARE), vertices - 1)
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
    return (best if scores[best] >= MIN_SILHOUETTE else 1), scores


def make_coherent(
    labels: np.ndarray, adjacency: sparse.csr_matrix, rest_points: np.ndarray
) -> np.ndarray:
    """Majority-smooth labels over mesh neighbours, then grow each group's largest part over
    every island too small to move alone and over the group's other parts, so that a group
    is one part of the object. A small group on a separate piece of the mesh joins the
    group nearest to it."""
    labels = np.asarray(labels, dtype=np.int64)
    vertices = labels.size
    adjacency = adjacency.tocsr()
    for _ in range(SMOOTHING_PASSES):
        smoothed = _majority(adjacency @ _one_hot(labels) + _one_hot(labels))
        if np.array_equal(smoothed, labels):
            break
        labels = smoothed
    minimum = max(4, int(np.ceil(MIN_GROUP_SHARE * vertices)))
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
    return np.asarray(votes.argmax(axis=1)).ravel()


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


def vertex_adjacency(
    vertex_count: int,
    face_vertex_counts: np.ndarray | None,
    face_vertex_indices: np.ndarray | None,
    rest_points: np.ndarray,
    neighbours: int = 6,
) -> sparse.csr_matrix:
    """Symmetric vertex adjacency: mesh edges, or nearest neighbours for point clouds."""
    if (
        face_vertex_counts is not None
        and face_vertex_indices is not None
        and len(face_vertex_indices)
    ):
        counts = np.asarray(face_vertex_counts, dtype=np.int64)
        indices = np.asarray(face_vertex_indices, dtype=np.int64)
        starts = np.repeat(np.cumsum(counts) - counts, counts)
        position = np.arange(indices.size) - starts
        following = starts + (position + 1) % np.repeat(counts, counts)
        rows, cols = indices, indices[following]
    else:
        k = min(neighbours + 1, vertex_count)
        _, nearest = cKDTree(rest_points).query(rest_points, k=k)
        rows = np.repeat(np.arange(vertex_count), k - 1)
        cols = nearest[:, 1:].ravel()
    matrix = sparse.csr_matrix(
        (np.ones(rows.size), (rows, cols)), shape=(vertex_count, vertex_count)
    )
    matrix = ((matrix + matrix.T) > 0).astype(np.float64)
    matrix.setdiag(0)
    matrix.eliminate_zeros()
    return matrix.tocsr()


def mesh_edges(template) -> np.ndarray:
    """(E, 2) the template's mesh edges, each once; none for a point cloud."""
    if template.face_vertex_counts is None:
        return np.zeros((0, 2), dtype=np.int64)
    adjacency = vertex_adjacency(
        template.vertex_count,
        template.face_vertex_counts,
        template.face_vertex_indices,
        template.points[0],
    )
    upper = sparse.triu(adjacency, k=1).tocoo()
    return np.stack([upper.row, upper.col], axis=1).astype(np.int64)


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
