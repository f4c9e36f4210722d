"""The object card's Personalized-PageRank matrix against networkx (DESIGN.md section 4).

`t_ppr` = (1-c)(I - cT)^-1 with T = A^T / k, A the adjacency of the directed k-NN graph (edge p -> each of
its k neighbours), c = 0.85 (Eqs. def_transition_matrix, ppr_precompute_coef). For any restart vector s,
r = t_ppr @ s must equal networkx's `pagerank(G, alpha=c, personalization=s)` on that graph.
"""

import networkx as nx
import numpy as np
import pytest

N = 256
ALPHA = 0.85
NX_TOL = 1e-12

# Comparison tolerance. networkx stops its power iteration once the l1 change of one step is below
# N * tol (= 2.6e-10 here), which leaves a total l1 error of up to about N * tol * c / (1 - c) ~ 1.5e-9
# spread over the vector: entries below 1e-9 are beneath its resolution, so where both values are
# below 1e-9 they are compared absolutely (|a - b| <= 1e-9); every other entry must agree to a
# relative 1e-4 (t_ppr itself is stored as f32, ~6e-8 relative).
REL_TOL = 1e-4
TINY = 1e-9


@pytest.fixture(scope="module")
def card(vapo, tmp_path_factory):
    """The built-in mug's object card with N = 256 keypoints, written by `vapo-synth prepare`."""
    out = tmp_path_factory.mktemp("card")
    vapo("prepare", "--builtin", "mug", "--n", str(N), "--out", out)
    path = out / "obj_000001.npz"
    assert path.is_file(), f"`prepare --builtin mug --out {out}` did not write {path.name}"
    with np.load(path, allow_pickle=False) as z:
        for key in ("keypoints", "knn", "t_ppr"):
            assert key in z.files, f"{path.name} lacks {key!r} (has {z.files})"
        return {k: z[k] for k in z.files}


def pagerank(G, s):
    """networkx PageRank with restart vector s (dict node -> mass).

    `nx.pagerank` uses scipy in networkx 3.x; this suite depends only on numpy and networkx, so without
    scipy fall back to networkx's pure-Python implementation of the very same power iteration (same
    arguments, same l1 stopping rule).
    """
    kwargs = dict(alpha=ALPHA, personalization=s, tol=NX_TOL, max_iter=10000)
    try:
        import scipy  # noqa: F401
    except ImportError:
        from networkx.algorithms.link_analysis.pagerank_alg import _pagerank_python

        return _pagerank_python(G, **kwargs)
    return nx.pagerank(G, **kwargs)


def restart_vectors(n):
    """Named restart vectors: uniform over random subsets of several sizes, and a single node."""
    rng = np.random.default_rng(0)
    vectors = {}
    for name, size in (("all nodes", n), ("a quarter of the nodes", n // 4), ("7 nodes", 7)):
        nodes = rng.choice(n, size=size, replace=False)
        s = np.zeros(n)
        s[nodes] = 1.0 / size
        vectors[f"uniform over {name}"] = s
    single = np.zeros(n)
    single[int(rng.integers(n))] = 1.0
    vectors["single node"] = single
    return vectors


def test_card_shapes(card):
    keypoints, knn, t_ppr = card["keypoints"], card["knn"], card["t_ppr"]
    assert keypoints.dtype == np.float32 and keypoints.shape == (N, 3)
    assert knn.dtype == np.int32 and knn.ndim == 2 and knn.shape[0] == N and 0 < knn.shape[1] < N
    assert t_ppr.dtype == np.float32 and t_ppr.shape == (N, N)


def test_knn_excludes_self_and_is_valid(card):
    knn = card["knn"]
    n, k = knn.shape
    assert knn.min() >= 0 and knn.max() < n, "neighbour index out of range"
    self_hits = np.flatnonzero((knn == np.arange(n)[:, None]).any(axis=1))
    assert self_hits.size == 0, f"knn rows {self_hits[:10].tolist()} contain their own index"
    dup_rows = [p for p in range(n) if np.unique(knn[p]).size != k]
    assert not dup_rows, f"knn rows {dup_rows[:10]} repeat a neighbour"


def test_knn_ordered_by_distance_then_index(card):
    # DESIGN section 4: k nearest other keypoints ordered by (distance, index); distances in f64.
    kp = card["keypoints"].astype(np.float64)
    knn = card["knn"]
    d = np.linalg.norm(kp[knn] - kp[:, None, :], axis=2)  # (N, k) distance of each listed neighbour
    assert np.all(np.diff(d, axis=1) >= -1e-9), "knn rows are not sorted by distance"
    # No unlisted keypoint is strictly closer than the k-th listed one.
    full = np.linalg.norm(kp[:, None, :] - kp[None, :, :], axis=2)
    np.fill_diagonal(full, np.inf)
    kth = np.sort(full, axis=1)[:, knn.shape[1] - 1]
    assert np.allclose(d[:, -1], kth, rtol=0, atol=1e-6), "knn does not hold the k nearest keypoints"


def test_t_ppr_columns_sum_to_one(card):
    # Column-stochastic: r = t_ppr @ s sums to 1 whenever s does.
    sums = card["t_ppr"].astype(np.float64).sum(axis=0)
    worst = int(np.argmax(np.abs(sums - 1)))
    assert np.all(np.abs(sums - 1) <= 1e-4), f"column {worst} of t_ppr sums to {sums[worst]!r}"
    assert card["t_ppr"].min() >= -1e-7, "t_ppr has negative entries"


@pytest.mark.parametrize("name", list(restart_vectors(N)))
def test_t_ppr_matches_networkx_pagerank(card, name):
    knn, t_ppr = card["knn"], card["t_ppr"]
    n = knn.shape[0]
    G = nx.DiGraph()
    G.add_nodes_from(range(n))
    G.add_edges_from((p, int(q)) for p in range(n) for q in knn[p])

    s = restart_vectors(n)[name]
    pr = pagerank(G, {i: float(s[i]) for i in range(n)})
    expected = np.array([pr[i] for i in range(n)])
    got = t_ppr.astype(np.float64) @ s

    diff = np.abs(got - expected)
    scale = np.maximum(np.abs(got), np.abs(expected))
    tiny = scale < TINY  # both below networkx's resolution: compare absolutely
    ok = np.where(tiny, diff <= TINY, diff <= REL_TOL * scale)
    bad = np.flatnonzero(~ok)
    if bad.size:
        worst = bad[np.argmax(diff[bad] / np.maximum(scale[bad], TINY))]
        pytest.fail(
            f"{name}: {bad.size} of {n} entries differ; worst node {worst}: t_ppr @ s = {got[worst]!r}, "
            f"networkx = {expected[worst]!r}"
        )
    assert abs(got.sum() - 1) <= 1e-4
