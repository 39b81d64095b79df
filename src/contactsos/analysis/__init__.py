"""The algorithms: global (30), regional (33), safety (34) verification, control design."""
from .control import design_controller
from .global_ import verify_global
from .region import verify_region
from .result import ControlResult, GlobalResult, RegionResult, Result, SafetyResult
from .safety import verify_safety

__all__ = ["verify_global", "verify_region", "verify_safety", "design_controller", "Result",
           "GlobalResult", "RegionResult", "SafetyResult", "ControlResult"]
