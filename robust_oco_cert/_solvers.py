"""The one place where cvxpy is called: solver choice, warnings, status, cached problems.

Every convex program of the package is solved through :func:`solve`, which checks that the
solver is installed, silences cvxpy's "solution may be inaccurate" warning (every answer is
re-verified without the solver by the caller), raises :class:`~robust_oco_cert.SolverError`
``from`` cvxpy's own error on a crash, and maps any status outside ``accept`` to a
:class:`~robust_oco_cert.SolverError` that names the problem and suggests a fix.
Parameterised problems that are built once and solved many times are cached by
:class:`ProblemCache`, whose lock covers setting the parameters, solving and reading the
solution, so that threads never mix each other's data.
"""

from __future__ import annotations

import functools
import threading
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from .exceptions import InputError, SolverError

__all__ = ["solver_name", "solve", "ProblemCache", "DEFAULT_SOLVER"]

#: Solver used when none is named.
DEFAULT_SOLVER = "CLARABEL"


def solver_name(solver: Any, *, allowed: tuple[str, ...] | None = None) -> str:
    """Return cvxpy's (upper-case) name of an installed solver; ``None`` means the default.

    Raises
    ------
    InputError
        If ``solver`` is not a string, not in ``allowed`` or not installed for cvxpy.
    """
    if solver is None:
        solver = DEFAULT_SOLVER
    if not isinstance(solver, str):
        raise InputError(f"solver must be a cvxpy solver name or None; found {solver!r}")
    name = solver.upper()
    if allowed is not None and name not in allowed:
        raise InputError(f"solver must be one of {allowed}; found {solver!r}")
    if name not in _installed_solvers():
        raise InputError(
            f"solver {solver!r} is not installed for cvxpy; installed: {list(_installed_solvers())}"
        )
    return name


@functools.cache
def _installed_solvers() -> tuple[str, ...]:
    """Return the solvers installed for cvxpy, asked once per process (cvxpy probes each)."""
    import cvxpy as cp

    return tuple(cp.installed_solvers())


def solve(
    prob: Any,
    name: str,
    *,
    what: str,
    hint: str,
    accept: tuple[str, ...] = ("optimal", "optimal_inaccurate"),
    gp: bool = False,
    **options: Any,
) -> str:
    """Solve ``prob`` with the installed solver ``name``; return the accepted status.

    Parameters
    ----------
    what : str
        The problem, for messages (e.g. ``"the l_inf LP"``).
    hint : str
        What to try instead (e.g. ``"use method='perron'"``).
    accept : tuple of str
        cvxpy statuses that are answers; any other raises :class:`SolverError`.
    """
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            prob.solve(solver=name, gp=gp, **options)
    except cp.error.SolverError as exc:
        if _cannot_solve(prob, name, gp):
            # cvxpy says "The solver OSQP is not installed." for an installed QP solver asked
            # to solve a GP: the solver is installed, it just cannot take this problem class
            raise SolverError(
                f"solver {name!r} is installed but cannot solve this problem class ({what}); "
                "use a conic solver such as solver='CLARABEL' (the default) or 'SCS'"
            ) from exc
        raise SolverError(f"cvxpy solver {name} failed on {what}: {exc}; {hint}") from exc
    if prob.status not in accept:
        raise SolverError(f"cvxpy solver {name} returned status {prob.status!r} for {what}; "
                          f"{hint}")
    return str(prob.status)


def _cannot_solve(prob: Any, name: str, gp: bool) -> bool:
    """Whether cvxpy refuses ``name`` for ``prob`` already when building the solving chain.

    That is where cvxpy rejects a solver for the problem class (no solve happens there), so an
    error there is "wrong kind of solver", while an error only in ``solve`` is a failure.
    """
    import cvxpy as cp

    try:
        prob.get_problem_data(solver=name, gp=gp)
    except cp.error.SolverError:
        return True
    except Exception:  # anything else: not a diagnosis we can make
        return False
    return False


class ProblemCache:
    """Parameterised cvxpy problems built once per key, used under one lock.

    ``build(key)`` returns the problem and its variables/parameters; :meth:`use` yields them
    with the lock held, so set the parameters, :func:`solve` and read the values inside.
    """

    def __init__(self, build: Callable[[Any], Any], maxsize: int = 64) -> None:
        self._build = functools.lru_cache(maxsize=maxsize)(build)
        self._lock = threading.Lock()

    @contextmanager
    def use(self, key: Any) -> Iterator[Any]:
        """Yield the cached problem for ``key`` with the lock held."""
        with self._lock:
            yield self._build(key)
