"""Simulations and the parallel bisection on a 2-worker Dask LocalCluster (issue 21): the
same reports as the forked workers, jobs that cannot travel refused, Ctrl-C keeping what
finished, a k-ary bisection whose worker verdicts are re-checked in the caller."""

import functools

import numpy as np
import pytest
from own_robots import planar_box

import contactsos as cs
from contactsos.analysis.bisection import kary_bisect
from contactsos.analysis.history import BisectionTrial
from contactsos.analysis.regional import region_program, region_setup
from contactsos.analysis.common import candidate
from contactsos.simcheck import empirical_region, escape_bound, validate_by_simulation
from contactsos.sos import CompileOptions


def test_validation_on_dask_is_the_forked_one(bean_bag_system, bean_bag_wrong_V, dask_client):
    system, wrong = bean_bag_system, bean_bag_wrong_V
    forked = validate_by_simulation(system, wrong, n=120, T=0.8, workers=2, batch=30)
    on_dask = validate_by_simulation(system, wrong, n=120, T=0.8, batch=30, client=dask_client)
    assert not on_dask.passed and on_dask.escapes  # a wrong V is caught there too
    assert on_dask.worst_V == forked.worst_V and on_dask.escapes == forked.escapes
    tuned = dask_client.run(lambda: __import__("contactsos.engine").engine._tuned)
    assert any(tuned.values())  # the nanny's malloc settings undone where tasks ran


def test_unsafe_tests_travel_and_symbols_do_not(bean_bag_system, bean_bag_energy, dask_client):
    system = bean_bag_system
    safety = cs.Result("safety", system, True, cs.Status.SOLVED, "hand-made", bean_bag_energy.V)
    z = system.q[1]
    common = dict(n=100, T=0.8, client=dask_client)
    by_expression = validate_by_simulation(system, safety, unsafe=[[z - 0.05]], **common)
    by_callable = validate_by_simulation(
        system, safety, unsafe=[lambda Q, V: Q[:, 1] >= 0.05], **common
    )
    assert not by_expression.passed and by_callable.escapes == by_expression.escapes
    with pytest.raises(cs.ContactSOSError, match="cannot be sent to Dask workers"):
        validate_by_simulation(system, safety, unsafe=[lambda Q, V, z=z: Q[:, 1] >= 1], **common)


def test_ctrl_c_on_dask_keeps_the_finished_batches(bean_bag_system, bean_bag_wrong_V, dask_client):
    def stop_at_the_first(line):
        if line.startswith("validate-sim"):
            raise KeyboardInterrupt

    report = validate_by_simulation(
        bean_bag_system,
        bean_bag_wrong_V,
        n=200,
        T=0.5,
        batch=25,
        client=dask_client,
        progress=stop_at_the_first,
    )
    assert report.interrupted and not report.passed and 25 <= report.simulated < 200
    again = validate_by_simulation(
        bean_bag_system, bean_bag_wrong_V, n=20, T=0.2, client=dask_client
    )
    assert again.simulated == 20  # the cluster is still usable


def test_empirical_region_and_escape_bound_on_dask(bean_bag_system, bean_bag_energy, dask_client):
    bag = bean_bag_system
    y, z = bag.q
    axes = [(z, (0.0, 0.3)), (bag.v[1], (-1.0, 1.0))]
    here = empirical_region(bag, axes, grid=4, T=0.5, workers=1)
    there = empirical_region(bag, axes, grid=4, T=0.5, client=dask_client)
    assert np.array_equal(here.label, there.label) and there.counts()["converged"] > 0
    kwargs = dict(n=200, rounds=2, T=0.6, seed=1)
    kwargs["inner"] = bean_bag_energy.V
    bound = escape_bound(bag, {"high": [z - 0.2]}, 5.0, client=dask_client, **kwargs)
    assert bound.rho == escape_bound(bag, {"high": [z - 0.2]}, 5.0, workers=1, **kwargs).rho
    assert np.isfinite(bound.rho) and bound.unsafe == "high"


# ------------------------------------------------------------------ k-ary bisection
@pytest.fixture(scope="module")
def box():
    return planar_box(m=1.3, w=0.5, h=0.5)


def test_a_kary_bisection_on_a_users_box(box, dask_client):
    """Two rounds of two trials (ρ_max and ρ_max/2 first), then the best ρ re-solved here;
    the file it writes is checked through the CLI test below."""
    result = cs.verify_region(box, 2, client=dask_client, max_iters=2, n_samples=2000)
    trials = result.history
    hi = trials[1].rho
    assert [t.rho for t in trials[:2]] == pytest.approx([hi / 2, hi])
    assert len(trials) == 5 and trials[-1].rho == result.rho  # 2 rounds of 2, then here
    assert result.verified and result.bracket[0] == result.rho > 0
    assert not any(t.verified for t in trials if t.rho > result.rho)  # lo: the largest


def test_a_workers_word_is_not_the_verdict(box, dask_client):
    """Trials that all claim success (a lying worker) at a ρ far past what holds: the
    caller's own solve refuses it."""
    shape, g_O, options, widths, mirror = region_setup(box, None, None, None)
    V, decision = candidate(box, 2, mirror=mirror)
    liar = functools.partial(BisectionTrial, 0, status="solved", verified=True, solve_seconds=0.0)
    found = kary_bisect(
        dask_client,
        liar,
        lambda rho: region_program(box, V, decision, g_O, shape, rho, mirror=mirror),
        100.0,
        "clarabel",
        options,
        None,
        2000,
        widths,
        3,
        0.01,
        None,
    )
    result = found.result("region", box, shape, g_O)
    assert not result.verified and result.rho is None
    assert [t.verified for t in found.history] == [True, True, False]


def test_a_parallel_bisection_refuses_what_cannot_travel(box, dask_client):
    with pytest.raises(cs.ModelError, match="alternation"):
        cs.verify_region(box, 2, method="alternation", client=dask_client)
    scaled = CompileOptions(scale=((box.poly.x[0].get_id(), 2.0),))
    with pytest.raises(cs.ModelError, match="cannot go to a worker"):
        cs.verify_region(box, 2, options=scaled, client=dask_client)


def test_the_cli_runs_on_a_scheduler_and_fails_fast_without_one(
    bean_bag_energy, dask_client, tmp_path, capsys
):
    from contactsos import cli

    path = tmp_path / "bag.json"
    cs.save(bean_bag_energy, path)
    address = dask_client.scheduler.address
    assert (
        cli.main(["validate-sim", str(path), "--n", "40", "--T", "0.4", "--scheduler", address])
        == 0
    )
    assert "PASSED" in capsys.readouterr().out
    assert cli.main(["validate-sim", str(path), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "no Dask scheduler answered" in capsys.readouterr().err


def test_the_cli_bisects_on_the_workers_of_a_scheduler(dask_client, tmp_path, capsys):
    from contactsos import cli

    args = ["verify", "--model", "own_robots:planar_box", "--max-iters", "1"]
    address = dask_client.scheduler.address
    assert cli.main(args + ["--scheduler", address, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "parallel bisection 1/1: 2 trials on 2 workers" in out and "verified" in out
    assert cs.check_file(tmp_path / "box.json", n_samples=500).verified


def test_identical_calls_in_a_row_share_nothing(bean_bag_system, dask_client):
    """Each call's job is scattered under a key of its own (a content key was released by
    the previous call's cleanup under the next one's tasks)."""
    bag = bean_bag_system
    axes = [(bag.q[1], (0.0, 0.3)), (bag.v[1], (-1.0, 1.0))]
    runs = [
        empirical_region(bag, axes, grid=5, T=0.3, batch=5, client=dask_client).label
        for _ in range(3)
    ]
    assert all(np.array_equal(runs[0], r) for r in runs[1:])


def test_bad_clusters_fail_fast_with_the_fix_named(bean_bag_system, bean_bag_energy):
    import socket
    import threading

    from contactsos.engine import engine

    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen()
    threading.Thread(target=silent.accept, daemon=True).start()  # accepts, never answers
    address = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
    with pytest.raises(cs.ContactSOSError, match="no Dask scheduler answered"):
        validate_by_simulation(bean_bag_system, bean_bag_energy, n=5, client=address)
    silent.close()
    for bad in (0, -1, 2.5):
        with pytest.raises(cs.ContactSOSError, match="workers must be an integer"):
            with engine(workers=bad):
                pass
    for address in ("", "garbage", "inproc://x", "tcp://host"):
        with pytest.raises(cs.ContactSOSError, match="scheduler address"):
            validate_by_simulation(bean_bag_system, bean_bag_energy, n=5, client=address)
    with pytest.raises(cs.ContactSOSError, match="must be a dask.distributed Client"):
        cs.verify_region(bean_bag_system, 2, client=5)
