"""The figures, written as PNG files: they draw the data they are handed and compute nothing.

Each drawing function takes data of :mod:`tuner.report.figures.data` (computed by
:mod:`tuner.harness.figures`) and a path, and returns the written path(s); one function per
module writes a whole set into a folder:

- :mod:`~tuner.report.figures.qft`: a loop-shaping design's Nichols templates and bounds,
  validation and step responses, with Bode and Nyquist (``loop_shaping``);
- :mod:`~tuner.report.figures.hinf`: a mixed-sensitivity design's weighted closed loops and step
  responses, with Bode and Nyquist (``mixed_sensitivity``);
- :mod:`~tuner.report.figures.loops`: Bode of ``L``, ``S``, ``T`` and Nyquist of designs over a
  plant family (``bode``, ``nyquist``; data in :mod:`~tuner.report.figures.data_loops`);
- :mod:`~tuner.report.figures.bench`: a benchmark's method steps, Bode and Nyquist, and summary
  bars marked with each design's verdict (``benchmark``);
- :mod:`~tuner.report.figures.sweep`: a sweep's history and Pareto front (``sweep``);
- :mod:`~tuner.report.figures.robot`: a robot validation case (``robot_case``).

matplotlib is imported only when a figure is drawn (:mod:`~tuner.report.figures.base`), so
importing these modules stays cheap; every file is written atomically.
"""
