"""Optuna search over the dissertation's space, from a laptop to a cluster."""

import contextlib
import numbers
import os
import shutil
import socket
import tempfile

import numpy as np
from sklearn.base import clone
from sklearn.utils import check_random_state

from ._common import check_param_names, prepare_cv
from ._scoring import resolve_scoring

__all__ = ["dissertation_space", "optuna_search", "OptunaSearchResult"]

_SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")
_JOURNAL_SUFFIXES = (".log", ".journal", ".jsonl")


def _optuna():
    try:
        import optuna
    except ImportError as exc:  # pragma: no cover - exercised without optuna only
        raise ImportError(
            "This needs Optuna: pip install 'sklearn-piesn[optuna]' (or pip install "
            "optuna)."
        ) from exc
    return optuna


def dissertation_space():
    """The continuous search space of the dissertation's Bayesian searches.

    Log-uniform ``ridge`` over the grid's range [1e-7, 1e-2], ``input_scaling``
    and ``feedback_scaling`` over the grid's range [0.05, 0.95], and the two
    parameters the grid kept fixed but the ESP search tuned (sec. 5.3.2):
    ``spectral_radius`` in [0.1, 1.0] and ``leak_rate`` in [0.05, 1.0].
    Add ``bias_scaling`` for plants that need a bias, e.g.
    ``space["bias_scaling"] = optuna.distributions.FloatDistribution(0, 0.5)``.

    Returns
    -------
    param_space : dict of str to optuna.distributions.BaseDistribution
        A fresh dict, usable as ``param_space`` of :func:`optuna_search` or
        ``param_distributions`` of ``optuna_integration.OptunaSearchCV``.

    See Also
    --------
    dissertation_grid : the discrete grid of the dissertation's grid search.

    Examples
    --------
    >>> from sklearn_piesn.model_selection import dissertation_space
    >>> space = dissertation_space()
    >>> sorted(space)
    ['feedback_scaling', 'input_scaling', 'leak_rate', 'ridge', 'spectral_radius']
    >>> space["ridge"].log
    True
    """
    F = _optuna().distributions.FloatDistribution
    return {
        "ridge": F(1e-7, 1e-2, log=True),
        "input_scaling": F(0.05, 0.95),
        "feedback_scaling": F(0.05, 0.95),
        "spectral_radius": F(0.1, 1.0),
        "leak_rate": F(0.05, 1.0),
    }


def _check_space(estimator, param_space):
    optuna = _optuna()
    dists = optuna.distributions
    if not isinstance(param_space, dict) or len(param_space) == 0:
        raise ValueError(
            f"param_space must be a non-empty dict of parameter names to Optuna "
            f"distributions (or lists of choices), got {param_space!r}."
        )
    space = {}
    for name, dist in param_space.items():
        if isinstance(dist, (list, tuple)):
            if len(dist) == 0:
                raise ValueError(f"param_space[{name!r}] is an empty list of choices.")
            dist = dists.CategoricalDistribution(list(dist))
        if not isinstance(dist, dists.BaseDistribution):
            raise ValueError(
                f"param_space[{name!r}] is {dist!r}; give an Optuna distribution, e.g. "
                "optuna.distributions.FloatDistribution(1e-7, 1e-2, log=True), or a "
                "list of choices."
            )
        space[name] = dist
    check_param_names(estimator, list(space), "param_space")
    return space


def _suggest(trial, name, dist):
    d = _optuna().distributions
    if isinstance(dist, d.FloatDistribution):
        return trial.suggest_float(name, dist.low, dist.high, log=dist.log, step=dist.step)
    if isinstance(dist, d.IntDistribution):
        return trial.suggest_int(name, dist.low, dist.high, log=dist.log, step=dist.step)
    if isinstance(dist, d.CategoricalDistribution):
        return trial.suggest_categorical(name, dist.choices)
    raise ValueError(f"Unsupported distribution for {name!r}: {dist!r}.")


def _redact(url):
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def open_storage(storage):
    """Turn ``storage`` into an Optuna storage (None stays None: in memory)."""
    optuna = _optuna()
    if storage is None or isinstance(storage, optuna.storages.BaseStorage):
        return storage
    if not isinstance(storage, (str, os.PathLike)):
        raise ValueError(
            f"storage must be None, a file path, a database URL or an Optuna storage, "
            f"got {storage!r}."
        )
    text = os.fspath(storage)
    low = text.lower()
    if "://" in text:
        url = text
    elif low.endswith(_SQLITE_SUFFIXES) or low.endswith(_JOURNAL_SUFFIXES):
        path = os.path.abspath(os.path.expanduser(text))
        parent = os.path.dirname(path)
        if not os.path.isdir(parent):
            raise ValueError(
                f"storage {text!r} cannot be opened: the folder {parent!r} does not "
                "exist. Create it first or choose another path."
            )
        if low.endswith(_JOURNAL_SUFFIXES):
            from optuna.storages.journal import JournalFileBackend

            try:
                return optuna.storages.JournalStorage(JournalFileBackend(path))
            except Exception as exc:
                raise ValueError(
                    f"storage {text!r} cannot be opened as an Optuna journal file "
                    f"({type(exc).__name__}: {exc})."
                ) from exc
        url = "sqlite:///" + path
    else:
        raise ValueError(
            f"storage={text!r}: cannot tell which storage this is. Give a path ending "
            f"in {'/'.join(_SQLITE_SUFFIXES)} (SQLite), in "
            f"{'/'.join(_JOURNAL_SUFFIXES)} (journal file), or a database URL such as "
            "'postgresql://user:password@host/db'."
        )
    engine_kwargs = None
    if url.startswith("sqlite"):
        # Several local workers may write at once: wait for the lock, do not fail.
        engine_kwargs = {"connect_args": {"timeout": 60}}
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs)
    except Exception as exc:
        hint = ""
        if url.startswith("postgresql"):
            hint = (
                " A PostgreSQL storage needs a driver (pip install psycopg2-binary), a "
                "reachable server and an existing database."
            )
        raise ValueError(
            f"storage {_redact(url)!r} cannot be opened ({type(exc).__name__}: "
            f"{exc}).{hint}"
        ) from exc


class _Objective:
    """Mean CV score of one trial; reports each fold for the pruner."""

    def __init__(self, estimator, U, y, folds, space, fit_params, scorer, error_score):
        self.estimator = estimator
        self.U = U
        self.y = y
        self.folds = folds
        self.space = space
        self.fit_params = fit_params
        self.scorer = scorer
        self.error_score = error_score

    def _score(self, params, train, test):
        est = clone(self.estimator).set_params(**params)
        est.fit(self.U[train], self.y[train], **self.fit_params)
        if self.scorer is None:
            return float(est.score(self.U[test], self.y[test]))
        return float(self.scorer(est, self.U[test], self.y[test]))

    def __call__(self, trial):
        optuna = _optuna()
        params = {name: _suggest(trial, name, dist) for name, dist in self.space.items()}
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        scores = []
        for k, (train, test) in enumerate(self.folds):
            try:
                score = self._score(params, train, test)
            except Exception as exc:
                if isinstance(self.error_score, str):  # "raise"
                    raise
                trial.set_user_attr("error", f"fold {k}: {type(exc).__name__}: {exc}")
                return float(self.error_score)
            scores.append(score)
            trial.set_user_attr("fold_scores", list(scores))
            trial.report(float(np.mean(scores)), step=k)
            # Prune only between folds: a fully evaluated trial is never thrown away.
            if k < len(self.folds) - 1 and trial.should_prune():
                raise optuna.TrialPruned()
        return float(np.mean(scores))


@contextlib.contextmanager
def _quiet(verbose):
    optuna = _optuna()
    old = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.INFO if verbose else optuna.logging.WARNING)
    try:
        yield
    finally:
        optuna.logging.set_verbosity(old)


def _make_pruner(pruner):
    optuna = _optuna()
    if pruner is None or pruner is False:
        return optuna.pruners.NopPruner()
    if isinstance(pruner, str):
        if pruner == "median":
            return optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0)
        raise ValueError(f'pruner must be "median", None or an Optuna pruner, got {pruner!r}.')
    if not isinstance(pruner, optuna.pruners.BasePruner):
        raise ValueError(f'pruner must be "median", None or an Optuna pruner, got {pruner!r}.')
    return pruner


def _make_sampler(sampler, seed):
    optuna = _optuna()
    if sampler is None:
        return optuna.samplers.TPESampler(seed=seed)
    if not isinstance(sampler, optuna.samplers.BaseSampler):
        raise ValueError(f"sampler must be an Optuna sampler or None, got {sampler!r}.")
    return sampler


def _run_worker(storage, study_name, objective, n_trials, timeout, sampler, pruner, verbose):
    """One process of a parallel search: load the shared study and optimize."""
    optuna = _optuna()
    with _quiet(verbose):
        study = optuna.load_study(
            study_name=study_name, storage=open_storage(storage),
            sampler=sampler, pruner=pruner,
        )
        study.optimize(objective, n_trials=n_trials, timeout=timeout)
    return os.getpid()


class OptunaSearchResult:
    """What :func:`optuna_search` returns.

    Attributes
    ----------
    best_estimator : estimator or None
        The estimator with ``best_params`` refit on all the data (None when
        ``refit=False``).
    best_params : dict
        Parameters of the best completed trial of the study.
    best_score : float
        Its mean validation score (free-run R^2 by default).
    best_trial : optuna.trial.FrozenTrial
        The best trial (``user_attrs`` hold ``fold_scores`` and ``worker``).
    study : optuna.study.Study
        The whole study, every worker's trials included.
    cv : cross-validation splitter
        The checked splitter that was used.

    Examples
    --------
    See :func:`optuna_search`.
    """

    def __init__(self, best_estimator, study, cv):
        self.best_estimator = best_estimator
        self.study = study
        self.best_trial = study.best_trial
        self.best_params = dict(study.best_params)
        self.best_score = float(study.best_value)
        self.cv = cv

    def _count(self, state):
        return sum(t.state == state for t in self.study.trials)

    @property
    def n_trials(self):
        """Number of completed trials in the study."""
        return self._count(_optuna().trial.TrialState.COMPLETE)

    @property
    def n_pruned(self):
        """Number of pruned trials in the study."""
        return self._count(_optuna().trial.TrialState.PRUNED)

    def __repr__(self):
        return (
            f"OptunaSearchResult(best_score={self.best_score:.4g}, "
            f"best_params={self.best_params}, n_trials={self.n_trials}, "
            f"n_pruned={self.n_pruned})"
        )


def _check_positive_int(value, name, allow_none=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}.")
    return int(value)


def optuna_search(
    estimator,
    U,
    y,
    *,
    param_space=None,
    n_trials=50,
    cv=None,
    scoring=None,
    storage=None,
    study_name=None,
    pruner="median",
    sampler=None,
    n_jobs=1,
    timeout=None,
    random_state=None,
    fit_params=None,
    refit=True,
    error_score=np.nan,
    verbose=False,
):
    """Bayesian hyperparameter search with Optuna on one sequence, in time order.

    Runs an Optuna study (TPE sampler by default) that maximises the mean
    validation score over the folds of ``cv``; every fold is a free run over
    its validation block continuing from the measured rows before it.  After
    each fold the running mean is reported to the study, so a pruner can stop
    a hopeless trial between folds (with a single split there is nothing to
    prune).  The best parameters are refit on all of ``U, y``.

    The same call scales from one process to many machines through
    ``storage``: in memory by default; an SQLite or journal file when a path
    is given, so that several processes (``n_jobs`` or separate commands) on
    one machine share the study; a database URL (PostgreSQL, MySQL) so that
    workers on many machines share it.  Every worker runs the same call with
    the same ``storage`` and ``study_name``; each adds its ``n_trials``.

    Parameters
    ----------
    estimator : ESNRegressor or PhysicsInformedESNRegressor
        The estimator to tune.
    U : array-like of shape (n_steps, n_inputs)
        One input sequence: training rows followed by validation rows.
    y : array-like of shape (n_steps,) or (n_steps, n_outputs)
        The measured outputs of the same steps.
    param_space : dict, default=None
        Parameter name to an ``optuna.distributions`` object, or to a list of
        choices; None uses :func:`dissertation_space`.
    n_trials : int, default=50
        Trials this call runs (split over ``n_jobs`` processes).
    cv : splitter, default=None
        None: ``ContiguousSplit(history=estimator.washout)``.  Checked by
        :func:`check_time_cv`.
    scoring : None, str or callable, default=None
        As in :func:`grid_search`; None is the estimator's free-run R^2.
    storage : None, str, path or optuna storage, default=None
        None: in memory.  A path ending in ``.db``/``.sqlite``/``.sqlite3``:
        an SQLite file.  A path ending in ``.log``/``.journal``/``.jsonl``: an
        Optuna journal file (safe for many local processes, no server).  A
        URL such as ``"postgresql://user:pw@host/db"``: passed to Optuna as
        is.  Or any ``optuna.storages.BaseStorage``.
    study_name : str or None, default=None
        Name of the study in the storage; an existing study of that name is
        continued.  Needed for several workers to share one study.
    pruner : "median", None or optuna.pruners.BasePruner, default="median"
        "median" is ``MedianPruner(n_startup_trials=5)`` on the running mean
        of the fold scores.  Only folds with more to come are pruned, so a
        fully evaluated trial always completes.
    sampler : optuna.samplers.BaseSampler or None, default=None
        None: ``TPESampler(seed=random_state)``.
    n_jobs : int, default=1
        Worker processes on this machine.  With ``n_jobs > 1`` and no
        ``storage`` the workers share a temporary journal file and the study
        is copied into memory at the end.
    timeout : float or None, default=None
        Stop each worker after this many seconds.
    random_state : int, RandomState instance or None, default=None
        Seeds the default sampler (worker ``k`` of ``n_jobs`` gets seed
        ``random_state + k``).  Give each separately started worker its own
        seed, or they propose the same first trials.  Parallel searches are
        not bit-for-bit reproducible.
    fit_params : dict or None, default=None
        Extra arguments of ``fit``, passed untouched to every fit, e.g.
        ``{"u_colloc": [U_f]}``.
    refit : bool, default=True
        Refit the best parameters on all of ``U, y``.
    error_score : "raise" or float, default=np.nan
        Value of a trial whose fit or free run fails; NaN marks it failed
        (the error is kept in its ``user_attrs["error"]``).
    verbose : bool, default=False
        Let Optuna log every trial.

    Returns
    -------
    result : OptunaSearchResult
        ``best_estimator``, ``best_params``, ``best_score``, ``best_trial``,
        ``study``, ``cv``.

    Raises
    ------
    ValueError
        For a parameter the estimator does not have, an empty space, a
        storage that cannot be opened, or a ``cv`` that breaks time order.
    RuntimeError
        When no trial of the study completed.

    See Also
    --------
    grid_search : exhaustive search over :func:`dissertation_grid`.
    optuna_integration.OptunaSearchCV : Optuna's own scikit-learn wrapper,
        which also works with these estimators.

    Examples
    --------
    >>> import numpy as np
    >>> from optuna.distributions import FloatDistribution
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.model_selection import ContiguousSplit, optuna_search
    >>> rng = np.random.default_rng(0)
    >>> U = np.repeat(rng.uniform(0, 1, 40), 20)[:, None]
    >>> Y = np.zeros(len(U))
    >>> for n in range(len(U) - 1):
    ...     Y[n + 1] = 0.9 * Y[n] + 0.1 * U[n, 0]
    >>> result = optuna_search(
    ...     ESNRegressor(n_reservoir=30, washout=20, random_state=0), U, Y,
    ...     param_space={"ridge": FloatDistribution(1e-7, 1e-2, log=True)},
    ...     n_trials=5, cv=ContiguousSplit(500, 300, history=20), random_state=0)
    >>> result.n_trials, bool(result.best_score > 0.9)
    (5, True)
    """
    optuna = _optuna()
    space = _check_space(estimator, dissertation_space() if param_space is None else param_space)
    n_trials = _check_positive_int(n_trials, "n_trials")
    n_jobs = _check_positive_int(n_jobs, "n_jobs")
    if isinstance(error_score, str) and error_score != "raise":
        raise ValueError(f'error_score must be "raise" or a number, got {error_score!r}.')
    cv = prepare_cv(cv, estimator, U)
    U_arr = np.asarray(U)
    y_arr = np.asarray(y)
    folds = [(np.asarray(tr), np.asarray(te)) for tr, te in cv.split(U_arr, y_arr)]
    objective = _Objective(
        estimator, U_arr, y_arr, folds, space, dict(fit_params or {}),
        resolve_scoring(scoring), error_score,
    )
    pruner = _make_pruner(pruner)
    if random_state is None or isinstance(random_state, numbers.Integral):
        seed = None if random_state is None else int(random_state)
    else:
        seed = int(check_random_state(random_state).randint(0, 2**31 - 1))
    n_jobs = min(n_jobs, n_trials)

    tmpdir = None
    spec = storage
    if n_jobs > 1 and storage is None:
        tmpdir = tempfile.mkdtemp(prefix="piesn-optuna-")
        spec = os.path.join(tmpdir, "study.journal")
    elif n_jobs > 1 and isinstance(storage, optuna.storages.InMemoryStorage):
        raise ValueError(
            "An in-memory storage cannot be shared by n_jobs > 1 processes; pass "
            "storage=None (a temporary journal file is used), a file path or a URL."
        )
    try:
        opened = open_storage(spec)
        with _quiet(verbose):
            study = optuna.create_study(
                storage=opened, study_name=study_name, direction="maximize",
                sampler=_make_sampler(sampler, seed), pruner=pruner,
                load_if_exists=study_name is not None,
            )
            if n_jobs == 1:
                study.optimize(objective, n_trials=n_trials, timeout=timeout)
            else:
                from joblib import Parallel, delayed

                shares = [n_trials // n_jobs + (k < n_trials % n_jobs) for k in range(n_jobs)]
                worker_spec = spec if isinstance(spec, (str, os.PathLike)) else opened
                Parallel(n_jobs=n_jobs)(
                    delayed(_run_worker)(
                        worker_spec, study.study_name, objective, share, timeout,
                        _make_sampler(sampler, None if seed is None else seed + k),
                        pruner, verbose,
                    )
                    for k, share in enumerate(shares)
                )
                if tmpdir is not None:
                    memory = optuna.storages.InMemoryStorage()
                    optuna.copy_study(
                        from_study_name=study.study_name, from_storage=opened,
                        to_storage=memory,
                    )
                    opened = memory
                study = optuna.load_study(
                    study_name=study.study_name, storage=opened,
                    sampler=_make_sampler(sampler, seed), pruner=pruner,
                )
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        errors = sorted({t.user_attrs.get("error", str(t.state)) for t in study.trials})
        raise RuntimeError(
            f"No trial of study {study.study_name!r} completed. Errors: "
            f"{'; '.join(errors[:3]) or 'none recorded'}. Narrow the search space "
            "(e.g. smaller feedback_scaling, larger ridge) or pass error_score='raise' "
            "to see the traceback."
        )
    best_estimator = None
    if refit:
        best_params = dict(study.best_params)
        check_param_names(
            estimator, list(best_params), f"the best trial of study {study.study_name!r}"
        )
        best_estimator = clone(estimator).set_params(**best_params)
        best_estimator.fit(U, y, **(fit_params or {}))
    return OptunaSearchResult(best_estimator, study, cv)
