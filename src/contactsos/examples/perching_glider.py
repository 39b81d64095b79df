"""The perching glider (§V-C, Figs. 4–5): a two-link glider whose feet grip a wall."""

from __future__ import annotations

import math

import numpy as np
from pydrake.symbolic import Expression, Jacobian, Variable, cos, sin

from ..errors import ModelError
from ..model import Contact, ContactSystem, Cover, from_lagrangian
from ._params import checked, finite, nonnegative, positive

__all__ = ["perching_glider", "nose_gap", "foot_force", "foot_overload", "foot_overload_cover",
           "unsafe_sets", "figure5_slices", "FOOT_FORCE_PIECES"]

FOOT_FORCE_PIECES = 64      # half-planes covering the foot-force set (`foot_overload_cover`)


def _points(q, p):
    """Positions (x out of the wall, z up; the foot at the origin) of the leg's and the body's
    centres of mass, the tail and the nose, as (x, z) pairs of expressions in q = (θ̂₁, θ̂₂)."""
    t1, t2 = q
    leg = (sin(t1), -cos(t1))                          # unit vector foot → hip
    boom = (sin(t1 + t2), -cos(t1 + t2))               # unit vector hip → tail

    def along(a, b):                                   # l_leg · leg + b · boom
        return tuple(p["l_leg"] * a * e1 + b * e2 for e1, e2 in zip(leg, boom))

    return {"leg": along(0.5, 0.0), "body": along(1.0, -p["c_body"]),
            "tail": along(1.0, p["l_tail"]), "nose": along(1.0, -p["l_nose"])}


def _times(M, x):
    """Matrix (rows of expressions) times vector, without numpy's object ufuncs."""
    return [sum((a * b for a, b in zip(row, x)), Expression(0.0)) for row in M]


@checked(l_leg=positive("the leg's length in m"), l_tail=positive("the tail's length in m"),
         l_nose=positive("the nose's length in m"),
         c_body=finite("the body's centre of mass ahead of the hip in m"),
         m_leg=positive("the leg's mass in kg"), m_body=positive("the body's mass in kg"),
         I_leg=positive("the leg's moment of inertia in kg m²"),
         I_body=positive("the body's moment of inertia in kg m²"),
         k=positive("the hip spring's stiffness in N m/rad"),
         b=nonnegative("the hip damper in N m s/rad"),
         rest_angle=finite("the leg's rest angle from the vertical in rad"),
         mu=nonnegative("the Coulomb friction coefficient"),
         foot_force_limit=positive("the spines' force limit in N"), g=positive("gravity in m/s²"))
def perching_glider(l_leg: float = 0.25, l_tail: float = 0.25, l_nose: float = 0.35,
                    c_body: float = 0.03, m_leg: float = 0.03, m_body: float = 0.37,
                    I_leg: float = 0.03 * 0.25 ** 2 / 12, I_body: float = 0.012,
                    k: float = 1.0, b: float = 0.05, rest_angle: float = 0.2604,
                    mu: float = 0.4, foot_force_limit: float = 4.5,
                    g: float = 9.81) -> ContactSystem:
    """q = (θ̂₁, θ̂₂): θ̂₁ the leg's angle from the downward vertical (positive away from the
    wall), θ̂₂ the hip joint angle (body relative to leg). The wall is x = 0, the foot is
    pinned at the origin (microspines engaged); the leg hangs from the foot to the hip; the
    body is a straight link through the hip with the tail l_tail behind and the nose l_nose
    ahead. The tail is a contact (φ = tail's x ≥ 0) that slides along the wall (tangent: the
    tail's height) with Coulomb friction; a torsional spring–damper acts on θ̂₂.

    Parameters (the paper adapts [12] without numbers; a 0.4 kg, 0.6 m glider):
    - m_leg = 0.03 kg, l_leg = 0.25 m, a uniform leg (I_leg = m l²/12);
    - m_body = 0.37 kg, I_body = 0.012 kg m² (≈ m L²/12 of the 0.6 m fuselage), its centre of
      mass c_body = 0.03 m ahead of the hip; l_tail = l_leg = 0.25 m, so foot, hip and tail form
      an isosceles triangle when the tail touches the wall and the rest has θ̂₂ = −2 θ̂₁: with
      rest_angle = 0.2604 the rest is (0.2604, −0.5208), the paper's offsets
      (θ₁ = θ̂₁ − 0.2604, θ₂ = θ̂₂ + 0.5207) to rounding; l_nose = 0.35 m;
    - spring k = 1.0 N m/rad, damper b = 0.05 N m s/rad: a soft suspension (≈ 1.4 Hz about
      the hip), the spring preloaded so that `rest_angle` is the frictionless rest
      (`_potential`, ≈ 6° of preload);
    - μ = 0.4: a plastic tail skid on a painted wall;
    - foot_force_limit = 4.5 N (`foot_overload`): the load at rest is 3.96 N (weight 3.92 N
      and the 0.56 N pull that balances the tail), so the spines tolerate ≈ 14 % dynamic
      overload. Both failure modes then matter (constrained minimisation over A): G_I(ρ)
      meets the nose set first, the energy meets the force set first (docs/benchmarks.md).
    With μ > 0 the rests form an arc of the contact curve (the tail may stick anywhere it
    does not need more friction than μ), so the glider is posed as a safety problem (34),
    where V need not be positive definite. State: 4 (two angles, two rates); polynomial
    variables: 6 (s₁, w₁, s₂, w₂, θ̂₁˙, θ̂₂˙). H depends on θ̂₂, so H⁻¹ = adj(H)/det H (§V-C).

    Shapes: "inner" is the paper's g_I = 2(1 − c₁) + 2(1 − c₂) + 0.1‖v‖² (G_I(ρ) = {g_I < ρ});
    G_O = ℝ⁴ (no "outer"), as the paper. A general quartic V needs a bounded G_O to get past
    the energy: {E ≤ 0.1 J}, below the nose set's energy level (`verify_safety(outer=E/0.1)`;
    docs/benchmarks.md)."""
    p = {"l_leg": l_leg, "l_tail": l_tail, "l_nose": l_nose, "c_body": c_body,
         "m_leg": m_leg, "m_body": m_body, "I_leg": I_leg, "I_body": I_body, "k": k, "b": b,
         "rest_angle": rest_angle, "mu": mu, "foot_force_limit": foot_force_limit, "g": g}
    if not math.isclose(l_leg, l_tail):
        raise ModelError(f"l_tail = {l_tail} must equal l_leg = {l_leg}: the rest is placed "
                         "by the isosceles foot–hip–tail triangle (θ̂₂ = −2θ̂₁)")
    t1, t2 = Variable("theta1"), Variable("theta2")
    t1d, t2d = Variable("theta1d"), Variable("theta2d")
    q, v = [t1, t2], [t1d, t2d]
    pts = _points(q, p)
    rest = {t1: rest_angle, t2: -2 * rest_angle}
    potential = _potential(q, pts, rest, p)
    tail = Contact(phi=pts["tail"][0], tangent=pts["tail"][1], mu=mu, name="tail")
    # from_lagrangian gives H, C and E of the undamped glider; the damper −b θ̂₂˙ joins C
    undamped = from_lagrangian(q, v, _kinetic(t2, t1d, t2d, p), potential, [tail],
                               angles=q, equilibrium=rest, name="perching_glider_undamped")
    d1, d2 = t1 - rest[t1], t2 - rest[t2]
    return ContactSystem(
        q, v, undamped.H, [undamped.C[0], undamped.C[1] + b * t2d], [tail],
        angles=q, equilibrium=rest, energy=undamped.energy, name="perching_glider", parameters=p,
        shapes={"inner": 2 * (1 - cos(d1)) + 2 * (1 - cos(d2)) + 0.1 * (t1d ** 2 + t2d ** 2)})


def _potential(q, pts, rest, p) -> Expression:
    """U = gravity + the hip spring k(1 − cos(θ̂₂ − θ̂₂*)), which is ½k(θ̂₂ − θ̂₂*)² within
    0.5 % for |θ̂₂ − θ̂₂*| < 0.25 and stays polynomial in sin/cos. Its free angle θ̂₂* is the
    preload that makes `rest` the frictionless rest: there gravity's generalized force is
    Jᵀ λ_N + the spring torque with a pushing tail force λ_N > 0 (ModelError when no λ_N > 0
    and |sin(preload)| < 1 balance it)."""
    t1, t2 = q
    k, g = p["k"], p["g"]
    U_grav = g * (p["m_leg"] * pts["leg"][1] + p["m_body"] * pts["body"][1])
    G = [e.Evaluate(rest) for e in Jacobian([U_grav], q)[0]]
    J = [e.Evaluate(rest) for e in Jacobian([pts["tail"][0]], q)[0]]
    lam_N = G[0] / J[0]
    preload = (lam_N * J[1] - G[1]) / k                      # sin(θ̂₂ − θ̂₂*) at the rest
    if lam_N <= 0 or abs(preload) >= 1:
        raise ModelError(f"no frictionless rest at θ̂₁ = {rest[t1]}: tail force "
                         f"{lam_N:.3g} N, spring would need sin(preload) = {preload:.3g}")
    t2_free = rest[t2] - math.asin(preload)
    return U_grav + k * (1 - cos(t2 - t2_free))


def _kinetic(t2, t1d, t2d, p) -> Expression:
    """T in closed form (|ṙ_body|² = l²θ̂₁˙² + c²ω² − 2lcθ̂₁˙ω cos θ̂₂, ω = θ̂₁˙ + θ̂₂˙): H then
    depends on cos θ̂₂ alone, with no sin²+cos² left for the circle reduction to cancel."""
    l_leg, c_body, m_body = p["l_leg"], p["c_body"], p["m_body"]
    w = t1d + t2d
    return 0.5 * ((p["m_leg"] * l_leg ** 2 / 4 + p["I_leg"]) * t1d ** 2 + p["I_body"] * w ** 2
                  + m_body * (l_leg ** 2 * t1d ** 2 + c_body ** 2 * w ** 2
                              - 2 * l_leg * c_body * t1d * w * cos(t2)))


def nose_gap(glider: ContactSystem) -> Expression:
    """The nose's distance from the wall, l_leg sin θ̂₁ − l_nose sin(θ̂₁ + θ̂₂); the nose hits
    the wall (first failure mode of §V-C) where it is ≤ 0."""
    return _points(glider.q, glider.parameters)["nose"][0]


def foot_force(glider: ContactSystem, lam_N=0.0, lam_T=0.0) -> tuple[np.ndarray, Expression]:
    """The force the wall exerts on the foot through the pin, F = N / D (x, z components), with
    D = det H(q) > 0 (H is positive definite for every q): Newton's law for the whole glider,
    F = Σ m_i a_i + M g ẑ − F_tail, with the centre-of-mass accelerations
    a_i = J_i v̇ + J̇_i v and v̇ = adj(H)(−C + J_tailᵀ λ_N + J_f,tailᵀ λ_T) / D.

    lam_N, lam_T: the tail's normal and tangential (upward) force, numbers or expressions.
    The default 0 gives the paper's force "as a rational function of the state" (§V-C): the
    pin load while the tail is off the wall. At the rest with the tail force that balances
    it, F = (−λ_N, M g − λ_T): the spines pull the glider onto the wall and carry its weight."""
    p = glider.parameters
    q, v = list(glider.q), list(glider.v)
    H = glider.H
    D = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    adj = [[H[1, 1], -H[0, 1]], [-H[1, 0], H[0, 0]]]
    force = [-c + j * lam_N + jf * lam_T
             for c, j, jf in zip(glider.C, glider.J[0], glider.J_f[0][0])]
    vdot_num = _times(adj, force)                             # D · v̇
    weight = p["g"] * (p["m_leg"] + p["m_body"])
    N = [-D * lam_N, D * (weight - lam_T)]
    pts = _points(q, p)
    for name, m in (("leg", p["m_leg"]), ("body", p["m_body"])):
        Jr = Jacobian(list(pts[name]), q)
        Jdot_v = _times(Jacobian(_times(Jr, v), q), v)        # J̇ v
        N = [n + m * (a + D * b) for n, a, b in zip(N, _times(Jr, vdot_num), Jdot_v)]
    N = np.array(N, dtype=object)
    return N, D


def foot_overload(glider: ContactSystem, limit: float | None = None) -> tuple[Expression,
                                                                              Expression]:
    """‖F‖² − limit² as (numerator, denominator) with the positive denominator D²
    (`foot_force`); the microspines let go (second failure mode of §V-C) where it is ≥ 0.
    limit defaults to the glider's `foot_force_limit`."""
    limit = glider.parameters["foot_force_limit"] if limit is None else float(limit)
    if not limit > 0:
        raise ModelError(f"the foot force limit must be a positive force in N, got {limit}")
    N, D = foot_force(glider)
    return N[0] ** 2 + N[1] ** 2 - (limit * D) ** 2, D ** 2


def foot_overload_cover(glider: ContactSystem, pieces: int = FOOT_FORCE_PIECES,
                        limit: float | None = None) -> Cover:
    """The foot-force set {‖F‖ ≥ L} (`foot_overload`) with an outer cover by `pieces`
    half-planes in F, {n_k·F ≥ L cos(π/K)}, n_k = (cos 2πk/K, sin 2πk/K): every F with
    ‖F‖ ≥ L lies within π/K of some n_k, so n_k·F ≥ ‖F‖ cos(π/K) ≥ L cos(π/K). Proving V ≥ 1
    on every piece proves it on the set — conservatively, as a piece also holds forces down
    to L cos(π/K) (0.9988 L for K = 64). F is taken in the leg frame (‖F‖ is invariant),
    where N = D·F has degree 4 instead of 5, so a piece is n_k·N − L cos(π/K)·D ≥ 0 of
    degree 4 and needs Gram blocks of 23 instead of the ≥ 127 of ‖N‖² − L²D²
    (docs/benchmarks.md). Both are scaled by D at the rest (≈ 3e-4) to O(1) coefficients,
    without which the programs end NumericalError."""
    limit = glider.parameters["foot_force_limit"] if limit is None else float(limit)
    if int(pieces) != pieces or pieces < 3:
        raise ModelError(f"a cover of {{‖F‖ ≥ L}} by half-planes needs pieces ≥ 3, got {pieces}")
    num, den = foot_overload(glider, limit)
    N, D = foot_force(glider)
    t1 = glider.q[0]
    # the leg-frame force and D as Polynomials in x, converted once: every piece is a
    # linear combination of these three, and a conversion (symbolic expansion and
    # reduction of a degree-4 rational force) is the expensive step
    pm = glider.poly
    leg = [pm.convert(e, "foot force") for e in
           (cos(t1) * N[0] + sin(t1) * N[1], -sin(t1) * N[0] + cos(t1) * N[1])]
    D0 = D.Evaluate(dict(zip(glider.q, glider.q0)))
    Dx = pm.convert((1 / D0) * D, "det H")
    level = limit * math.cos(math.pi / pieces)
    cover = []
    for k in range(pieces):
        a = 2 * math.pi * k / pieces
        piece = (math.cos(a) / D0) * leg[0] + (math.sin(a) / D0) * leg[1] - level * Dx
        cover.append((piece, Dx))
    return Cover(exact=((num, den),), pieces=tuple((p,) for p in cover))


def unsafe_sets(glider: ContactSystem, limit: float | None = None,
                pieces: int = FOOT_FORCE_PIECES) -> dict:
    """The two failure modes of §V-C as basic semialgebraic sets X_u = {u_k ≥ 0}, expressions
    in q, v (sin/cos of the angles): {"nose": [−nose_gap], "foot force": Cover}, the rational
    overload of `foot_overload` with the half-plane cover of `foot_overload_cover` by which
    `verify_safety` proves it (D > 0 is checked there before it is cleared)."""
    return {"nose": [-nose_gap(glider)], "foot force": foot_overload_cover(glider, pieces, limit)}


def figure5_slices(glider: ContactSystem, half_angle: float = 0.6, half_rate: float = 4.0
                   ) -> list[dict]:
    """The two slices of Fig. 5 for `plot.save_safety_slices`: (a) the tail on the wall —
    θ̂₂ = −2θ̂₁ (the isosceles foot–hip–tail triangle keeps φ = 0) and θ̂₂˙ = −2θ̂₁˙ (sliding
    along it), over (θ̂₁, θ̂₁˙); (b) zero joint velocities, over (θ̂₁, θ̂₂)."""
    (t1, t2), (t1d, _) = glider.q, glider.v
    r1, r2 = glider.q0

    def on_wall(Q, V):
        Q, V = Q.copy(), V.copy()
        Q[:, 1], V[:, 1] = -2 * Q[:, 0], -2 * V[:, 0]
        return Q, V

    return [{"axes": [(t1, (r1 - half_angle, r1 + half_angle)), (t1d, (-half_rate, half_rate))],
             "through": on_wall, "title": "(a) tail on the wall: θ̂₂ = −2θ̂₁, θ̂₂˙ = −2θ̂₁˙"},
            {"axes": [(t1, (r1 - half_angle, r1 + half_angle)),
                      (t2, (r2 - half_angle, r2 + half_angle))],
             "title": "(b) zero joint velocities"}]
