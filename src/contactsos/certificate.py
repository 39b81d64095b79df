"""Certificate files: a versioned JSON record of a result (schema `contactsos/2`).

A file holds the system's name, parameters and model hash; V, g_I, g_O, ρ, the controller;
the solver and timings; the validation report; and the certificate itself: for every
condition the presolved p and each multiplier's basis monomials with its Gram matrix (τ: its
coefficients), plus the compile options that fix the presolve (elimination, quotient ring,
scaling). `contactsos check FILE` re-expands the conditions from the model the file names and
re-proves every identity from these matrices, with no solver (`validate.check_file`).

Floats are written with repr, so the round trip is exact; a SHA-256 of the content detects
corruption and edits. `load` refuses — with a CertificateError that says what to do — a
missing, truncated, corrupted or edited file, another schema (contactsos/1 files predate the
Gram matrices), or, when a system is given, another model. `load` never writes; `save` writes a
temporary file and renames it into place, so an existing file is never half-overwritten."""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile

import numpy as np
from pydrake.symbolic import Expression, Monomial, Polynomial

from .errors import CertificateError
from .sos.check import Block, identities, numeric_polynomial
from .sos.program import CompileOptions

__all__ = ["SCHEMA", "Certificate", "polynomial_to_json", "polynomial_from_json",
           "result_to_dict", "save", "load"]

SCHEMA = "contactsos/2"
_REQUIRED = ("kind", "system", "V", "status", "verified", "program", "sha256")


def polynomial_to_json(p: Polynomial | None):
    if p is None:
        return None
    terms = []
    for mono, coeff in p.monomial_to_coefficient_map().items():
        terms.append([_monomial_to_json(mono), float(coeff.Evaluate())])
    terms.sort(key=lambda t: (sum(t[0].values()), sorted(t[0].items())))
    return terms


def _monomial_to_json(mono: Monomial) -> dict:
    return {v.get_name(): int(k) for v, k in mono.get_powers().items()}


def _monomial_from_json(powers: dict, by_name: dict) -> Monomial:
    try:
        return Monomial({by_name[n]: int(k) for n, k in powers.items()}) if powers \
            else Monomial()
    except KeyError as exc:
        raise CertificateError(f"the certificate names a variable {exc} that the system's "
                               f"state {sorted(by_name)} does not have") from None


def polynomial_from_json(terms, variables) -> Polynomial:
    by_name = {v.get_name(): v for v in variables}
    return Polynomial({_monomial_from_json(powers, by_name): Expression(float(coeff))
                       for powers, coeff in terms})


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
        entry = {"name": ident.name, "trivial": ident.trivial}
        if not ident.trivial:
            entry["p"] = polynomial_to_json(numeric_polynomial(ident.condition.p, env))
            entry["blocks"] = [{
                "label": b.label, "kind": b.kind,
                "basis": [_monomial_to_json(m) for m in b.basis],
                "value": (polynomial_to_json(b.value) if b.kind == "fixed"
                          else np.asarray(b.value, dtype=float).tolist())}
                for b in ident.blocks]
        conditions.append(entry)
    return {"options": {"eliminate": opts.eliminate, "quotient": opts.quotient,
                        "scale": [[names[vid], d] for vid, d in opts.scale if vid in names]},
            "conditions": conditions}


def result_to_dict(result, validation=None) -> dict:
    """The file's content; `validation`: a `validate.Validation` to record with it."""
    sys = result.system
    solution = result.solution
    data = _clean({
        "schema": SCHEMA,
        "kind": result.kind,
        "system": {"name": sys.name, "parameters": sys.parameters,
                   "fingerprint": sys.fingerprint,
                   "state": [x.get_name() for x in sys.poly.x]},
        "verified": result.verified,
        "status": result.status.value,
        "reason": result.reason,
        "V": polynomial_to_json(result.V),
        "g_I": polynomial_to_json(result.g_I),
        "g_O": polynomial_to_json(result.g_O),
        "rho": result.rho,
        "bracket": result.bracket,
        "controller": [polynomial_to_json(u) for u in result.controller]
        if result.controller else None,
        "stats": result.stats,
        "history": list(result.history),
        "report": result.report(),
        "program": (_program_to_dict(solution) if solution is not None and solution.has_values
                    else None),
        "validation": validation.as_dict() if validation is not None else None,
    })
    data["sha256"] = _digest(data)
    return data


def _digest(data: dict) -> str:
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


class Certificate(dict):
    """A loaded and checked certificate file: the JSON mapping, plus typed accessors."""

    def system(self):
        """The built-in example the file names, with its recorded parameters (CertificateError
        for an unknown system or another model)."""
        from .examples import EXAMPLES
        name = self["system"].get("name")
        makers = {fn().name: fn for fn in EXAMPLES.values()}
        if name not in makers:
            raise CertificateError(f"the certificate is for {name!r}, which is not a built-in "
                                   "example; load it with load(path, system) from Python")
        system = makers[name](**self["system"].get("parameters", {}))
        check_model(self, system, getattr(self, "path", "the certificate"))
        return system

    def polynomial(self, key: str, variables) -> Polynomial | None:
        return polynomial_from_json(self[key], variables) if self.get(key) else None

    @property
    def conditions(self) -> list:
        return (self["program"] or {}).get("conditions", [])

    def compile_options(self, variables) -> CompileOptions:
        """The presolve options of the certified program (scaling by variable name)."""
        opts = (self["program"] or {}).get("options", {})
        by_name = {v.get_name(): v for v in variables}
        try:
            scale = tuple((by_name[n].get_id(), float(d)) for n, d in opts.get("scale", []))
        except KeyError as exc:
            raise CertificateError(f"the certificate scales a variable {exc} the system does "
                                   "not have") from None
        return CompileOptions(eliminate=bool(opts.get("eliminate", True)),
                              quotient=bool(opts.get("quotient", True)), scale=scale)

    def blocks(self, entry: dict, condition) -> tuple:
        """The multipliers of one condition entry as `sos.check.Block`s; each multiplies the
        constraint of `condition` (re-expanded from the model) that carries its label."""
        by_name = {v.get_name(): v for v in condition.indeterminates}
        targets = {"sos": dict(zip(condition.labels, condition.inequalities)),
                   "fixed": dict(zip(condition.labels, condition.inequalities)),
                   "free": dict(zip(condition.eq_labels, condition.equalities))}
        out = []
        for b in entry.get("blocks", []):
            try:
                kind, label = b["kind"], b["label"]
                basis = tuple(_monomial_from_json(m, by_name) for m in b["basis"])
                if kind == "sos" and label == "σ₀":
                    g = Polynomial(1.0)
                else:
                    g = targets[kind][label]
                if kind == "fixed":
                    value = polynomial_from_json(b["value"], condition.indeterminates)
                else:
                    value = np.asarray(b["value"], dtype=float)
                    shape = (len(basis), len(basis)) if kind == "sos" else (len(basis),)
                    if value.shape != shape:
                        raise ValueError(f"value of shape {value.shape}, expected {shape}")
            except (KeyError, TypeError, ValueError) as exc:
                raise CertificateError(
                    f"condition {entry.get('name')!r}: malformed multiplier "
                    f"{b.get('label') if isinstance(b, dict) else b!r} ({type(exc).__name__}: "
                    f"{exc}); the file is not one this version wrote") from None
            out.append(Block(label, g, kind, basis, value))
        return tuple(out)


def check_model(data: dict, system, path):
    if data["system"].get("fingerprint") != system.fingerprint:
        raise CertificateError(
            f"{path} certifies model {data['system'].get('name')!r} (hash "
            f"{data['system'].get('fingerprint')}), not {system.name!r} (hash "
            f"{system.fingerprint}): parameters or dynamics differ.")


def load(path, system=None) -> Certificate:
    """Read and check a certificate file; with `system`, refuse another model."""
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
    if not isinstance(data, dict) or "schema" not in data:
        raise CertificateError(f"{path} has no 'schema' field: not a contactsos certificate")
    if data["schema"] != SCHEMA:
        why = (" (it predates the Gram matrices needed to re-prove the identities)"
               if data["schema"] == "contactsos/1" else "")
        raise CertificateError(f"{path} has schema {data['schema']!r}{why}; this version "
                               f"reads {SCHEMA!r}. Re-run the analysis and save it again.")
    for key in _REQUIRED:
        if key not in data:
            raise CertificateError(f"{path} misses the field {key!r}: truncated or edited")
    if data["sha256"] != _digest(data):
        raise CertificateError(f"{path} does not match its checksum: the file was corrupted "
                               "or edited after it was written. Re-run the analysis.")
    if system is not None:
        check_model(data, system, path)
    cert = Certificate(data)
    cert.path = os.fspath(path)
    return cert
