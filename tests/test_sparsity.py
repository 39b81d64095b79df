"""Term sparsity (sos/sparsity.py): the graphs on known supports, the circle ideal's
reduction, and certificates of the sparse programs through the public API and the CLI —
checked by the trust gate, which knows nothing of sparsity — with their negatives."""

import json
from collections import Counter

import pytest
from own_robots import planar_box
from pydrake.symbolic import Polynomial, Variable

import contactsos as cs
from contactsos.cli import main
from contactsos.examples import rimless_wheel
from contactsos.sos import CompileOptions
from contactsos.sos.sparsity import term_cliques

x, y = Variable("x"), Variable("y")
s, w = Variable("s"), Variable("w")


def _basis(*exprs):
    return tuple(next(iter(Polynomial(e).monomial_to_coefficient_map())) for e in exprs)


def _names(cliques):
    return sorted(sorted(str(m) for m in c) for c in cliques)


def test_separable_quartic_splits_into_its_cross_free_cliques():
    """p = x⁴ + y⁴ over the σ₀ basis (x, y, x², xy, y²): only x²·y² lands in the support
    (a square), so the graph is {x²–y²} and three singletons, at the first step and the
    fixed point alike."""
    basis = _basis(x, y, x * x, x * y, y * y)
    for steps in (1, 0):
        for mode in ("block", "chordal"):
            (cliques,) = term_cliques(
                [x, y], (), [Polynomial(x**4 + y**4)], [(basis, Polynomial(1))], [], mode, steps
            )
            assert _names(cliques) == [["x"], ["x * y"], ["x^2", "y^2"], ["y"]]


def test_dense_support_keeps_one_block():
    basis = _basis(x, y)
    (cliques,) = term_cliques(
        [x, y], (), [Polynomial((x + y) ** 2)], [(basis, Polynomial(1))], [], "chordal"
    )
    assert _names(cliques) == [["x", "y"]]


def test_edges_follow_the_reduction_modulo_the_circle():
    """w·(s w) = s w² ≡ 2 s w − s³ on s² + w² = 2w: with p = s³ the edge w–sw exists only
    when products are reduced."""
    basis = _basis(w, s * w)
    p = [Polynomial(s**3)]
    (reduced,) = term_cliques([s, w], ((s, w),), p, [(basis, Polynomial(1))], [], "block")
    (free,) = term_cliques([s, w], (), p, [(basis, Polynomial(1))], [], "block")
    assert _names(reduced) == [["s * w", "w"]]
    assert _names(free) == [["s * w"], ["w"]]


def test_a_chordal_extension_covers_every_edge_of_a_cycle():
    """A 4-cycle of basis monomials x, y, x², y² via the products xy, xy², x²y... is not
    chordal; its extension's cliques still hold each edge."""
    basis = _basis(x, y, x * x, y * y)
    p = Polynomial(x * y + x**2 * y**2 + x**3 + y**3)
    (cliques,) = term_cliques([x, y], (), [p], [(basis, Polynomial(1))], [], "chordal")
    edges = [("x", "y"), ("x", "x^2"), ("y", "y^2"), ("x^2", "y^2")]
    names = [{str(m) for m in c} for c in cliques]
    assert all(any({a, b} <= c for c in names) for a, b in edges)
    assert max(len(c) for c in cliques) == 3


def test_unknown_mode_is_refused(bean_bag_system):
    with pytest.raises(cs.ModelError, match="sparsity='tssos'.*'block', 'chordal'"):
        cs.verify_global(bean_bag_system, "energy", options=CompileOptions(sparsity="tssos"))
    with pytest.raises(ValueError, match="block"):
        term_cliques([x], (), [Polynomial(x**2)], [(_basis(x), Polynomial(1))], [], "tssos")


def test_sparse_certificate_of_a_box_is_verified_by_the_trust_gate():
    """A box built here: the chordal program's Gram blocks are narrower than the dense
    program's, and its certificate passes `validate` (which rebuilds every condition)."""
    box = planar_box(m=1.2, w=0.5, h=0.7)
    dense = cs.verify_region(box, 2, max_iters=3, n_samples=2000)
    sparse = cs.verify_region(
        box, 2, max_iters=3, n_samples=2000, options=CompileOptions(sparsity="chordal")
    )
    assert sparse.verified and cs.validate(sparse).verified
    assert sparse.stats["largest_block"] < dense.stats["largest_block"]
    assert sparse.rho >= 0.9 * dense.rho


def test_sparse_program_rejects_a_wrong_V(bean_bag_system):
    """½ m‖v‖² + 2 m g z grows while the bag rises: not certified with sparsity either."""
    (yd, zd), z = bean_bag_system.v, bean_bag_system.q[1]
    for mode in ("block", "chordal"):
        result = cs.verify_global(
            bean_bag_system,
            0.5 * (yd**2 + zd**2) + 2 * 9.81 * z,
            options=CompileOptions(sparsity=mode),
        )
        assert not result.verified


def test_cli_sparsity_flag_writes_a_checked_certificate(tmp_path, capsys):
    code = main(
        [
            "verify",
            "--model",
            "own_robots:planar_box",
            "--param",
            "w=0.5",
            "--sparsity",
            "chordal",
            "--max-iters",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    (out,) = tmp_path.glob("*.json")
    assert json.loads(out.read_text())["kind"] == "region"
    assert main(["check", str(out), "--samples", "5000"]) == 0
    code = main(["verify", "bean-bag", "--sparsity", "tssos"])
    assert code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_the_plan_of_every_condition_is_guarded_before_any_gram_matrix():
    """With sparsity the dense σ₀ estimate is no bound, so the compiled plan is guarded:
    block sparsity leaves the quartic wheel's 40-wide block, refused at max_block = 30."""
    wheel = rimless_wheel()
    with pytest.raises(
        cs.ModelError,
        match="planned program has Gram blocks 40 wide.*block term sparsity.*--sparsity chordal",
    ):
        cs.verify_region(
            wheel, 4, max_iters=1, options=CompileOptions(sparsity="block", max_block=30)
        )


def _wheel_program(**options):
    from contactsos.analysis.common import candidate
    from contactsos.analysis.regional import region_program, region_setup
    from contactsos.sos import compile_problem

    wheel = rimless_wheel()
    shape, g_O, opts, _, mirror = region_setup(wheel, None, None, CompileOptions(**options))
    V, decision = candidate(wheel, 4, mirror=mirror)
    problem = region_program(wheel, V, decision, g_O, shape, 0.5, mirror=mirror)
    return compile_problem(problem, opts)


def test_sparsity_splits_the_wide_blocks_and_leaves_the_narrow():
    """By default only multipliers at least half as wide as the widest are split; with
    sparsity_from = 0 every one is. The plan the guard reads is the program built."""
    dense = _wheel_program().size.psd_blocks
    wide = _wheel_program(sparsity="chordal").size.psd_blocks
    every = _wheel_program(sparsity="chordal", sparsity_from=0.0)
    assert dense[0] == 40 and wide[0] < 30
    assert not Counter(b for b in dense if b < 20) - Counter(wide)  # the narrow ones stay
    assert len(every.size.psd_blocks) > len(wide)
    assert every.planned.psd_blocks == every.size.psd_blocks
