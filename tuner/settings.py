"""The one home of tuner's numeric defaults: tolerances, grid sizes, seeds and solver options.

Nothing else in the package writes these numbers as literals; change them here (or pass them as
options) and every module follows.
"""

from __future__ import annotations

# --- Expressions -------------------------------------------------------------------------------
#: Longest expression text accepted (characters); longer input is rejected, not parsed.
EXPR_MAX_LENGTH = 2000
#: Largest |n| in ``x^n`` / ``x**n``.
EXPR_MAX_EXPONENT = 24
#: Largest polynomial degree an expression may reach (numerator or denominator).
EXPR_MAX_DEGREE = 40
#: Relative size below which a leading coefficient counts as zero (degree drop).
COEFF_ZERO_RTOL = 1e-12

# --- Dead time -------------------------------------------------------------------------------
#: Order of the Padé approximant that stands in for exp(-tau*s) in poles and step responses.
PADE_ORDER = 8

# --- Plant sampling --------------------------------------------------------------------------
#: Points along every edge of the parameter box (corners included) in dense sample sets.
EDGE_POINTS = 11
#: Default points per axis of a parameter grid.
GRID_POINTS = 5

# --- Certificate (tuner verify) --------------------------------------------------------------
#: Points of the dense verification grid (log-spaced).
VERIFY_FREQ_POINTS = 4000
#: Decades the verification grid extends below the lowest and above the highest crossover.
VERIFY_DECADES_AROUND_CROSSOVER = 3.0
#: The grid's lowest point times this is checked too, standing in for the w -> 0 limit.
VERIFY_DC_FACTOR = 1e-6
#: Random plants drawn for verification, on top of corners and edges.
VERIFY_RANDOM_SAMPLES = 600
#: Seed of the verification draw; distinct from every design seed so samples are fresh.
VERIFY_SEED = 20260917
#: Local maxima of each spec's violation curve refined between grid points.
VERIFY_REFINE_PEAKS = 12
#: Golden-section iterations per refined peak (each shrinks the bracket by 0.618).
VERIFY_REFINE_ITERATIONS = 40
#: A closed-loop pole counts as stable when Re(p) < -STABILITY_RTOL * max(1, |p|).
STABILITY_RTOL = 1e-9
#: Margin (dB) a spec may miss by and still pass: numerical noise, not engineering slack.
SPEC_TOL_DB = 1e-6

# --- Time-domain scoring ---------------------------------------------------------------------
#: Points of the uniform time grid on [0, horizon] (exact samples of the step response).
STEP_POINTS = 2001
#: Plants scored per vectorised chunk (bounds memory: chunk x points x outputs doubles).
STEP_CHUNK = 128
#: Settling band as a fraction of the final value (2 % settling time).
SETTLING_BAND = 0.02
#: 1-norm a matrix is brought below (by halving its time step) before its exponential is summed as
#: a Taylor series; the halvings are undone by exact doubling. Smaller costs more doublings, larger
#: a longer series (the degree is chosen from this bound to reach double precision).
STEP_EXPM_NORM = 0.5
#: Matrix exponentials per vectorised batch in exact sampling at arbitrary times (bounds memory).
STEP_EXPM_BATCH = 16384
#: Default horizon (s) when a loop does not set one.
DEFAULT_HORIZON = 10.0
#: Random plants scored per loop (besides the corners) when a loop does not set it.
EVALUATE_RANDOM_SAMPLES = 200
#: Seed of the evaluation draw.
EVALUATE_SEED = 7
