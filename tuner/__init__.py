"""tuner: automatic robust controller tuning for uncertain plants, with independent certificates.

The public API lives in :mod:`tuner.api`; its names that do not clash with a submodule are also
here, loaded on first use (so ``import tuner`` and the command line stay fast)::

    import tuner
    problem = tuner.load("problems/manipulator.toml")
    record = tuner.design(problem.loop("joint1"), "qft")

``tuner.verify``, ``tuner.evaluate`` and ``tuner.bench`` are the modules behind the command line;
their API functions are ``tuner.api.verify``, ``tuner.api.evaluate`` and ``tuner.api.bench``.
"""

__version__ = "0.1.0"

#: Names of :mod:`tuner.api` offered here (the rest of its ``__all__`` names a submodule).
_API_NAMES = (
    "TF",
    "Certificate",
    "ClosedLoops",
    "Design",
    "Evaluation",
    "Loop",
    "Problem",
    "SpecError",
    "as_design",
    "certificate_from_dict",
    "design",
    "load",
    "loop",
    "methods",
    "record",
    "table",
    "to_control",
    "write_results",
)

__all__ = ["__version__", "api", *_API_NAMES]


def __getattr__(name: str):
    # PEP 562: the API (and python-control, cvxpy, ... behind it) is imported on first use only.
    if name == "api" or name in _API_NAMES:
        import importlib

        api = importlib.import_module("tuner.api")
        return api if name == "api" else getattr(api, name)
    raise AttributeError(f"module 'tuner' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
