"""A mesh's vertex adjacency and edges, which analysis, synthesis and evaluate all use."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree  # pyright: ignore[reportAttributeAccessIssue] (compiled)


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
