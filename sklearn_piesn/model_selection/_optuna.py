"""Optuna's ``OptunaSearchCV`` in time order, from one process to many machines.

Optuna runs the study (sampler, trial loop, storage) and ``OptunaSearchCV``
cross-validates each trial; what this module adds is the time-ordered
default split, the checks before the first fit, the storage by name, and
worker *processes* sharing one study (``OptunaSearchCV`` runs threads,
which a free run, a Python loop, cannot use).
"""

import contextlib
import copy
import numbers
import os
import shutil
import tempfile
import warnings

import numpy as np
from sklearn.base import clone
from sklearn.utils import check_random_state

from ._common import check_param_names, prepare_cv, probed_refit, searched_washouts
from ._scoring import resolve_scoring
from ._spaces import dissertation_space
from ._storage import import_optuna, open_storage

__all__ = ["optuna_search"]


def _check_space(estimator, param_space):
    """Distributions by name; a list or tuple of values is a choice among them."""
    dists = import_optuna().distributions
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


def _check_positive_int(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}.")
    return int(value)


@contextlib.contextmanager
def _known_warnings():
    """Hide the warnings ``OptunaSearchCV`` gives on every use here."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="OptunaSearchCV is experimental")
        # With one split (ContiguousSplit) it cannot feed Optuna's terminator.
        warnings.filterwarnings("ignore", message="Failed to report cross validation scores")
        # It feeds the terminator through a module Optuna has deprecated.
        warnings.filterwarnings("ignore", message="`optuna.terminator` module has been",
                                category=FutureWarning)
        # Its mean and std of a failed trial's all-NaN fold scores.
        warnings.filterwarnings("ignore", message="Mean of empty slice", category=RuntimeWarning)
        warnings.filterwarnings("ignore", message="Degrees of freedom <= 0",
                                category=RuntimeWarning)
        yield


def _search(estimator, space, *, cv, scoring, n_trials, timeout, refit, error_score,
            study, verbose):
    from ._optuna_cv import ProbedOptunaSearchCV

    with _known_warnings():
        return ProbedOptunaSearchCV(
            estimator, space, cv=cv, scoring=scoring, n_trials=n_trials, timeout=timeout,
            refit=refit, error_score=error_score, study=study, n_jobs=1, verbose=verbose,
        )


def _run_worker(search, storage, study_name, sampler, U, y, fit_params):
    """One process of a parallel search: load the shared study and add trials to it."""
    optuna = import_optuna()
    study = optuna.load_study(study_name=study_name, storage=open_storage(storage),
                              sampler=sampler)
    with _known_warnings():
        search.set_params(study=study).fit(U, y, **fit_params)


def _worker_samplers(sampler, seed, n_jobs):
    """A sampler per worker: TPE with seeds ``seed + k``, or reseeded copies."""
    optuna = import_optuna()
    if sampler is None:
        return [optuna.samplers.TPESampler(seed=None if seed is None else seed + k)
                for k in range(n_jobs)]
    samplers = [copy.deepcopy(sampler) for _ in range(n_jobs)]
    for each in samplers:
        # As Optuna does for its own threads: each worker draws its own numbers.
        # A GridSampler still follows its one shuffled grid (trial k takes point k).
        each.reseed_rng()
    return samplers


def _check_stored_trials(estimator, study):
    """A continued study may hold parameters the estimator lacks: say so before any fit.

    (``OptunaSearchCV`` would log the error of its refit and refit the defaults.)
    """
    names = sorted({name for t in study.trials for name in t.params})
    if names:
        check_param_names(estimator, names, f"study {study.study_name!r} in the storage")


def _raise_if_nothing_completed(study):
    optuna = import_optuna()
    states = [t.state for t in study.trials]
    if optuna.trial.TrialState.COMPLETE not in states:
        raise RuntimeError(
            f"No trial of study {study.study_name!r} completed ({len(states)} failed or "
            "were cut short). Narrow the search space (e.g. smaller feedback_scaling, "
            "larger ridge), or see why a trial fails with sklearn.model_selection."
            "cross_validate(estimator.set_params(**trial.params), U, y, cv=cv, "
            "error_score='raise')."
        )


def optuna_search(estimator, U, y, *, param_space=None, n_trials=50, cv=None, scoring=None,
                  storage=None, study_name=None, sampler=None, n_jobs=1, timeout=None,
                  random_state=None, fit_params=None, refit=True, error_score=np.nan,
                  verbose=0):
    """Bayesian hyperparameter search with Optuna on one sequence, in time order.

    A checked front end to ``optuna_integration.OptunaSearchCV``: the space,
    the ``cv`` and the storage are checked before any fit, the default
    ``cv`` is the dissertation's contiguous split, and each trial's score is
    the mean over the folds of a free run over the validation block,
    continuing from the measured rows before it.  Optuna's study chooses the
    trials (TPE by default) and keeps them in ``storage``; the best
    parameters are refit on all of ``U, y``.

    The same call scales from one process to many machines through
    ``storage`` and ``n_jobs``.  ``n_jobs`` worker processes on this machine
    share the study (through a temporary journal file when ``storage`` is
    None); on many machines, every worker runs the same call with the same
    database ``storage`` and ``study_name``, each adding its ``n_trials``.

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
        Trials this call adds to the study (split over ``n_jobs`` processes).
    cv : splitter, default=None
        None: ``ContiguousSplit(history=estimator.washout)``.  Checked by
        :func:`check_time_cv`.
    scoring : None, str or callable, default=None
        As in :func:`grid_search`; None is the estimator's free-run R^2.
    storage : None, str, path or optuna storage, default=None
        None: in memory.  A path ending in ``.db``/``.sqlite``/``.sqlite3``:
        an SQLite file.  A path ending in ``.log``/``.journal``/``.jsonl``: an
        Optuna journal file (safe for many local processes, no server).  A
        URL such as ``"postgresql+psycopg2://user:password@host:5432/db"``: a
        database server (``psycopg2-binary`` is in the ``engines`` extra).
        Or any ``optuna.storages.BaseStorage``.
    study_name : str or None, default=None
        Name of the study in the storage; an existing study of that name is
        continued.  Needed for separately started workers to share one study.
    sampler : optuna.samplers.BaseSampler or None, default=None
        None: ``TPESampler(seed=random_state)``.  With ``n_jobs > 1`` each
        worker gets its own copy, reseeded as Optuna does for its threads;
        an ``optuna.samplers.GridSampler`` still gives trial ``k`` the
        ``k``-th point of its one shuffled grid, so the workers never repeat
        a point while the grid lasts.
    n_jobs : int, default=1
        Worker processes on this machine, each running an ``OptunaSearchCV``
        with its share of ``n_trials`` on the shared study.
    timeout : float or None, default=None
        Stop each worker after this many seconds.
    random_state : int, RandomState instance or None, default=None
        Seeds the default sampler (worker ``k`` of ``n_jobs`` gets seed
        ``random_state + k``).  Give each separately started worker its own
        seed, or they propose the same first trials.  Parallel TPE searches
        are not reproducible bit for bit.
    fit_params : dict or None, default=None
        Extra arguments of ``fit``, passed untouched to every fit, e.g.
        ``{"u_colloc": [U_f]}``.
    refit : bool, default=True
        Refit the best parameters on all of ``U, y``.
    error_score : float, default=np.nan
        Score of a fold whose fit or free run fails; a trial whose folds all
        fail is marked failed and the study goes on.  ``"raise"`` is not
        offered: ``OptunaSearchCV`` loses the error in that case
        (optuna-integration issue 194); to see it, run
        ``sklearn.model_selection.cross_validate`` with
        ``error_score="raise"`` on the trial's parameters.
    verbose : int, default=0
        Verbosity of ``OptunaSearchCV``.  Optuna's own line per trial follows
        ``optuna.logging.set_verbosity``.

    Returns
    -------
    search : optuna_integration.OptunaSearchCV
        The fitted search: ``best_params_``, ``best_score_``,
        ``best_trial_``, ``study_``, ``trials_`` (every trial of the study,
        from every worker), ``n_trials_``, ``trials_dataframe()`` (each
        fold's score is in ``user_attrs``) and, with ``refit``,
        ``best_estimator_``.  With ``n_jobs > 1`` the trials ran in the
        worker processes and the search returned was fitted on the finished
        study with ``n_trials=0`` (its fit only refits the study's best).

    Raises
    ------
    ValueError
        For a parameter the estimator does not have, an empty space, a
        storage that cannot be opened, or a ``cv`` that breaks time order.
    RuntimeError
        When no trial of the study completed.

    See Also
    --------
    grid_search : Exhaustive search over :func:`dissertation_grid`.
    recommended_space : A space that also covers the feedback noise.

    Examples
    --------
    >>> import numpy as np
    >>> import optuna
    >>> from optuna.distributions import FloatDistribution
    >>> from scipy.signal import lfilter
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.model_selection import ContiguousSplit, optuna_search
    >>> optuna.logging.set_verbosity(optuna.logging.WARNING)
    >>> U = np.repeat(np.random.default_rng(0).uniform(0, 1, 40), 20)[:, None]
    >>> Y = lfilter([0, 0.1], [1, -0.9], U[:, 0])  # y[n+1] = 0.9 y[n] + 0.1 u[n]
    >>> search = optuna_search(
    ...     ESNRegressor(n_reservoir=30, washout=20, random_state=0), U, Y,
    ...     param_space={"ridge": FloatDistribution(1e-7, 1e-2, log=True)},
    ...     n_trials=5, cv=ContiguousSplit(500, 300, history=20), random_state=0)
    >>> search.n_trials_, bool(search.best_score_ > 0.9)
    (5, True)
    """
    optuna = import_optuna()
    space = _check_space(estimator, dissertation_space() if param_space is None else param_space)
    n_trials = _check_positive_int(n_trials, "n_trials")
    n_jobs = min(_check_positive_int(n_jobs, "n_jobs"), n_trials)
    if isinstance(error_score, str) or not isinstance(error_score, numbers.Real):
        raise ValueError(
            f"error_score must be a number (np.nan marks a failed fold), got "
            f"{error_score!r}. To see why a fit fails, run sklearn.model_selection."
            "cross_validate(..., error_score='raise') on its parameters."
        )
    if sampler is not None and not isinstance(sampler, optuna.samplers.BaseSampler):
        raise ValueError(f"sampler must be an Optuna sampler or None, got {sampler!r}.")
    if n_jobs > 1 and isinstance(storage, optuna.storages.InMemoryStorage):
        raise ValueError(
            "An in-memory storage cannot be shared by n_jobs > 1 processes; pass "
            "storage=None (a temporary journal file is used), a file path or a URL."
        )
    cv = prepare_cv(cv, estimator, U, searched_washouts(space))
    fit_params = dict(fit_params or {})
    if random_state is None or isinstance(random_state, numbers.Integral):
        seed = None if random_state is None else int(random_state)
    else:
        seed = int(check_random_state(random_state).randint(0, 2**31 - 1))
    samplers = _worker_samplers(sampler, seed, n_jobs) if n_jobs > 1 else None
    template = _search(
        estimator, space, cv=cv, scoring=resolve_scoring(scoring), n_trials=n_trials,
        timeout=timeout, refit=refit, error_score=error_score, study=None, verbose=verbose,
    )

    tmpdir = None
    if n_jobs > 1 and storage is None:
        tmpdir = tempfile.mkdtemp(prefix="piesn-optuna-")
        storage = os.path.join(tmpdir, "study.journal")
    try:
        opened = open_storage(storage)
        study = optuna.create_study(
            storage=opened, study_name=study_name, direction="maximize",
            sampler=sampler if sampler is not None else optuna.samplers.TPESampler(seed=seed),
            load_if_exists=study_name is not None,
        )
        _check_stored_trials(estimator, study)
        if n_jobs == 1:
            return _fit_or_explain(template.set_params(study=study), study, U, y, fit_params)
        from joblib import Parallel, delayed

        shares = [n_trials // n_jobs + (k < n_trials % n_jobs) for k in range(n_jobs)]
        worker_storage = storage if isinstance(storage, (str, os.PathLike)) else opened
        with _known_warnings():
            workers = [clone(template).set_params(n_trials=share, refit=False)
                       for share in shares]
        Parallel(n_jobs=n_jobs)(
            delayed(_run_worker)(worker, worker_storage, study.study_name, samplers[k],
                                 U, y, fit_params)
            for k, worker in enumerate(workers)
        )
        if tmpdir is not None:
            # The journal file goes with tmpdir: keep the study in memory.
            memory = optuna.storages.InMemoryStorage()
            optuna.copy_study(from_study_name=study.study_name, from_storage=opened,
                              to_storage=memory)
            opened = memory
        study = optuna.load_study(study_name=study.study_name, storage=opened,
                                  sampler=study.sampler)
        with _known_warnings():
            collector = clone(template).set_params(study=study, n_trials=0)
        return _fit_or_explain(collector, study, U, y, fit_params)
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _fit_or_explain(search, study, U, y, fit_params):
    """Fit ``search``; when no trial completed, say so instead of Optuna's refit error.

    The refit of the best trial is then probed; an unstable one gives way to
    the next-best trial whose refit stays in its output envelope
    (:func:`~sklearn_piesn.model_selection._common.probed_refit`).
    """
    with _known_warnings():
        try:
            search.fit(U, y, **fit_params)
        except ValueError:
            _raise_if_nothing_completed(study)
            raise
    _raise_if_nothing_completed(study)
    search.rejected_refits_ = []
    if search.refit:
        optuna = import_optuna()
        done = [t for t in search.study_.trials if t.state == optuna.trial.TrialState.COMPLETE
                and t.value is not None and np.isfinite(t.value)]
        sign = -1.0 if search.study_.direction == optuna.study.StudyDirection.MAXIMIZE else 1.0
        ranked = [(t, t.params) for t in sorted(done, key=lambda t: sign * t.value)]
        best = search.best_estimator_
        est, trial, _, rejected = probed_refit(search.estimator, U, y, search.cv, ranked,
                                               fit_params, first=best)
        if est is not best:
            search.best_estimator_ = est
            search.chosen_trial_ = trial
        search.rejected_refits_ = rejected
    return search
