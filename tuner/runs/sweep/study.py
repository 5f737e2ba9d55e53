"""A sweep's optuna study: its storage, sampler, and the attributes its trials carry.

Storage: a SQLite file in the output folder by default (:func:`default_storage`), or any optuna
RDB URL (PostgreSQL to share one study among machines), with optuna's heartbeat on, so that a
trial whose process was killed is failed once it has been silent for ``settings.SWEEP_GRACE``
seconds. A study records the space it was made from: a resume from another space is refused.
optuna (and sqlalchemy) are imported only when a study is opened.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tuner import settings
from tuner.errors import SpecError
from tuner.runs.sweep.space import Space

if TYPE_CHECKING:
    import optuna

#: The database file of the default storage, inside the output folder.
DATABASE = "study.db"
#: Trial attributes a sweep writes: why a trial failed, what it found (see
#: :func:`tuner.runs.sweep.trials.evaluate`), which worker ran it (host, pid, index).
FAILURE, RESULT, WORKER = "failure", "result", "worker"
#: Study attributes: the space file it was made from (canonical JSON), its objectives' names.
SPACE, OBJECTIVES = "space", "objectives"


def default_storage(out: str | Path) -> str:
    """The SQLite URL of the study file in the output folder (a relative folder stays relative,
    to the working folder of every process of the sweep)."""
    return f"sqlite:///{Path(out) / DATABASE}"


def storage(url: str) -> optuna.storages.RDBStorage:
    """The RDB storage at ``url``, with the heartbeat that fails killed trials.

    Raises
    ------
    SpecError
        If it cannot be opened (a bad URL, a missing driver, a server down).
    """
    import optuna

    engine: dict[str, Any] = {}
    if url.startswith("sqlite"):
        database = sqlite_file(url)
        if database is not None:
            database.parent.mkdir(parents=True, exist_ok=True)
        engine["connect_args"] = {"timeout": settings.SWEEP_SQLITE_TIMEOUT}
    else:
        engine["pool_pre_ping"] = True
    try:
        with warnings.catch_warnings():
            # The heartbeat is "experimental" in optuna; it is what fails killed trials.
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(
                url,
                engine_kwargs=engine,
                heartbeat_interval=settings.SWEEP_HEARTBEAT,
                grace_period=settings.SWEEP_GRACE,
            )
    except Exception as exc:  # sqlalchemy: bad URL, missing driver, server down
        raise SpecError(
            f"cannot open the storage ({type(exc).__name__}: {exc})",
            key="--storage",
            got=redact(url),
        ) from None


def sqlite_file(url: str) -> Path | None:
    """The database file of a SQLite URL (None for another database, an in-memory one, or a
    URL that does not parse: opening it says what is wrong)."""
    from sqlalchemy.engine import make_url

    try:
        parsed = make_url(url)
    except Exception:
        return None
    if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
        return None
    return Path(parsed.database)


def redact(url: str) -> str:
    """``url`` with any password hidden."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return "<unparseable URL>"


def sampler(space: Space, seed: int) -> optuna.samplers.BaseSampler:
    """The space's sampler (seeded TPE, multivariate, or NSGA-II), seeded with ``seed``."""
    import optuna

    if space.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(population_size=settings.SWEEP_POPULATION, seed=seed)
    return optuna.samplers.TPESampler(
        n_startup_trials=settings.SWEEP_STARTUP_TRIALS, seed=seed, multivariate=True
    )


def open_study(space: Space, url: str, *, seed: int | None = None) -> optuna.Study:
    """Create the study or load it (a re-run resumes); one made from another space is refused.

    ``seed`` seeds the sampler (default: the space's).

    Raises
    ------
    SpecError
        For a bad storage, or a study of that name made with other objectives or from another
        space file.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=space.name,
        storage=storage(url),
        directions=space.directions,
        sampler=sampler(space, space.sampler_seed if seed is None else seed),
        load_if_exists=True,
    )
    if [d.name.lower() for d in study.directions] != space.directions:
        raise SpecError(
            f"study {space.name!r} exists with other objectives",
            expected=str(space.directions),
            got=[d.name.lower() for d in study.directions],
        )
    made_from = study.user_attrs.get(SPACE)
    if made_from is None:
        study.set_user_attr(SPACE, space.identity)
        study.set_user_attr(OBJECTIVES, space.objective_names)
    elif made_from != space.identity:
        raise SpecError(
            f"study {space.name!r} in this storage was made from a different space file",
            source=space.source,
            expected="the same space file to resume, or another name",
        )
    if study.metric_names != space.objective_names:  # a new study, or one made before they were
        name_metrics(study, space.objective_names)
    return study


def name_metrics(study: optuna.Study, names: list[str]) -> None:
    """Name the study's objectives in optuna's own terms (``metric_names``), so that optuna's
    tools (optuna-dashboard, ``trials_dataframe``, the plots) label them by name."""
    import optuna

    with warnings.catch_warnings():
        # set_metric_names is "experimental" in optuna; the names are only labels.
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.set_metric_names(names)


def load_study(name: str, url: str) -> optuna.Study:
    """An existing study (for ``tuner sweep show`` and the report). A read: a SQLite file that
    does not exist is an error, not created empty.

    Raises
    ------
    SpecError
        For a bad storage, a SQLite file that does not exist (saying how to make it), or no
        study of that name in it (naming the ones there).
    """
    import optuna

    database = sqlite_file(url)
    if database is not None and not database.exists():
        raise SpecError(
            f"no sweep storage: {database} does not exist (a sweep makes it: tuner sweep "
            f"SPACE.toml --out {database.parent}; make sweeps makes results/sweep)",
            got=redact(url),
        )
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        return optuna.load_study(study_name=name, storage=storage(url))
    except KeyError:
        names = [s.study_name for s in optuna.get_all_study_summaries(storage(url))]
        raise SpecError(
            f"no study {name!r} in the storage", got=redact(url), expected=f"one of {names}"
        ) from None


def objectives(study: optuna.Study) -> list[str]:
    """The study's objective names (its ``metric_names``, or ``value0``, ... for a study made
    elsewhere without them)."""
    found = study.user_attrs.get(OBJECTIVES) or study.metric_names
    return found or [f"value{i}" for i in range(len(study.directions))]


def directions(study: optuna.Study) -> list[str]:
    """``minimize`` / ``maximize`` of each objective, in order."""
    return [d.name.lower() for d in study.directions]


def best(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """The feasible (certified) Pareto-optimal trials (one objective: the best one), by number."""
    return sorted(study.best_trials, key=lambda t: t.number)
