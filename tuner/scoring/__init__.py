"""Time-domain scoring: exact unit-step responses of many closed loops at once, and indices.

- :mod:`~tuner.scoring.step`: the engine (ISE, IAE, ITAE, overshoot, settling time, peak effort
  of N loops over one shared denominator each);
- :mod:`~tuner.scoring.family`: a design over samples of a loop's plant family (corners and
  seeded random plants).
"""

from tuner.scoring.family import (
    ERRORS,
    PAPER_ERROR,
    ClosedLoop,
    Evaluation,
    Scores,
    closed_loop,
    evaluate,
    score,
)
from tuner.scoring.step import StepIndices, step_indices, step_responses

__all__ = [
    "ERRORS",
    "PAPER_ERROR",
    "ClosedLoop",
    "Evaluation",
    "Scores",
    "StepIndices",
    "closed_loop",
    "evaluate",
    "score",
    "step_indices",
    "step_responses",
]
