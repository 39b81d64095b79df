"""Certificate files: a versioned JSON record of a result (schema `contactsos/3`).

A file holds the system's name, parameters and model hash; the *claim* — V, g_I, g_O, the
inner form, the controller, the positivity margin eps, the friction form, the lift and the
unsafe sets: everything that decides what must be proved (`conditions.Claim`) — and, when
the exact step moved V, the exact V with rational coefficients; ρ with the inner shape it
scales; the solver and its timings; and the certificate itself: for every condition the
presolved p and each multiplier's basis monomials with its Gram matrix (τ: its
coefficients), plus the compile options that fix the presolve (elimination, quotient ring,
scaling). `contactsos check FILE` rebuilds the complete list of conditions from the model
and the claim and re-proves each from these matrices, with no solver (`trust`).

Floats are written with repr, so the round trip is exact; a SHA-256 of the content detects
corruption (it is a checksum, not a signature: anyone can recompute it, so nothing read
here is trusted beyond its form). Reading is strict: every field has its type and range
checked, and a malformed one raises a CertificateError that names it. `load` never writes;
`save` writes a temporary file and renames it into place, so an existing file is never
half-overwritten."""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import re
import tempfile
from fractions import Fraction

import numpy as np
from pydrake.symbolic import Polynomial

from .conditions import Claim
from .embedded import model_digest, model_from_json, model_to_json
from .errors import CertificateError, ContactSOSError
from .jsonpoly import (finite, is_finite_number, monomial_from_json, monomial_to_json,
                       polynomial_from_json, polynomial_to_json, term_list)
from .sos.check import Block, identities, numeric_polynomial
from .sos.program import CompileOptions

__all__ = ["SCHEMA", "Certificate", "polynomial_to_json", "polynomial_from_json",
           "rational_to_json", "rational_from_json", "claim_to_json", "exact_to_json",
           "result_to_dict", "save", "save_guarded", "weaker", "beside", "load", "from_dict",
           "record_exact", "write_atomic", "digest", "SCALE_RANGE"]

SCHEMA = "contactsos/3"
_REQUIRED = ("kind", "system", "claim", "status", "verified", "program", "sha256")
SCALE_RANGE = (2.0 ** -20, 2.0 ** 20)   # a recorded state scale d is a power of two here:
                                        # an exact change of variables, far from the under-
                                        # and overflow that could zero a term


def rational_to_json(terms) -> list:
    """((Monomial, Fraction), ...) → [[monomial, "p/q"], ...]."""
    return [[monomial_to_json(m), _fraction_text(c)] for m, c in terms]


_RATIONAL = re.compile(r"-?[0-9]{1,4096}(/[0-9]{1,4096})?")


def _fraction(text, what: str) -> Fraction:
    """An exact value written 'p/q' (integers of at most 4096 digits; no exponents, which
    could ask for an integer of any size)."""
    value = None
    if isinstance(text, str) and _RATIONAL.fullmatch(text):
        try:
            value = Fraction(text)
        except ZeroDivisionError:
            value = None
    if value is None:
        raise CertificateError(f"{what}: an exact value must be a string 'p/q' of integers, "
                               f"got {str(text)[:40]!r}")
    return value


def _fraction_text(c: Fraction) -> str:
    return f"{c.numerator}/{c.denominator}"


def rational_from_json(terms, variables, what: str = "an exact polynomial") -> tuple:
    by_name = {v.get_name(): v for v in variables}
    return tuple((monomial_from_json(powers, by_name, what), _fraction(coeff, what))
                 for powers, coeff in term_list(terms, what))


def exact_to_json(V_exact, report) -> dict:
    """A passed exact certificate (`sos.exact.ExactReport` with its rational blocks) and the
    exact V it is for (None: the certificate's float V, exactly)."""
    blocks = lambda r: [{"label": b.label, "kind": b.kind,
                         "basis": [monomial_to_json(m) for m in b.basis],
                         "value": ([[_fraction_text(v) for v in row] for row in b.value]
                                   if b.kind == "sos" else [_fraction_text(v) for v in b.value])}
                        for b in r.blocks]
    return {"V": None if V_exact is None else rational_to_json(V_exact),
            "conditions": [{"name": r.name, "blocks": blocks(r)} for r in report.records
                           if r.blocks]}


# ------------------------------------------------------------------ claims
def claim_to_json(claim: Claim) -> dict:
    return {"kind": claim.kind, "V": polynomial_to_json(claim.V),
            "g_O": polynomial_to_json(claim.g_O), "g_I": polynomial_to_json(claim.g_I),
            "inner": claim.inner,
            "controller": (None if claim.controller is None else
                           [polynomial_to_json(u) for u in claim.controller]),
            "eps": claim.eps, "friction": claim.friction, "lift": claim.lift,
            "unsafe": [[name, [polynomial_to_json(u) for u in us]]
                       for name, us in claim.unsafe], "decay": claim.decay}


def _claim_from_json(data, kind: str, x) -> Claim:
    if not isinstance(data, dict):
        raise CertificateError("the field 'claim' must be a mapping")
    poly = lambda key: (None if data.get(key) is None else
                        polynomial_from_json(data[key], x, f"the claim's {key}"))
    V = poly("V")
    if V is None or all(c.Evaluate() == 0 for c in V.monomial_to_coefficient_map().values()):
        raise CertificateError("the claim's V is missing or identically zero: nothing is "
                               "certified")
    controller = data.get("controller")
    if controller is not None:
        if not isinstance(controller, list):
            raise CertificateError("the claim's controller must be a list of polynomials")
        controller = tuple(polynomial_from_json(u, x, f"the claim's controller[{k}]")
                           for k, u in enumerate(controller))
    unsafe = data.get("unsafe") or []
    if not isinstance(unsafe, list) or not all(
            isinstance(s, list) and len(s) == 2 and isinstance(s[0], str)
            and isinstance(s[1], list) and s[1] for s in unsafe):
        raise CertificateError("the claim's unsafe sets must be [[name, [u_k, ...]], ...]")
    if len({name for name, _ in unsafe}) != len(unsafe):
        raise CertificateError("the claim names an unsafe set twice")
    unsafe = tuple((name, tuple(polynomial_from_json(u, x, f"unsafe set {name!r}")
                                for u in us)) for name, us in unsafe)
    eps = data.get("eps")
    if eps is not None:
        eps = finite(eps, "the claim's eps")
    decay = data.get("decay")
    if decay is not None:
        decay = finite(decay, "the claim's decay")
    lift = data.get("lift", False)
    if not isinstance(lift, bool):
        raise CertificateError(f"the claim's lift must be true or false, got {lift!r}")
    if data.get("kind") != kind:
        raise CertificateError(f"the claim's kind {data.get('kind')!r} is not the file's "
                               f"{kind!r}")
    try:
        return Claim(kind, V, g_O=poly("g_O"), g_I=poly("g_I"), inner=data.get("inner"),
                     controller=controller, eps=eps, friction=data.get("friction"),
                     lift=lift, unsafe=unsafe, decay=decay)
    except ContactSOSError as exc:
        raise CertificateError(f"the file's claim is ill-formed: {exc}") from None


# ------------------------------------------------------------------ writing
def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else str(f)
    if hasattr(obj, "value") and hasattr(obj, "name"):  # enums
        return obj.value
    return obj


def _program_to_dict(solution) -> dict:
    """Compile options and every condition's certificate at the projected solution."""
    idents, env = identities(solution)
    names = {v.get_id(): v.get_name() for i in idents for v in i.condition.indeterminates}
    opts = solution.program.options
    conditions = []
    for ident in idents:
        entry = {"name": ident.name, "trivial": str(ident.trivial) if ident.trivial else ""}
        if not ident.trivial:
            entry["p"] = polynomial_to_json(numeric_polynomial(ident.condition.p, env))
            entry["blocks"] = [{
                "label": b.label, "kind": b.kind,
                "basis": [monomial_to_json(m) for m in b.basis],
                "value": (polynomial_to_json(b.value) if b.kind == "fixed"
                          else np.asarray(b.value, dtype=float).tolist())}
                for b in ident.blocks]
        conditions.append(entry)
    return {"options": {"eliminate": opts.eliminate, "quotient": opts.quotient,
                        "scale": [[names[vid], d] for vid, d in opts.scale if vid in names]},
            "conditions": conditions}


def result_to_dict(result, validation=None) -> dict:
    """The file's content; `validation`: a `trust.Validation` to record with it (its
    exact V, when it has one, becomes the file's)."""
    sys = result.system
    solution = result.solution
    claim = result.claim
    exact = getattr(validation, "exact", None)
    data = _clean({
        "schema": SCHEMA,
        "kind": result.kind,
        "system": {"name": sys.name, "parameters": sys.parameters,
                   "fingerprint": sys.fingerprint,
                   "state": [x.get_name() for x in sys.poly.x]},
        "model": model_to_json(sys),
        "verified": result.verified and (validation is None or validation.verified),
        "status": result.status.value,
        "reason": (result.reason if validation is None or validation.verified
                   or not result.verified else
                   f"{result.reason}; trust gate: {validation.reason}"),
        "claim": None if claim is None else claim_to_json(claim),
        "exact": (exact_to_json(validation.V_exact, exact)
                  if validation is not None and validation.proved and exact is not None
                  and exact.passed else None),
        "shape": polynomial_to_json(result.shape),
        "rho": result.rho,
        "bracket": result.bracket,
        "stats": result.stats,
        "history": [h.as_dict() for h in result.history],
        "report": result.report(),
        "program": (_program_to_dict(solution) if solution is not None and solution.has_values
                    and claim is not None else None),
        "validation": validation.as_dict() if validation is not None else None,
    })
    data["sha256"] = digest(data)
    return data


def digest(data: dict) -> str:
    """The sha256 of a file's body (every field but "sha256", canonical JSON): a checksum
    against corruption, not a signature — the check never trusts a file for it."""
    body = {k: v for k, v in data.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, ensure_ascii=False,
                                     separators=(",", ":")).encode()).hexdigest()


def write_atomic(path, text: str) -> str:
    """Write `text` to `path` through a temporary file renamed into place (mode 0644):
    never half-written, never leaves the temporary behind."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def save(result, path, validation=None) -> str:
    """Write atomically (a temporary file renamed into place): nothing half-written."""
    return write_atomic(path, json.dumps(result_to_dict(result, validation), indent=1,
                                         ensure_ascii=False))


def weaker(new: dict, old: dict) -> str | None:
    """Why the existing certificate `old` (a file's dict) is stronger than the new result
    `new` (`result_to_dict`), so that it must be kept; None when `new` may replace it. A
    verified file beats a not-verified one; a verified file of another kind or model is
    kept; so is one whose claim proves a faster decay (`Claim.decay`, none counting as 0);
    of two verified files of the same kind and model, the larger `rho` wins when both
    have one (bisection, safety), else the smaller `stats["trace_GI"]` when both have one
    (alternation, control); at equal strength a file that records an exact certificate
    beats one that does not. Incomparable results keep the old file: a faster decay with a
    smaller ρ goes beside it (`save_guarded`)."""
    if not old.get("verified"):
        return None
    if not new.get("verified"):
        return "it is verified and the new result is not"
    if old.get("kind") != new.get("kind"):
        return (f"it is a verified {old.get('kind')} certificate, the new result a "
                f"{new.get('kind')} one")
    f_old = (old.get("system") or {}).get("fingerprint")
    f_new = (new.get("system") or {}).get("fingerprint")
    if f_old != f_new:
        return (f"it is verified for another model (hash {f_old}, the new result's {f_new}: "
                "other parameters)")
    d_old, d_new = (_number_or_none((c.get("claim") or {}).get("decay")) or 0.0
                    for c in (old, new))
    if d_old > d_new:
        return (f"its claim proves convergence at the rate {d_old:.6g}, the new result's "
                + (f"only at {d_new:.6g}" if d_new else "none"))
    r_old, r_new = _number_or_none(old.get("rho")), _number_or_none(new.get("rho"))
    t_old = _number_or_none((old.get("stats") or {}).get("trace_GI"))
    t_new = _number_or_none((new.get("stats") or {}).get("trace_GI"))
    if r_old is not None and r_new is not None and r_new != r_old:
        return (f"its rho = {r_old:.6g} is larger than the new rho = {r_new:.6g}"
                if r_new < r_old else None)
    if t_old is not None and t_new is not None and t_new != t_old:
        return (f"its Trace G_I = {t_old:.6g} is smaller (a larger inner set) than the new "
                f"{t_new:.6g}" if t_new > t_old else None)
    if old.get("exact") is not None and new.get("exact") is None:
        return "it records an exact certificate and the new result does not"
    return None


def _number_or_none(x):
    return float(x) if is_finite_number(x) else None


def save_guarded(result, path, validation=None) -> tuple[str, str | None]:
    """Save `result` at `path` unless a stronger certificate is there (`weaker`) or a file
    that cannot be read as one (kept untouched): then beside it, as <stem>.new.json.
    Returns (the path written, why the existing file was kept or None)."""
    new = result_to_dict(result, validation)
    reason = None
    if os.path.lexists(path):
        try:
            old = load(path)
        except (ContactSOSError, OSError) as exc:   # unreadable: not ours to delete
            reason = f"it cannot be read as a certificate ({str(exc).splitlines()[0]})"
        else:
            reason = weaker(new, old)
    target = path if reason is None else beside(path)
    write_atomic(target, json.dumps(new, indent=1, ensure_ascii=False))
    return target, reason


def beside(path, suffix=".new") -> str:
    """<stem><suffix><ext>: where a result goes that may not replace the file at `path`."""
    stem, ext = os.path.splitext(os.fspath(path))
    return f"{stem}{suffix}{ext}"


def record_exact(path, validation) -> str:
    """Rewrite the certificate file at `path` with the exact certificate a `check_file`
    found (`trust.Validation`: its passed exact report and exact V), re-signed: a
    stronger file, whose proof is then about the V it carries and re-checks in ℚ alone."""
    exact = validation.exact
    if exact is None or not exact.passed:
        raise CertificateError(f"{path}: there is no passed exact certificate to record "
                               f"({validation.reason})")
    data = dict(load(path))
    data["exact"] = exact_to_json(validation.V_exact, exact)
    data["sha256"] = digest(data)
    return write_atomic(path, json.dumps(data, indent=1, ensure_ascii=False))


# ------------------------------------------------------------------ reading
class Certificate(dict):
    """A loaded certificate file: the JSON mapping, plus strict typed accessors. Nothing it
    returns is trusted: `trust.check_certificate` re-derives what must be proved."""

    path = "the certificate"

    def system(self):
        """The model the file certifies (`resolve_model`)."""
        return self.resolve_model()[0]

    def resolve_model(self):
        """(system, where it came from): the built-in example the file names, rebuilt with
        its recorded parameters, when that is the model; else the model embedded in the
        file (`embedded.model_from_json`). CertificateError when neither is available."""
        example = self._example()
        name = self["system"].get("name")
        if example is not None:
            return example, f"the built-in example {name!r} with the recorded parameters"
        if self.get("model") is None:
            raise CertificateError(f"{self.path} embeds no model and names no built-in "
                                   f"example ({self['system'].get('name')!r}); load it with "
                                   "load(path, system) or pass --model")
        params = self["system"].get("parameters")
        if not isinstance(params, dict) or not self._embeds(name, params):
            raise CertificateError(f"{self.path}: its system section (name {name!r}, "
                                   "parameters) does not describe the model it embeds: the "
                                   "file was edited")
        system = model_from_json(self["model"])
        check_model(self, system, self.path)
        return system, (f"the model embedded in the file ({name!r}, polynomial form sha256 "
                        f"{model_digest(self['model'])[:12]})")

    def _example(self):
        """The built-in example the file names with its parameters, if it is the model."""
        info = self["system"]
        name, params = info.get("name"), info.get("parameters")
        makers = _example_makers()
        if name not in makers:
            return None
        if not isinstance(params, dict):
            raise CertificateError(f"{self.path}: the system's parameters must be a mapping "
                                   f"name → number, got {params!r}")
        try:
            system = makers[name](**{k: finite(v, f"parameter {k!r}")
                                     for k, v in params.items()})
        except TypeError as exc:
            raise CertificateError(f"{self.path}: parameters {sorted(params)} do not fit "
                                   f"{name!r} ({exc})") from None
        except ContactSOSError as exc:
            raise CertificateError(f"{self.path}: its parameters build no valid model: "
                                   f"{exc}") from None
        if system.fingerprint != info.get("fingerprint") and self._embeds(name, params):
            return None                # a model of one's own under an example's name
        check_model(self, system, self.path)
        return system

    def _embeds(self, name, params) -> bool:
        """The file embeds a model that its system section describes (same name and
        parameters): a section edited apart from the model is not one of them."""
        model = self.get("model")
        if not isinstance(model, dict) or model.get("name") != name:
            return False
        numbers = {k: v for k, v in params.items()
                   if isinstance(v, (int, float)) and not isinstance(v, bool)}
        return model.get("parameters") == {k: float(v) for k, v in numbers.items()}

    def claim(self, system) -> Claim:
        """The claim, over `system`'s analysis state (strictly parsed and validated)."""
        check_state(self, system, self.path)
        return _claim_from_json(self["claim"], self["kind"], system.poly.x)

    def section(self, key: str) -> dict:
        """The mapping under `key` ({} when absent or null; CertificateError otherwise)."""
        value = self.get(key)
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise CertificateError(f"{self.path}: the field {key!r} must be a mapping, got "
                                   f"{type(value).__name__}")
        return value

    @property
    def has_exact(self) -> bool:
        """Whether the file records an exact certificate (`exact_to_json`)."""
        return self.get("exact") is not None

    def exact_V(self, system) -> tuple | None:
        """The exact V ((Monomial, Fraction), ...) of the recorded exact certificate, or None
        (none recorded, or it is for the float V itself)."""
        exact = self.section("exact")
        if not exact:
            return None
        V = exact.get("V")
        return None if V is None else rational_from_json(V, system.poly.x, "the exact V")

    def exact_blocks(self, condition) -> tuple:
        """The recorded exact blocks (`sos.exact.ExactBlock`) of one condition, monomials read
        over the re-expanded condition's indeterminates; () when none is recorded."""
        from .sos.exact import ExactBlock
        entries = self.section("exact").get("conditions", [])
        if not isinstance(entries, list):
            raise CertificateError(f"{self.path}: exact.conditions must be a list")
        mine = [e for e in entries if isinstance(e, dict) and e.get("name") == condition.name]
        if len(mine) > 1:
            raise CertificateError(f"{self.path}: the exact certificate lists "
                                   f"{condition.name!r} twice")
        by_name = {v.get_name(): v for v in condition.indeterminates}
        what = f"the exact certificate of {condition.name!r}"
        out = []
        for b in (mine[0].get("blocks", []) if mine else []):
            if not (isinstance(b, dict) and b.get("kind") in ("sos", "free")
                    and isinstance(b.get("label"), str) and isinstance(b.get("basis"), list)
                    and isinstance(b.get("value"), list)):
                raise CertificateError(f"{what}: a malformed block {b!r:.80}")
            basis = tuple(monomial_from_json(m, by_name, what) for m in b["basis"])
            n = len(basis)
            if b["kind"] == "sos":
                rows = b["value"]
                if len(rows) != n or not all(isinstance(r, list) and len(r) == n for r in rows):
                    raise CertificateError(f"{what}: a Gram matrix of the wrong shape")
                value = tuple(tuple(_fraction(v, what) for v in r) for r in rows)
            else:
                if len(b["value"]) != n:
                    raise CertificateError(f"{what}: a τ of the wrong length")
                value = tuple(_fraction(v, what) for v in b["value"])
            out.append(ExactBlock(b["label"], b["kind"], basis, value))
        return tuple(out)

    def shape(self, system) -> Polynomial | None:
        return (None if self.get("shape") is None else
                polynomial_from_json(self["shape"], system.poly.x, "the inner shape"))

    def number(self, key: str) -> float | None:
        return None if self.get(key) is None else finite(self[key], f"the field {key!r}")

    @property
    def conditions(self) -> list:
        """The certified conditions' entries, each a mapping with a distinct 'name'."""
        entries = self.section("program").get("conditions", [])
        if not isinstance(entries, list) or not all(
                isinstance(e, dict) and isinstance(e.get("name"), str)
                and isinstance(e.get("trivial", ""), str) for e in entries):
            raise CertificateError(f"{self.path}: program.conditions must be a list of "
                                   "entries with a 'name' and a 'trivial' text")
        names = [e["name"] for e in entries]
        if len(set(names)) != len(names):
            raise CertificateError(f"{self.path} lists a condition twice")
        return entries

    def compile_options(self, variables) -> CompileOptions:
        """The presolve options of the certified program (scaling by variable name), each
        value checked: booleans, and scales d finite with SCALE_RANGE[0] ≤ d ≤ SCALE_RANGE[1]
        (x = d·x̂ is then an exact change of variables that zeroes no term)."""
        opts = self.section("program").get("options", {})
        by_name = {v.get_name(): v for v in variables}
        if not isinstance(opts, dict):
            raise CertificateError(f"{self.path}: program.options must be a mapping")
        flags = {k: opts.get(k, True) for k in ("eliminate", "quotient")}
        if not all(isinstance(v, bool) for v in flags.values()):
            raise CertificateError(f"{self.path}: options eliminate/quotient must be true or "
                                   f"false, got {flags}")
        scale = []
        items = opts.get("scale", [])
        if not isinstance(items, list):
            raise CertificateError(f"{self.path}: options.scale must be a list")
        for item in items:
            if not (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str)
                    and item[0] in by_name):
                raise CertificateError(f"{self.path}: a scale entry {str(item)[:40]!r} names "
                                       f"no variable of {sorted(by_name)}")
            d = finite(item[1], f"the scale of {item[0]}")
            if not (SCALE_RANGE[0] <= d <= SCALE_RANGE[1] and math.frexp(d)[0] == 0.5):
                raise CertificateError(f"{self.path}: the scale of {item[0]} is {d!r}; a "
                                       f"state scale must be a power of two in [2^-20, 2^20]")
            scale.append((by_name[item[0]].get_id(), d))
        if len({vid for vid, _ in scale}) != len(scale):
            raise CertificateError(f"{self.path}: a variable is scaled twice")
        return CompileOptions(scale=tuple(scale), **flags)

    def blocks(self, entry: dict, condition) -> tuple:
        """The multipliers of one condition entry as `sos.check.Block`s; each multiplies the
        constraint of `condition` (re-expanded from the model) that carries its label."""
        by_name = {v.get_name(): v for v in condition.indeterminates}
        targets = {"sos": dict(zip(condition.labels, condition.inequalities)),
                   "fixed": dict(zip(condition.labels, condition.inequalities)),
                   "free": dict(zip(condition.eq_labels, condition.equalities))}
        out = []
        blocks = entry.get("blocks", [])
        if not isinstance(blocks, list):
            raise CertificateError(f"condition {entry['name']!r}: blocks must be a list")
        for b in blocks:
            try:
                kind, label = b["kind"], b["label"]
                basis = tuple(monomial_from_json(m, by_name) for m in b["basis"])
                if kind == "sos" and label == "σ₀":
                    g = Polynomial(1.0)
                else:
                    g = targets[kind][label]
                if kind == "fixed":
                    value = polynomial_from_json(b["value"], condition.indeterminates)
                else:
                    value = np.asarray(b["value"], dtype=float)
                    shape = (len(basis), len(basis)) if kind == "sos" else (len(basis),)
                    if value.shape != shape or not np.all(np.isfinite(value)):
                        raise ValueError(f"value of shape {value.shape}, expected a finite "
                                         f"{shape}")
                    if kind == "sos" and not np.array_equal(value, value.T):
                        raise ValueError("a Gram matrix that is not symmetric")
            except (KeyError, TypeError, ValueError, OverflowError, CertificateError) as exc:
                raise CertificateError(
                    f"condition {entry.get('name')!r}: malformed multiplier "
                    f"{b.get('label') if isinstance(b, dict) else b!r} ({type(exc).__name__}: "
                    f"{exc}); the file is not one this version wrote") from None
            out.append(Block(label, g, kind, basis, value))
        return tuple(out)


@functools.cache
def _example_makers() -> dict:
    """{system name: factory} of the built-in examples (each built once per process)."""
    from .examples import EXAMPLES
    return {fn().name: fn for fn in EXAMPLES.values()}


def check_model(data: dict, system, path):
    """Refuse a file for another model: its recorded fingerprint, or its embedded model's
    polynomial form, must be `system`'s."""
    if data["system"].get("fingerprint") == system.fingerprint:
        return
    model = data.get("model")
    if not isinstance(model, dict) or model_digest(model) != model_digest(model_to_json(system)):
        raise CertificateError(
            f"{path} certifies model {data['system'].get('name')!r} (hash "
            f"{data['system'].get('fingerprint')}), not {system.name!r} (hash "
            f"{system.fingerprint}): parameters or dynamics differ.")


def check_state(data: dict, system, path):
    state = [x.get_name() for x in system.poly.x]
    if data["system"].get("state") != state:
        raise CertificateError(f"{path} is over the state {data['system'].get('state')}, "
                               f"not {system.name}'s {state}")


def load(path, system=None) -> Certificate:
    """Read and check a certificate file's form; with `system`, refuse another model."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise CertificateError(f"no certificate file at {path}") from None
    except IsADirectoryError:
        raise CertificateError(f"{path} is a directory, not a certificate file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CertificateError(f"{path} is not a valid certificate: corrupted or truncated "
                               f"JSON ({exc}). Re-run the analysis to write it again.") from None
    return from_dict(data, path, system)


def from_dict(data, path="the certificate", system=None) -> Certificate:
    """A certificate mapping (a file's content, or `result_to_dict`'s) with its form checked."""
    if not isinstance(data, dict) or "schema" not in data:
        raise CertificateError(f"{path} has no 'schema' field: not a contactsos certificate")
    if data["schema"] != SCHEMA:
        if not isinstance(data["schema"], str):
            raise CertificateError(f"{path}: the field 'schema' must be a string")
        why = {"contactsos/1": " (it predates the Gram matrices needed to re-prove the "
                               "identities)",
               "contactsos/2": " (it predates the recorded claim: which conditions it must "
                               "prove could not be re-derived)"}.get(data["schema"], "")
        raise CertificateError(f"{path} has schema {data['schema']!r}{why}; this version "
                               f"reads {SCHEMA!r}. Re-run the analysis and save it again.")
    for key in _REQUIRED:
        if key not in data:
            raise CertificateError(f"{path} misses the field {key!r}: truncated or edited")
    if data["sha256"] != digest(data):
        raise CertificateError(f"{path} does not match its checksum: the file was corrupted "
                               "or edited after it was written. Re-run the analysis.")
    if not isinstance(data["system"], dict) or not isinstance(data["system"].get("name"), str):
        raise CertificateError(f"{path}: the field 'system' must name the model")
    if system is not None:
        check_model(data, system, path)
    cert = Certificate(data)
    cert.path = os.fspath(path)
    return cert
