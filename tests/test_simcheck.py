"""Certificates cross-checked by simulation: empirical regions (Fig. 7b) and Monte-Carlo
validation of certified sets, with wrong certificates that must be flagged."""

import json
import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import contactsos as cs
from contactsos import Result
from contactsos.certificate import digest, load, save
from contactsos.cli import main
from contactsos.examples import bean_bag, rimless_wheel
from contactsos.plot import plot_slice, slice_grid, slice_states
from contactsos.simcheck import (
    CONVERGED,
    INADMISSIBLE,
    NOT_CONVERGED,
    empirical_region,
    overlay_region,
    validate_by_simulation,
)
from contactsos.sos import Status

G = 9.81


def wheel_energy_result(scale):
    """A regional 'certificate' for the rimless wheel: V = E / (scale·E*), the example's
    G_I scaled by `scale` and its G_O. scale < 1 lies within the true region; scale = 3 puts
    states above the single-support saddle in G_I (they fall over, out of G_O)."""
    wheel = rimless_wheel()
    p = wheel.parameters
    E_star = p["m"] * p["g"] * p["l"] * (1 - math.cos(p["alpha"]))
    pm = wheel.poly
    return wheel, Result(
        "region",
        wheel,
        True,
        Status.SOLVED,
        f"hand-made, scale {scale}",
        (1.0 / (scale * E_star)) * pm.energy,
        g_I=(1.0 / scale) * pm.convert(wheel.shapes["inner"]),
        g_O=pm.convert(wheel.shapes["outer"]),
    )


# -------------------------------------------------------------------------- slices
def test_slice_states_follow_plot_slice_grid(bean_bag_system, bean_bag_energy):
    system, result = bean_bag_system, bean_bag_energy
    z, zd = system.q[1], system.v[1]
    axes = [(z, (-0.1, 0.4)), (zd, (-2.0, 2.0))]
    fixed = {system.v[0]: 0.3}
    X1, X2, Q, V = slice_states(system, axes, fixed, n=11)
    ref = slice_grid(result, axes, fixed, n=11)
    assert np.array_equal(X1, ref["X1"]) and np.array_equal(X2, ref["X2"])
    assert np.allclose(result.value(Q, V).reshape(X1.shape), ref["V"], rtol=0, atol=1e-12)
    assert np.array_equal(result.admissible(Q, V).reshape(X1.shape), ref["admissible"])
    assert np.all(V[:, 0] == 0.3)
    with pytest.raises(cs.ContactSOSError, match="not a coordinate"):
        slice_states(system, [(z, (0, 1)), (cs.Contact, (0, 1))])
    with pytest.raises(cs.ContactSOSError, match="lo < hi"):
        slice_states(system, [(z, (1, 0)), (zd, (0, 1))])
    with pytest.raises(cs.ContactSOSError, match="same coordinate"):
        slice_states(system, [(z, (0, 1)), (z, (0, 1))])


def test_empirical_region_bean_bag_converges_everywhere_admissible(
    bean_bag_system, bean_bag_energy
):
    system, result = bean_bag_system, bean_bag_energy
    z, zd = system.q[1], system.v[1]
    lines = []
    region = empirical_region(
        system, [(z, (-0.2, 0.6)), (zd, (-3.0, 3.0))], grid=(5, 4), T=1.5, progress=lines.append
    )
    below = region.X1 < 0
    assert np.all(region.label[below] == INADMISSIBLE)
    assert np.all(region.label[~below] == CONVERGED)
    assert region.counts()["converged"] == (~below).sum() and lines
    with pytest.raises(ValueError):
        region.label[0, 0] = NOT_CONVERGED  # immutable
    fig_handles = plot_slice(result, [(z, (-0.2, 0.6)), (zd, (-3.0, 3.0))], n=41)
    handles = overlay_region(region, ax=fig_handles["ax"])
    assert len(handles["converged"].get_offsets()) == (~below).sum()


def test_empirical_region_rimless_wheel_fast_spin_falls_over():
    """Fig. 7b's kind of slice (velocities, positions at the rest): a slow spin settles,
    a fast one carries the wheel over the single-support saddle: not converged."""
    wheel = rimless_wheel()
    xd, thd = wheel.v[0], wheel.v[2]
    region = empirical_region(wheel, [(xd, (-1.0, 1.0)), (thd, (-20.0, 20.0))], grid=(3, 5), T=3.0)
    spin = region.X2[:, 0]  # rows: θ̇ = −20, −10, 0, 10, 20
    assert np.all(region.label[spin == 0] == CONVERGED)
    assert np.all(region.label[np.abs(spin) == 20] == NOT_CONVERGED)


# ---------------------------------------------------------------------- validation
def test_true_energy_certificate_passes(bean_bag_system, bean_bag_energy):
    system, result = bean_bag_system, bean_bag_energy
    report = validate_by_simulation(system, result, n=300, T=1.0)
    assert report.passed and report.simulated == 300 and not report.escapes
    assert 0.95 < report.worst_V <= 1.0 + 1e-12  # started near the level, never rose
    assert report.converged == 300 and report.sampled == "{V ≤ 1} ∩ A"
    smaller = validate_by_simulation(system, result, n=100, T=1.0, level=0.2)
    assert smaller.passed and 0.15 < smaller.worst_V <= 0.2


def test_wrong_lyapunov_function_is_flagged(bean_bag_system, bean_bag_wrong_V):
    system, result = bean_bag_system, bean_bag_wrong_V
    report = validate_by_simulation(system, result, n=300, T=1.0)
    assert not report.passed and len(report.escapes) > 10 and report.worst_V > 1.2
    assert all(e.reason.startswith(("V > 1", "V rose")) for e in report.escapes)
    assert all(e.v0[1] > 0 for e in report.escapes)  # rising: V̇ = m g ż > 0
    assert "FAILED" in report.summary()


def test_region_inside_the_true_region_passes():
    wheel, result = wheel_energy_result(0.9)
    report = validate_by_simulation(wheel, result, n=100, T=2.0)
    assert report.passed and report.sampled == "G_I ∩ A ∩ Ω₁" and report.worst_V < 1.0


def test_inner_set_bigger_than_the_true_region_is_flagged():
    wheel, result = wheel_energy_result(3.0)
    report = validate_by_simulation(wheel, result, n=100, T=2.0)
    assert not report.passed and report.escapes
    assert {e.reason for e in report.escapes} == {"left G_O"}
    assert report.worst_V <= 1.0 + 1e-9  # energy never rises: V alone passes


def test_certificate_file_gives_the_same_report(bean_bag_system, bean_bag_energy, tmp_path):
    system, result = bean_bag_system, bean_bag_energy
    path = tmp_path / "bag.json"
    save(result, path)
    from_file = validate_by_simulation(system, load(path), n=200, T=1.0, seed=3)
    direct = validate_by_simulation(system, result, n=200, T=1.0, seed=3)
    assert from_file.passed and from_file.worst_V == direct.worst_V
    with pytest.raises(cs.CertificateError, match="parameters or dynamics"):
        validate_by_simulation(bean_bag(mu=0.9), load(path), n=10)
    broken = json.loads(path.read_text())
    del broken["claim"]["V"]
    with pytest.raises(cs.CertificateError, match="checksum"):
        validate_by_simulation(system, broken, n=10)
    broken["sha256"] = digest(broken)
    with pytest.raises(cs.CertificateError, match="V is missing"):
        validate_by_simulation(system, broken, n=10)


def test_parallel_matches_sequential(bean_bag_system, bean_bag_wrong_V):
    system, result = bean_bag_system, bean_bag_wrong_V
    one = validate_by_simulation(system, result, n=120, T=0.8, workers=1, batch=30)
    two = validate_by_simulation(system, result, n=120, T=0.8, workers=2, batch=30)
    assert one.worst_V == two.worst_V and one.escapes == two.escapes


def test_unsafe_sets(bean_bag_system, bean_bag_energy):
    """V = energy keeps the bag below 1/(m g) ≈ 0.102 m: {z ≥ 0.2} is never entered,
    {z ≥ 0.05} is."""
    system, result = bean_bag_system, bean_bag_energy
    safety = Result("safety", system, True, Status.SOLVED, "hand-made", result.V)
    with pytest.raises(cs.ContactSOSError, match="unsafe"):
        validate_by_simulation(system, safety, n=10)
    z = system.q[1]
    assert validate_by_simulation(system, safety, n=150, T=1.0, unsafe=[z - 0.2]).passed
    report = validate_by_simulation(system, safety, n=150, T=1.0, unsafe=[[z - 0.05, 1.0 - z]])
    assert not report.passed and {e.reason for e in report.escapes} == {"entered unsafe set 0"}
    by_callable = validate_by_simulation(
        system, safety, n=150, T=1.0, unsafe=[lambda Q, V: Q[:, 1] >= 0.05]
    )
    assert by_callable.escapes == report.escapes


def test_interrupt_returns_what_was_computed(bean_bag_system, bean_bag_wrong_V):
    system, result = bean_bag_system, bean_bag_wrong_V
    for workers in (1, 2):
        calls = []

        def stop_after_two(line, calls=calls):
            calls.append(line)
            if len(calls) == 2:
                raise KeyboardInterrupt

        report = validate_by_simulation(
            system, result, n=200, T=0.5, workers=workers, batch=25, progress=stop_after_two
        )
        assert report.interrupted and not report.passed and report.simulated == 50


def test_bad_input(bean_bag_system, bean_bag_energy):
    system, result = bean_bag_system, bean_bag_energy
    with pytest.raises(cs.ContactSOSError):
        validate_by_simulation(system, result, n=0)
    with pytest.raises(cs.ContactSOSError):
        validate_by_simulation(system, result, n=10, workers=0)
    with pytest.raises(cs.ContactSOSError, match="level"):
        validate_by_simulation(system, result, n=10, level=-1.0)
    with pytest.raises(cs.ContactSOSError, match="Result or a certificate"):
        validate_by_simulation(system, "bag.json", n=10)
    wheel, region = wheel_energy_result(0.9)
    with pytest.raises(cs.ContactSOSError, match="level must be 1"):
        validate_by_simulation(wheel, region, n=10, level=0.5)
    zd = system.v[1]
    unbounded = Result(
        "global", system, True, Status.SOLVED, "hand-made", system.poly.convert(zd**2)
    )
    with pytest.raises(cs.ContactSOSError, match="unbounded"):
        validate_by_simulation(system, unbounded, n=10)


# ----------------------------------------------------------------------------- CLI
def test_cli_simulate_and_validate_sim(bean_bag_energy, bean_bag_wrong_V, tmp_path, capsys):
    assert (
        main(["simulate", "bean-bag", "--x0", "z=0.5,yd=1", "--T", "1", "--out", str(tmp_path)])
        == 0
    )
    assert (tmp_path / "bean_bag_trajectory.png").stat().st_size > 0
    assert (
        main(["simulate", "bean-bag", "--x0", "0,0.5,1,0", "--T", "0.2", "--out", str(tmp_path)])
        == 0
    )
    assert main(["simulate", "bean-bag", "--x0", "w=1", "--out", str(tmp_path)]) == 2
    assert main(["simulate", "bean-bag", "--x0", "0,1", "--out", str(tmp_path)]) == 2
    good = save(bean_bag_energy, tmp_path / "good.json")
    wrong = save(bean_bag_wrong_V, tmp_path / "wrong.json")
    capsys.readouterr()
    assert (
        main(
            [
                "validate-sim",
                str(good),
                "--n",
                "100",
                "--T",
                "0.5",
                "--json",
                str(tmp_path / "report.json"),
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    assert "PASSED" in out.out and "validate-sim: 100/100" in out.err
    assert json.loads((tmp_path / "report.json").read_text())["passed"] is True
    assert main(["validate-sim", str(wrong), "--n", "100", "--T", "0.5"]) == 1
    assert main(["validate-sim", str(tmp_path / "missing.json")]) == 2


# ------------------------------------------------------------------ slow: the wheel
@pytest.mark.slow
def test_rimless_wheel_certificate_passes_1000_trajectories():
    wheel = rimless_wheel()
    result = cs.verify_region(wheel, degree=2)
    assert result.verified
    report = validate_by_simulation(wheel, result, n=1000, T=3.0)
    assert report.passed and report.simulated == 1000 and report.worst_V <= 1.0


def test_metrics_of_the_certified_component_follow_the_level():
    """V = E/(0.9 E*): C = {E ≤ 0.9 E*} at the rest's basin, so its largest energy is
    0.9 E*; G_I lies inside it. An unverified result has no C."""
    from dataclasses import replace

    from contactsos.analysis.metrics import region_metrics

    wheel, result = wheel_energy_result(0.9)
    m = region_metrics(result, n=40_000)
    assert 0.85 < m["max_energy_ratio_C"] <= 0.9 + 1e-9
    assert m["max_energy_ratio"] <= m["max_energy_ratio_C"] + 1e-9
    assert m["volume_C"] > 0.9 * m["volume"] and m["E_star"] == pytest.approx(0.747265, 1e-5)
    assert "volume_C" not in region_metrics(replace(result, verified=False), n=1000)


def test_escape_bound_interrupted_after_a_round_keeps_its_bound(bean_bag_system, bean_bag_energy):
    from contactsos.simcheck import escape_bound

    bag = bean_bag_system

    def stop(line):
        if "least confirmed" in line:
            raise KeyboardInterrupt

    r = escape_bound(
        bag,
        {"high": [bag.q[1] - 0.2]},
        5.0,
        inner=bean_bag_energy.V,
        n=200,
        rounds=3,
        T=0.6,
        workers=1,
        progress=stop,
    )
    assert r.interrupted and len(r.rounds) == 1 and r.rounds[0][2] > 0
    assert np.isfinite(r.rho) and r.rho < 5.0  # the round's confirmed bound is kept
