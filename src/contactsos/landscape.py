"""The energy landscape of a resting body, numerically: its potential on the admissible
configurations A = {φ ≥ 0}, the critical level E* at which the rest stops being isolated,
and how far each coordinate reaches below E*. This is what the regional shapes are derived
from (`analysis.shapes.derived_shapes`, §IV-B), so that a user's own model needs no
hand-tuned G_I, G_O.

E* is the lowest energy at which the component of {E ≤ E*} ∩ A that holds the rest reaches
another equilibrium (the rimless wheel pivoting onto its next pair of spokes, a box tipping
onto its side) or a state from which the body leaves. Since kinetic energy is ≥ 0 it is a
property of the potential U on configurations: the mountain pass from the rest. It is found
by a minimax flood over a grid of the analysed configuration coordinates (translations in a
box scaled by the contact geometry, angles over the whole circle) and refined at the pass
to the balance point on its closed contacts, ∇U = Σ λ_i ∇φ_i (tipping on one foot)."""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize, minimize_scalar, root

from .model import ContactSystem
from .poly import compile_polynomial

__all__ = ["Landscape", "Critical", "critical_level", "axis_reach", "derive"]

GRID_NODES = 250_000     # nodes of the configuration grid (per dimension: its d-th root,
PER_AXIS = 500           # at most this many)
DROP = 0.25              # a pass is crossed when the flood falls by this share of its level
RANGE_DOUBLINGS = 3      # translations' box doubled at most this often looking for E*
CREST = 0.05             # a profile that falls this share of E* below its top has crested


@dataclass(frozen=True)
class Critical:
    """E* (relative to the rest), where it is (`q`, the pass configuration), `kind`
    ("equilibrium": the flood falls into another basin; "escape": it leaves the box through
    a translation), the closed contacts at the pass, and the grid's own estimate."""
    E_star: float
    q: tuple
    kind: str
    contacts: tuple
    coarse: float

    def describe(self) -> str:
        on = f" balancing on {', '.join(self.contacts)}" if self.contacts else ""
        return f"E* = {self.E_star:.4g} ({self.kind}{on})"


class Landscape:
    """U(q), ∇U = C(q, 0), φ(q), ∇φ = J and H(q) of a system, vectorised over rows of
    configurations in the system's own coordinates. U is the declared energy at v = 0 or,
    without one, the line integral of C(q, 0) from the rest (None when C(q, 0) is not a
    gradient: `conservative`)."""

    def __init__(self, system: ContactSystem):
        pm = system.poly
        self.system, self.pm = system, pm
        self._cache: dict = {}
        self.dims = tuple(c.index for c in pm.coords if c.kind != "ignored")
        self.angle = tuple(c.kind == "angle" for c in pm.coords if c.kind != "ignored")
        self._zero_v = np.zeros(system.n)
        nodes, weights = np.polynomial.legendre.leggauss(10)
        self._gauss = ((nodes + 1) / 2, weights / 2)
        self.conservative = pm.energy is not None or self._curl_free()
        self.flat = self._flat() if self.conservative else ()

    def _flat(self, samples: int = 16) -> tuple:
        """The analysed coordinates that change neither U nor any gap (a box's yaw on flat
        ground): the grid holds them at the rest, as the energy cannot tell them apart."""
        rng = np.random.default_rng(1)
        Q = np.tile(self.system.q0, (samples, 1))
        Q[:, list(self.dims)] += rng.uniform(-1.0, 1.0, (samples, len(self.dims)))
        base = np.column_stack([self.potential(Q), self.gaps(Q)])
        out = []
        for j in self.dims:
            moved = Q.copy()
            moved[:, j] += rng.uniform(-1.0, 1.0, samples)
            other = np.column_stack([self.potential(moved), self.gaps(moved)])
            if np.allclose(base, other, rtol=1e-9, atol=1e-12):
                out.append(j)
        return tuple(out)

    def _x(self, Q):
        Q = np.atleast_2d(Q)
        return self.pm.states(Q, np.zeros((len(Q), self.system.n)))

    def _eval(self, polys, Q) -> np.ndarray:
        X = self._x(Q)
        return np.column_stack([self._compiled(p)(X) for p in polys])

    def _compiled(self, p):
        """p compiled once (`poly.compile_polynomial`; the model's polynomials persist)."""
        f = self._cache.get(id(p))
        if f is None:
            f = self._cache[id(p)] = compile_polynomial(p, self.pm.x)
        return f

    def gradient(self, Q) -> np.ndarray:
        """C(q, 0): ∇U in the system's coordinates."""
        return self._eval(self.pm.C, Q)

    def gaps(self, Q) -> np.ndarray:
        return self._eval(self.pm.phi, Q) if self.pm.phi else np.zeros((len(Q), 0))

    def gap_gradients(self, q) -> np.ndarray:
        """J_i(q) as rows, one per contact."""
        return np.array([self._eval(J, q)[0] for J in self.pm.J])

    def mass_matrix(self, q) -> np.ndarray:
        n = self.system.n
        return self._eval(self.pm.H.ravel(), q)[0].reshape(n, n)

    def potential(self, Q) -> np.ndarray:
        """U(q) − U(q₀)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if self.pm.energy is not None:
            return self._compiled(self.pm.energy)(self._x(Q))
        D = Q - self.system.q0
        t, w = self._gauss
        total = np.zeros(len(Q))
        for ti, wi in zip(t, w):
            total += wi * np.sum(self.gradient(self.system.q0 + ti * D) * D, axis=1)
        return total

    def _curl_free(self, samples: int = 6) -> bool:
        """C(q, 0) is a gradient: the line integral along two paths agrees (straight, and
        coordinate by coordinate) at random configurations near the rest."""
        rng = np.random.default_rng(0)
        q0 = self.system.q0
        for _ in range(samples):
            q = q0.copy()
            q[list(self.dims)] += rng.uniform(-0.5, 0.5, len(self.dims))
            straight = self.potential(q[None])[0]
            bent, corner = 0.0, q0.copy()
            for j in self.dims:
                step = corner.copy()
                step[j] = q[j]
                bent += _segment(self, corner, step)
                corner = step
            if abs(straight - bent) > 1e-6 * max(1.0, abs(straight)):
                return False
        return True


def _segment(land: Landscape, a, b) -> float:
    t, w = land._gauss
    pts = a + t[:, None] * (b - a)
    return float(np.sum(w * (land.gradient(pts) @ (b - a))))


def _land(model) -> Landscape:
    """A system's Landscape, built once by the caller that holds one (`derive`)."""
    return model if isinstance(model, Landscape) else Landscape(model)


# ---------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class _Grid:
    axes: tuple          # per analysed coordinate: offsets from q₀
    periodic: tuple      # an angle over the whole circle
    escape: tuple        # a translation: leaving through its edge is leaving
    Q: np.ndarray        # every node, in the system's coordinates
    U: np.ndarray        # potential (inf where inadmissible)


def _length_scale(land: Landscape) -> float:
    """The contact geometry's size: open gaps at the rest and the levers ∂φ/∂θ of angles."""
    q0 = land.system.q0[None]
    sizes = list(np.abs(land.gaps(q0)[0]))
    if land.pm.J:
        G = land.gap_gradients(q0)
        sizes += [abs(G[i, j]) for i in range(len(G))
                  for j, ang in zip(land.dims, land.angle) if ang]
    big = max(sizes, default=0.0)
    return big if big > 1e-9 else 1.0


def _grid(land: Landscape, halves) -> _Grid:
    """Nodes over q₀ + [−h_j, h_j] per analysed coordinate (h_j None: an angle's whole
    circle), GRID_NODES in all."""
    d = max(1, len(land.dims) - len(land.flat))
    per = min(PER_AXIS, max(9, int(round(GRID_NODES ** (1.0 / d)))))
    axes = []
    for j, h in zip(land.dims, halves):
        if j in land.flat:
            axes.append(np.zeros(1))
        elif h is None:
            n = per + per % 2                          # even: 0 is a node
            axes.append(np.linspace(-math.pi, math.pi, n, endpoint=False))
        else:
            axes.append(np.linspace(-h, h, per + 1 - per % 2))
    mesh = np.meshgrid(*axes, indexing="ij")
    Q = np.tile(land.system.q0, (mesh[0].size, 1))
    for k, j in enumerate(land.dims):
        Q[:, j] += mesh[k].ravel()
    U = land.potential(Q)
    gaps = land.gaps(Q)
    admissible = np.all(gaps >= -1e-12, axis=1) if gaps.shape[1] else np.ones(len(Q), bool)
    U = np.where(admissible, U, np.inf)
    return _Grid(tuple(axes), tuple(h is None for h in halves),
                 tuple(not ang and j not in land.flat for j, ang in zip(land.dims, land.angle)),
                 Q, U)


def _flood(grid: _Grid):
    """Minimax flood from the rest node: nodes in order of the lowest possible highest U on
    a path to them. Returns (pass level, pass node, kind) at the first node that lies DROP
    below the level reached (another basin, or a translation's edge), else None."""
    shape = tuple(len(a) for a in grid.axes)
    start = int(np.ravel_multi_index(tuple(int(np.argmin(np.abs(a))) for a in grid.axes),
                                     shape))
    U = grid.U
    if not np.isfinite(U[start]):
        return None
    done = np.zeros(U.size, bool)
    heap = [(U[start], start)]
    level, level_node = -np.inf, start
    while heap:
        p, node = heapq.heappop(heap)
        if done[node]:
            continue
        done[node] = True
        if p > level:
            level, level_node = p, node
        idx = np.unravel_index(node, shape)
        edge = any(out and (i == 0 or i == n - 1)
                   for i, n, out in zip(idx, shape, grid.escape))
        if level > 0 and U[node] < level - DROP * level:
            return level, level_node, "escape" if edge else "equilibrium"
        for k, n in enumerate(shape):
            for step in (-1, 1):
                j = idx[k] + step
                if grid.periodic[k]:
                    j %= n
                elif not 0 <= j < n:
                    continue
                nb = int(np.ravel_multi_index(idx[:k] + (j,) + idx[k + 1:], shape))
                if not done[nb] and np.isfinite(U[nb]):
                    heapq.heappush(heap, (max(p, U[nb]), nb))
    return None


def _balance(land: Landscape, q, closed) -> np.ndarray | None:
    """The configuration near q where ∇U = Σ λ_i ∇φ_i with φ_i = 0 on the closed
    contacts (a constrained critical point: the pass itself), or None. Flat coordinates
    stay at q's (they move nothing)."""
    dims = [j for j in land.dims if j not in land.flat]
    k = len(closed)

    def residual(z):
        qq = q.copy()
        qq[dims] = z[:len(dims)]
        lam = z[len(dims):]
        grad = land.gradient(qq[None])[0][dims]
        rows = land.gap_gradients(qq[None])[list(closed)][:, dims] if k else np.zeros((0,
                                                                                      len(dims)))
        gaps = land.gaps(qq[None])[0][list(closed)]
        return np.concatenate([grad - rows.T @ lam, gaps])

    z0 = np.concatenate([q[dims], np.zeros(k)])
    if k:
        rows = land.gap_gradients(q[None])[list(closed)][:, dims]
        z0[len(dims):] = np.linalg.lstsq(rows.T, land.gradient(q[None])[0][dims], rcond=None)[0]
    sol = root(residual, z0, method="hybr")
    if not sol.success or np.any(sol.x[len(dims):] < -1e-9):
        return None
    out = q.copy()
    out[dims] = sol.x[:len(dims)]
    return out


def critical_level(system: ContactSystem | Landscape) -> Critical | None:
    """E* of the rest (module docstring), or None: no pass in the largest box searched
    (a body that only rises, like the bean bag), or a potential that cannot be built. The
    flood runs first over the whole circle of each angle and translations in a box scaled
    by the contact geometry (doubled while nothing is found), then again zoomed on the
    pass it found (`_zoom`), so that thin admissible wedges are resolved."""
    land = _land(system)
    if not land.conservative or not land.dims:
        return None
    half = 2.0 * _length_scale(land)
    for _ in range(RANGE_DOUBLINGS + 1):
        halves = [None if ang else half for ang in land.angle]
        grid = _grid(land, halves)
        found = _flood(grid)
        if found is not None:
            fine = _grid(land, _zoom(land, grid, found, halves))
            again = _flood(fine)
            return _refine(land, fine, *again) if again is not None else \
                _refine(land, grid, *found)
        if all(land.angle):
            return None
        half *= 2.0
    return None


def _zoom(land: Landscape, grid: _Grid, found, halves) -> list:
    """Per-coordinate half-widths around the rest that hold the pass 2.5 times over (at
    least three coarse steps; a translation also 3·level/|∂U/∂q_j| when gravity acts along
    it), never wider than the coarse grid."""
    level, node, _ = found
    offset = grid.Q[node] - land.system.q0
    slope = np.abs(land.gradient(land.system.q0[None])[0])
    out = []
    for k, (j, h) in enumerate(zip(land.dims, halves)):
        if len(grid.axes[k]) == 1:           # a flat coordinate, held at the rest
            out.append(h)
            continue
        step = grid.axes[k][1] - grid.axes[k][0]
        want = max(2.5 * abs(offset[j]), 3 * step)
        if h is None:
            out.append(None if want >= math.pi else want)
        else:
            if slope[j] > 0:
                want = max(want, 3 * level / slope[j])
            out.append(min(h, want))
    return out


def _refine(land: Landscape, grid: _Grid, level, node, kind) -> Critical:
    """The pass refined to a balance point (`_balance`) on the k contacts nearest to
    touching at the grid's pass node, for each k: the admissible one whose energy is
    closest to the grid's level (within DROP of it), else the grid's own pass."""
    q = grid.Q[node].copy()
    names = land.system.contact_names
    order = [int(i) for i in np.argsort(land.gaps(q[None])[0])]
    found = []
    for k in range(len(order) + 1):
        closed = tuple(sorted(order[:k]))
        balanced = _balance(land, q, closed)
        if balanced is None or not np.all(land.gaps(balanced[None])[0] >= -1e-9):
            continue
        E = float(land.potential(balanced[None])[0])
        if 0 < E and abs(E - level) <= DROP * level:
            found.append((abs(E - level), E, tuple(balanced), closed))
    if not found:
        return Critical(float(level), tuple(q), kind, (), float(level))
    _, E, at, closed = min(found)
    return Critical(E, at, kind, tuple(names[i] for i in closed), float(level))


# ------------------------------------------------------------ reach per coordinate
def _lowest(land: Landscape, q_start, j, value):
    """(min U(q) over A with q_j = value, its argmin) with the other analysed coordinates
    free, searched from q_start; (nan, q_start) when no admissible q was found."""
    dims = [i for i in land.dims if i != j]
    base = q_start.copy()
    base[j] = value

    def at(z):
        qq = base.copy()
        qq[dims] = z
        return qq[None]

    if dims:
        cons = [{"type": "ineq", "fun": lambda z: land.gaps(at(z))[0],
                 "jac": lambda z: land.gap_gradients(at(z))[:, dims]}] if land.pm.phi else []
        res = minimize(lambda z: land.potential(at(z))[0], base[dims], method="SLSQP",
                       jac=lambda z: land.gradient(at(z))[0][dims], constraints=cons,
                       options={"maxiter": 200, "ftol": 1e-12})
        z = res.x
    else:
        z = np.zeros(0)
    q = at(z)
    if land.pm.phi and not np.all(land.gaps(q)[0] >= -1e-7):
        return math.nan, q_start
    return float(land.potential(q)[0]), q[0]


def axis_reach(system: ContactSystem | Landscape, E_star: float, limit: float) -> dict:
    """{q index: t}: for each analysed coordinate, the smallest offset t from the rest (on
    either side that is admissible) at which the lowest energy with q_j = q₀_j ± t reaches
    E* — the half-axis of an energy-matched shape. Translations are searched up to `limit`,
    angles up to π; a coordinate that never reaches E* gets the search's end, one whose
    admissible range ends first gets that end."""
    land = _land(system)
    return {j: _reach(land, j, math.pi if ang else limit, E_star)
            for j, ang in zip(land.dims, land.angle)}


def _reach(land: Landscape, j: int, end: float, E_star: float) -> float:
    """The smaller over both sides of `_reach_side`."""
    return min(_reach_side(land, j, end, E_star, sign) for sign in (1.0, -1.0))


def _reach_side(land: Landscape, j: int, end: float, E_star: float, sign: float) -> float:
    """Where the profile t ↦ min U(q₀ + sign·t e_j) first reaches E*, or its first crest
    if it turns down before (the basin ends there; at the pass the two coincide, the
    profile touching E* from below); `end` if neither, or if this side is inadmissible."""
    q0 = land.system.q0
    ts, Us, start = [0.0], [0.0], q0.copy()

    def profile(t):
        return _lowest(land, start, j, q0[j] + sign * t)[0]

    for t in np.linspace(0.0, end, 65)[1:]:
        U, q = _lowest(land, start, j, q0[j] + sign * t)
        if math.isnan(U):                  # the admissible range ends before t
            return ts[-1] if ts[-1] > 0 else end
        if U >= E_star:
            return float(brentq(lambda s: profile(s) - E_star, ts[-1], t, xtol=1e-7 * end))
        if max(Us) > CREST * E_star and U < max(Us) - CREST * E_star:    # past a crest
            # below E* (a real rise and fall, not the optimiser's noise)
            top = int(np.argmax(Us))
            crest = minimize_scalar(lambda s: -profile(s), bounds=(ts[max(0, top - 1)], t),
                                    method="bounded", options={"xatol": 1e-7 * end})
            return float(crest.x)
        ts.append(t)
        Us.append(U)
        start = q
    return end


# ------------------------------------------------------------------- the recipe
OUTER_K = np.linspace(1.0, 0.6, 9)          # position half-axes: k₀·k, k₀ through the pass
OUTER_C = np.linspace(1.06, 1.6, 28)        # velocity half-axes: c × the kinetic reach,
                                            # ≥ 6 % beyond it (strict in every velocity)
LEVEL_TIE = 2e-3                            # levels this close count as equal
REFINES = 6                                 # SLSQP-refined G_O candidates at most


@dataclass(frozen=True)
class Recipe:
    """Energy-matched shapes as half-axes per analysis-state variable name: `inner` (the
    energy reaches E* at each axis end, every other coordinate at rest), `outer` (G_O: the
    positions' ellipsoid through the pass, scaled by k, velocities c × their kinetic
    reach) and `level`, the lowest energy on ∂G_O ∩ A found on the grid, relative to E*."""
    critical: Critical
    inner: dict
    outer: dict
    level: float
    k: float
    c: float

    def describe(self) -> str:
        return (f"shapes derived from the energy: {self.critical.describe()}; G_O boundary "
                f"at ≥ {self.level:.3f} E* (positions ×{self.k:.2f} through the pass, "
                f"velocities ×{self.c:.2f} the kinetic reach)")


def _inner_axes(land: Landscape, crit: Critical, reach: dict) -> dict:
    """{x name: half-axis}: x̃ ↦ t, an angle's (s, w) ↦ (sin t, 1 − cos t) (s at most 1),
    a velocity ↦ √(2E*/H_jj(q₀))."""
    H = land.mass_matrix(land.system.q0[None])
    out = {}
    for c in land.pm.coords:
        if c.kind == "translation":
            out[c.vars[0].get_name()] = reach[c.index]
        elif c.kind == "angle":
            t = reach[c.index]
            out[c.vars[0].get_name()] = math.sin(min(t, math.pi / 2))
            out[c.vars[1].get_name()] = 1 - math.cos(t)
    for j, v in enumerate(land.system.v):
        out[v.get_name()] = math.sqrt(2 * crit.E_star / H[j, j])
    return out


class _Shell:
    """The lowest energy on ∂G_O ∩ A for G_O's half-axes (b_pos over the positions, c·a_vel
    over the velocities), relative to E*: the min over admissible q with g_pos(q) ≤ 1 of
    U(q) + (1 − g_pos(q))·c²·κ(q), κ(q) = λ_min(½ D H(q) D), D = diag(a_vel) — the least
    kinetic energy on the velocity shell that is left. `grid_level` scans the grid's
    nodes (precomputed once); `level` refines the lowest by SLSQP, since the grid misses the
    thin admissible wedges where a body balances."""

    def __init__(self, land: Landscape, grid: _Grid, a_vel, E_star):
        n, self.land, self.E_star = land.system.n, land, E_star
        self.D = np.diag(a_vel)
        self.npos = len(land.pm.positions)
        live = np.flatnonzero(np.isfinite(grid.U))
        self.Q, self.U = grid.Q[live], grid.U[live]
        self.X = land._x(self.Q)[:, :self.npos]
        H = land._eval(land.pm.H.ravel(), self.Q).reshape(-1, n, n)
        self.kappa = 0.5 * np.linalg.eigvalsh(self.D @ H @ self.D)[:, 0]

    def grid_level(self, b_pos, c) -> float:
        g = np.sum((self.X / b_pos) ** 2, axis=1)
        ok = g <= 1.0
        if not ok.any():
            return -math.inf
        return float(np.min(self.U[ok] + (1 - g[ok]) * c * c * self.kappa[ok])) / self.E_star

    def _F(self, Q, b_pos, c):
        land, n = self.land, self.land.system.n
        g = np.sum((land._x(Q)[:, :self.npos] / b_pos) ** 2, axis=1)
        H = land._eval(land.pm.H.ravel(), Q).reshape(-1, n, n)
        kappa = 0.5 * np.linalg.eigvalsh(self.D @ H @ self.D)[:, 0]
        return land.potential(Q) + (1 - g) * c * c * kappa, g

    def level(self, b_pos, c, starts: int = 8) -> float:
        land, dims = self.land, list(self.land.dims)
        g = np.sum((self.X / b_pos) ** 2, axis=1)
        ok = np.flatnonzero(g <= 1.0)
        if not ok.size:
            return -math.inf
        vals = self.U[ok] + (1 - g[ok]) * c * c * self.kappa[ok]
        order = ok[np.argsort(vals)]
        best = float(vals.min())
        full = lambda z: _with(land.system.q0, dims, z)
        cons = [{"type": "ineq", "fun": lambda z: 1 - self._F(full(z), b_pos, c)[1]}]
        if land.pm.phi:
            cons.append({"type": "ineq", "fun": lambda z: land.gaps(full(z))[0]})
        for node in order[:: max(1, len(order) // starts)][:starts]:
            res = minimize(lambda z: self._F(full(z), b_pos, c)[0][0], self.Q[node][dims],
                           method="SLSQP", constraints=cons,
                           options={"maxiter": 100, "ftol": 1e-12})
            q = full(res.x)
            F, gq = self._F(q, b_pos, c)
            if gq[0] <= 1 + 1e-9 and (not land.pm.phi or np.all(land.gaps(q)[0] >= -1e-9)):
                best = min(best, float(F[0]))
        return best / self.E_star


def _with(q0, dims, z) -> np.ndarray:
    q = np.array(q0, dtype=float)
    q[dims] = z
    return q[None]


def derive(system: ContactSystem) -> Recipe | None:
    """The energy-matched shapes of `system` (class docstring), or None when it has no
    critical level (`critical_level`). G_O's position ellipsoid has the inner half-axes, or
    the pass's coordinate where that is farther (a basin that ends sooner on one side than
    on the other, as a stool's over a foot and over an edge), scaled by k₀ to pass through
    the pass; its velocity half-axes are the smallest multiple c of the kinetic reach whose
    boundary stays at E* (to LEVEL_TIE), else the (k, c) whose boundary is highest."""
    land = Landscape(system)
    crit = critical_level(land)
    if crit is None:
        return None
    reach = axis_reach(land, crit.E_star, 8 * _length_scale(land))
    inner = _inner_axes(land, crit, reach)
    pos_names = [x.get_name() for x in land.pm.positions]
    a_pos = np.array([inner[n] for n in pos_names])
    a_vel = np.array([inner[v.get_name()] for v in system.v])
    x_pass = land._x(np.array(crit.q)[None])[0, :len(pos_names)]
    a_pos = np.maximum(a_pos, np.abs(x_pass))      # an asymmetric basin: cover the pass
    k0 = max(1.0, float(np.sqrt(np.sum((x_pass / a_pos) ** 2))))
    by_name = dict(zip(pos_names, a_pos))
    halves = [None if c.kind == "angle" else max(1.25 * k0 * by_name[c.vars[0].get_name()],
                                                   1e-6)
              for c in land.pm.coords if c.kind != "ignored"]
    shell = _Shell(land, _grid(land, halves), a_vel, crit.E_star)
    scan = ((k, c) for k in OUTER_K for c in OUTER_C        # the largest G_O first
            if shell.grid_level(k0 * k * a_pos, c) >= 1 - LEVEL_TIE)
    best, tried = (-math.inf, 1.0, 1.0), 0
    for k, c in scan:
        level = shell.level(k0 * k * a_pos, c)
        tried += 1
        if level > best[0] + LEVEL_TIE:
            best = (level, k, c)
        if level >= 1 - LEVEL_TIE or tried == REFINES:
            break
    if not tried:                          # nothing stays at E*: the highest the grid sees
        k, c = max(((k, c) for k in OUTER_K for c in OUTER_C),
                   key=lambda kc: shell.grid_level(k0 * kc[0] * a_pos, kc[1]))
        best = (shell.level(k0 * k * a_pos, c), k, c)
    level, k, c = best
    outer = dict(zip(pos_names, k0 * k * a_pos))
    outer.update({v.get_name(): c * a for v, a in zip(system.v, a_vel)})
    return Recipe(crit, inner, outer, level, float(k0 * k), float(c))
