"""The flexible-structure generator (robust_oco_cert.examples.flexible_structure)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal

from robust_oco_cert import InputError
from robust_oco_cert.examples import FlexibleStructure, flexible_structure
from robust_oco_cert.systems import as_plant

#: Agreement of two floating-point computations of the same matrices.
FP_ATOL = 1e-13


@pytest.fixture(scope="module")
def fs() -> FlexibleStructure:
    return flexible_structure(8, n_inputs=3, seed=4)


def test_shapes_and_plant(fs):
    assert fs.n_modes == 8 and fs.A.shape == (16, 16) and fs.B.shape == (16, 3)
    assert fs.K.shape == (3, 16) and fs.omega.shape == fs.zeta.shape == (8,)
    assert fs.phi.shape == (8, 3) and fs.plant.dt == 0.01
    G = as_plant(fs.plant)
    np.testing.assert_array_equal(G.A, fs.A)
    np.testing.assert_array_equal(G.B, fs.B)
    assert np.all(np.diff(fs.omega) >= 0)
    assert np.all((0.5 <= fs.omega) & (fs.omega <= 60.0))
    assert np.all((0.005 <= fs.zeta) & (fs.zeta <= 0.02))
    # block diagonal in modal coordinates
    mask = np.kron(np.eye(8), np.ones((2, 2))).astype(bool)
    assert not np.any(fs.A[~mask])


def test_zoh_matches_scipy_cont2discrete(fs):
    # independent sampling: scipy.signal.cont2discrete of the continuous modal model
    Ac, Bc = fs.continuous()
    n = Ac.shape[0]
    Ad, Bd, *_ = scipy.signal.cont2discrete((Ac, Bc, np.eye(n), np.zeros((n, 3))), fs.dt,
                                            method="zoh")
    np.testing.assert_allclose(fs.A, Ad, rtol=0, atol=FP_ATOL)
    np.testing.assert_allclose(fs.B, Bd, rtol=0, atol=FP_ATOL)


def test_discrete_poles_closed_form(fs):
    # closed form: z = exp(s dt), s = -zeta omega +- j omega sqrt(1 - zeta^2)
    s = -fs.zeta * fs.omega + 1j * fs.omega * np.sqrt(1 - fs.zeta**2)
    want = np.sort_complex(np.concatenate([np.exp(s * fs.dt), np.exp(np.conj(s) * fs.dt)]))
    got = np.sort_complex(np.linalg.eigvals(fs.A))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert fs.open_loop_spectral_radius == pytest.approx(np.abs(want).max(), rel=1e-14)


def test_baseline_is_the_lqr_gain_and_stabilises(fs):
    # independent of python-control: scipy's DARE and the LQR gain formula
    n, m = fs.B.shape
    X = sla.solve_discrete_are(fs.A, fs.B, np.eye(n), np.eye(m))
    K = np.linalg.solve(np.eye(m) + fs.B.T @ X @ fs.B, fs.B.T @ X @ fs.A)
    np.testing.assert_allclose(fs.K, K, rtol=1e-7, atol=1e-9)
    rho = float(np.abs(np.linalg.eigvals(fs.A - fs.B @ fs.K)).max())
    assert rho == pytest.approx(fs.spectral_radius, rel=1e-12)
    assert 0.99 < fs.spectral_radius < fs.open_loop_spectral_radius < 1.0


def test_weights_move_the_closed_loop_radius():
    weak = flexible_structure(6, seed=2, input_weight=1e4)
    strong = flexible_structure(6, seed=2, input_weight=1e-2)
    base = flexible_structure(6, seed=2)
    assert strong.spectral_radius < base.spectral_radius < weak.spectral_radius
    assert weak.spectral_radius < weak.open_loop_spectral_radius
    assert weak.input_weight == 1e4 and strong.state_weight == 1.0


def test_deterministic_in_the_seed():
    a, b, c = (flexible_structure(5, seed=s) for s in (3, 3, 4))
    for name in ("A", "B", "K", "omega", "zeta", "phi"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.omega, c.omega)


def test_to_dict_and_repr(fs):
    d = json.loads(json.dumps(fs.to_dict()))
    np.testing.assert_array_equal(np.array(d["A"]), fs.A)
    assert d["seed"] == 4 and d["spectral_radius"] == fs.spectral_radius
    assert repr(fs).startswith("FlexibleStructure(n_modes=8, n_states=16, n_inputs=3")


@pytest.mark.parametrize("kwargs, match", [
    ({"n_modes": 0}, "n_modes"),
    ({"n_modes": 2.5}, "n_modes"),
    ({"n_modes": "4"}, "n_modes"),
    ({"n_inputs": 0}, "n_inputs"),
    ({"zeta": (0.02, 0.01)}, r"zeta must satisfy 0 < low <= high < 1; found \(0.02, 0.01\)"),
    ({"zeta": (0.0, 0.01)}, "zeta must satisfy"),
    ({"zeta": (0.5, 1.0)}, "zeta must satisfy"),
    ({"zeta": 0.01}, r"zeta must be a pair \(low, high\)"),
    ({"omega": (-1.0, 2.0)}, "omega must satisfy"),
    ({"omega": (1.0, float("inf"))}, "omega must satisfy"),
    ({"omega": (0.5, 400.0)}, r"omega\[1\] \* dt must be below pi.*found 400 \* 0.01 = 4"),
    ({"dt": 0.0}, "dt must be positive"),
    ({"seed": -1}, "seed"),
    ({"input_weight": 0.0}, "input_weight must be positive"),
    ({"state_weight": -1.0}, "state_weight must be positive"),
])
def test_bad_arguments_raise(kwargs, match):
    args = {"n_modes": 3, **kwargs}
    n_modes = args.pop("n_modes")
    with pytest.raises(InputError, match=match):
        flexible_structure(n_modes, **args)
