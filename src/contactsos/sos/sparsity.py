"""Term sparsity: each SOS multiplier's Gram matrix split into blocks over the cliques of its
term-sparsity graph (Wang, Magron & Lasserre, "TSSOS: a moment-SOS hierarchy that exploits
term sparsity", SIAM J. Optim. 31(1), 2021, §3 and §5; "Chordal-TSSOS", ibid. 31(1), 2021).

For one identity p = σ₀ + Σ σ_k g_k + Σ τ_l h_l (mod I), let S be the support the identity
can use: p's and the constraints' monomials, the squares of σ₀'s basis and what the free τ_l h_l
reach. σ_k's graph has its basis monomials as nodes and an edge β–γ when some monomial of
β·γ·g_k (reduced modulo I) lies in S. The graph is completed — to its connected components
("block", TSSOS's block closure) or by a minimum-degree chordal extension whose cliques are
merged where that is cheaper ("chordal") — and
σ_k = Σ_c b_cᵀ Q_c b_c over its cliques c, Q_c ⪰ 0. Each further step adds to S the supports
g_k·β·γ of the completed graphs' edges and rebuilds the graphs; the steps stop at a fixed
point or after `steps`.

A restriction whatever the graph: a sum of SOS blocks is SOS, so a certificate of the sparse
program is one of the dense one, and the checker needs nothing new. The graph only decides
how much is lost. Monomials are hashed to int64 keys (a random linear form of the exponents);
a collision can only add an edge."""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Polynomial
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..poly import CircleIdeal, is_constant

__all__ = ["MODES", "term_cliques"]

MODES = ("block", "chordal")


class _Supports:
    """Monomials over fixed variables as exponent rows and their keys, with products reduced
    modulo the circle ideal (w^k ≡ a_k(s) + b_k(s)·w, `CircleIdeal.power_coefficients`)."""

    def __init__(self, variables, pairs):
        self.index = {v.get_id(): i for i, v in enumerate(variables)}
        self.pairs = [(self.index[s.get_id()], self.index[w.get_id()]) for s, w in pairs
                      if s.get_id() in self.index and w.get_id() in self.index]
        rng = np.random.default_rng(20210101)
        self.weights = rng.integers(1, 2**62, size=len(variables), dtype=np.int64)

    def rows(self, monomials) -> np.ndarray:
        out = np.zeros((len(monomials), len(self.index)), dtype=np.int64)
        for r, m in enumerate(monomials):
            for v, k in m.get_powers().items():
                out[r, self.index[v.get_id()]] = k
        return out

    def support(self, p: Polynomial) -> np.ndarray:
        return self.rows([m for m, c in p.monomial_to_coefficient_map().items()
                          if not (is_constant(c) and c.Evaluate() == 0.0)])

    def keys(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(keys of the reduced monomials of each row, the row each came from)."""
        owner = np.arange(len(rows))
        for si, wi in self.pairs:
            k = rows[:, wi]
            keep = k <= 1
            parts, owners = [rows[keep]], [owner[keep]]
            for kv in np.unique(k[~keep]):
                a, b = CircleIdeal.power_coefficients(int(kv))
                sel = k == kv
                for e, w in [(e, 0) for e, c in a if c] + [(e, 1) for e, c in b if c]:
                    r = rows[sel].copy()
                    r[:, si] += e
                    r[:, wi] = w
                    parts.append(r)
                    owners.append(owner[sel])
            rows, owner = np.concatenate(parts), np.concatenate(owners)
        return rows @ self.weights, owner


def _edges(sup: _Supports, basis_rows, g_rows, known) -> np.ndarray:
    """Upper-triangle pairs (i, j) of the basis with some reduced β_i·β_j·α in `known`."""
    i, j = np.triu_indices(len(basis_rows), 1)
    pair = basis_rows[i] + basis_rows[j]
    hit = np.zeros(len(i), dtype=bool)
    for alpha in g_rows:
        keys, owner = sup.keys(pair + alpha)
        hit[owner[np.isin(keys, known)]] = True
    return np.stack([i[hit], j[hit]], axis=1)


def _components(n: int, edges: np.ndarray) -> list[list[int]]:
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    return [list(np.flatnonzero(label == c)) for c in range(count)]


def _chordal_cliques(n: int, edges: np.ndarray) -> list[list[int]]:
    """Maximal cliques of a minimum-degree chordal extension: eliminate the node of least
    degree, join its neighbours; each node with its neighbours at elimination is a clique."""
    adj = [set() for _ in range(n)]
    for a, b in edges:
        adj[a].add(b)
        adj[b].add(a)
    alive, cliques = set(range(n)), []
    while alive:
        v = min(alive, key=lambda u: (len(adj[u]), u))
        nbrs = adj[v]
        cliques.append(frozenset(nbrs | {v}))
        for a in nbrs:
            adj[a] |= nbrs - {a}
            adj[a].discard(v)
        alive.discard(v)
    maximal = [c for c in cliques if not any(c < d for d in cliques)]
    return [sorted(c) for c in _merged(list(dict.fromkeys(maximal)))]


def _merged(cliques: list) -> list:
    """Merge overlapping cliques while that lowers Σ|C|³ (Garstka, Cannon & Goulart, "A
    clique graph based merging strategy for decomposable SDPs", IFAC 2020): two blocks
    sharing most of their monomials cost more than their union, in variables and in the
    equalities that tie the shared entries."""
    while True:
        best, pair = 0, None
        for a in range(len(cliques)):
            for b in range(a + 1, len(cliques)):
                if cliques[a] & cliques[b]:
                    gain = (len(cliques[a]) ** 3 + len(cliques[b]) ** 3
                            - len(cliques[a] | cliques[b]) ** 3)
                    if gain > best:
                        best, pair = gain, (a, b)
        if pair is None:
            return cliques
        a, b = pair
        cliques = [c for k, c in enumerate(cliques) if k not in pair] + [
            cliques[a] | cliques[b]]


def _complete(n: int, edges: np.ndarray, mode: str) -> list[list[int]]:
    return _components(n, edges) if mode == "block" else _chordal_cliques(n, edges)


def _clique_support(sup: _Supports, basis_rows, g_rows, cliques) -> np.ndarray:
    """Keys of g·β·γ over every pair (β = γ included) inside a clique."""
    out = []
    for c in cliques:
        i, j = np.triu_indices(len(c))
        pair = basis_rows[c][i] + basis_rows[c][j]
        for alpha in g_rows:
            out.append(sup.keys(pair + alpha)[0])
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def term_cliques(variables, pairs, given, sos_terms, free_terms, mode: str,
                 steps: int = 1) -> list[list[tuple]]:
    """The cliques of each SOS term's completed term-sparsity graph (module docstring).

    given: the polynomials whose monomials start S (p, every constraint, fixed products);
    sos_terms: [(basis, g), ...]; free_terms: [(basis, h), ...]. S also holds the squares of
    every SOS basis and all that the free terms reach. Returns, per SOS term, its cliques as
    tuples of basis monomials in basis order. steps ≥ 1; 0 iterates to the fixed point."""
    if mode not in MODES:
        raise ValueError(f"term sparsity {mode!r}: use one of {MODES}")
    sup = _Supports(variables, pairs)
    rows = [(sup.rows(basis), sup.support(g)) for basis, g in sos_terms]
    known = [sup.keys(sup.support(q))[0] for q in given]
    known += [sup.keys(2 * b_rows)[0] for b_rows, _ in rows]
    for basis, h in free_terms:
        b_rows = sup.rows(basis)
        known += [sup.keys(b_rows + alpha)[0] for alpha in sup.support(h)]
    known = np.unique(np.concatenate(known))
    cliques, step = None, 0
    while steps == 0 or step < steps:
        new = [_complete(len(b), _edges(sup, b, g, known), mode) for b, g in rows]
        if new == cliques:
            break
        cliques, step = new, step + 1
        grown = [_clique_support(sup, b, g, c) for (b, g), c in zip(rows, cliques)]
        known = np.unique(np.concatenate([known, *grown]))
    return [[tuple(basis[i] for i in c) for c in cl]
            for (basis, _), cl in zip(sos_terms, cliques)]
