"""The scalar fast path of the IT2 fuzzy PD inference equals the numpy path to the last bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rovapp.fuzzy._scalar import ScalarIT2PD
from rovapp.fuzzy.controllers import IT2FuzzyPD, IT2FuzzyPDConfig
from rovapp.fuzzy.sets import IT2Triangular

_inputs = st.one_of(
    st.floats(-3.0, 3.0, allow_nan=False),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 0.3, -0.7, 1e-300, -5e-324, 2.0]),
)
_rule = st.floats(-1.0, 1.0, allow_nan=False)
_rules = st.tuples(*[st.tuples(_rule, _rule, _rule)] * 3)


def _same(a: float, b: float) -> bool:
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


@settings(max_examples=300, deadline=None)
@given(e=_inputs, de=_inputs, fou=st.floats(0.0, 0.49), rules=_rules)
def test_scalar_inference_is_bit_identical(
    e: float, de: float, fou: float, rules: tuple[tuple[float, float, float], ...]
) -> None:
    pd = IT2FuzzyPD(IT2FuzzyPDConfig(fou=fou, rules=rules))
    assert pd._scalar is not None
    assert _same(pd._scalar.infer(e, de), pd._infer_vectorised(e, de))


def test_default_controller_trajectory_matches_the_numpy_path() -> None:
    fast, ref = IT2FuzzyPD(), IT2FuzzyPD()
    ref._scalar = None  # the reference runs the vectorised path only
    for k in range(400):
        error = 0.8 * math.sin(0.03 * k) + (0.2 if k % 37 == 0 else 0.0)
        assert _same(fast.update(error, 0.05), ref.update(error, 0.05))
    assert fast.last_rule_output == ref.last_rule_output


def test_other_reducers_keep_the_numpy_path() -> None:
    assert IT2FuzzyPD(IT2FuzzyPDConfig(reducer="km"))._scalar is None
    assert IT2FuzzyPD(IT2FuzzyPDConfig(reducer="nie_tan"))._scalar is None


@settings(max_examples=200, deadline=None)
@given(x=_inputs, fou=st.floats(0.0, 0.9), height=st.floats(0.05, 1.0))
def test_scalar_grades_equal_the_sets_membership_for_every_shoulder_kind(
    x: float, fou: float, height: float
) -> None:
    # Ramps, -inf/+inf shoulders and vertical edges (a == b, b == c: steps), upper and lower.
    for a, b, c in (
        ([-math.inf, -1.0, 0.0], [-1.0, -1.0, 0.5], [0.0, 0.0, 0.5]),
        ([-1.0, 0.0, 0.5], [-1.0, 0.5, 0.5], [0.0, 0.5, math.inf]),
    ):
        sets = IT2Triangular.from_fou(a, b, c, fou=fou, lower_height=height)
        lower, upper = ScalarIT2PD(sets, np.zeros((1, 9)), lambda e, de: 0.0)._grades(x)
        ref_lower, ref_upper = sets.membership(x)
        assert all(map(_same, lower, ref_lower.tolist()))
        assert all(map(_same, upper, ref_upper.tolist()))
