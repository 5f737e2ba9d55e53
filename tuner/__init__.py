"""tuner: automatic robust controller tuning for uncertain plants, with independent certificates.

The verbs of the command line are functions here (:mod:`tuner.api`), loaded on first use (so
``import tuner`` and the command line stay fast)::

    import tuner
    problem = tuner.load("problems/manipulator.toml")
    record = tuner.design(problem.loop("joint1"), "qft")
    certificate = tuner.verify(problem.loop("joint1"), record)
    scores = tuner.evaluate(problem.loop("joint1"), record)
    result = tuner.bench(problem, ["qft", "reference"])
    print(tuner.table(result.records))
"""

__version__ = "0.1.0"

#: The names of :mod:`tuner.api`, offered here too (its ``__all__``).
API = (
    "TF",
    "Certificate",
    "ClosedLoops",
    "Design",
    "Evaluation",
    "Loop",
    "Problem",
    "Proof",
    "ProofOptions",
    "Scope",
    "SpecError",
    "Status",
    "as_design",
    "bench",
    "certificate_from_dict",
    "compare",
    "design",
    "evaluate",
    "figures",
    "load",
    "loop",
    "methods",
    "record",
    "table",
    "to_control",
    "verify",
    "write_results",
)

__all__ = ["API", "__version__", "api", *API]


def __getattr__(name: str):
    # PEP 562: the API (and python-control, scipy, ... behind it) is imported on first use only.
    if name == "api" or name in API:
        import importlib

        api = importlib.import_module("tuner.api")
        return api if name == "api" else getattr(api, name)
    raise AttributeError(f"module 'tuner' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
