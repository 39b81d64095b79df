"""Certificate files and the CLI: round trip, corrupted / foreign files, exit codes."""

import json

import pytest

import contactsos as cs
from contactsos.certificate import load, polynomial_from_json, save
from contactsos.cli import main
from contactsos.examples import bean_bag


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    bag = bean_bag()
    r = cs.verify_global(bag, "energy")
    path = tmp_path_factory.mktemp("cert") / "bag.json"
    save(r, path)
    return bag, r, path


def test_round_trip_is_exact(saved):
    bag, r, path = saved
    data = load(path, bag)
    V = polynomial_from_json(data["V"], bag.poly.x)
    assert (V - r.V).monomial_to_coefficient_map() == {} or all(
        abs(c.Evaluate()) == 0 for c in (V - r.V).monomial_to_coefficient_map().values())
    assert data["verified"] is True and data["system"]["fingerprint"] == bag.fingerprint


def test_bad_files_are_refused(saved, tmp_path):
    bag, _, path = saved
    text = path.read_text()
    (tmp_path / "trunc.json").write_text(text[: len(text) // 2])
    with pytest.raises(cs.CertificateError, match="truncated"):
        load(tmp_path / "trunc.json")
    data = json.loads(text)
    data["schema"] = "contactsos/0"
    (tmp_path / "old.json").write_text(json.dumps(data))
    with pytest.raises(cs.CertificateError, match="schema"):
        load(tmp_path / "old.json")
    with pytest.raises(cs.CertificateError, match="not 'bean_bag'|parameters or dynamics"):
        load(path, bean_bag(mu=0.9))


def test_cli_exit_codes(saved, tmp_path, capsys):
    _, _, path = saved
    assert main(["list"]) == 0
    assert main(["verify-global", "bean-bag", "--V", "energy", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "bean_bag_global.json").exists()
    assert main(["check", str(path)]) == 0
    assert main(["verify-global", "no-such-robot"]) == 2
    assert "unknown example" in capsys.readouterr().err
