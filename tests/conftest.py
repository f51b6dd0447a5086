"""Test configuration: reproducible hypothesis runs.

Profile ``ci`` (loaded by default) makes every property test deterministic: examples are
derived from the test itself (``derandomize=True``), no example database is read or written
(so a failure seen on one machine cannot resurface elsewhere as a different test order), and no
deadline (timings on a shared machine are noise, not failures). Each property test fixes its own
``max_examples``; the profile's value applies to tests that do not.

Profile ``explore`` draws fresh random examples on every run, for looking for new
counterexamples: ``python -m pytest --hypothesis-profile=explore --hypothesis-seed=N ...``
(``--hypothesis-seed`` makes such a run repeatable). What it finds becomes a named reference
case (``@example`` or a regression test), not a change of profile.
"""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import HealthCheck, settings

#: Examples per property test that does not set its own ``max_examples``.
DEFAULT_EXAMPLES = 25

#: What both profiles share: no example database, no deadline, the failing example printed.
_COMMON: dict[str, Any] = {
    "database": None,
    "deadline": None,
    "max_examples": DEFAULT_EXAMPLES,
    "print_blob": True,
    "suppress_health_check": [HealthCheck.too_slow],
}
settings.register_profile("ci", derandomize=True, **_COMMON)
settings.register_profile("explore", derandomize=False, **_COMMON)
settings.load_profile("ci")


@pytest.fixture
def injectable_cvxpy_status(monkeypatch: pytest.MonkeyPatch) -> None:
    """Let a fake ``Problem.solve`` report a status by setting ``problem.injected_status``.

    cvxpy's ``Problem.status`` is patched to return that attribute when it is set and cvxpy's
    own status otherwise, so tests inject failures without writing cvxpy's private state.
    """
    import cvxpy as cp

    own = cp.Problem.status.fget
    monkeypatch.setattr(cp.Problem, "status",
                        property(lambda self: getattr(self, "injected_status", None) or own(self)))
