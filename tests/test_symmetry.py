"""Mirror symmetry: exact orbit matching, parity-split Gram blocks, and no loss of soundness
when a declared mirror is wrong."""

import dataclasses

import pytest
from pydrake.symbolic import Polynomial, Variable

import contactsos as cs
from contactsos.analysis.common import candidate, problem_mirror
from contactsos.analysis.regional import region_program, region_setup
from contactsos.examples import rimless_wheel
from contactsos.sos import CompileOptions, compile_problem
from contactsos.sos.symmetry import Mirror, orbits
from contactsos.sos.trivial import Case


def _program(system, degree=2, symmetry=True, **opts):
    shape, g_O, options, _, mirror = region_setup(
        system, None, None, CompileOptions(symmetry=symmetry, **opts)
    )
    V, dec = candidate(system, degree, mirror=mirror)
    return compile_problem(region_program(system, V, dec, g_O, shape, 0.5, mirror=mirror), options)


def _images(program):
    return [r.name for r in program.records if r.trivial and r.trivial.case is Case.MIRROR]


def test_mirror_acts_on_monomials_and_polynomials():
    a, b = Variable("a"), Variable("b")
    T = Mirror(frozenset({a.get_id()}))
    p = Polynomial(a * a * b + a * b + b)
    assert T.sign(list(Polynomial(a * b).monomial_to_coefficient_map())[0]) == -1
    assert not T.invariant(p)
    assert T.invariant(Polynomial(a * a * b + b))
    assert T.apply(T.apply(p)).EqualTo(p)


def test_wheel_feet_are_proved_once_with_smaller_blocks():
    w = rimless_wheel()
    sym, naive = _program(w), _program(w, symmetry=False)
    assert sorted(_images(sym)) == ["impact at foot_left, slip +", "impact at foot_left, slip −"]
    assert not _images(naive)
    assert sym.size.largest_block < naive.size.largest_block
    assert sym.size.decision_variables < naive.size.decision_variables
    parts = {m.part for r in sym.records for m in r.multipliers}
    assert {"even", "odd"} <= parts  # split blocks of self-mirrored conditions
    assert any(p.startswith("mirror image") for p in parts)  # σ_left tied to σ_right


def test_bean_bag_slip_directions_are_mirror_images(bean_bag_energy):
    r = bean_bag_energy
    assert r.verified
    images = [x for x in r.solution.program.records if x.trivial and x.trivial.case is Case.MIRROR]
    assert len(images) == 1 and images[0].name.startswith("impact at ground, slip")
    # the dropped condition is still sampled by the independent check
    assert images[0].name in {row["condition"] for row in r.report() if "samples" in row}


def test_searched_V_is_mirror_invariant():
    w = rimless_wheel()
    mirror = problem_mirror(w, None, w.poly.energy)
    V, _ = candidate(w, 4, mirror=mirror)
    assert mirror is not None and mirror.invariant(V)


def test_wrong_mirror_declaration_drops_nothing_it_should_not():
    """Feet with different friction are not mirror images: both are compiled."""
    w = rimless_wheel()
    feet = [w.contacts[0], dataclasses.replace(w.contacts[1], mu=0.3)]
    lopsided = cs.ContactSystem(
        w.q,
        w.v,
        w.H,
        w.C,
        feet,
        angles=w.angles,
        ignore=w.ignore,
        equilibrium=dict(zip(w.q, w.q0)),
        energy=w.energy,
        shapes=w.shapes,
        mirror=w.mirror,
        name="lopsided",
    )
    prog = _program(lopsided)
    assert _images(prog) == []
    names = [r.name for r in prog.records if not r.trivial]
    assert sum(n.startswith("impact at foot_left") for n in names) == 2
    conds = [r.condition for r in prog.records]
    roles = orbits(conds, Mirror.from_signs(lopsided.poly.mirror))
    assert roles[1].invariant  # the continuous condition is still self-mirrored


def test_mirror_must_fix_the_rest():
    w = rimless_wheel()
    with pytest.raises(cs.ModelError, match="reflection"):
        cs.ContactSystem(
            w.q,
            w.v,
            w.H,
            w.C,
            w.contacts,
            angles=w.angles,
            ignore=w.ignore,
            equilibrium=dict(zip(w.q, w.q0)),
            mirror=[w.q[1]],
        )


def test_newton_pruning_shrinks_the_program_and_keeps_the_answer(bean_bag_system):
    """Pruning along gradings only drops monomials that cannot occur: the quartic search
    verifies with and without it, with fewer variables with it."""
    bag = bean_bag_system
    full = cs.verify_global(bag, degree=4, options=CompileOptions(newton=False))
    pruned = cs.verify_global(bag, degree=4)
    assert full.verified and pruned.verified
    assert pruned.stats["decision_variables"] < full.stats["decision_variables"]


def test_an_equality_mapped_to_its_negative_gets_an_odd_multiplier():
    """h∘T = −h is the same set {h = 0}: the condition is self-mapped and h's multiplier
    odd (τh even). 1 − xy ≥ 0 on {x = 0} needs τ = −y: with an even τ only, no certificate."""
    from contactsos.conditions import Condition
    from contactsos.sos import SOSProblem

    x, y = Variable("x"), Variable("y")
    T = Mirror(frozenset({x.get_id(), y.get_id()}))
    cond = Condition(
        "odd equality",
        "test",
        Polynomial(1 - x * y),
        (),
        (Polynomial(x),),
        (x, y),
        eq_labels=("x = 0",),
    )
    (role,) = orbits([cond], T)
    assert role.eq_perm == (0,) and role.eq_signs == (-1,) and role.equality_parity(0) == -1
    prog = compile_problem(SOSProblem([cond], mirror=T), CompileOptions(eliminate=False))
    (tau,) = [m for m in prog.records[0].multipliers if m.free]
    assert tau.basis and all(T.sign(m) < 0 for m in tau.basis)
    assert prog.solve().status is cs.Status.SOLVED


def test_kind_bump_raises_only_that_kind_of_condition():
    """CompileOptions.kind_bump: the impacts' σ₀ bases grow (identity 4 → 6), no other's."""
    w = rimless_wheel()
    base, bumped = _program(w, 4), _program(w, 4, kind_bump=(("contact", 2),))

    def sigma0(program):
        return {r.name: len(r.sigma0.basis) for r in program.records if r.sigma0 is not None}

    b0, b1 = sigma0(base), sigma0(bumped)
    assert b0.keys() == b1.keys()
    for name in b0:
        if name.startswith("impact"):
            assert b1[name] > b0[name], name
        else:
            assert b1[name] == b0[name], name


def test_a_mirror_image_carries_a_multiplier_of_an_equality_mapped_to_its_negative():
    """The stool's u ∥ J_f v equality maps to −h under the mirror: the image certificate
    multiplies h with τ's image sign-flipped, and checks (it used to be left unproved, and
    the trust gate refused the file)."""
    import numpy as np
    from pydrake.symbolic import Polynomial, Variable

    from contactsos.conditions import Condition
    from contactsos.sos.check import Block, Identity, check_identity, mirrored
    from contactsos.sos.symmetry import Mirror

    x, y = Variable("x"), Variable("y")
    mirror = Mirror(frozenset({x.get_id()}))
    # p = x² + x y² on {x y = 0}: kept as τ·(x y) with τ = y, and σ₀ = x²
    kept = Condition(
        "kept",
        "contact",
        Polynomial(x * x + x * y * y),
        (),
        (Polynomial(x * y),),
        (x, y),
        eq_labels=("h",),
    )
    (mx,), (my,) = (list(Polynomial(v).monomial_to_coefficient_map()) for v in (x, y))
    blocks = (
        Block("σ₀", Polynomial(1), "sos", (mx,), np.array([[1.0]])),
        Block("h", Polynomial(x * y), "free", (my,), np.array([1.0])),
    )
    image = Condition(
        "image",
        "contact",
        Polynomial(x * x - x * y * y),
        (),
        (Polynomial(x * y),),
        (x, y),
        eq_labels=("h",),
    )
    carried = mirrored(Identity("kept", kept, blocks), "image", image, mirror)
    assert carried is not None
    assert check_identity(carried).passed
    assert carried.blocks[1].value[0] == -1.0
