import numpy as np
import pytest

from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.validation import check_covariance, check_int, check_pose, check_vector, is_valid_covariance


def reference_valid(c):
    c = np.asarray(c, float)
    if not np.all(np.isfinite(c)) or not np.allclose(c, c.T):
        return False
    lam = np.linalg.eigvalsh(c)
    return bool(lam[0] > 0 and lam[0] > 1e-12 * lam[-1])


def test_fast_covariance_check_agrees_with_eigenvalues():
    rng = np.random.default_rng(0)
    for k in range(5000):
        A = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-4, 2)
        c = A @ A.T if k % 3 else A + A.T
        if k % 7 == 0:
            c = c + np.diag(rng.uniform(-1, 1, 3)) * 1e-3
        if k % 11 == 0:
            c = np.diag([1.0, 1.0, 10 ** rng.uniform(-14, -9)])
        assert is_valid_covariance(c) == reference_valid(c), c


def test_checks_name_the_field():
    with pytest.raises(ValidationError, match=r"cov must be symmetric positive definite"):
        check_covariance(np.diag([1.0, -1.0, 1.0]), "cov")
    with pytest.raises(ValidationError, match=r"cov must be finite"):
        check_covariance(np.full((3, 3), np.nan), "cov")
    with pytest.raises(ValidationError, match=r"v must have shape \(3\)"):
        check_vector(np.zeros(4), "v")
    with pytest.raises(InputTypeError, match="v must be a numeric array"):
        check_vector(["a", "b", "c"], "v")
    with pytest.raises(ValidationError, match="rotation"):
        check_pose(np.diag([1.0, 1.0, -1.0, 1.0]), "T")
    assert not is_valid_covariance(np.array([[1.0, 0.5, 0], [0.4, 1, 0], [0, 0, 1]]))


@pytest.mark.parametrize("value, minimum, match", [
    (-1, 0, "n must be a non-negative integer, got -1"),
    (0, 1, "n must be a positive integer, got 0"),
    (3, 4, "n must be an integer >= 4, got 3"),
    (True, 0, "n must be a non-negative integer, got True"),
    (2.0, 0, r"n must be a non-negative integer, got 2.0"),
])
def test_check_int_names_the_field_and_the_value(value, minimum, match):
    with pytest.raises(ValidationError, match=match):
        check_int(value, "n", minimum)


def test_check_int_returns_a_plain_int():
    out = check_int(np.int64(5), "n", 1)
    assert out == 5 and type(out) is int
