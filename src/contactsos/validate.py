"""Re-validation from a certificate file alone (no solver run): `contactsos check FILE`.

The file's V is re-checked against the model it names: every condition of Theorem 4 (and,
for regional results, the boundary and inner conditions of (33)) is sampled on admissible
points. A SOS re-proof needs the Gram matrices, which the file's report summarises."""

from __future__ import annotations

from .certificate import load, polynomial_from_json
from .conditions import boundary_condition, lyapunov_conditions
from .errors import CertificateError
from .sampling import sample_condition

__all__ = ["check_file", "sampled_conditions"]


def sampled_conditions(system, V, g_O=None, n=20_000, widths=None):
    """Sample every condition for a numeric V (and G_O when regional)."""
    conds = lyapunov_conditions(system, V, region=g_O,
                                positivity="global" if g_O is None else "local")
    if g_O is not None:
        conds.append(boundary_condition(system, V, g_O))
    from .sos.program import CompileOptions, presolve
    out = []
    for cond in conds:
        pre, _, trivial = presolve(cond, CompileOptions())
        if pre is None:
            continue
        out.append(sample_condition(cond.name, pre.p, pre.inequalities, pre.equalities,
                                    pre.indeterminates, pre.ideal.pairs, n=n,
                                    half_widths=widths))
    return out


def check_file(path, n: int = 20_000) -> dict:
    from .examples import EXAMPLES
    data = load(path)
    name = data["system"]["name"]
    makers = {fn().name: fn for fn in EXAMPLES.values()}
    if name not in makers:
        raise CertificateError(f"{path} certifies {name!r}, which is not a built-in example; "
                               "re-check it from Python with your ContactSystem")
    system = makers[name](**data["system"].get("parameters", {}))
    load(path, system)  # refuse a mismatched model
    V = polynomial_from_json(data["V"], system.poly.x)
    g_O = polynomial_from_json(data["g_O"], system.poly.x) if data.get("g_O") else None
    from .analysis.shapes import sampling_widths
    rows = sampled_conditions(system, V, g_O, n=n, widths=sampling_widths(system, g_O))
    ok = bool(data["verified"]) and all(r.passed for r in rows)
    return {"file": str(path), "system": name, "kind": data["kind"],
            "recorded_verified": data["verified"], "verified": ok,
            "conditions": [r.as_dict() for r in rows], "rho": data.get("rho")}
