"""Typed errors. Each message says what is wrong and how to fix it."""


class ContactSOSError(Exception):
    """Base class of every error this package raises on purpose."""


class ModelError(ContactSOSError, ValueError):
    """The contact system is ill-posed: wrong dimensions, a non-polynomial term after
    substitution, a point that is not an equilibrium, a negative friction coefficient..."""


class SolverError(ContactSOSError, RuntimeError):
    """An unknown or unavailable solver was requested, or the solver process died."""


class CertificateError(ContactSOSError, ValueError):
    """A certificate file is corrupted, truncated, of another schema or of another model."""
