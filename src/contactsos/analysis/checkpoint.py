"""Control-design checkpoints: the state after a completed iteration of Algorithm 1, written
atomically with a checksum, from which `design_controller(checkpoint=...)` resumes."""

from __future__ import annotations

import json

import numpy as np

from ..certificate import digest, polynomial_from_json, polynomial_to_json, write_atomic
from ..errors import CertificateError
from ..model import ContactSystem
from .bilinear import Iterate
from .history import from_dict as record_from_dict

__all__ = ["CHECKPOINT_SCHEMA", "save_checkpoint", "load_checkpoint"]

CHECKPOINT_SCHEMA = "contactsos-control-checkpoint/1"


def save_checkpoint(path, system: ContactSystem, settings: dict, state: Iterate,
                    history) -> None:
    """Write `state` (after its iteration) and the history, atomically."""
    body = {"schema": CHECKPOINT_SCHEMA,
            "system": {"name": system.name, "fingerprint": system.fingerprint,
                       "state": [x.get_name() for x in system.poly.x]},
            "settings": settings,
            "iteration": state.iteration, "cost": state.cost,
            "initial_cost": state.initial_cost,
            "V": polynomial_to_json(state.V),
            "controller": [polynomial_to_json(P) for P in state.u],
            "G_I": state.G_I.tolist(), "G_O": state.G_O.tolist(),
            "outer_multipliers": state.outer,
            "history": [h.as_dict() for h in history]}
    body["sha256"] = digest(body)
    write_atomic(path, json.dumps(body, ensure_ascii=False))


def _read(path) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CertificateError(f"checkpoint {path} is corrupted or truncated ({exc}); delete "
                               "it to start the design afresh") from None
    if not isinstance(data, dict) or data.get("schema") != CHECKPOINT_SCHEMA:
        raise CertificateError(f"{path} is not a control-design checkpoint (schema "
                               f"{CHECKPOINT_SCHEMA!r})")
    if data.get("sha256") != digest(data):
        raise CertificateError(f"checkpoint {path} does not match its checksum: corrupted "
                               "or edited; delete it to start afresh")
    return data


def _same_design(path, data: dict, system: ContactSystem, settings: dict) -> None:
    if data["system"]["fingerprint"] != system.fingerprint:
        raise CertificateError(f"checkpoint {path} is for model {data['system']['name']!r} "
                               f"(hash {data['system']['fingerprint']}), not {system.name!r} "
                               f"(hash {system.fingerprint})")
    saved = {"structure": "general", **data["settings"]}   # files from before `structure`
    if saved != settings:
        diff = sorted(k for k in set(settings) | set(saved)
                      if settings.get(k) != saved.get(k))
        raise CertificateError(f"checkpoint {path} was written with other design settings "
                               f"({', '.join(diff)}); use the same ones to resume or delete it")


def load_checkpoint(path, system: ContactSystem, settings: dict) -> tuple[Iterate, list]:
    """(the iterate, the history records) saved by `design_controller(..., checkpoint=path)`;
    CertificateError for a corrupted or edited file, another schema, another model, or
    other design settings."""
    data = _read(path)
    _same_design(path, data, system, settings)
    x = system.poly.x
    state = Iterate(polynomial_from_json(data["V"], x),
                    np.array(data["G_I"], dtype=float), np.array(data["G_O"], dtype=float),
                    data["cost"], f"checkpoint (iteration {data['iteration']})",
                    data["initial_cost"],
                    u=tuple(polynomial_from_json(t, x) for t in data["controller"]),
                    outer=data["outer_multipliers"], iteration=data["iteration"])
    return state, [record_from_dict(h) for h in data["history"]]
