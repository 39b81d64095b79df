"""Exponential convergence to the rest (`Claim.decay`, docs/theory.md): −V̇ ≥ αV along the
continuous dynamics with Theorem 4's contact conditions, so V(x(t)) ≤ e^{−αt} V(x(0)) on C.
Certified for the bean bag and a user's box with slipping corners; never for a frictionless
mass (stable, not asymptotically); a forged or weakened decay claim is not verified."""

import dataclasses
import json

import pytest
from pydrake.symbolic import Variable

import contactsos as cs
from contactsos.certificate import load, save_guarded
from contactsos.cli import main
from contactsos.report import write_report
from contactsos.simcheck import validate_by_simulation
from contactsos.trust import check_file, validate
from forgery import forged
from own_robots import planar_box


def puck(m=2.0, mu=0.8):
    """A point mass on a floor, built here (not an example): q = (y, z), y cyclic."""
    y, z, yd, zd = Variable("y"), Variable("z"), Variable("yd"), Variable("zd")
    return cs.ContactSystem(
        q=[y, z],
        v=[yd, zd],
        H=[[m, 0], [0, m]],
        C=[0, m * 9.81],
        contacts=[cs.Contact(phi=z, tangent=y, mu=mu, name="floor")],
        ignore=[y],
        equilibrium={y: 0.0, z: 0.0},
        mirror=[y],
        energy=0.5 * m * (yd**2 + zd**2) + m * 9.81 * z,
        name="puck",
    )


@pytest.fixture(scope="module")
def converging(tmp_path_factory):
    """(system, the puck's decay certificate at α = 1, its file)."""
    system = puck()
    result = cs.verify_region(system, 4, decay=1.0, max_iters=12)
    assert result.verified and result.decay == 1.0
    path = tmp_path_factory.mktemp("decay") / "puck.json"
    result.save(path)
    return system, result, path


def _edited(path, change, name="edited.json"):
    """The file at `path` changed in place by `change(data)` and re-signed beside it."""
    data = json.loads(path.read_text())
    change(data)
    return forged(path, data, name)


def test_a_users_puck_converges_and_the_gate_agrees(converging):
    system, result, path = converging
    assert 1e-4 < result.rho < 1e-2  # the unit ball's G_I, in the puck's units
    assert "unit ball" in result.stats["shapes"] and "shrunk" not in result.stats["shapes"]
    assert validate(result, n_samples=2000).verified
    assert check_file(path, n_samples=2000).verified
    written = write_report(path, path.parent, n_samples=500)
    markdown = next(f for f in written if f.endswith(".md"))
    assert "decay rate α = 1.0 /s" in open(markdown).read()


def test_simulations_from_the_certified_set_decay_at_the_rate(converging):
    system, result, _ = converging
    report = validate_by_simulation(system, result, n=60, T=2.0)
    assert report.passed and report.simulated == 60


def test_a_decay_claim_on_an_energy_certificate_fails_in_simulation(
    bean_bag_system, bean_bag_energy
):
    """Energy is constant in flight: e^{−t}V(0) falls below it, and the check says so."""
    claim = dataclasses.replace(bean_bag_energy.claim, decay=1.0)
    forged = dataclasses.replace(bean_bag_energy, claim=claim)
    report = validate_by_simulation(bean_bag_system, forged, n=60, T=1.0, level=0.5)
    assert not report.passed
    assert any(e.reason.startswith("V above e^(−1 t) V(0)") for e in report.escapes)


def test_a_frictionless_mass_is_stable_but_not_certified_to_converge():
    slider = puck(mu=0.0)
    assert cs.verify_region(slider, 4, rho_max=0.002, max_iters=1).verified
    result = cs.verify_region(slider, 4, decay=0.1, rho_max=0.002, max_iters=3)
    assert not result.verified and result.V is None


@pytest.mark.slow  # one quartic solve on the box and the gate
def test_a_box_with_slipping_corners_converges_with_default_shapes():
    box = planar_box(mu=0.2)
    result = cs.verify_region(box, 4, decay=0.01, rho_max=0.25, max_iters=1)
    note = result.stats["shapes"]
    assert result.verified and "derived from the energy" in note and "shrunk" in note
    assert validate(result, n_samples=2000).verified


def test_a_raised_rate_is_refused(converging, capsys):
    """The conditions rebuilt from the edited claim are not the ones the file certifies."""
    _, _, path = converging
    faster = _edited(path, lambda d: d["claim"].update(decay=10.0))
    with pytest.raises(cs.CertificateError, match="'continuous dynamics' re-expanded"):
        check_file(faster, n_samples=500)
    assert main(["check", str(faster), "--samples", "500"]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_a_decay_added_to_an_energy_certificate_is_not_verified(bean_bag_energy, tmp_path):
    path = tmp_path / "bag.json"
    bean_bag_energy.save(path)
    for rate in (1.0, 1e-13):
        added = _edited(path, lambda d, rate=rate: d["claim"].update(decay=rate))
        with pytest.raises(cs.CertificateError, match="trivial .* the model's condition is not"):
            check_file(added, n_samples=500)


def test_a_rate_too_small_to_show_is_not_verified(converging, monkeypatch):
    """Refused by the analysis and, were the analysis fooled, by the gate."""
    system, result, _ = converging
    slow = cs.verify_region(system, 4, decay=1e-12, rho_max=result.rho, max_iters=1)
    assert not slow.verified and "too small to show V decaying" in slow.reason
    import contactsos.analysis.certify as certify

    monkeypatch.setattr(certify, "decay_weakness", lambda *args: "")
    fooled = cs.verify_region(system, 4, decay=1e-12, rho_max=result.rho, max_iters=1)
    assert fooled.verified
    checked = validate(fooled, n_samples=500)
    assert not checked.verified and "too small to show V decaying" in checked.reason


@pytest.mark.parametrize("bad", [-1.0, 0.0, "fast", True])
def test_an_ill_formed_rate_is_refused(converging, bad, capsys):
    _, _, path = converging
    forged = _edited(path, lambda d: d["claim"].update(decay=bad))
    with pytest.raises(cs.CertificateError):
        check_file(forged, n_samples=100)
    assert main(["check", str(forged), "--samples", "100"]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_a_decay_certificate_is_not_overwritten_by_one_without(converging, tmp_path):
    system, result, path = converging
    target = tmp_path / "puck.json"
    result.save(target)
    plain = cs.verify_region(system, 4, max_iters=12)
    assert plain.verified and plain.rho > result.rho
    written, reason = save_guarded(plain, target)
    assert written != str(target) and "convergence at the rate 1" in reason
    assert load(target)["claim"]["decay"] == 1.0


def test_bad_rates_are_refused_before_any_work(converging):
    system = converging[0]
    for bad in (0.0, -2.0, float("nan"), True):
        with pytest.raises(cs.ModelError, match="decay"):
            cs.verify_region(system, 4, decay=bad)
    with pytest.raises(cs.ModelError, match="bisection"):
        cs.verify_region(system, 4, decay=1.0, method="alternation")


def test_cli_verify_decay(tmp_path, capsys):
    out = tmp_path / "out"
    args = "verify bean-bag --degree 4 --decay 1 --eps 0.002 --max-iters 12 --out"
    code = main(args.split() + [str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "VERIFIED" in printed and "converges: V ≤ e^(−1.0 t) V(0)" in printed
    saved = load(out / "bean_bag.json")
    assert saved["claim"]["decay"] == 1.0 and saved["claim"]["eps"] == 0.002
    assert main(["check", str(out / "bean_bag.json"), "--samples", "500"]) == 0
    assert main(["verify", "bean-bag", "--decay", "-1"]) == 2
    assert main(["verify", "bean-bag", "--eps", "0"]) == 2


def test_huge_numbers_are_refused_not_crashed(converging, tmp_path, capsys):
    system, result, path = converging
    with pytest.raises(cs.ModelError, match="decay"):
        cs.verify_region(system, 4, decay=10**400)
    with pytest.raises(cs.ModelError, match="eps"):
        cs.verify_region(system, 4, eps=10**400)
    target = tmp_path / "puck.json"
    huge = _edited(path, lambda d: d["claim"].update(decay=10**400), "huge.json")
    target.write_text(huge.read_text())
    written, reason = save_guarded(result, target)  # the old file's number is not a rate
    assert str(written) == str(target) and reason is None


def test_check_states_the_rate(converging, capsys):
    assert main(["check", str(converging[2]), "--samples", "500"]) == 0
    assert "decay rate α = 1.0 /s" in capsys.readouterr().out


def test_the_parallel_bisection_keeps_the_rate(converging, dask_client):
    """Trials on Dask workers (the model rebuilt there) ask the same (9α)."""
    system, result, _ = converging
    found = cs.verify_region(
        system, 4, decay=1.0, rho_max=2 * result.rho, max_iters=2, client=dask_client
    )
    assert found.verified and found.decay == 1.0 and found.rho <= 2 * result.rho


def test_the_analysis_refuses_a_margin_too_small_for_its_V(converging):
    """The gate's margin rule is the analysis's too: ε ≥ 10⁻⁶ ‖V‖_max (V ≤ 1 on a G_I of
    radius ≈ 0.04 has coefficients in the hundreds)."""
    system, result, _ = converging
    small = cs.verify_region(system, 4, decay=1.0, eps=2e-6, rho_max=result.rho, max_iters=1)
    assert not small.verified and "too small to show V positive definite" in small.reason
