"""The figures, written as PNG files: they draw the data they are handed and compute nothing.

Each drawing function takes data of :mod:`tuner.report.figures.data` (computed by
:mod:`tuner.harness.figures`) and a path, and returns the written path(s); one function per
module writes a whole set into a folder:

- :mod:`~tuner.report.figures.qft`: a loop-shaping design's Nichols templates and bounds,
  validation and step responses (``loop_shaping``);
- :mod:`~tuner.report.figures.hinf`: a mixed-sensitivity design's weighted closed loops and step
  responses (``mixed_sensitivity``);
- :mod:`~tuner.report.figures.bench`: a benchmark's method steps and summary bars
  (``benchmark``);
- :mod:`~tuner.report.figures.sweep`: a sweep's history and Pareto front (``sweep``);
- :mod:`~tuner.report.figures.robot`: a robot validation case (``robot_case``).

matplotlib is imported only when a figure is drawn (:mod:`~tuner.report.figures.base`), so
importing these modules stays cheap; every file is written atomically.
"""
