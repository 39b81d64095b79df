"""The algorithms: global (30), regional (33), safety (34) verification, control design."""
from .global_ import verify_global
from .region import verify_region
from .result import Result

__all__ = ["verify_global", "verify_region", "Result"]
