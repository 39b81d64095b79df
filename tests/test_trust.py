"""The trust gate under attack: forged, scaled and incomplete certificates are refused or not
verified, through the API and the CLI; a mutated file never verifies a false claim."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import contactsos as cs
from contactsos.certificate import polynomial_to_json
from contactsos.cli import main
from contactsos.conditions import claim_conditions
from contactsos.examples import bean_bag, rimless_wheel
from contactsos.sampling import sample_condition
from contactsos.simcheck import validate_by_simulation
from contactsos.sos.program import CompileOptions, presolve
from contactsos.trust import check_file, validate
from forgery import forged as _forged


@pytest.fixture(scope="module")
def bag_file(tmp_path_factory, bean_bag_system, bean_bag_energy):
    """(system, its energy certificate, the certificate's file in this module's directory)."""
    assert bean_bag_energy.verified
    path = tmp_path_factory.mktemp("trust") / "bag.json"
    bean_bag_energy.save(path)
    return bean_bag_system, bean_bag_energy, path


@pytest.fixture(scope="module")
def wheel_file(tmp_path_factory):
    """One bisection trial of the rimless wheel at ρ = 0.7 (verified, quadratic V)."""
    w = rimless_wheel()
    r = cs.verify_region(w, 2, rho_max=0.7, max_iters=1)
    assert r.verified and r.rho == 0.7
    path = tmp_path_factory.mktemp("trust") / "wheel.json"
    r.save(path)
    return w, r, path


@pytest.mark.parametrize("model", ["wheel", "user box"])
def test_the_analysis_judges_its_identities_where_the_gate_does(wheel_file, model):
    """The analysis compiles in a scaled frame but checks its identities moved into the
    state's own units (`sos.check.in_own_units`), as the gate does: the same margins,
    residuals and scales per condition, so an analysis cannot call verified what the gate
    then refuses (the stool at ρ = 2.23 once was: docs/benchmarks.md, "The projection").
    On the wheel and on a box built here (its shapes derived, defaults otherwise)."""
    if model == "wheel":
        r = wheel_file[1]
    else:
        from own_robots import planar_box

        r = cs.verify_region(planar_box(m=2.0, w=0.5, h=0.3, mu=0.3), 2, max_iters=3)
        assert r.verified, r.reason
    assert dict(r.solution.program.options.scale)  # written in a scaled frame
    gate = {row.name: row for row in validate(r, n_samples=200, exact=False).conditions}
    checked = [c for c in r.verdict.check.conditions if np.isfinite(c.margin)]
    assert len(checked) >= 4
    for c in checked:
        row = gate[c.name]
        assert c.margin == pytest.approx(row.margin, rel=1e-6, abs=1e-12 * c.scale), c.name
        assert c.bound == pytest.approx(row.bound, rel=1e-3, abs=1e-15 * c.scale), c.name


def _energy_like(system, a, b):
    """a·½m|v|² + b·m g z as JSON terms over the bean bag's state."""
    (y, z), (yd, zd) = system.q, system.v
    m, g = system.parameters["m"], system.parameters["g"]
    return polynomial_to_json(system.poly.convert(a * 0.5 * m * (yd**2 + zd**2) + b * m * g * z))


# ---------------------------------------------------------------- incomplete files
@pytest.mark.parametrize("a, b", [(1.0, 2.0), (1.0, 0.0)])  # ½m|v|² + 2mgz; kinetic only
def test_a_file_with_only_some_conditions_is_refused(bag_file, a, b, capsys):
    bag, _, path = bag_file
    data = json.loads(path.read_text())
    data["claim"]["V"] = _energy_like(bag, a, b)
    data["program"]["conditions"] = [
        e for e in data["program"]["conditions"] if e["name"].startswith("impact")
    ]
    forged = _forged(path, data)
    with pytest.raises(cs.CertificateError, match="missing: .*V positive.*continuous"):
        check_file(forged, n_samples=100)
    assert main(["check", str(forged), "--samples", "100"]) == 2
    err = capsys.readouterr().err
    assert "missing" in err and "Traceback" not in err


def test_a_region_file_without_its_inner_condition_is_refused(wheel_file):
    w, _, path = wheel_file
    data = json.loads(path.read_text())
    data["program"]["conditions"] = [
        e for e in data["program"]["conditions"] if e["name"] != "V ≤ 1 on G_I"
    ]
    data["claim"]["g_I"] = [[m, c / 5] for m, c in data["claim"]["g_I"]]
    with pytest.raises(cs.CertificateError, match="missing: \\['V ≤ 1 on G_I'\\]"):
        check_file(_forged(path, data), n_samples=100)
    data["claim"]["inner"] = None  # no inner form at all: an ill-formed claim
    with pytest.raises(cs.CertificateError, match="ill-formed.*inner form"):
        check_file(_forged(path, data), n_samples=100)


def test_an_extra_or_duplicated_condition_is_refused(bag_file):
    _, _, path = bag_file
    data = json.loads(path.read_text())
    entries = data["program"]["conditions"]
    data["program"]["conditions"] = entries + [dict(entries[0], name="V ≥ 1 on ∂G_O")]
    with pytest.raises(cs.CertificateError, match="not required"):
        check_file(_forged(path, data), n_samples=100)
    data["program"]["conditions"] = entries + [entries[0]]
    with pytest.raises(cs.CertificateError, match="twice"):
        check_file(_forged(path, data), n_samples=100)


# ---------------------------------------------------------------- forged settings
def test_zero_scales_with_trivial_claims_are_refused(bag_file):
    """Every state variable scaled by 0 and every condition marked "p is identically zero",
    for V = −ż²: refused for the scale, and a trivial claim is re-derived, never read."""
    bag, _, path = bag_file
    data = json.loads(path.read_text())
    data["claim"]["V"] = [[{"zd": 2}, -1.0]]
    for e in data["program"]["conditions"]:
        e.update(trivial="p is identically zero")
        e.pop("blocks", None)
    data["program"]["options"]["scale"] = [[x.get_name(), 0.0] for x in bag.poly.x]
    with pytest.raises(cs.CertificateError, match="scale of .* must be a power of two"):
        check_file(_forged(path, data), n_samples=100)
    for bad in (2.0**-40, float("nan"), "1", -1.0, 3.0, 10**400):
        data["program"]["options"]["scale"] = [["zd", bad]]
        with pytest.raises(cs.CertificateError, match="scale"):
            check_file(_forged(path, data), n_samples=100)
    data["program"]["options"]["scale"] = []
    with pytest.raises(cs.CertificateError, match="trivial"):
        check_file(_forged(path, data), n_samples=100)


def test_an_edited_rho_is_refused_by_check_and_report(wheel_file, tmp_path, capsys):
    w, r, path = wheel_file
    data = json.loads(path.read_text())
    data["rho"], data["bracket"] = 5.0, [5.0, 5.0]
    forged = _forged(path, data)
    with pytest.raises(cs.CertificateError, match="ρ = 5.0.*divided by 0.7"):
        check_file(forged, n_samples=100)
    assert main(["report", str(forged), "--out", str(tmp_path), "--samples", "100"]) == 2
    assert "ρ = 5" in capsys.readouterr().err
    data["rho"], data["bracket"] = 0.7, [0.6, 0.8]  # a bracket below ρ
    with pytest.raises(cs.CertificateError, match="bracket"):
        check_file(_forged(path, data), n_samples=100)
    v = check_file(path, n_samples=1000, exact=False)
    assert v.verified and v.rho == pytest.approx(0.7, rel=1e-12)


def test_a_forged_margin_or_settings_are_refused_or_not_verified(bag_file):
    _, _, path = bag_file
    data = json.loads(path.read_text())
    for eps, match in (
        (0.0, "eps must be a finite number > 0"),
        (-1.0, "eps must be a finite number > 0"),
        ("x", "eps"),
    ):
        forged = copy.deepcopy(data)
        forged["claim"]["eps"] = eps
        with pytest.raises(cs.CertificateError, match=match):
            check_file(_forged(path, forged), n_samples=100)
    for key, value, match in (
        ("friction", "sticky", "friction"),
        ("kind", "region", "kind"),
        ("lift", "yes", "lift"),
        ("V", [[{"a": 1}, 1.0]], "'a'"),
        ("V", [[{"zd": "a"}, 1.0]], "power"),
        ("V", [[{"zd": 2}, "nan"]], "finite"),
        ("V", [[{"zd": 2}, 0.0]], "identically zero"),
    ):
        forged = copy.deepcopy(data)
        forged["claim"][key] = value
        with pytest.raises(cs.CertificateError, match=match):
            check_file(_forged(path, forged), n_samples=100)
    forged = copy.deepcopy(data)
    forged["system"]["parameters"] = None
    with pytest.raises(cs.CertificateError, match="parameters"):
        check_file(_forged(path, forged), n_samples=100)
    forged["system"] = dict(data["system"], name="robot")
    with pytest.raises(cs.CertificateError, match="does not describe the model it embeds"):
        check_file(_forged(path, forged), n_samples=100)
    del forged["model"]
    with pytest.raises(cs.CertificateError, match="embeds no model and names no built-in"):
        check_file(_forged(path, forged), n_samples=100)


# ---------------------------------------------------------------- scale
def test_a_scaled_false_V_is_not_verified(bean_bag_system):
    """V = 10⁻⁹·(E + 0.1·m g z ż) rises in flight: tolerances relative to V's scale reject
    it, as they reject E + 0.1·m g z ż; the energy scaled by 10⁻⁹ is still verified."""
    bag = bean_bag_system
    (y, z), (yd, zd) = bag.q, bag.v
    E, mg = bag.energy, bag.parameters["m"] * bag.parameters["g"]
    for s in (1.0, 1e-9):
        r = cs.verify_global(bag, s * (E + 0.1 * mg * z * zd))
        assert not r.verified and "continuous dynamics" in r.failing
    with pytest.raises(cs.ModelError, match="eps"):
        cs.verify_global(bag, 1e-9 * (E + 0.1 * mg * z * zd), eps=1e-12)
    for s in (1e-9, 1.0, 1e6):
        r = cs.verify_global(bag, s * E)
        v = validate(r, n_samples=2000)
        assert r.verified and v.verified and v.proved, (s, v.reason)


@pytest.mark.parametrize("k", [-30, 30])
def test_check_is_invariant_to_scaling_the_certificate(bag_file, k):
    """V, eps, every recorded p and every multiplier times 2^k: the same verdict."""
    _, _, path = bag_file
    data = json.loads(path.read_text())
    c = 2.0**k
    data["claim"]["V"] = [[m, c * v] for m, v in data["claim"]["V"]]
    data["claim"]["eps"] *= c
    for e in data["program"]["conditions"]:
        if "p" in e:
            e["p"] = [[m, c * v] for m, v in e["p"]]
        for b in e.get("blocks", []):
            b["value"] = (np.asarray(b["value"]) * c).tolist()
    v = check_file(_forged(path, data), n_samples=2000)
    assert v.verified and v.proved, v.reason


def test_a_scaled_wrong_V_in_a_file_is_neither_verified_nor_proved(bag_file):
    """The energy's certificate relabelled as one of 10⁻⁹·(½m|v|² + 2mgz): the identities do
    not close at any scale, and the exact step may not move V to another function."""
    bag, _, path = bag_file
    data = json.loads(path.read_text())
    data["claim"]["V"] = _energy_like(bag, 1e-9, 2e-9)
    data["claim"]["eps"] = 1e-12
    forged = _forged(path, data)
    with pytest.raises(cs.CertificateError, match="differs from the one certified"):
        check_file(forged, n_samples=100)


def test_positivity_margin_is_refused_at_or_below_zero(bean_bag_system):
    bag = bean_bag_system
    (y, z), (yd, zd) = bag.q, bag.v
    for eps in (0.0, -1.0, float("nan"), 1e-9, True):
        with pytest.raises(cs.ModelError, match="eps"):
            cs.verify_global(bag, 0.5 * yd**2, eps=eps)
    r = cs.verify_global(bag, 0.5 * yd**2)  # not positive definite
    assert not r.verified
    assert not cs.verify_global(bag, 0 * zd).verified  # V ≡ 0


def test_a_vanishing_margin_in_a_file_is_not_verified(bag_file):
    _, _, path = bag_file
    data = json.loads(path.read_text())
    data["claim"]["eps"] = 1e-300
    with pytest.raises(cs.CertificateError, match="differs"):  # V positive is another p
        check_file(_forged(path, data), n_samples=100)


def test_validate_sim_is_relative_to_V(bean_bag_system):
    """A 10⁻⁹-scaled false V (it rises in flight) fails validation by simulation, as the
    unscaled one does."""
    bag = bean_bag_system
    (y, z), (yd, zd) = bag.q, bag.v
    E, mg = bag.energy, bag.parameters["m"] * bag.parameters["g"]
    for s in (1.0, 1e-9):
        r = cs.verify_global(bag, s * (0.5 * (yd**2 + zd**2) + 2 * mg * z))
        report = validate_by_simulation(bag, r, n=100, T=0.5, level=s * 10.0)
        assert not report.passed and report.escapes, s


def test_samples_must_be_asked_for(bag_file, capsys):
    _, _, path = bag_file
    for n in (0, -10, 2.5):
        with pytest.raises(ValueError, match="n_samples"):
            check_file(path, n_samples=n)
    assert main(["check", str(path), "--samples", "0"]) == 2
    assert "Traceback" not in capsys.readouterr().err


# ---------------------------------------------------------------- exact V
def test_a_proof_is_about_the_V_the_file_carries(wheel_file, tmp_path):
    """The wheel's tight conditions need V moved off its floats: the file is proved only
    once it records that exact V (and its rational certificate), which re-checks in ℚ; an
    edited exact value or an exact V far from V is refused or not proved."""
    w, r, path = wheel_file
    local = tmp_path / "wheel.json"
    local.write_text(path.read_text())
    v = check_file(local, n_samples=500)
    assert v.verified and not v.proved and v.V_exact is not None
    assert main(["check", str(local), "--samples", "500", "--record-exact"]) == 0
    again = check_file(local, n_samples=500)
    assert again.proved and again.exact.passed and again.exact.unknowns == 0
    data = json.loads(local.read_text())
    edited = copy.deepcopy(data)
    block = next(
        b
        for e in edited["exact"]["conditions"]
        for b in e["blocks"]
        if e["name"] == "continuous dynamics" and b["kind"] == "sos" and len(b["value"]) > 1
    )
    num, den = map(int, block["value"][0][0].split("/"))
    block["value"][0][0] = f"{num + 1}/{den}"
    bad = check_file(_forged(local, edited, "edited.json"), n_samples=500)
    assert bad.verified and not bad.proved
    far = copy.deepcopy(data)
    far["exact"]["V"] = [[m, "1000/1"] for m, _ in far["exact"]["V"]]
    with pytest.raises(cs.CertificateError, match="another function"):
        check_file(_forged(local, far, "far.json"), n_samples=500)


def test_a_result_carries_its_exact_V(wheel_file, tmp_path):
    w, r, _ = wheel_file
    v = validate(r, n_samples=500)
    assert v.verified and v.proved and v.V_exact is not None
    path = r.save(tmp_path / "proved.json", v)
    again = check_file(path, n_samples=500)
    assert again.proved and again.exact.unknowns == 0


# ---------------------------------------------------------------- mutation fuzzing
def _leaves(obj, path=()):
    """Every (path, value) of a JSON tree, containers included."""
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (i,))


def _holds(path, n=20_000) -> bool:
    """An oracle for the file's claim: each of its conditions, re-expanded, holds on n fresh
    admissible samples (another seed than the check's)."""
    cert = cs.load(path)
    system = cert.system()
    for cond in claim_conditions(system, cert.claim(system)):
        pre, _, trivial = presolve(cond, CompileOptions())
        if trivial:
            continue
        s = sample_condition(
            cond.name,
            pre.p,
            pre.inequalities,
            pre.equalities,
            pre.indeterminates,
            pre.ideal.pairs,
            n=n,
            seed=7,
            tol=1e-9,
            auxiliary=pre.auxiliary,
            half_widths={x.get_id(): 3.0 for x in pre.indeterminates},
        )
        if not s.passed:
            return False
    return True


_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, "x", None, [], {}, True]),
)


@pytest.fixture(scope="module")
def quartic_file(tmp_path_factory, bean_bag_system):
    bag = bean_bag_system
    r = cs.verify_global(bag, degree=4)
    assert r.verified
    path = tmp_path_factory.mktemp("trust") / "quartic.json"
    r.save(path)
    return bag, path


@settings(
    max_examples=40,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_no_mutation_verifies_a_false_claim(quartic_file, data):
    """A true certificate with one field replaced, scaled, or deleted (and re-signed) is
    refused with a CertificateError, or not verified, or verified for a claim that holds."""
    bag, path = quartic_file
    original = json.loads(path.read_text())
    targets = [
        (p, v)
        for p, v in _leaves(original)
        if p and p[0] in ("claim", "program", "system", "kind", "exact")
    ]
    where, value = data.draw(st.sampled_from(targets))
    mutated = copy.deepcopy(original)
    parent = mutated
    for key in where[:-1]:
        parent = parent[key]
    how = data.draw(st.sampled_from(["replace", "scale", "delete"]))
    if how == "delete":
        del parent[where[-1]]
    elif how == "scale" and isinstance(value, float):
        parent[where[-1]] = value * data.draw(st.sampled_from([0.0, -1.0, 2.0, 1e-9, 1 + 1e-6]))
    else:
        parent[where[-1]] = data.draw(_VALUES)
    forged = _forged(path, mutated, "mutated.json")
    try:
        v = check_file(forged, n_samples=500, exact=False)
    except cs.CertificateError:
        return
    if v.verified:
        assert _holds(forged), (where, how)


_ARG = st.one_of(
    st.integers(-3, 5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([None, "x", True, 2.5, 0, -1e-3, 1e-3]),
)


@settings(
    max_examples=30, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    degree=_ARG,
    eps=_ARG,
    n_samples=_ARG,
    friction=st.sampled_from(["edges", "indeterminate", "x", None]),
    solver=st.sampled_from(["clarabel", "nope", 3]),
    solver_options=st.sampled_from(
        [None, {}, {"max_iter": 50}, {"bogus": 1}, {"max_iter": "many"}]
    ),
)
def test_fuzzed_api_arguments_give_results_or_typed_errors(
    degree, eps, n_samples, friction, solver, solver_options
):
    """Any argument either gives a Result or a ContactSOSError that names the fix."""
    kwargs = {
        k: v
        for k, v in dict(
            degree=degree,
            eps=eps,
            n_samples=n_samples,
            friction=friction,
            solver=solver,
            solver_options=solver_options,
        ).items()
        if v is not None
    }
    if isinstance(kwargs.get("n_samples"), int) and kwargs["n_samples"] > 2000:
        kwargs["n_samples"] = 2000
    try:
        r = cs.verify_global(bean_bag(), **kwargs)
    except cs.ContactSOSError as exc:
        assert str(exc)
        return
    assert isinstance(r, cs.Result)


def test_a_saved_zero_V_is_refused_by_check(bean_bag_system, tmp_path):
    bag = bean_bag_system
    r = cs.verify_global(bag, 0 * bag.v[1])
    assert not r.verified
    path = r.save(tmp_path / "zero.json")
    with pytest.raises(cs.CertificateError, match="identically zero"):
        check_file(path, n_samples=100)


def test_an_oversized_program_is_refused_before_it_is_built(capsys):
    """Degree 10 on the rimless wheel predicts ≈ 357-wide Gram blocks: refused at once with
    the sizes, unless the limit is raised."""
    w = rimless_wheel()
    with pytest.raises(cs.ModelError, match="degree 10.*≈ 357 wide.*max_block"):
        cs.verify_region(w, 10)
    with pytest.raises(cs.ModelError, match="past the limit 30"):
        cs.verify_region(w, 4, options=CompileOptions(max_block=30))
    assert main(["verify", "rimless-wheel", "--degree", "10"]) == 2
    assert "--max-block" in capsys.readouterr().err
    assert main(["verify-global", "bean-bag", "--degree", "4"]) == 0  # and said when it runs
    assert "size: a V of degree 4 on bean_bag" in capsys.readouterr().out


FORGED = Path(__file__).parent / "forged"


def test_forged_files_of_the_adversarial_review_are_refused(capsys):
    """tests/forged/README.md: a Gram matrix that is not symmetric is refused; a recorded
    scale cannot move the frame the tolerances are judged in."""
    with pytest.raises(cs.CertificateError, match="not symmetric"):
        check_file(FORGED / "asymmetric_gram.json", n_samples=500)
    v = check_file(FORGED / "inflating_scale.json", n_samples=500)
    assert not v.verified and "continuous dynamics" in v.reason
    assert main(["check", str(FORGED / "inflating_scale.json"), "--samples", "500"]) == 1
    assert main(["check", str(FORGED / "asymmetric_gram.json"), "--samples", "500"]) == 2
    for name, condition in (
        ("wide_outer_set_safety.json", "V ≥ 1 on unsafe set high"),
        ("wide_outer_set_region.json", "V ≤ 1 on G_I"),
    ):
        v = check_file(FORGED / name, n_samples=2000)
        assert not v.verified and condition in v.reason, name


def _edit(data, path, value):
    data = copy.deepcopy(data)
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return data


@pytest.mark.parametrize(
    "path, value",
    [
        (("claim", "V", 0, 1), 10**400),
        (("claim", "eps"), 10**400),
        (("schema",), ["x"]),
        (("program", "options", "scale"), 5),
        (("program", "options", "scale"), [[["yd"], 2.0]]),
        (("program", "options", "scale"), [["yd", 2.0**20]]),
        (("program",), 1.5),
        (("claim", "V"), [[{"yd": 64}, 1.0]]),
        (("exact",), []),
        (("exact",), {"V": [[{"yd": 2}, "1e400"]], "conditions": []}),
        (
            ("exact",),
            {
                "V": None,
                "conditions": [
                    {
                        "name": "V positive",
                        "blocks": [
                            {
                                "label": "σ₀",
                                "kind": "sos",
                                "basis": [{}],
                                "value": [["1e999999999"]],
                            }
                        ],
                    }
                ],
            },
        ),
    ],
)
def test_malformed_numbers_are_typed_errors_or_not_verified(bag_file, path, value):
    """Numbers past a float, huge powers, exponent strings (that could ask for an integer of
    any size), containers where a value belongs: a CertificateError, never another error."""
    _, _, file = bag_file
    data = _edit(json.loads(file.read_text()), path, value)
    try:
        v = check_file(_forged(file, data), n_samples=100)
    except cs.CertificateError:
        return
    assert not v.verified or not v.proved


@pytest.mark.parametrize("bracket", [[0.7, "abc"], [0.7, None], [0.7, [1]], [0.7, "inf"]])
def test_a_malformed_bracket_or_shape_is_refused(wheel_file, bracket):
    _, _, path = wheel_file
    data = json.loads(path.read_text())
    with pytest.raises(cs.CertificateError, match="bracket"):
        check_file(_forged(path, dict(data, bracket=bracket)), n_samples=100)
    with pytest.raises(cs.CertificateError, match="shape"):
        check_file(_forged(path, dict(data, shape=[])), n_samples=100)


def test_cli_verify_exits_1_when_the_gate_refuses(monkeypatch, tmp_path, capsys):
    """The CLI's verdict is the analysis's and the gate's: a refusal exits 1 and is what
    the file records."""
    import dataclasses

    import contactsos.trust as trust

    real = trust.validate

    def refusing(result, **kwargs):
        found = real(result, **kwargs)
        return dataclasses.replace(found, verified=False, proved=False, reason="refused here")

    monkeypatch.setattr(trust, "validate", refusing)
    code = main(["verify-global", "bean-bag", "--V", "energy", "--out", str(tmp_path)])
    assert code == 1
    assert "trust gate: NOT VERIFIED — refused here" in capsys.readouterr().out
    saved = json.loads((tmp_path / "bean_bag_global.json").read_text())
    assert saved["verified"] is False and saved["validation"]["reason"] == "refused here"
