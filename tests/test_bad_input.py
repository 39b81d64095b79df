"""Issue 18: every bad input gets a typed error that names the fix; the command line exits 2
with one line on stderr and no traceback (0 verified, 1 not verified, 2 bad input, 130
interrupted), and nothing a user already has is overwritten by a weaker result."""

import dataclasses
import inspect
import json
import math
import os
import shutil
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.symbolic import Variable, sin

import contactsos as cs
from contactsos import cli
from contactsos.certificate import load, result_to_dict, weaker
from contactsos.examples import EXAMPLES, bean_bag, rimless_wheel
from contactsos.sos.solvers import Status, run_solver

NAN, INF = float("nan"), float("inf")


def _one_line_error(capsys, start="contactsos: error:"):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(start), err
    return lines[0]


# ---------------------------------------------------------------- 1. non-finite parameters
@pytest.mark.parametrize(
    "kwargs",
    [
        {"m": NAN},
        {"m": INF},
        {"g": -INF},
        {"mu": NAN},
        {"m": 0.0},
        {"g": -9.81},
        {"mu": -0.1},
        {"m": "1"},
    ],
)
def test_bean_bag_refuses_bad_parameters(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(cs.ModelError, match=f"parameter {name} = .* must be"):
        bean_bag(**kwargs)


@pytest.mark.parametrize(
    "kwargs, what",
    [
        ({"l": 0}, "spoke length"),
        ({"l": -1.0}, "spoke length"),
        ({"I": 0}, "inertia"),
        ({"alpha": 0}, r"\(0, π/2\)"),
        ({"alpha": math.pi / 2}, r"\(0, π/2\)"),
        ({"g": 0}, "gravity"),
        ({"m": NAN}, "mass"),
        ({"l": 1e-5}, "grid"),
    ],
)
def test_rimless_wheel_refuses_bad_parameters(kwargs, what):
    with pytest.raises(cs.ModelError, match=what):
        rimless_wheel(**kwargs)


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_every_example_refuses_nan_and_inf(name):
    make = EXAMPLES[name]
    first = next(iter(inspect.signature(make).parameters))
    for bad in (NAN, INF, -INF):
        with pytest.raises(cs.ModelError, match=f"parameter {first} = .* must be"):
            make(**{first: bad})


def _point_mass(**over):
    z, zd = Variable("z"), Variable("zd")
    kw = dict(q=[z], v=[zd], H=[[1.0]], C=[9.81], contacts=[cs.Contact(phi=z, name="floor")])
    kw.update({k: (v(z, zd) if callable(v) else v) for k, v in over.items()})
    return cs.ContactSystem(**kw)


@pytest.mark.parametrize(
    "over, what",
    [
        ({"H": [[INF]]}, r"H\[0, 0\]"),
        ({"H": [[NAN]]}, r"H\[0, 0\]"),
        ({"C": lambda z, zd: [INF * z + 9.81]}, r"C\[0\]"),
        ({"C": [NAN]}, r"C\[0\]"),
        ({"contacts": lambda z, zd: [cs.Contact(phi=INF * z, name="floor")]}, "φ of floor"),
        ({"contacts": lambda z, zd: [cs.Contact(phi=z, J=[[INF]], name="floor")]}, "J of floor"),
        ({"equilibrium": [NAN]}, "equilibrium"),
        ({"energy": lambda z, zd: 0.5 * zd**2 + INF * z}, "energy"),
    ],
)
def test_contact_system_refuses_non_finite_numbers(over, what):
    with pytest.raises(cs.ModelError, match=what):
        _point_mass(**over)


# ---------------------------------------------------------------- 2. the friction coefficient
@pytest.mark.parametrize("mu", ["abc", None, NAN, INF, -0.5, True, [0.5]])
def test_contact_friction_must_be_a_finite_real(mu):
    with pytest.raises(cs.ModelError, match="friction coefficient"):
        cs.Contact(phi=Variable("z"), tangent=Variable("y"), mu=mu, name="ground")


# ---------------------------------------------------------------- 3. foreign variables
def test_v_of_another_instance_is_refused_by_identity():
    mine, other = bean_bag(), bean_bag()
    with pytest.raises(cs.ModelError, match="identity, not by name") as info:
        cs.verify_global(mine, other.energy)
    assert "system.q, system.v" in str(info.value)
    assert "zd" in str(info.value)  # names the foreign variables


def test_shape_in_foreign_variables_is_refused(bean_bag_system):
    bag = bean_bag_system
    stray = Variable("w")
    with pytest.raises(cs.ModelError, match=r"\['w'\].*identity"):
        bag.poly.convert(bag.q[1] ** 2 + stray**2, "shape")


def test_to_polynomial_names_stray_variables():
    from contactsos.poly import to_polynomial

    z, k = Variable("z"), Variable("k")
    with pytest.raises(cs.ModelError, match=r"\['k'\]"):
        to_polynomial(z + k, [z], "gap")
    assert to_polynomial(z + k, [z], "gap", coefficients=[k]).TotalDegree() == 1


def test_dynamics_in_foreign_variables_are_refused():
    with pytest.raises(cs.ModelError, match=r"C\[0\] depends on \['k'\]"):
        _point_mass(C=[9.81 + Variable("k")])


# ---------------------------------------------------------------- 4. an angle outside sin/cos
def _joint_limit(phi):
    th, thd = Variable("theta"), Variable("thetad")
    return cs.ContactSystem(
        [th], [thd], [[1.0]], [0.0], [cs.Contact(phi=phi(th), name="limit")], angles=[th]
    )


def test_gap_linear_in_a_declared_angle_says_how_to_write_it():
    system = _joint_limit(lambda th: 0.5 - th)  # θ_w − θ: the natural joint limit
    with pytest.raises(cs.ModelError, match="other than through sin/cos") as info:
        system.poly
    assert "sin" in str(info.value) and "angles=" in str(info.value)


def test_gap_written_with_sin_is_accepted():
    system = _joint_limit(lambda th: math.sin(0.5) - sin(th))
    assert system.poly.phi[0].TotalDegree() == 1


# ---------------------------------------------------------------- 5. one Variable, two roles
def test_a_variable_cannot_be_position_and_velocity():
    z = Variable("z")
    with pytest.raises(cs.ModelError, match=r"both q\[0\] and v\[0\]"):
        cs.ContactSystem([z], [z], [[1.0]], [9.81], [cs.Contact(phi=z)])


def test_a_variable_cannot_appear_twice_in_q():
    z, a, b = Variable("z"), Variable("a"), Variable("b")
    with pytest.raises(cs.ModelError, match=r"both q\[0\] and q\[1\]"):
        cs.ContactSystem([z, z], [a, b], [[1.0, 0], [0, 1.0]], [0, 9.81], [cs.Contact(phi=z)])


# ---------------------------------------------------------------- 6. solver options
def test_unknown_solver_option_is_a_solver_error_naming_it(bean_bag_system):
    with pytest.raises(cs.SolverError, match="'max_itr'.*max_iter"):
        cs.verify_global(bean_bag_system, "energy", solver_options={"max_itr": 5})


@pytest.mark.parametrize("solver", ["clarabel", "clarabel-drake", "scs"])
def test_unknown_option_surfaces_from_the_forked_solver(solver):
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1)
    prog.AddLinearCost(x[0])
    prog.AddBoundingBoxConstraint(0, 1, x)
    with pytest.raises(cs.SolverError, match="bogus"):
        run_solver(prog, solver, {"bogus": 1}, isolate=True)


def test_solver_option_of_the_wrong_type_is_a_solver_error(bean_bag_system):
    with pytest.raises(cs.SolverError, match="max_iter"):
        cs.verify_global(bean_bag_system, "energy", solver_options={"max_iter": "many"})


# ---------------------------------------------------------------- 7. no traceback, ever
def test_unexpected_exception_is_one_line_internal_error(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("something\nbroke")

    monkeypatch.setattr(cli, "cmd_list", boom)
    monkeypatch.delenv("CONTACTSOS_DEBUG", raising=False)
    assert cli.main(["list"]) == 2
    line = _one_line_error(capsys, "contactsos: internal error: RuntimeError: something broke")
    assert "CONTACTSOS_DEBUG=1" in line


def test_debug_variable_prints_the_traceback(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("broke")

    monkeypatch.setattr(cli, "cmd_list", boom)
    monkeypatch.setenv("CONTACTSOS_DEBUG", "1")
    assert cli.main(["list"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "contactsos: internal error: RuntimeError: broke" in err


def test_keyboard_interrupt_exits_130_with_one_line(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_list", interrupted)
    assert cli.main(["list"]) == 130
    _one_line_error(capsys, "contactsos: interrupted (")


def test_model_error_is_one_line_error(capsys):
    assert cli.main(["verify-global", "bean-bag", "--param", "mu=-1"]) == 2
    _one_line_error(capsys)


def test_argparse_errors_stay_exit_2_on_one_line(capsys):
    assert cli.main(["verify-global"]) == 2
    _one_line_error(capsys)
    assert cli.main(["no-such-command"]) == 2
    _one_line_error(capsys)


# ---------------------------------------------------------------- 8. flags and parameters
@pytest.mark.parametrize(
    "argv, flag",
    [
        (["verify-global", "bean-bag", "--param", "m=nan"], "m = nan"),
        (["verify-global", "bean-bag", "--param", "m=inf"], "m = inf"),
        (["verify", "rimless-wheel", "--param", "l=0"], "l = 0"),
        (["verify-global", "bean-bag", "--degree", "0"], "--degree"),
        (["verify-global", "bean-bag", "--degree", "-2"], "--degree"),
        (["verify-global", "bean-bag", "--degree", "two"], "--degree"),
        (["verify", "rimless-wheel", "--degree", "0"], "--degree"),
        (["verify", "rimless-wheel", "--max-iters", "0"], "--max-iters"),
        (["verify-safety", "perching-glider", "--max-iters", "0"], "--max-iters"),
        (["design", "wall-pendulum", "--V-degree", "0"], "--V-degree"),
        (["check", "x.json", "--samples", "-10"], "--samples"),
        (["check", "x.json", "--samples", "0"], "--samples"),
        (["validate-sim", "x.json", "--n", "0"], "--n"),
        (["validate-sim", "x.json", "--T", "-1"], "--T"),
        (["validate-sim", "x.json", "--dt", "0"], "--dt"),
        (["validate-sim", "x.json", "--workers", "0"], "--workers"),
        (["validate-sim", "x.json", "--T", "nan"], "--T"),
        (["simulate", "bean-bag", "--x0", "z=1", "--T", "inf"], "--T"),
        (["simulate", "bean-bag", "--x0", "z=nan"], "--x0"),
    ],
)
def test_bad_flags_and_parameters_exit_2_with_one_line(argv, flag, capsys, tmp_path):
    assert cli.main(argv + (["--out", str(tmp_path)] if argv[0] == "simulate" else [])) == 2
    line = _one_line_error(capsys)
    assert flag in line


# ---------------------------------------------------------------- 9. a closed stdout
def _console_script():
    script = os.path.join(os.path.dirname(sys.executable), "contactsos")
    return [script] if os.path.exists(script) else [sys.executable, "-m", "contactsos.cli"]


@pytest.mark.parametrize("reader", ["head -1", "true"])
def test_closed_stdout_is_no_traceback(reader):
    command = " ".join(_console_script()) + f" list | {reader}"
    run = subprocess.run(
        ["bash", "-o", "pipefail", "-c", command], capture_output=True, text=True, timeout=120
    )
    assert "Traceback" not in run.stderr and "BrokenPipe" not in run.stderr, run.stderr
    assert run.returncode == 0, run.stderr


def test_closed_stdout_still_writes_files_and_exit_code(tmp_path, monkeypatch):
    class Closed:  # a reader that went away
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Closed())
    code = cli.main(["verify-global", "bean-bag", "--V", "energy", "--out", str(tmp_path)])
    monkeypatch.undo()
    assert code == 0
    assert load(tmp_path / "bean_bag_global.json")["verified"]


# ------------------------------------------------------ 10. an --out that cannot be written
@pytest.mark.parametrize("where", ["under-a-file", "/proc/contactsos"])
def test_unwritable_out_is_refused_before_the_solve(where, tmp_path, capsys):
    if where == "under-a-file":
        (tmp_path / "file").write_text("x")
        out = str(tmp_path / "file" / "sub")
    else:
        out = where
    assert cli.main(["verify-global", "bean-bag", "--V", "energy", "--out", out]) == 2
    captured = capsys.readouterr()
    assert "VERIFIED" not in captured.out  # refused before any solve
    assert len(captured.err.strip().splitlines()) == 1 and "--out" in captured.err
    assert "Traceback" not in captured.err


def test_unwritable_json_is_refused_before_the_check(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert cli.main(["check", "x.json", "--json", str(tmp_path / "file" / "r.json")]) == 2
    assert "--json" in _one_line_error(capsys)


# ---------------------------------------------------------------- 11. never a weaker overwrite
def _cert(verified=True, kind="region", rho=None, trace=None, fingerprint="f"):
    return {
        "kind": kind,
        "verified": verified,
        "rho": rho,
        "system": {"fingerprint": fingerprint},
        "stats": {} if trace is None else {"trace_GI": trace},
    }


@pytest.mark.parametrize(
    "new, old, keep",
    [
        (_cert(False), _cert(True), "verified"),
        (_cert(True), _cert(False), None),
        (_cert(False), _cert(False), None),
        (_cert(True, rho=0.5), _cert(True, rho=0.747), "rho"),
        (_cert(True, rho=0.8), _cert(True, rho=0.747), None),
        (_cert(True, rho=0.747), _cert(True, rho=0.747), None),
        (_cert(True, trace=9.0), _cert(True, trace=8.83), "Trace"),
        (_cert(True, trace=8.5), _cert(True, trace=8.83), None),
        (_cert(True, kind="global"), _cert(True, kind="global"), None),
        (_cert(False, kind="global"), _cert(True, kind="global"), "verified"),
        (_cert(True, rho=0.9, fingerprint="g"), _cert(True, rho=0.7), "another model"),
        (_cert(True, kind="control", trace=1.0), _cert(True, kind="region", rho=0.7), "region"),
        (_cert(True, rho=0.7), dict(_cert(True, rho=0.7), exact={}), "exact certificate"),
        (dict(_cert(True, rho=0.7), exact={}), _cert(True, rho=0.7), None),
    ],
)
def test_weaker(new, old, keep):
    reason = weaker(new, old)
    assert (reason is None) if keep is None else (keep in reason)


def _verify_bag(out):
    return cli.main(["verify-global", "bean-bag", "--V", "energy", "--out", str(out)])


def test_weaker_result_goes_beside_a_stronger_file(tmp_path, capsys):
    target = tmp_path / "bean_bag_global.json"
    assert _verify_bag(tmp_path) == 0
    first = target.read_text()
    assert _verify_bag(tmp_path) == 0  # as strong: replaced
    assert load(target)["verified"] and not (tmp_path / "bean_bag_global.new.json").exists()
    capsys.readouterr()
    # a not-verified result (no linear V is a Lyapunov function) must not replace it
    assert cli.main(["verify-global", "bean-bag", "--degree", "1", "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert load(target)["verified"]
    beside = load(tmp_path / "bean_bag_global.new.json")
    assert not beside["verified"]
    assert f"kept {target}" in out and "is verified and the new result is not" in out
    # the other way round: a verified result replaces a not-verified file
    shutil.copy(tmp_path / "bean_bag_global.new.json", target)
    assert _verify_bag(tmp_path) == 0
    assert load(target)["verified"]
    assert json.loads(first)["kind"] == "global"


def test_unreadable_existing_file_is_kept(tmp_path, capsys):
    target = tmp_path / "bean_bag_global.json"
    target.write_text("{ not json")
    assert _verify_bag(tmp_path) == 0
    assert target.read_text() == "{ not json"
    assert load(tmp_path / "bean_bag_global.new.json")["verified"]
    assert "cannot be read" in capsys.readouterr().out


def test_interrupted_result_is_saved_then_130(tmp_path, monkeypatch, capsys):
    import contactsos.analysis as analysis

    real = analysis.verify_global

    def interrupted(*args, **kwargs):
        r = real(*args, **kwargs)
        return dataclasses.replace(
            r, verified=False, status=Status.INTERRUPTED, reason="interrupted"
        )

    assert _verify_bag(tmp_path) == 0
    monkeypatch.setattr(analysis, "verify_global", interrupted)
    capsys.readouterr()
    assert _verify_bag(tmp_path) == 130
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("contactsos: interrupted (")
    assert load(tmp_path / "bean_bag_global.json")["verified"]  # kept
    assert load(tmp_path / "bean_bag_global.new.json")["status"] == "interrupted"


def test_result_to_dict_feeds_weaker(tmp_path, bean_bag_energy):
    r = bean_bag_energy
    new = result_to_dict(r)
    assert weaker(new, new) is None
    assert weaker(dict(new, verified=False), new) is not None


# ---------------------------------------------------------------- fuzzing the command line
_number_text = st.one_of(
    st.integers(-5, 5).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", "abc", "0x10", "1,2", "=", " "]),
    st.text(max_size=6),
)
_param = st.tuples(st.sampled_from(["m", "g", "mu", "nope", ""]), _number_text).map(
    lambda kv: f"{kv[0]}={kv[1]}"
)
_x0 = st.one_of(
    st.lists(
        st.tuples(
            st.sampled_from(["y", "z", "yd", "zd", "q"]),
            st.floats(-3, 3) | st.sampled_from([NAN, INF]),
        ),
        max_size=3,
    ).map(lambda kvs: ",".join(f"{k}={v!r}" for k, v in kvs)),
    st.lists(st.floats(0, 2).map(repr), max_size=5).map(",".join),
    st.text(max_size=8),
)


@st.composite
def _argv(draw):
    kind = draw(st.sampled_from(["simulate", "verify-global", "check"]))
    params = [a for p in draw(st.lists(_param, max_size=2)) for a in ("--param", p)]
    if kind == "simulate":
        return ["simulate", "bean-bag", *params, "--x0", draw(_x0), "--T", "0.02"]
    if kind == "verify-global":
        degree = draw(st.one_of(st.integers(-3, 4).map(str), _number_text))
        return ["verify-global", "bean-bag", *params, "--degree", degree]
    return ["check", "missing.json", "--samples", draw(_number_text)]


@settings(
    max_examples=30,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(argv=_argv())
def test_fuzzed_command_lines_never_crash(argv, tmp_path, capsys):
    if argv[0] == "simulate":
        argv = argv + ["--out", str(tmp_path)]
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err and "internal error" not in err, (argv, err)
