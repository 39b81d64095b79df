"""contactsos: sum-of-squares certificates for rigid bodies with impacts and friction.

Posa, Tobenkin, Tedrake, "Stability Analysis and Control of Rigid-Body Systems with Impacts
and Friction" (IEEE TAC 2016). Layers, data flowing one way:
model → conditions → sos → analysis → trust / simcheck / plot / cli (docs/architecture.md)."""
from .errors import CertificateError, ContactSOSError, ModelError, SolverError
from .model import Contact, ContactSystem, from_lagrangian
from .multibody import from_multibody
from .analysis import (ControlResult, GlobalResult, RegionResult, Result, SafetyResult,
                       design_controller, verify_global, verify_region, verify_safety)
from .sos import Status
from .certificate import load, save
from .simulation import simulate
from .trust import Validation, check_file, validate

__all__ = ["Contact", "ContactSystem", "from_lagrangian", "from_multibody", "verify_global",
           "verify_region", "verify_safety", "design_controller", "Result", "GlobalResult",
           "RegionResult", "SafetyResult", "ControlResult", "Status", "ModelError", "SolverError",
           "CertificateError", "ContactSOSError", "load", "save", "simulate", "validate",
           "check_file", "Validation"]
__version__ = "0.1.0"
