"""Certificate files and the CLI: exact round trip, re-proof from the file alone, corrupted /
edited / foreign / old files, nothing overwritten, exit codes, reports."""

import json

import numpy as np
import pytest

import contactsos as cs
from contactsos.certificate import SCHEMA, digest, load, polynomial_from_json
from contactsos.cli import main
from contactsos.examples import bean_bag
from contactsos.sos.check import identities
from contactsos.trust import check_file


@pytest.fixture(scope="module")
def saved(tmp_path_factory, bean_bag_system, bean_bag_energy):
    """(system, its energy certificate, the certificate's file in this module's directory)."""
    path = tmp_path_factory.mktemp("cert") / "bag.json"
    bean_bag_energy.save(path)
    return bean_bag_system, bean_bag_energy, path


def _rewrite(path, data):
    """A consistently re-signed edit (what a buggy writer would produce)."""
    data = dict(data)
    data.pop("sha256", None)
    data["sha256"] = digest(data)
    path.write_text(json.dumps(data))


def test_round_trip_is_exact(saved):
    bag, r, path = saved
    data = cs.load(path)
    assert data["schema"] == SCHEMA and data["verified"] is True
    assert data["system"]["fingerprint"] == bag.fingerprint
    V = polynomial_from_json(data["claim"]["V"], bag.poly.x)
    assert all(c.Evaluate() == 0.0 for c in (V - r.V).monomial_to_coefficient_map().values())
    idents, _ = identities(r.solution)
    written = {e["name"]: e for e in data.conditions}
    for ident in idents:
        entry = written[ident.name]
        assert entry["trivial"] == (str(ident.trivial) if ident.trivial else "")
        for b, w in zip(ident.blocks, entry.get("blocks", [])):
            assert w["label"] == b.label and w["kind"] == b.kind
            assert np.array_equal(np.asarray(w["value"]), b.value)  # bit for bit


def test_check_reproves_the_identities_from_the_file(saved, tmp_path):
    _, _, path = saved
    v = check_file(path)
    assert v.verified, v.reason
    assert all(c.samples >= 100_000 and c.proved for c in v.conditions)
    # one Gram entry of the file changed (and re-signed): the identity no longer closes
    data = json.loads(path.read_text())
    entry = next(e for e in data["program"]["conditions"] if e["name"] == "V positive")
    entry["blocks"][-1]["value"][0][0] += 1e-3
    _rewrite(tmp_path / "edited.json", data)
    bad = check_file(tmp_path / "edited.json", n_samples=1000)
    assert not bad.verified
    row = next(c for c in bad.conditions if c.name == "V positive")
    assert not row.passed and "residual" in row.note


def test_bad_files_are_refused_and_left_alone(saved, tmp_path):
    bag, _, path = saved
    text = path.read_text()
    cases = {
        "trunc.json": (text[: len(text) // 2], "truncated"),
        "garbage.json": ("\x00\x01 not json", "corrupted"),
    }
    data = json.loads(text)
    edited = dict(data, rho=0.5)
    cases["edited.json"] = (json.dumps(edited), "checksum")
    old = dict(data, schema="contactsos/1")
    cases["old.json"] = (json.dumps(old), "contactsos/1.*re-run|predates")
    cases["other.json"] = (json.dumps(dict(data, schema="contactsos/9")), "schema")
    cases["missing.json"] = (
        json.dumps({k: v for k, v in data.items() if k != "program"}),
        "misses the field 'program'",
    )
    for name, (content, message) in cases.items():
        p = tmp_path / name
        p.write_text(content)
        with pytest.raises(cs.CertificateError, match=message):
            load(p)
        assert p.read_text() == content  # nothing overwritten
    with pytest.raises(cs.CertificateError, match="parameters or dynamics"):
        load(path, bean_bag(mu=0.9))
    with pytest.raises(cs.CertificateError, match="no certificate file"):
        load(tmp_path / "absent.json")


def test_mismatched_model_in_file_is_refused(saved, tmp_path):
    _, _, path = saved
    data = json.loads(path.read_text())
    data["system"]["parameters"]["mu"] = 0.9  # another model than the hash names
    _rewrite(tmp_path / "mu.json", data)
    with pytest.raises(cs.CertificateError, match="parameters or dynamics"):
        check_file(tmp_path / "mu.json")


def test_cli_exit_codes_and_report(saved, tmp_path, capsys):
    _, _, path = saved
    assert main(["list"]) == 0
    assert main(["verify-global", "bean-bag", "--V", "energy", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "bean_bag_global.json").exists()
    assert main(["check", str(path), "--samples", "2000"]) == 0
    assert "VERIFIED" in capsys.readouterr().out
    (tmp_path / "trunc.json").write_text(path.read_text()[:100])
    assert main(["check", str(tmp_path / "trunc.json")]) == 2
    assert "truncated" in capsys.readouterr().err
    assert main(["report", str(path), "--out", str(tmp_path / "rep"), "--samples", "2000"]) == 0
    md = (tmp_path / "rep" / "bag_report.md").read_text()
    assert "ρ" in md and "| V positive |" in md and ".png" in md
    assert list((tmp_path / "rep").glob("*.png"))
    assert main(["verify-global", "no-such-robot"]) == 2
    assert "unknown example" in capsys.readouterr().err
    # --param builds the example with other parameters; a bad one is named with the fix
    assert (
        main(
            [
                "verify-global",
                "bean-bag",
                "--param",
                "m=2",
                "--V",
                "energy",
                "--out",
                str(tmp_path / "m2"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert load(str(tmp_path / "m2" / "bean_bag_global.json"))["system"]["parameters"]["m"] == 2
    assert main(["verify-global", "bean-bag", "--param", "mass=2"]) == 2
    assert "parameters ['m'" in capsys.readouterr().err
    assert main(["verify-global", "bean-bag", "--param", "m=heavy"]) == 2
    assert "not a number" in capsys.readouterr().err
