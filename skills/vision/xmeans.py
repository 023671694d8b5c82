"""X-means: k-means that also estimates the number of clusters (Pelleg & Moore, ICML 2000).

Starting from one cluster, every cluster is tentatively split in two by a local 2-means and the split is
kept when it raises the Bayesian information criterion of that cluster's points under identical
spherical Gaussians; then all centres are refined by a global k-means, and the loop repeats until no
split is kept or ``max_clusters`` is reached. Deterministic: a split starts from the centre moved by
plus and minus one standard deviation along the cluster's principal axis.

The object-hypothesis generator (:mod:`skills.vision.surfaces`) uses it to split a plane's points into
objects and to drop points far from their cluster centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.check import check_samples
from skills.config import ParamGroup


class XMeansParams(ParamGroup):
    """X-means (Pelleg & Moore 2000): k-means that splits a cluster while the split raises the BIC."""

    max_clusters: int = Field(8, ge=1, description="Most clusters one plane is split into (ours).")
    kmeans_iterations: int = Field(20, ge=1, description="Lloyd iterations of each k-means run.")
    covariance: Literal["spherical", "full"] = Field(
        "spherical",
        description="Cluster model of the BIC: 'spherical' (Pelleg & Moore: one shared variance, the paper's) or "
        "'full' (each cluster its own covariance: a uniformly textured rectangle is no longer split in two).",
    )
    min_std_m: float = Field(
        0.001, gt=0, description="Floor of every standard deviation in the BIC, m (the stereo noise), so few points never fit perfectly."
    )
    min_cluster_points: int = Field(
        3, ge=1,
        description="A split is kept only if both halves have this many points; halves below the hypothesis' "
        "min_points are then dropped as outliers (ours: lets a few stray points of a neighbour split off).",
    )
    outlier_factor: float = Field(
        2.5, gt=0,
        description="Points farther from their cluster centre than this many times the cluster's RMS radius "
        "are dropped as outliers (ours: a uniform rectangle's corners lie within 1.8 RMS radii).",
    )


def kmeans(x: NDArray[np.float64], centres: NDArray[np.float64], iterations: int) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Lloyd's k-means from the given ``centres`` (k, d) on ``x`` (n, d); returns centres and labels (n,).

    A centre that loses all its points keeps its position.
    """
    centres = np.array(centres, dtype=float)
    labels = np.zeros(len(x), np.intp)
    ks = np.arange(len(centres))[:, None]
    xt2 = -2.0 * x.T  # (d, n)
    for step in range(iterations):
        # nearest centre: |x - c|^2 = |x|^2 - 2 x.c + |c|^2, the first term the same for every centre
        new_labels = np.argmin(centres @ xt2 + (centres**2).sum(axis=1)[:, None], axis=0)
        onehot = (new_labels == ks).astype(float)  # (k, n)
        counts = onehot.sum(axis=1)
        centres = np.where(counts[:, None] > 0, (onehot @ x) / np.maximum(counts, 1.0)[:, None], centres)
        if step > 0 and not (new_labels != labels).any():
            break
        labels = new_labels
    return centres, labels


def bic(
    x: NDArray[np.float64],
    centres: NDArray[np.float64],
    labels: NDArray[np.intp],
    covariance: str = "spherical",
    min_std: float = 0.0,
) -> float:
    """BIC of ``x`` (n, d) under k Gaussians at ``centres`` (k, d) with the hard assignment ``labels`` (n,).

    ``l - p/2 log n`` with the maximum-likelihood log-likelihood ``l``. ``covariance='spherical'``
    (Pelleg & Moore): one variance shared by all clusters and dimensions, ``p = k (d + 1)``;
    ``'full'``: each cluster its own covariance, ``p = k - 1 + k d + k d (d + 1) / 2``. Variances are
    floored at ``min_std**2``. Larger is better.
    """
    n, d = x.shape
    k = len(centres)
    if n <= k:
        return -np.inf
    counts_all = np.bincount(labels, minlength=k).astype(float)
    counts = counts_all[counts_all > 0]
    mixing = float((counts * np.log(counts / n)).sum())
    floor = min_std**2
    if covariance == "spherical":
        sse = float(((x - centres[labels]) ** 2).sum())
        variance = max(sse / (d * (n - k)), floor, 1e-300)
        log_likelihood = mixing - 0.5 * n * d * np.log(2 * np.pi * variance) - 0.5 * d * (n - k)
        p = k * (d + 1)
    elif covariance == "full":
        log_likelihood = mixing
        for j in np.flatnonzero(counts_all > 0):
            r = x[labels == j] - centres[j]
            cov = r.T @ r / counts_all[j] + floor * np.eye(d)
            _, logdet = np.linalg.slogdet(cov)
            log_likelihood -= 0.5 * counts_all[j] * (d * np.log(2 * np.pi) + logdet + d)
        p = k - 1 + k * d + k * d * (d + 1) // 2
    else:
        raise ValueError(f"covariance: expected 'spherical' or 'full', got {covariance!r}")
    return log_likelihood - 0.5 * p * np.log(n)


@dataclass(frozen=True)
class Clusters:
    """Result of :func:`xmeans`.

    Attributes
    ----------
    centres : ndarray, shape (k, d)
    labels : ndarray, shape (n,), int
        Cluster of each point; -1 for points dropped as outliers.
    """

    centres: NDArray[np.float64]
    labels: NDArray[np.intp]

    def __len__(self) -> int:
        return len(self.centres)


def _split_test(
    members: NDArray[np.float64], params: XMeansParams, min_cluster: int, centre: NDArray[np.float64]
) -> tuple[bool, NDArray[np.float64]]:
    """X-means' test of one cluster ``members`` (n, d) at ``centre`` (d,): split it by a local 2-means
    and keep the split when both children have ``min_cluster`` points and the BIC (:func:`bic`)
    rises. Returns the verdict and the two children (2, d).

    The 2-means starts from the mean moved by plus and minus one standard deviation along the
    principal axis and runs :func:`kmeans`' iteration (at most ``kmeans_iterations``, until the
    labels stop changing) with the nearest centre found by the side of the two centres' bisector.
    Everything the spherical BIC needs comes from the cluster's sums, sums of squares and Gram
    matrix, so the test costs little beyond the 2-means' projections.
    """
    n, d = members.shape
    xt = np.ascontiguousarray(members.T)
    gram = (xt @ members).tolist()
    total = xt.sum(axis=1).tolist()
    mean = [t / n for t in total]
    scatter = [[gram[i][j] - n * mean[i] * mean[j] for j in range(d)] for i in range(d)]
    if d == 2:  # the largest eigenpair in closed form
        a, b, c = scatter[0][0], scatter[0][1], scatter[1][1]
        value = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
        vector = [b, value - a] if abs(value - a) >= abs(value - c) else [value - c, b]
        length = math.hypot(vector[0], vector[1])
        vector = [v / length for v in vector] if length > 0 else [1.0, 0.0]
    else:
        values, vectors = np.linalg.eigh(np.array(scatter))
        value, vector = float(values[-1]), vectors[:, -1].tolist()
    step_size = math.sqrt(max(value, 0.0) / n)
    c0 = [m + v * step_size for m, v in zip(mean, vector)]
    c1 = [m - v * step_size for m, v in zip(mean, vector)]
    second, s1, n1 = None, [0.0] * d, 0
    for _ in range(params.kmeans_iterations):
        w = np.array([q - p for p, q in zip(c0, c1)])
        new = w @ xt > 0.5 * (sum(q * q for q in c1) - sum(p * p for p in c0))
        n1 = int(np.count_nonzero(new))
        s1 = (xt @ new).tolist() if n1 else [0.0] * d
        if n1:
            c1 = [v / n1 for v in s1]
        c0 = [(t - v) / (n - n1) for t, v in zip(total, s1)] if n1 < n else c0
        if second is not None and not (new != second).any():
            break
        second = new
    children = np.array([c0, c1])
    n0 = n - n1
    if min(n0, n1) < min_cluster:
        return False, children
    if params.covariance != "spherical":
        labels = second.astype(np.intp)
        parent = bic(members, np.asarray(centre)[None, :], np.zeros(n, np.intp), params.covariance, params.min_std_m)
        return bic(members, children, labels, params.covariance, params.min_std_m) > parent, children
    squares = sum(gram[i][i] for i in range(d))
    s0 = [t - v for t, v in zip(total, s1)]
    sse_one = max(squares - sum(t * t for t in total) / n, 0.0)
    sse_two = max(squares - sum(v * v for v in s1) / n1 - sum(v * v for v in s0) / n0, 0.0)
    floor = params.min_std_m**2

    def score(sse: float, k: int, mixing: float) -> float:
        if n <= k:
            return -math.inf
        variance = max(sse / (d * (n - k)), floor, 1e-300)
        return mixing - 0.5 * n * d * math.log(2 * math.pi * variance) - 0.5 * d * (n - k) - 0.5 * k * (d + 1) * math.log(n)

    mixing = n0 * math.log(n0 / n) + n1 * math.log(n1 / n)
    return score(sse_two, 2, mixing) > score(sse_one, 1, 0.0), children


def xmeans(x: NDArray[np.float64], params: XMeansParams, min_cluster: int = 1) -> Clusters:
    """Cluster ``x`` (n, d) with X-means, then drop points far from their centre.

    Parameters
    ----------
    x : ndarray, shape (n, d)
        The samples (for a plane, its inliers in 3-D).
    params : XMeansParams
        ``max_clusters``, ``kmeans_iterations`` and ``outlier_factor``.
    min_cluster : int
        A split is only kept when both children have at least this many points.

    Returns
    -------
    Clusters
        Centres ordered by decreasing size and labels (n,), -1 for outliers: points farther from
        their centre than ``outlier_factor`` times the cluster's RMS distance to it.
    """
    x = check_samples(x)
    if len(x) == 0:
        return Clusters(np.zeros((0, x.shape[1])), np.zeros(0, np.intp))
    centres = x.mean(axis=0, keepdims=True)
    labels = np.zeros(len(x), np.intp)
    unsplittable: set[bytes] = set()  # memberships whose split test failed (the test is deterministic)
    while len(centres) < params.max_clusters:
        new_centres = []
        split_any = False
        k = len(centres)
        order = np.argsort(labels, kind="stable")
        bounds = np.searchsorted(labels[order], np.arange(k + 1)).tolist()
        for j in range(k):
            rows = order[bounds[j] : bounds[j + 1]]
            key = rows.tobytes()
            if len(new_centres) + (k - j) + 1 > params.max_clusters or len(rows) < 2 * min_cluster or key in unsplittable:
                new_centres.append(centres[j])
                continue
            accept, children = _split_test(x[rows], params, min_cluster, centres[j])
            if accept:
                new_centres.extend(children)
                split_any = True
            else:
                new_centres.append(centres[j])
                unsplittable.add(key)
        if not split_any:
            break
        centres, labels = kmeans(x, np.array(new_centres[: params.max_clusters]), params.kmeans_iterations)
    # outliers: far from their centre relative to the cluster's RMS radius
    distance = np.linalg.norm(x - centres[labels], axis=1)
    counts = np.bincount(labels, minlength=len(centres))
    rms = np.sqrt(np.bincount(labels, weights=distance**2, minlength=len(centres)) / np.maximum(counts, 1))
    labels = np.where(distance <= params.outlier_factor * rms[labels] + 1e-12, labels, -1)
    # order by size, renumber
    sizes = np.bincount(labels[labels >= 0], minlength=len(centres))
    order = np.argsort(-sizes, kind="stable")
    order = order[sizes[order] > 0]
    remap = np.full(len(centres), -1, np.intp)
    remap[order] = np.arange(len(order))
    return Clusters(centres[order], np.where(labels >= 0, remap[np.maximum(labels, 0)], -1))
