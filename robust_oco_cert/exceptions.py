"""Exception hierarchy of robust_oco_cert.

Every error raised on purpose by the toolkit derives from :class:`RobustOCOError`, and each
subclass also derives from the builtin that a caller would naturally catch (``ValueError`` for bad
input, ``RuntimeError`` for numerical or solver failures).
"""

from __future__ import annotations

__all__ = [
    "RobustOCOError",
    "InputError",
    "DimensionError",
    "ContinuousTimeError",
    "UnstableSystemError",
    "NotStabilizingError",
    "NumericalError",
    "HorizonError",
    "SolverError",
    "CertificateFormatError",
]


class RobustOCOError(Exception):
    """Base class of all errors raised by robust_oco_cert."""


class InputError(RobustOCOError, ValueError):
    """An argument has an invalid value (NaN/inf, negative where positive is needed, ...)."""


class DimensionError(InputError):
    """An argument has the wrong shape or inconsistent dimensions."""


class ContinuousTimeError(InputError):
    """A continuous-time system was passed where a discrete-time one is required."""


class UnstableSystemError(InputError):
    """A system that must be (Schur) stable is unstable or marginally stable."""


class NotStabilizingError(UnstableSystemError):
    """The baseline controller ``K`` does not stabilise the nominal plant."""


class NumericalError(RobustOCOError, RuntimeError):
    """A numerical computation failed or lost the accuracy needed for a certificate."""


class HorizonError(NumericalError):
    """The certified norm did not reach the requested tolerance within ``max_horizon``."""


class SolverError(NumericalError):
    """An optimisation solver failed or returned an unusable status."""


class CertificateFormatError(InputError):
    """A stored certificate or system file is malformed."""
