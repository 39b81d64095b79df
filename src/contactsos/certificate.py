"""Certificate files: a versioned JSON record of a result (schema `contactsos/1`).

Holds the system's name, parameters and model hash, V, the shapes g_I, g_O, ρ, the solver
and timings, and the validation report. `load` refuses a corrupted or truncated file, another
schema version, or (when a system is given) another model — with a CertificateError."""

from __future__ import annotations

import json
import math
import os
import tempfile

import numpy as np
from pydrake.symbolic import Expression, Monomial, Polynomial

from .errors import CertificateError

__all__ = ["SCHEMA", "polynomial_to_json", "polynomial_from_json", "result_to_dict",
           "save", "load"]

SCHEMA = "contactsos/1"


def polynomial_to_json(p: Polynomial | None):
    if p is None:
        return None
    terms = []
    for mono, coeff in p.monomial_to_coefficient_map().items():
        powers = {v.get_name(): int(k) for v, k in mono.get_powers().items()}
        terms.append([powers, float(coeff.Evaluate())])
    terms.sort(key=lambda t: (sum(t[0].values()), sorted(t[0].items())))
    return terms


def polynomial_from_json(terms, variables) -> Polynomial:
    by_name = {v.get_name(): v for v in variables}
    out = {}
    for powers, coeff in terms:
        try:
            mono = Monomial({by_name[n]: int(k) for n, k in powers.items()}) if powers \
                else Monomial()
        except KeyError as exc:
            raise CertificateError(f"the certificate names a variable {exc} that the system's "
                                   f"state {sorted(by_name)} does not have") from None
        out[mono] = Expression(float(coeff))
    return Polynomial(out)


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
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


def result_to_dict(result) -> dict:
    sys = result.system
    return _clean({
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
    })


def save(result, path) -> str:
    """Write atomically (a temporary file renamed into place): nothing half-written."""
    data = json.dumps(result_to_dict(result), indent=1, ensure_ascii=False)
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(data)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path


def load(path, system=None) -> dict:
    """Read and validate a certificate file; with `system`, refuse another model."""
    try:
        with open(path) as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise CertificateError(f"no certificate file at {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CertificateError(f"{path} is not a valid certificate: corrupted or truncated "
                               f"JSON ({exc}). Re-run the analysis to write it again.") from None
    if not isinstance(data, dict) or "schema" not in data:
        raise CertificateError(f"{path} has no 'schema' field: not a contactsos certificate")
    if data["schema"] != SCHEMA:
        raise CertificateError(f"{path} has schema {data['schema']!r}; this version reads "
                               f"{SCHEMA!r}. Re-run the analysis with this version.")
    for key in ("kind", "system", "V", "status", "verified"):
        if key not in data:
            raise CertificateError(f"{path} misses the field {key!r}: truncated or edited")
    if system is not None and data["system"].get("fingerprint") != system.fingerprint:
        raise CertificateError(
            f"{path} certifies model {data['system'].get('name')!r} (hash "
            f"{data['system'].get('fingerprint')}), not {system.name!r} (hash "
            f"{system.fingerprint}): parameters or dynamics differ.")
    return data
