"""A model of one's own through the command line and the certificate file (issue 20): the
CLI builds it from FILE.py:factory, the file embeds its polynomial form, and `check`,
`report` and `simulate` work from the file alone in a fresh process that cannot import the
author's code; an edited embedded model is refused or not verified, never verified."""

import json
import os
import shutil
import subprocess
import sys

import pytest
from own_robots import planar_box

from contactsos import cli
from contactsos.certificate import digest
from contactsos.embedded import model_digest, model_from_json, model_to_json
from contactsos.errors import CertificateError
from contactsos.examples import EXAMPLES

HERE = os.path.dirname(os.path.abspath(__file__))


def _contactsos(*argv, cwd):
    """The console script in a fresh process, in a folder without the tests' modules."""
    script = os.path.join(os.path.dirname(sys.executable), "contactsos")
    cmd = [script] if os.path.exists(script) else [sys.executable, "-m", "contactsos.cli"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        cmd + list(argv), capture_output=True, text=True, cwd=cwd, env=env, timeout=600
    )


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_every_example_rebuilds_exactly_from_its_embedded_model(name):
    system = EXAMPLES[name]()
    data = model_to_json(system)
    rebuilt = model_from_json(json.loads(json.dumps(data)))
    assert model_digest(model_to_json(rebuilt)) == model_digest(data)
    assert [x.get_name() for x in rebuilt.poly.x] == [x.get_name() for x in system.poly.x]


def test_a_malformed_embedded_model_is_refused_with_the_field_named():
    data = model_to_json(planar_box())
    with pytest.raises(CertificateError, match="state"):
        model_from_json(dict(data, state=data["state"][::-1]))
    with pytest.raises(CertificateError, match="C must hold 3"):
        model_from_json(dict(data, C=data["C"][:2]))
    with pytest.raises(CertificateError, match="format"):
        model_from_json(dict(data, format="other/9"))


@pytest.fixture(scope="module")
def box_file(tmp_path_factory):
    """`contactsos verify --model own_robots.py:planar_box` → its certificate file, copied
    into a folder of its own (where the author's code is not)."""
    out = tmp_path_factory.mktemp("author")
    model = os.path.join(HERE, "own_robots.py") + ":planar_box"
    assert cli.main(["verify", "--model", model, "--max-iters", "2", "--out", str(out)]) == 0
    reviewer = tmp_path_factory.mktemp("reviewer")
    return str(shutil.copy(out / "box.json", reviewer / "box.json"))


def test_the_cli_verifies_a_model_of_ones_own_with_derived_shapes(box_file, capsys):
    with open(box_file) as fh:
        data = json.load(fh)
    assert data["verified"] and data["model"]["name"] == "box"
    assert data["stats"]["shapes"].startswith("shapes derived from the energy")


def test_check_and_report_work_from_the_file_alone(box_file):
    folder = os.path.dirname(box_file)
    run = _contactsos("check", "box.json", "--samples", "2000", cwd=folder)
    assert run.returncode == 0, run.stderr
    assert "VERIFIED" in run.stdout and "model embedded in the file" in run.stdout
    run = _contactsos("report", "box.json", "--samples", "2000", "--out", "rep", cwd=folder)
    assert run.returncode == 0, run.stderr
    with open(os.path.join(folder, "rep", "box_report.md")) as fh:
        text = fh.read()
    assert "model embedded in the file" in text and "| C, the component of" in text


def test_simulate_runs_the_embedded_model_and_refuses_a_start_that_penetrates(box_file):
    folder = os.path.dirname(box_file)
    run = _contactsos(
        "simulate",
        "--certificate",
        "box.json",
        "--x0",
        "thetad=1.0",
        "--T",
        "0.5",
        "--out",
        "sim",
        cwd=folder,
    )
    assert run.returncode == 0, run.stderr
    assert os.path.exists(os.path.join(folder, "sim", "box_trajectory.png"))
    run = _contactsos("simulate", "--certificate", "box.json", "--x0", "theta=0.3", cwd=folder)
    assert run.returncode == 2 and "penetrates" in run.stderr and "Traceback" not in run.stderr


def _forged(box_file, tmp_path, edit):
    with open(box_file) as fh:
        data = json.load(fh)
    edit(data)
    data["sha256"] = digest(data)
    path = tmp_path / "forged.json"
    path.write_text(json.dumps(data))
    return str(path)


def test_an_edited_embedded_model_is_never_verified(box_file, tmp_path):
    """Weaker gravity in the embedded C (a consistent model, but not the one certified):
    the identities no longer hold for it."""

    def lighter(data):
        data["system"]["fingerprint"] = "0" * 16
        data["model"]["C"][1] = [[{}, 5.0]]

    path = _forged(box_file, tmp_path, lighter)
    run = _contactsos("check", path, "--samples", "2000", cwd=str(tmp_path))
    assert run.returncode in (1, 2), run.stdout
    assert "Traceback" not in run.stderr


def test_a_file_checked_against_another_model_is_refused(box_file, capsys):
    model = os.path.join(HERE, "own_robots.py") + ":planar_box"
    assert cli.main(["check", box_file, "--model", model, "--param", "w=0.5"]) == 2
    assert "differ" in capsys.readouterr().err


@pytest.mark.parametrize(
    "spec, message",
    [
        ("nothere.py:planar_box", "no file"),
        ("own_robots.py:nope", "no function"),
        ("own_robots.py", "FILE.py:factory"),
        ("no_such_package.mod:f", "cannot import"),
    ],
)
def test_a_bad_model_spec_exits_2_with_the_fix(spec, message, capsys, monkeypatch):
    monkeypatch.chdir(HERE)
    assert cli.main(["verify", "--model", spec]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_validate_sim_runs_the_embedded_model(box_file):
    folder = os.path.dirname(box_file)
    run = _contactsos(
        "validate-sim", "box.json", "--n", "16", "--T", "0.5", "--workers", "1", cwd=folder
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Traceback" not in run.stderr


def test_a_system_section_edited_apart_from_its_model_is_refused(box_file, tmp_path):
    def heavier(data):
        data["system"]["parameters"] = {"m": 2.0}

    run = _contactsos("check", _forged(box_file, tmp_path, heavier), cwd=str(tmp_path))
    assert run.returncode == 2 and "does not describe the model it embeds" in run.stderr
