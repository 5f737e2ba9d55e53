"""Step scores of a loop's plant family (tuner.scoring.evaluate) on a plant free of parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tuner import api


def test_a_plant_free_of_parameters_is_scored_at_every_sample():
    # Found by the fuzz run (issue 21): `tuner evaluate` on `plant = "1/(s + 1)"` gave an
    # IndexError, the plant's one row against the samples' 200. By hand, with C = 1:
    # y = 1/(s + 2) r, so y(t) = (1 - exp(-2t))/2, no overshoot; u = r - y = (1 + exp(-2t))/2
    # peaks at u(0) = 1; |y - 1/2| <= 0.02 * 1/2 from t = ln(50)/2 on.
    loop = api.loop("fixed", plant="1/(s + 1)", qft={"stability": 1.3})
    scores = api.evaluate(loop, {"controller": {"num": [1.0], "den": [1.0]}}, random=3)
    for part in (scores.corners, scores.random):
        assert part.stable.all() and part.stable.shape == (len(part.samples),)
        indices = part.indices
        np.testing.assert_allclose(indices.overshoot, 0.0, atol=1e-9)
        np.testing.assert_allclose(indices.peak_effort, 1.0, rtol=1e-9)
        np.testing.assert_allclose(indices.settling_time, math.log(50) / 2, rtol=2e-3)
    assert len(scores.random.samples) == 3


@pytest.mark.parametrize("random", [0, 1, 5])
@pytest.mark.parametrize("parameters", [{}, {"K": [1.0, 2.0]}])
def test_the_sample_count_is_kept(random, parameters):
    # No random plants (`[evaluate] samples = 0`, documented as valid) gave a ValueError in the
    # plant's evaluation on no samples (issue 21's fuzz run); a fixed plant, an IndexError.
    plant = "K/(s*(s + 1))" if parameters else "2/(s*(s + 1))"
    loop = api.loop("fixed", plant=plant, parameters=parameters, qft={"stability": 1.3})
    scores = api.evaluate(loop, {"controller": {"num": [0.5], "den": [1.0]}}, random=random)
    assert len(scores.random.samples) == scores.random.indices.iae.size == random
