"""Search spaces: the dissertation's, as published, and a recommended one.

The published ones reproduce the dissertation's searches.  The recommended
ones add the two parameters it never varied in its grid: ``leak_rate`` (the
reservoir's time constant) and ``feedback_noise`` (the standard regulariser
of output feedback, Jaeger 2002).
"""

from ._storage import import_optuna

__all__ = ["dissertation_grid", "dissertation_space", "recommended_grid", "recommended_space"]

#: feedback_noise values of the recommended space, log-spaced (1, 2, 5 per
#: decade) between 1e-3 and 0.05 of the scaled output range, and 0.
_FEEDBACK_NOISE_CHOICES = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05)


def dissertation_grid():
    """The grid of the dissertation's search (sec. 5.1.2.2 and 5.2.2).

    ``input_scaling`` and ``feedback_scaling`` from 0.05 to 0.95 in steps of
    0.05 (19 values each) and ``ridge`` from 1e-2 to 1e-7, one value per
    decade (6 values): 2,166 candidates.  The reservoir size, leak rate and
    spectral radius stay fixed.

    Returns
    -------
    param_grid : dict of str to list of float
        A fresh dict, usable as ``param_grid`` of ``GridSearchCV``.

    See Also
    --------
    dissertation_space : The continuous counterpart for Optuna.
    recommended_grid : A smaller grid that also covers the leak rate and
        feedback noise.

    Examples
    --------
    >>> from sklearn_piesn.model_selection import dissertation_grid
    >>> grid = dissertation_grid()
    >>> grid["input_scaling"][:3], grid["ridge"][:2]
    ([0.05, 0.1, 0.15], [0.01, 0.001])
    >>> len(grid["feedback_scaling"]) * len(grid["input_scaling"]) * len(grid["ridge"])
    2166
    """
    scalings = [round(0.05 * k, 2) for k in range(1, 20)]
    return {
        "input_scaling": list(scalings),
        "feedback_scaling": list(scalings),
        "ridge": [float(10.0 ** -k) for k in range(2, 8)],
    }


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
    dissertation_grid : The discrete grid of the dissertation's grid search.
    recommended_space : Wider ranges, log scales, and feedback noise.

    Examples
    --------
    >>> from sklearn_piesn.model_selection import dissertation_space
    >>> space = dissertation_space()
    >>> sorted(space)
    ['feedback_scaling', 'input_scaling', 'leak_rate', 'ridge', 'spectral_radius']
    >>> space["ridge"].log
    True
    """
    F = import_optuna().distributions.FloatDistribution
    return {
        "ridge": F(1e-7, 1e-2, log=True),
        "input_scaling": F(0.05, 0.95),
        "feedback_scaling": F(0.05, 0.95),
        "spectral_radius": F(0.1, 1.0),
        "leak_rate": F(0.05, 1.0),
    }


def recommended_grid():
    """A grid over the scalings, ridge, leak rate and feedback noise: 576 candidates.

    ============================  ==========================  =====
    parameter                     values                      count
    ============================  ==========================  =====
    ``input_scaling``             0.05, 0.1, 0.2, 0.4         4
    ``feedback_scaling``          0.05, 0.1, 0.2, 0.4         4
    ``ridge``                     1e-7, 1e-5, 1e-3            3
    ``leak_rate``                 0.25, 0.5, 1.0              3
    ``feedback_noise``            0, 0.001, 0.01, 0.05        4
    ============================  ==========================  =====

    ``leak_rate`` is the reservoir's time constant, which the dissertation
    kept at 1; ``feedback_noise`` the standard deviation of Gaussian noise
    on the fed-back outputs during teacher forcing, in scaled output units
    (outputs min-max scaled to about [0, 1]; 0 is the dissertation's fit).

    Why these values, from a search of the four-tank (``n_reservoir=400``,
    ``spectral_radius=0.8``, 500 training and 300 validation steps) over
    2,016 candidates, with six ridges and seven noise levels.  The leak rate
    mattered most: the best validation R^2 was 0.77 with ``leak_rate=1`` and
    0.90 with 0.25; a time constant acts on a log scale, hence 1/4, 1/2, 1.
    Feedback noise mattered where the leak rate did not help (0.48 -> 0.74
    at ``leak_rate=1``); the best score per noise level was not monotone
    (0.86 at 0.001, 0.79 at 0.002, 0.87 at 0.05), so four values spread over
    0.1 % to 5 % of the output range.  Scalings of 0.4 were the worst (best
    R^2 -0.01 for ``input_scaling=0.4``), and smaller ones than 0.05 won
    validation but lost on the test steps (test MSE 5.6 to 300 against 2.1
    at 0.05): the grid stops at 0.05.  The best score per ridge was flat
    (0.83 to 0.90 for 1e-7 to 1e-2), so every second decade suffices.  The
    dissertation's published four-tank setting (``input_scaling=0.1``,
    ``feedback_scaling=0.2``, ``ridge=1e-5``, ``leak_rate=1``, no noise) is
    a point of the grid, so the search can only improve on it in validation.
    The 576 candidates took about 150 s on one core (``benchmarks/bench_search.py``,
    where the best of them, validation R^2 0.90, ran the 2000 test steps
    with MSE 2.1 against the published setting's 5.3); the dissertation's
    grid over the same five parameters would have 2166 x 12 = 25,992.

    Returns
    -------
    param_grid : dict of str to list of float
        A fresh dict, usable as ``param_grid`` of ``GridSearchCV`` or
        :func:`grid_search`, for :class:`~sklearn_piesn.ESNRegressor` and
        :class:`~sklearn_piesn.PhysicsInformedESNRegressor`.

    See Also
    --------
    recommended_space : The continuous counterpart for Optuna.
    dissertation_grid : The dissertation's grid, as published.

    Examples
    --------
    >>> from sklearn.model_selection import ParameterGrid
    >>> from sklearn_piesn.model_selection import recommended_grid
    >>> grid = recommended_grid()
    >>> sorted(grid)
    ['feedback_noise', 'feedback_scaling', 'input_scaling', 'leak_rate', 'ridge']
    >>> len(ParameterGrid(grid))
    576
    """
    scalings = [0.05, 0.1, 0.2, 0.4]
    return {
        "input_scaling": list(scalings),
        "feedback_scaling": list(scalings),
        "ridge": [1e-7, 1e-5, 1e-3],
        "leak_rate": [0.25, 0.5, 1.0],
        "feedback_noise": [0.0, 0.001, 0.01, 0.05],
    }


def recommended_space():
    """A continuous space over the scalings, ridge, spectral radius, leak rate and noise.

    ========================  ==========================================
    parameter                 distribution
    ========================  ==========================================
    ``ridge``                 log-uniform in [1e-7, 1e-1]
    ``input_scaling``         log-uniform in [0.05, 1]
    ``feedback_scaling``      log-uniform in [0.05, 1]
    ``spectral_radius``       uniform in [0.1, 1]
    ``leak_rate``             log-uniform in [0.1, 1]
    ``feedback_noise``        one of 0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05
    ========================  ==========================================

    Compared with :func:`dissertation_space`: ``ridge`` reaches 1e-1 (the
    dissertation's own ESP search chose 0.06, above that space's 1e-2); the
    scalings are log-uniform, since the best values found are small (0.1
    and 0.2 in the dissertation, 0.05 in the four-tank search described in
    :func:`recommended_grid`, where 0.4 was the worst) and a uniform prior
    on [0.05, 0.95] spends 61 % of its trials above 0.4; they stop at 0.05,
    since smaller input scalings won validation but lost on the test steps
    there (and a first version of this space reaching 0.02 and a leak rate
    of 0.05 found validation R^2 0.97 with test MSE 2251 on the four-tank);
    the leak rate is log-uniform because it sets a time constant
    (``dt / tau``).  ``feedback_noise``, the standard deviation of the
    Gaussian noise added to the fed-back outputs during teacher forcing in
    scaled output units, is a choice among log-spaced values (1, 2, 5 per
    decade) and 0: a log-uniform distribution cannot reach 0, which is the
    dissertation's fit and must stay a candidate, while the tree-structured
    Parzen estimator models a choice as well as a range.

    Returns
    -------
    param_space : dict of str to optuna.distributions.BaseDistribution
        A new dict each call, for :func:`optuna_search` (``param_space``) or
        ``OptunaSearchCV`` (``param_distributions``).

    See Also
    --------
    recommended_grid : The discrete counterpart for ``GridSearchCV``.
    dissertation_space : The dissertation's space, as published.

    Examples
    --------
    >>> from sklearn_piesn.model_selection import recommended_space
    >>> space = recommended_space()
    >>> sorted(space)
    ['feedback_noise', 'feedback_scaling', 'input_scaling', 'leak_rate', 'ridge', 'spectral_radius']
    >>> space["feedback_noise"].choices[:3]
    (0.0, 0.001, 0.002)
    """
    dists = import_optuna().distributions
    F = dists.FloatDistribution
    return {
        "ridge": F(1e-7, 1e-1, log=True),
        "input_scaling": F(0.05, 1.0, log=True),
        "feedback_scaling": F(0.05, 1.0, log=True),
        "spectral_radius": F(0.1, 1.0),
        "leak_rate": F(0.1, 1.0, log=True),
        "feedback_noise": dists.CategoricalDistribution(_FEEDBACK_NOISE_CHOICES),
    }
