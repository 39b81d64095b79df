"""Parameter sweeps on a 2-worker Dask LocalCluster (issue 21): every point a task that
writes its certificate, a failing point reported without stopping the others, a second
run keeping every file that passes the check, bad grids refused before any work."""

import csv
import os

import pytest

from contactsos import ContactSOSError, ModelError, check_file
from contactsos.sweep import grid_points, parse_range, sweep


@pytest.fixture(scope="module")
def client(dask_client):
    return dask_client


def test_ranges_and_grids():
    assert parse_range("0.1:0.3:3") == pytest.approx([0.1, 0.2, 0.3])
    assert parse_range("1,2") == [1.0, 2.0] and parse_range("4") == [4.0]
    for bad in ("1:2:0", "a", "", "1:2"):
        with pytest.raises(ModelError):
            parse_range(bad)
    assert grid_points({"mu": [1, 2], "degree": [2, 4]})[1] == {"mu": 1, "degree": 4}
    with pytest.raises(ModelError, match="non-empty"):
        grid_points({"mu": []})


def test_a_bean_bag_sweep_with_a_failing_point_then_resumed(client, tmp_path):
    grid = {"mu": [0.2, 0.8, -1.0]}
    first = sweep(
        "bean-bag", grid, "verify-global", out=str(tmp_path), client=client, n_samples=2000
    )
    by_mu = {r["mu"]: r for r in first.rows}
    assert by_mu[0.2]["verified"] and by_mu[0.8]["verified"]
    assert "ModelError" in by_mu[-1.0]["error"] and not by_mu[-1.0]["verified"]
    for mu in (0.2, 0.8):
        assert check_file(by_mu[mu]["file"], n_samples=500).verified
    again = sweep(
        "bean-bag", grid, "verify-global", out=str(tmp_path), client=client, n_samples=2000
    )
    kept = {r["mu"]: r["reused"] for r in again.rows}
    assert kept == {0.2: True, 0.8: True, -1.0: False}
    with open(again.table, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["verified"] for r in rows] == ["True", "True", "False"]


def test_a_wheel_sweep_over_friction_writes_a_figure(client, tmp_path):
    out = sweep(
        "rimless-wheel",
        {"mu": [0.1, 1.0]},
        "verify",
        out=str(tmp_path),
        client=client,
        max_iters=1,
        rho_max=0.5,
        n_samples=2000,
    )
    assert [r["verified"] for r in out.rows] == [True, True]
    assert [r["rho"] for r in out.rows] == [0.5, 0.5]
    assert out.figure and os.path.exists(out.figure)


def test_bad_sweeps_fail_before_any_work(tmp_path):
    with pytest.raises(ModelError, match="unknown parameter"):
        sweep("bean-bag", {"nope": [1.0]}, out=str(tmp_path))
    with pytest.raises(ModelError, match="analysis"):
        sweep("bean-bag", {"mu": [1.0]}, "verify-nothing", out=str(tmp_path))
    with pytest.raises(ContactSOSError, match="no unsafe sets"):
        sweep("bean-bag", {"mu": [1.0]}, "verify-safety", out=str(tmp_path))
    assert not os.listdir(tmp_path)


def test_an_unreachable_scheduler_is_an_error_within_seconds(tmp_path):
    with pytest.raises(ContactSOSError, match="no Dask scheduler answered"):
        sweep(
            "bean-bag",
            {"mu": [0.5]},
            "verify-global",
            out=str(tmp_path),
            scheduler="tcp://127.0.0.1:9",
        )


def test_the_cli_sweeps_with_ranges_and_exit_codes(tmp_path, capsys):
    from contactsos import cli

    out = str(tmp_path / "s")

    def run(mu):
        return cli.main(
            [
                "sweep",
                "bean-bag",
                "--param",
                f"mu={mu}",
                "--analysis",
                "verify-global",
                "--workers",
                "1",
                "--out",
                out,
            ]
        )

    assert run("0.2:0.5:2") == 0
    assert "2 points, 2 verified" in capsys.readouterr().out
    assert run("-1") == 1  # the point failed
    assert cli.main(["sweep", "bean-bag", "--out", out]) == 2  # nothing to sweep
    assert "at least one --param" in capsys.readouterr().err


def test_ctrl_c_keeps_every_finished_point(client, tmp_path):
    grid = {"mu": [0.2, 0.4, 0.6, 0.8]}

    def stop_after_the_first(line):
        if line.startswith("sweep 1/"):
            raise KeyboardInterrupt

    first = sweep(
        "bean-bag",
        grid,
        "verify-global",
        out=str(tmp_path),
        client=client,
        progress=stop_after_the_first,
        n_samples=2000,
    )
    assert first.interrupted and 1 <= len(first.rows) < 4
    assert all(r["verified"] and os.path.exists(r["file"]) for r in first.rows)
    again = sweep(
        "bean-bag", grid, "verify-global", out=str(tmp_path), client=client, n_samples=2000
    )
    assert not again.interrupted and [r["verified"] for r in again.rows] == [True] * 4
    assert sum(r["reused"] for r in again.rows) >= len(first.rows)


BAG_WITH_A_CEILING = """
from contactsos.examples import bean_bag


def bag(mu=0.5):
    return bean_bag(mu=mu)


def unsafe_sets(system):
    return {"ceiling": [system.q[1] - 1.0]}
"""


def test_a_safety_sweep_reads_the_unsafe_sets_beside_the_factory(client, tmp_path):
    (tmp_path / "bag.py").write_text(BAG_WITH_A_CEILING)
    out = sweep(
        f"{tmp_path}/bag.py:bag",
        {"mu": [0.3]},
        "verify-safety",
        out=str(tmp_path / "out"),
        client=client,
        degree=2,
        max_iters=2,
        n_samples=2000,
    )
    (row,) = out.rows
    assert row["verified"], row["error"]
    assert check_file(row["file"], n_samples=500).verified


def test_a_file_is_reused_only_for_its_own_model_and_analysis(client, tmp_path):
    """Two factories of the same name in two folders, and a second analysis, into one
    --out: nothing of one is taken for the other."""
    for folder, m in (("a", 1.0), ("b", 5.0)):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "bag.py").write_text(
            "from contactsos.examples import bean_bag\n\n\n"
            f"def make(mu=0.5):\n    return bean_bag(m={m}, mu=mu)\n"
        )
    out = str(tmp_path / "out")
    common = dict(out=out, client=client, n_samples=1000)
    first = sweep(f"{tmp_path}/a/bag.py:make", {"mu": [0.5]}, "verify-global", **common)
    other = sweep(f"{tmp_path}/b/bag.py:make", {"mu": [0.5]}, "verify-global", **common)
    assert first.rows[0]["verified"] and not other.rows[0]["reused"]
    regional = sweep(f"{tmp_path}/a/bag.py:make", {"mu": [0.5]}, "verify", **common, max_iters=1)
    assert not regional.rows[0]["reused"] and regional.rows[0]["file"] != first.rows[0]["file"]
