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
#: Local worst points that miss a spec, reported per spec (where a designer should look).
VERIFY_REPORT_VIOLATIONS = 8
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

# --- QFT designer ----------------------------------------------------------------------------
#: Design frequencies span this many decades below and above the reference frequency (the
#: highest finite spec band edge), at QFT_POINTS_PER_DECADE.
QFT_DECADES_BELOW = 2.0
QFT_DECADES_ABOVE = 0.5
QFT_POINTS_PER_DECADE = 8
#: Frequencies the exchange may add, relative to the reference frequency (below this, the
#: design constraints differ from their DC limits only at rounding level).
QFT_EXCHANGE_RANGE = (1e-6, 1e3)
#: Each violation joins the design set with these neighbours (factors on its frequency).
QFT_EXCHANGE_CLUSTER = (0.9, 0.97, 1.0, 1.03, 1.1)
#: Template samples: nominal, corners and this many points along every edge of the box (where a
#: template's boundary lies); the exchange adds interior plants where the certificate finds them.
QFT_TEMPLATE_EDGE_POINTS = 4
#: Every design constraint is tightened by this margin (dB), so that the certificate, which
#: checks between design frequencies and on fresh plants, is not failed by interpolation alone.
QFT_MARGIN_DB = 0.02
#: Seeded multi-start: number of initial points and the seed of their draw.
QFT_STARTS = 6
QFT_SEED = 11
#: Log-normal spread of the initial points around the loop-shaping guess.
QFT_START_SPREAD = 1.0
#: Certificate-driven exchange rounds (solve, certify, add the violations) at most.
QFT_EXCHANGE_ROUNDS = 12
#: Descent after the first certified design: ask for one better by this factor (0.7: 30 % less
#: objective, e.g. Kd), halving the step (in log) whenever the certificate refuses, until the
#: step is below the resolution, in at most this many attempts of at most this many rounds.
QFT_DESCENT_FACTOR = 0.7
QFT_DESCENT_RESOLUTION = 0.02
QFT_DESCENT_STEPS = 8
#: The descent's first, long step (a factor on the objective).
QFT_DESCENT_FIRST = 1e-3
QFT_DESCENT_ROUNDS = 3
#: Starting points of each descent attempt: the best design so far and the first seeded ones.
QFT_DESCENT_STARTS = 3
#: Box on every controller/prefilter coefficient variable (they are optimised as logarithms).
QFT_VALUE_RANGE = (1e-6, 1e6)
#: Damping range of a second-order prefilter.
QFT_DAMPING_RANGE = (0.3, 5.0)
#: IPOPT options for every QFT solve.
QFT_IPOPT = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.max_iter": 300,
    "ipopt.max_cpu_time": 2.0,
    "ipopt.tol": 1e-8,
    "ipopt.acceptable_tol": 1e-6,
    "print_time": False,
}
#: IPOPT options of the descent's capped NLPs (often infeasible: fail fast).
QFT_IPOPT_DESCENT = {**QFT_IPOPT, "ipopt.max_iter": 80, "ipopt.max_cpu_time": 0.5}

# --- QFT templates and bounds (tuner.freq.templates, tuner.freq.bounds) -----------------------
#: Template samples: a box grid with this many points per uncertain axis (fills the template).
TEMPLATE_GRID_POINTS = 7
#: Template samples: points along every edge of the box (where a template's boundary lies).
TEMPLATE_EDGE_POINTS = 21
#: Phase step (degrees) of the bound grid on [-360, 0], both ends included.
BOUND_PHASE_STEP_DEG = 1.0
#: Tracking bounds: the widest range of nominal-loop magnitudes scanned (dB) and the scan step.
#: The scan is narrowed to where the answer is not proven analytically; where it is not, a point
#: forbidden at the lowest (highest) magnitude is taken as forbidden below (above) it.
BOUND_SCAN_MIN_DB = -60.0
BOUND_SCAN_MAX_DB = 100.0
BOUND_SCAN_STEP_DB = 0.5
#: Tracking bounds: width (dB) below which a magnitude interval the refinement between scan
#: points cannot certify allowed is taken as forbidden (how far outside its true edge a bound
#: may lie).
BOUND_RESOLUTION_DB = 1e-4
#: Tracking bounds: most magnitude intervals the refinement keeps open at once; beyond it every
#: open interval is taken as forbidden (bounds memory and time in degenerate cases).
BOUND_WORKLIST_MAX = 400_000
#: Largest (template points x phases x magnitudes) block evaluated at once in a scan (memory).
BOUND_SCAN_BLOCK = 2_000_000

# --- Plots (tuner.plot) ----------------------------------------------------------------------
#: Resolution of every written PNG (dots per inch) and the figure size (inches).
PLOT_DPI = 110
PLOT_SIZE = (8.0, 5.5)
#: Frequencies of the validation curves, spanning decades around the family's crossovers, and
#: the coarse grid (low, high rad/s, points) that locates those crossovers.
PLOT_FREQ_POINTS = 600
PLOT_DECADES_AROUND_CROSSOVER = 2.0
PLOT_COARSE_GRID = (1e-5, 1e6, 551)
#: Random plants drawn for the validation curves (besides nominal, corners and edges), and seed.
PLOT_RANDOM_SAMPLES = 40
PLOT_SEED = 5
#: Time points of the plotted step responses.
PLOT_STEP_POINTS = 401
#: Design frequencies of the figures when neither the design nor the problem names them: this
#: many, log-spaced from decades below to decades above the nominal loop's crossover.
PLOT_DESIGN_POINTS = 8
PLOT_DESIGN_DECADES = (2.0, 1.0)
