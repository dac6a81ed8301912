import numpy as np
import pytest

from nhtrack import CallableReference, CircleReference, InvalidReferenceError, LemniscateReference, PointReference
from nhtrack.errors import ParameterError


@pytest.mark.parametrize("ref", [CircleReference(center=(1, 2), radius=3, omega=0.7, phase=0.2),
                                 LemniscateReference(a=4, omega=0.6, phase=1.0), PointReference((1, 2))])
def test_derivatives_by_finite_differences(ref):
    h = 1e-5
    for t in (0.0, 1.3, 7.7):
        r = np.array(ref.evaluate(t)).reshape(4, 2)
        for k in range(3):
            fd = (np.array(ref.evaluate(t + h)).reshape(4, 2)[k] - np.array(ref.evaluate(t - h)).reshape(4, 2)[k]) / (2 * h)
            np.testing.assert_allclose(fd, r[k + 1], atol=1e-8)


def test_callable_reference_validation():
    good = CallableReference(lambda t: [[t, 0], [1, 0], [0, 0], [0, 0]], name="line")
    assert good.evaluate(1.0) == (1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(InvalidReferenceError, match="non-finite value at t=2"):
        CallableReference(lambda t: [[np.inf, 0], [1, 0], [0, 0], [0, 0]]).evaluate(2.0)
    with pytest.raises(InvalidReferenceError, match="four length-2"):
        CallableReference(lambda t: [[0, 0], [1, 0]]).evaluate(0.0)
    with pytest.raises(InvalidReferenceError, match="raised ZeroDivisionError"):
        CallableReference(lambda t: 1 / 0).evaluate(0.0)
    with pytest.raises(ParameterError):
        CallableReference(3)


def test_bad_reference_parameters():
    with pytest.raises(ParameterError, match="radius"):
        CircleReference(radius=-1)
    with pytest.raises(ParameterError, match="omega"):
        CircleReference(omega=0)
    with pytest.raises(ParameterError, match="point"):
        PointReference((1, float("nan")))
