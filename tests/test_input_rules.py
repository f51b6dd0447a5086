"""The input rules shared by every public function, each tested once against a catalogue.

Every public entry point checks its arguments through a few rules (``_validation``: finite
arrays, matrices, nonnegative / positive reals, counts, options; ``systems.as_system`` and
``systems.as_plant`` for systems; ``norms.check_rtol`` for norm tolerances). Each rule is fed
every hostile value of :data:`V` it must refuse and must raise one of the package's errors that
names the argument. That the entry points route their arguments through these rules is checked
once per argument and kind of bad value in ``test_bad_inputs.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import control
import numpy as np
import pytest
import scipy.signal

from robust_oco_cert import DiscreteSystem
from robust_oco_cert._validation import (
    as_finite_array,
    as_matrix,
    check_count,
    check_nonnegative,
    check_options,
    check_positive,
    read_only,
)
from robust_oco_cert.exceptions import (
    ContinuousTimeError,
    DimensionError,
    InputError,
    RobustOCOError,
)
from robust_oco_cert.norms import check_rtol
from robust_oco_cert.systems import as_plant, as_system

#: The hostile values, by name.
V: dict[str, Any] = {
    "nan": math.nan,
    "inf": math.inf,
    "-inf": -math.inf,
    "neg": -1.0,
    "zero": 0.0,
    "half": 0.5,
    "str": "abc",
    "none": None,
    "object": object(),
    "complex": 1j,
    "bigint": 10**400,
    "bool": True,
    "np_bool": np.bool_(True),
    "list2": [1.0, 2.0],
    "nan_arr": np.array([[np.nan]]),
    "inf_arr": np.array([[np.inf]]),
    "empty": np.zeros((0, 0)),
    "3d": np.zeros((2, 2, 2)),
    "ragged": [[1.0, 2.0], [3.0]],
    "obj_arr": np.array([1.0, "a"], dtype=object),
    "cplx_arr": np.array([[1j]]),
    "cplx_tiny": np.array([[1.0 + 1e-3j]]),
    "cplx_list": [[0.9j]],
    "dict": {},
    "wrong_shape": np.ones((3, 2)),
    "ct_control": control.tf([1.0], [1.0, 1.0]),
    "ct_scipy": scipy.signal.lti([1.0], [1.0, 1.0]),
    "system": DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]]),
    "huge_int": 10**15,
    "option": "no-such-option",
    "pair_nan": (math.nan, 0.1),
    "pair_shape": (np.ones((2, 3)), 1.0),
    "triple": (0.9, 0.1, 0.15),
    "output_not_state": DiscreteSystem([[0.5]], [[1.0]], [[2.0]], [[0.0]]),
    "str_number": "10",
}

#: Bad values every array rule refuses (numbers that are not finite reals, non-numbers).
_NOT_REAL_ARRAY = ("nan", "inf", "-inf", "str", "none", "object", "complex", "bigint", "nan_arr",
                   "inf_arr", "ragged", "obj_arr", "cplx_arr", "cplx_tiny", "cplx_list", "dict",
                   "system")
#: Bad values every scalar rule refuses.
_NOT_REAL_NUMBER = ("nan", "-inf", "str", "none", "object", "complex", "list2", "nan_arr",
                    "obj_arr", "dict", "system", "str_number")
_NOT_A_SYSTEM = ("nan", "str", "none", "object", "complex", "nan_arr", "inf_arr", "3d", "ragged",
                 "obj_arr", "cplx_arr", "dict", "ct_control", "ct_scipy", "bigint")


#: The argument name the rules are given; every message must contain it.
NAME = "the_arg"


def _matrix_1x1(value: Any) -> Any:
    return as_matrix(value, NAME, shape=(1, 1))


#: rule id -> (the rule applied to a value under the argument name NAME, the hostile values it
#: refuses, the exception for values that are not refused as plain InputError).
RULES: dict[str, tuple[Callable[[Any], Any], tuple[str, ...], dict[str, type[Exception]]]] = {
    "as_finite_array": (lambda v: as_finite_array(v, NAME), _NOT_REAL_ARRAY, {}),
    "as_finite_array-ndim": (lambda v: as_finite_array(v, NAME, ndim=1),
                             ("3d", "wrong_shape", "nan_arr"), {"3d": DimensionError,
                                                               "wrong_shape": DimensionError,
                                                               "nan_arr": DimensionError}),
    "as_matrix": (_matrix_1x1, (*_NOT_REAL_ARRAY, "3d", "wrong_shape", "list2"),
                  {"3d": DimensionError, "wrong_shape": DimensionError,
                   "list2": DimensionError}),
    "check_nonnegative": (lambda v: check_nonnegative(v, NAME),
                          (*_NOT_REAL_NUMBER, "inf", "neg", "bigint"), {}),
    "check_nonnegative-allow_inf": (lambda v: check_nonnegative(v, NAME, allow_inf=True),
                                    (*_NOT_REAL_NUMBER, "neg", "bigint"), {}),
    "check_positive": (lambda v: check_positive(v, NAME),
                       (*_NOT_REAL_NUMBER, "inf", "neg", "zero", "bigint"), {}),
    "check_count": (lambda v: check_count(v, NAME),
                    (*_NOT_REAL_NUMBER, "inf", "neg", "zero", "half", "bool", "np_bool"), {}),
    "check_count-maximum": (lambda v: check_count(v, NAME, maximum=10**6),
                            ("huge_int", "bigint"), {}),
    "check_options": (lambda v: check_options(v, NAME, ("a", "b")),
                      ("option", "none", "object", "nan", "bigint", "list2", "dict", "system"),
                      {}),
    "as_system": (lambda v: as_system(v, NAME), _NOT_A_SYSTEM,
                  {"3d": DimensionError, "ct_control": ContinuousTimeError,
                   "ct_scipy": ContinuousTimeError}),
    "as_plant": (lambda v: as_plant(v, NAME),
                 (*_NOT_A_SYSTEM, "list2", "empty", "pair_nan", "pair_shape", "triple",
                  "output_not_state"),
                 {"3d": DimensionError, "ct_control": ContinuousTimeError,
                  "ct_scipy": ContinuousTimeError, "empty": DimensionError,
                  "list2": DimensionError, "pair_shape": DimensionError}),
}


def _rule_cases() -> list[Any]:
    return [pytest.param(rule, key, id=f"{rule}-{key}")
            for rule, (_, keys, _) in RULES.items() for key in keys]


@pytest.mark.parametrize("rule, key", _rule_cases())
def test_rule_refuses_the_value_naming_the_argument(rule: str, key: str) -> None:
    fn, _, special = RULES[rule]
    with pytest.raises(RobustOCOError) as info:
        fn(V[key])
    assert isinstance(info.value, special.get(key, InputError)), info.value
    assert NAME in str(info.value), f"the message does not name the argument: {info.value}"


@pytest.mark.parametrize("value", [math.nan, 0.0, -1e-9, 1.0, 2.0, math.inf, "abc", 10**400])
def test_check_rtol_refuses_values_outside_0_1(value: Any) -> None:
    with pytest.raises(InputError, match=r"^rtol"):
        check_rtol(value)


def test_check_rtol_none_means_the_tightest_certifiable() -> None:
    assert check_rtol(None) is None
    assert check_rtol(1e-9) == 1e-9


def test_complex_arrays_are_refused_not_cast() -> None:
    # numpy would drop the imaginary part with a ComplexWarning: x+ = 0.9j x would become A = 0
    with pytest.raises(InputError, match="x must be real; found complex"):
        as_finite_array(np.array([[0.9j]]), "x")


def test_booleans_are_refused_not_read_as_one_and_zero() -> None:
    # a JSON system file refuses them too: True for delta or a matrix hides a wrong argument
    for fn in (lambda: as_finite_array([[True]], "x"), lambda: check_positive(True, "x"),
               lambda: check_positive(np.bool_(True), "x")):
        with pytest.raises(InputError, match="x must be a real"):
            fn()


def test_integers_beyond_the_float_range_are_input_errors() -> None:
    for fn in (lambda: as_finite_array([[10**400]], "x"), lambda: check_positive(10**400, "x")):
        with pytest.raises(InputError, match="x must be a real"):
            fn()


def test_as_matrix_shapes_scalars_and_vectors() -> None:
    assert as_matrix(2.0, "x").shape == (1, 1)
    assert as_matrix([1.0, 2.0], "x").shape == (2, 1)
    assert as_matrix([], "x").shape == (0, 0)
    with pytest.raises(DimensionError, match="x has the wrong number of columns; expected 3 "
                                             "instead of 2"):
        as_matrix(np.ones((2, 2)), "x", shape=(None, 3))


def test_scalar_rules_return_floats() -> None:
    assert check_nonnegative(0, "x") == 0.0 and isinstance(check_nonnegative(0, "x"), float)
    assert check_nonnegative(math.inf, "x", allow_inf=True) == math.inf
    assert check_positive(math.inf, "x", allow_inf=True) == math.inf
    assert check_positive(np.float32(0.5), "x") == 0.5


def test_check_count_accepts_integral_numbers_in_range() -> None:
    assert check_count(10.0, "x") == 10 and isinstance(check_count(np.int64(3), "x"), int)
    assert check_count(0, "x", minimum=0) == 0
    with pytest.raises(InputError, match="x = 11 is too large"):
        check_count(11, "x", maximum=10)
    with pytest.raises(InputError, match="x must be an integer >= 2; found 1"):
        check_count(1, "x", minimum=2)


def test_check_options_names_the_allowed_values() -> None:
    assert check_options("a", "x", ("a", "b")) == "a"
    with pytest.raises(InputError, match=r"x must be one of \('a', 'b'\); found 'c'"):
        check_options("c", "x", ("a", "b"))


def test_read_only_copies_or_freezes_in_place() -> None:
    src = np.array([1, 2])
    out = read_only(src)
    assert not out.flags.writeable and out.dtype == float and src.flags.writeable
    kept = read_only(src, dtype=None)
    assert kept.dtype == src.dtype and kept is not src
    same = read_only(src, copy=False)
    assert same is src and not src.flags.writeable


def test_as_plant_output_must_be_the_state() -> None:
    with pytest.raises(InputError, match="output"):
        as_plant(V["output_not_state"], "x")
    G = as_plant(([[0.9]], [[0.1]]))
    assert G.C.tolist() == [[1.0]] and G.D.tolist() == [[0.0]]


def test_directed_rounding_is_on_the_exact_decimal_value() -> None:
    # reference: the exact decimal expansion of the double (decimal.Decimal(x))
    from decimal import Decimal

    from robust_oco_cert.rounding import directed

    rng = np.random.default_rng(11)
    for x in np.concatenate([rng.uniform(0, 10, 200), 10.0 ** rng.uniform(-300, 300, 200),
                             [0.1, 0.3, 1.0, 9.9999999, 0.05343695823789156]]):
        lo, hi = Decimal(directed(float(x), 6, up=False)), Decimal(directed(float(x), 6, up=True))
        assert lo <= Decimal(float(x)) <= hi
        assert hi - lo <= Decimal(10) ** (Decimal(float(x)).adjusted() - 5) * 2
