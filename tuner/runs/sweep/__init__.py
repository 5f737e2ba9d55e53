"""Hyperparameter sweeps (``tuner sweep SPACE.toml``): an optuna study over design choices.

A space file (TOML) names one loop of one problem, the design method, the objectives and the
search space::

    problem = "../manipulator.toml"
    loop = "joint1"
    method = "qft"
    [fixed]                        # values every trial takes (addressed as in [space])
    "options.descend" = false
    "qft.objective.hf-gain" = 1.0
    [objectives]                   # quantities of the benchmark record -> direction
    itae = "minimize"
    peak_effort = "minimize"
    [space."qft.controller"]       # a key of the loop's table in the problem file ...
    choices = ["pid", "pid-filter"]
    [space."qft.objective.crossover"]
    float = [0.01, 1.0]
    log = true
    [space."options.starts"]       # ... or, prefixed "options.", an option of the designer
    int = [1, 4]

- :mod:`~tuner.runs.sweep.space`: the space file read and checked (every option value against
  the method's typed options, every override against the problem);
- :mod:`~tuner.runs.sweep.trials`: one trial designed and scored, the workers that run trials on
  a shared study, the bookkeeping of killed trials;
- :mod:`~tuner.runs.sweep.study`: the optuna storage, sampler and study;
- :mod:`~tuner.runs.sweep.report`: the trials as rows, the best ones, the study's summary and
  report files, and the data of its figures (drawn by the caller).

Only certified designs (in the design's own scope) are feasible: an uncertified one keeps its
true scores and is marked infeasible through optuna's constraints (the worst margin's shortfall
in dB). A swept (or fixed) spec level makes that certificate judge the trial's own level, so
every design is also certified against the problem file as written (``as_written``; the report
says which best designs pass it). A trial whose designer raises or whose solver fails is a
failed trial with the reason in its ``failure`` attribute; the sweep goes on. optuna is imported
only when a study is opened.
"""
