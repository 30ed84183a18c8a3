"""The blends' output check: its quick test never accepts what the exact one refuses."""

import numpy as np
import pytest

from methods.blends.start_conditioned import _clearly_positive_definite, check_output
from spd_envs.geometry import spd2


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e-100, 1.0, 1e100, 1e150, 1e290])
@pytest.mark.parametrize("cond", [1.0, 1e3, 1e8, 1e14])
def test_the_quick_check_accepts_only_what_the_closed_form_accepts(scale, cond):
    # symmetric 2x2 matrices, definite, semi-definite and indefinite, at every scale
    rng = np.random.default_rng(7)
    angle = rng.uniform(0.0, np.pi, 200)
    lo, hi = scale * rng.uniform(-0.2, 1.0, 200), scale * cond * rng.uniform(0.5, 1.0, 200)
    c, s = np.cos(angle), np.sin(angle)
    x = np.empty((200, 2, 2))
    x[:, 0, 0], x[:, 1, 1] = hi * c * c + lo * s * s, hi * s * s + lo * c * c
    x[:, 0, 1] = x[:, 1, 0] = (hi - lo) * c * s
    x = x[np.all(np.isfinite(x), axis=(1, 2))]
    exact = spd2.positive_definite(x)
    quick = np.array([_clearly_positive_definite(m[None]) for m in x])
    assert not np.any(quick & ~exact)
    if scale == 1.0 and cond == 1.0:
        assert quick[exact].mean() > 0.9  # the quick test decides the usual case


def test_check_output_names_the_first_bad_sample():
    x = np.broadcast_to(np.eye(2), (4, 2, 2)).copy()
    assert check_output(x, "Blend") is x
    x[2] = [[1.0, 2.0], [2.0, 1.0]]
    with pytest.raises(ValueError, match="sample 2 of 4"):
        check_output(x, "Blend")
    x[2] = np.nan
    with pytest.raises(ValueError, match="sample 2 of 4"):
        check_output(x, "Blend")
