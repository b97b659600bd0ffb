from __future__ import annotations

import numpy as np
import pytest

from ndoarm.control.switching import ImpFal, fal, sgn

F = ImpFal(b=0.5, c=0.02, d=1.0, f1=1.0, f2=1.0)


def test_impfal_is_odd():
    for s in np.linspace(-5, 5, 2001):
        assert F(-s) == -F(s)


@pytest.mark.parametrize("x", [0.02, 1.0])
def test_impfal_is_continuous_at_both_thresholds(x):
    for sign in (1.0, -1.0):
        a = F(sign * x * (1 - 1e-12))
        b = F(sign * x)
        c = F(sign * x * (1 + 1e-12))
        assert abs(a - b) < 1e-9 and abs(c - b) < 1e-9


def test_impfal_is_monotone_and_its_zones():
    s = np.linspace(-3, 3, 60001)
    v = np.array([F(x) for x in s])
    assert np.all(np.diff(v) > 0)
    assert F(0.01) == pytest.approx(0.01 / 0.02**0.5)  # linear zone
    assert F(0.25) == pytest.approx(0.5)  # fal zone |s|^b
    assert F(2.0) == pytest.approx(1.0 + 1.0)  # strengthened zone f1 d^b + f2 (|s| - d)


def test_impfal_refuses_bad_parameters():
    with pytest.raises(ValueError):
        ImpFal(b=0.5, c=1.0, d=0.5, f1=1.0, f2=1.0)


def test_fal_and_sgn():
    assert fal(0.01, 0.5, 0.02) == pytest.approx(0.01 / 0.02**0.5)
    assert fal(-4.0, 0.5, 0.02) == pytest.approx(-2.0)
    assert (sgn(3.0), sgn(-0.1), sgn(0.0)) == (1.0, -1.0, 0.0)
