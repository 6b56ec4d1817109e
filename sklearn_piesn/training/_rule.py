r"""The one rule that picks a physics-informed model on held-out data.

Every candidate (the plain ESN on the same reservoir, the physics alone with
the user's and with the estimated parameters, the physics with a linear
error term estimated with them, each hybrid variant at each ridge) is fitted on the training record without a held-out block and
free-runs over the block from the measured history before it, for each fold
of :mod:`~sklearn_piesn.training._folds` (the held-out end of each sequence
and the blocks before it).  Its score is the normalised mean squared error of
those free runs, charged for every step that a stability probe (held corners
of the input box and random levels, each restarted from the end of the
held-out end's run) spends outside the plant's envelope:

.. math::

    E = \frac{1}{m} \sum_{j=1}^{m} \frac{1}{c_j^2} \Big(
        \frac{1}{n} \sum_{t \in \text{held out}} (y_{tj} - \hat y_{tj})^2
        + \frac{1}{n_0} \sum_{t \in \text{probe}} d_{tj}^2 \Big)

over the ``n`` held-out steps of every fold, ``n_0`` of them the ends' (the
probe's charge per step of the end it starts from, as when the end was all
that was held out),
``c_j`` the span of output ``j``'s envelope and ``d`` the distance
outside the envelope, widened on the probe to where the physics alone goes
there (held at a corner of the input box a plant may leave the range its
record knows).  ``d^2`` is the least squared error a probe step can have,
whatever the plant does inside its envelope, so the charge grows from zero
with the excursion: a free run that diverges loses, one that dips a hair
below an empty tank does not.  (The free-run scorers of
:mod:`sklearn_piesn._free_run` also add the block's variance at every step
outside.  Here that charged a model the output's whole variance for every
probe step it spent a few hundredths of a volt below an empty tank: on the
simulated cascaded-tanks rig of :mod:`sklearn_piesn._experiments._rig` the
plain ESN, the best model over the held-out end and over the validation run,
lost to a hybrid with 1.8 x its validation RMSE, and the hybrid ended worse
than 1.1 x the better baseline in 9 of 10 runs, against 1 of 10 now.)

**The rule is the one-standard-error rule** (Breiman et al. 1984; Hastie,
Tibshirani and Friedman 2009, sec. 7.10): the *simplest* candidate whose
score is within one standard error of the lowest wins, and is refitted on
the whole record.  The standard error is the larger of two, each from
:data:`N_BLOCKS` contiguous blocks of the held-out steps (the errors of a
free run are correlated in time, so single steps would overstate the
evidence, and never below the i.i.d. estimate, which the few blocks of a short
stretch can undercut by orders of magnitude): that of the best candidate's
own mean error (Breiman's, the uncertainty of the lowest score itself), and
that of the mean difference between the candidate's and the best candidate's
per-step errors.  The first
keeps two models whose runs differ by a hair from being told apart by the
hair's consistency: with 1% noise on a Van der Pol record every candidate
scored within 0.3% of the noise floor, the paired error of the estimated
physics was tiny, so it was out, while the user's wrong physics, its
differences noisier, was in and won (1.86 over the test against the
estimated physics' 0.011).  Simplicity orders the models by how far they depart from the
user's equations: the physics alone with the estimated parameters (the user
marked them uncertain), then with the user's, then with a linear error term
(a few coefficients, :mod:`~sklearn_piesn.training._hybrid_error_term`),
then the hybrids with the physics as their backbone from the
strongest ridge to the weakest (a strong ridge is the physics alone), then
the input hybrid (the physics only drives its reservoir), then the plain ESN,
which keeps none of the physics.  So a correction that predicts a short, noisy held-out
stretch insignificantly better than the physics does not replace it, while a
missing term that the physics cannot explain is corrected.  Scores at or
below :data:`EXACT_SCORE` (1e-20, an RMS error of 1e-10 of each span) tie
whatever their standard errors: there every candidate is exact to rounding,
and the simplest wins.
"""

import warnings
from dataclasses import dataclass, replace

import numpy as np

from .._warn import user_stacklevel
from ..exceptions import ModelChoiceWarning

__all__ = ["CandidateScore", "ModelChoice", "choose", "penalised_error", "LINEAR_ERROR",
           "warn_not_a_hybrid"]

#: The rule, as stated in warnings and in :attr:`ModelChoice.rule`.
RULE = ("the simplest model whose normalised mean squared error over the held-out blocks "
        "of the training record (each probe step outside the envelope charged as error) is "
        "within one standard error of the lowest (scores at or below 1e-20, exact to "
        "rounding, tie)")
#: Contiguous blocks of the held-out stretch for the standard error.
N_BLOCKS = 10
#: Scores at or below this tie: a normalised MSE of 1e-20 is an RMS error of
#: 1e-10 of each output's span, where a free run of exact equations differs
#: from another only by rounding and by the parameter estimate's tolerance.
#: Below it, a lower score is no evidence (on the mismatch study's Van der Pol
#: with its parameters estimated, the physics alone scored 8.9e-31 and a full
#: hybrid, fitted to the rounding, 3.0e-32; over the test the physics was
#: 9 x better, 2.4e-24 against 2.2e-23).
EXACT_SCORE = 1e-20
#: Fewest held-out steps of a sequence, and fewest steps before them beyond
#: the washout: below 20 steps, the 10 blocks of the standard error hold one
#: or two steps each and the error of a free run is mostly its first steps'.
#: (The PI-ESN-a's trust decision uses the same floor.)
MIN_HELD_OUT = 20
#: The variant of the physics with its linear error term estimated
#: (:mod:`~sklearn_piesn.training._hybrid_error_term`).
LINEAR_ERROR = "linear error term"
#: The hybrid variants from the one closest to the physics to the farthest.
_VARIANT_ORDER = ("output", "parallel", "full", "input")


@dataclass(frozen=True)
class CandidateScore:
    r"""One candidate's held-out score, as :func:`choose` compares it.

    The rule's score of a candidate is :math:`E = E_{held} + E_{probe}`: the
    normalised mean squared error of its free run over the held-out blocks,
    :math:`E_{held} = \frac{1}{n_y} \sum_j \frac{1}{n c_j^2} \sum_n
    (\hat y_{n,j} - y_{n,j})^2` with :math:`c_j` the span of the plant's
    envelope of output ``j`` (``output_envelope_``, the operating range),
    plus what its stability probe's steps outside the plant's envelope are
    charged (:func:`penalised_error`).  Each field is an attribute of the
    same name (the record is frozen).

    Parameters
    ----------
    name : str
        E.g. ``"ESN"``, ``"physics (estimated)"``, ``"output hybrid"``.
    kind : {"esn", "physics", "hybrid"}
        What the candidate is.
    variant : str or None
        The hybrid variant; for ``kind="physics"`` ``"user"``,
        ``"estimated"`` or :data:`LINEAR_ERROR` (``"linear error term"``).
    ridge : float or None
        The readout's ridge (None for the physics alone).
    held_out_error : float
        :math:`E_{held}`, normalised mean squared error of the held-out free
        run.
    probe_penalty : float
        :math:`E_{probe}`, what the probe's steps outside the envelope add;
        NaN where the probe was not run.

    Examples
    --------
    >>> from sklearn_piesn.model_selection import CandidateScore
    >>> c = CandidateScore("output hybrid", "hybrid", "output", 1e-4, 0.001, 0.0)
    >>> c.label, c.score
    ('output hybrid (ridge 0.0001)', 0.001)
    """

    name: str
    kind: str
    variant: object
    ridge: object
    held_out_error: float
    probe_penalty: float

    @property
    def probed(self):
        """Whether the probe ran (not needed when the held-out error alone lost).

        Examples
        --------
        >>> from sklearn_piesn.model_selection import CandidateScore
        >>> CandidateScore("ESN", "esn", None, 1e-5, 0.3, float("nan")).probed
        False
        """
        return not np.isnan(self.probe_penalty)

    @property
    def score(self):
        """``held_out_error + probe_penalty``: what the rule compares.

        Unprobed, the held-out error alone: a lower bound of the score.

        Examples
        --------
        >>> from sklearn_piesn.model_selection import CandidateScore
        >>> CandidateScore("ESN", "esn", None, 1e-5, 0.25, 0.5).score
        0.75
        """
        return self.held_out_error + (self.probe_penalty if self.probed else 0.0)

    @property
    def label(self):
        """The name with the ridge, for tables and warnings.

        Examples
        --------
        >>> from sklearn_piesn.model_selection import CandidateScore
        >>> CandidateScore("physics (user)", "physics", "user", None, 0.1, 0.0).label
        'physics (user)'
        """
        return self.name if self.ridge is None else f"{self.name} (ridge {self.ridge:g})"


@dataclass(frozen=True)
class ModelChoice:
    """Which model a fit uses, and the scores that decided.

    :attr:`~sklearn_piesn.HybridESNRegressor.model_choice_` holds one; each
    field is an attribute of the same name (the record is frozen).

    Parameters
    ----------
    winner : CandidateScore
        The model used (refitted on the whole record).
    candidates : tuple of CandidateScore
        Every candidate scored, in the order tried; empty without validation.
    validated : bool
        False when nothing was held out (``validation_fraction=0`` or too
        short a record): the model is then the one the parameters name.
    rule : str
        The rule, in words.
    start : {"measured", "smoothed", "simulated", "smoothed-simulated"}, default="measured"
        Where the free runs of the physics and of the hybrids start after a
        measured history: the last measured state, the physics' own
        reconstruction of it, or the physics simulated over the last steps
        from either (:mod:`~sklearn_piesn.training._hybrid_start`).
    start_scores : tuple of CandidateScore
        The physics alone from each start on the held-out blocks; the lowest
        held-out error decided ``start``
        (:func:`~sklearn_piesn.training._hybrid_fit.choose_start`).  Empty
        without validation, and where the measurements show no noise (the
        measured start is then exact).
    bars : tuple of float
        Per candidate, in the order of ``candidates``, the score it had to
        reach to count as within one standard error of the best: the best
        score plus the standard error of the candidate's per-step difference
        to the best (at least the best's own), and at least
        :data:`EXACT_SCORE`.  The winner is the simplest candidate with
        ``score <= bar``.  Empty where no standard error was computed (no
        validation, or the lowest score won outright).

    Examples
    --------
    >>> from sklearn_piesn.model_selection import CandidateScore
    >>> from sklearn_piesn.training._rule import choose
    >>> esn = CandidateScore("ESN", "esn", None, 1e-5, 0.02, 0.0)
    >>> hyb = CandidateScore("output hybrid", "hybrid", "output", 1e-4, 0.001, 0.0)
    >>> choose([esn, hyb]).winner.name
    'output hybrid'
    """

    winner: CandidateScore
    candidates: tuple
    validated: bool
    rule: str = RULE
    start: str = "measured"
    start_scores: tuple = ()
    bars: tuple = ()

    def best(self, kind, variant=None):
        """The best-scoring candidate of a kind (and variant), or None.

        Parameters
        ----------
        kind : {"esn", "physics", "hybrid"}
            The candidates' :attr:`CandidateScore.kind`.
        variant : str, optional
            And their variant (``"user"``, ``"estimated"``, ``"output"``, ...).

        Returns
        -------
        CandidateScore or None
            The lowest :attr:`CandidateScore.score` among them.

        Examples
        --------
        >>> from sklearn_piesn.model_selection import CandidateScore, ModelChoice
        >>> a = CandidateScore("output hybrid", "hybrid", "output", 1e-4, 0.002, 0.0)
        >>> b = CandidateScore("full hybrid", "hybrid", "full", 1e-4, 0.001, 0.0)
        >>> ModelChoice(b, (a, b), True).best("hybrid").name
        'full hybrid'
        """
        pool = [c for c in self.candidates
                if c.kind == kind and (variant is None or c.variant == variant)]
        return min(pool, key=lambda c: c.score) if pool else None

    def decision(self):
        """Why the winner won, in numbers: its score, its bar and the lowest score.

        Returns
        -------
        str
            E.g. ``"physics (estimated) scored 0.00137, under its bar 0.0015:
            the lowest score (output hybrid (ridge 1), 0.000419) plus the
            standard error of the two's per-step difference (0.00108)"``;
            the winner's score alone where no bar was computed.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.model_selection import CandidateScore
        >>> from sklearn_piesn.training._rule import choose
        >>> phys = CandidateScore("physics (estimated)", "physics", "estimated", None, 1.0, 0.0)
        >>> hyb = CandidateScore("output hybrid", "hybrid", "output", 1.0, 0.9, 0.0)
        >>> errors = np.array([[1.0, 1.0, 1.0, 1.0], [0.6, 1.2, 0.6, 1.2]])
        >>> print(choose([phys, hyb], step_errors=errors).decision())
        ... # doctest: +NORMALIZE_WHITESPACE
        physics (estimated) scored 1, under its bar 1.07: the lowest score (output hybrid
        (ridge 1), 0.9) plus the standard error of the two's per-step difference (0.173)
        """
        w = self.winner
        if not self.bars:
            return f"{w.label} scored {w.score:.3g}"
        i = next(k for k, c in enumerate(self.candidates) if c is w or c == w)
        bar = self.bars[i]
        pool = [c for c in self.candidates if c.probed and np.isfinite(c.score)]
        best = min(pool, key=lambda c: c.score)
        if best is w or best == w:
            return f"{w.label} scored {w.score:.3g}, the lowest score"
        if bar <= EXACT_SCORE:
            return (f"{w.label} scored {w.score:.3g} and the lowest ({best.label}) "
                    f"{best.score:.3g}: both at or below {EXACT_SCORE:g}, exact to rounding, a tie")
        return (f"{w.label} scored {w.score:.3g}, under its bar {bar:.3g}: the lowest score "
                f"({best.label}, {best.score:.3g}) plus the standard error of the two's "
                f"per-step difference ({bar - best.score:.3g})")

    def summary(self):
        """A line per kind: the best candidate of each and its score.

        A score written ``>= x`` is a lower bound: that candidate's held-out
        error alone already lost, so its stability probe, which can only add
        to the score, was not run.

        Returns
        -------
        str
            ``"label: score; ..."`` for the ESN, the physics alone with the
            user's and the estimated parameters and with its linear error
            term, and the best hybrid.

        Examples
        --------
        >>> from sklearn_piesn.model_selection import CandidateScore, ModelChoice
        >>> esn = CandidateScore("ESN", "esn", None, 1e-5, 0.02, float("nan"))
        >>> hyb = CandidateScore("output hybrid", "hybrid", "output", 1e-4, 0.001, 0.0)
        >>> ModelChoice(hyb, (esn, hyb), True).summary()
        'ESN (ridge 1e-05): >= 0.02; output hybrid (ridge 0.0001): 0.001'
        """
        rows = []
        for kind, variant in [("esn", None), ("physics", "user"), ("physics", "estimated"),
                              ("physics", LINEAR_ERROR), ("hybrid", None)]:
            c = self.best(kind, variant)
            if c is not None:
                bound = "" if c.probed else ">= "
                rows.append(f"{c.label}: {bound}{c.score:.3g}")
        return "; ".join(rows)


def simplicity(c):
    """Sort key of a candidate: smaller is simpler (closer to the user's equations).

    Examples
    --------
    >>> from sklearn_piesn.training._rule import CandidateScore, simplicity
    >>> weak = CandidateScore("output hybrid", "hybrid", "output", 1e-6, 0.0, 0.0)
    >>> strong = CandidateScore("output hybrid", "hybrid", "output", 1.0, 0.0, 0.0)
    >>> simplicity(strong) < simplicity(weak)
    True
    """
    if c.kind == "physics":
        # estimated parameters first: the user marked them uncertain, so the
        # nominal values are the further guess (a four-tank missing its leak:
        # the nominal physics was within the noise of the best on a short
        # held-out stretch and 20 x the estimated physics over the test)
        # then the equations with the linear error term: a correction of
        # theirs, but of a few coefficients, not a reservoir's readout
        return (0, {"estimated": 0.0, "user": 1.0}.get(c.variant, 2.0), 0)
    if c.kind == "hybrid" and c.variant != "input":
        order = _VARIANT_ORDER.index(c.variant) if c.variant in _VARIANT_ORDER else 9
        return (1, -float(np.log10(max(c.ridge, 1e-300))), order)
    if c.kind == "hybrid":
        # no physics backbone: a strong ridge is no physics either
        return (2, -float(np.log10(max(c.ridge, 1e-300))), 0)
    return (3, 0.0, 0)


def standard_error(diff, min_block=1):
    """Standard error of the mean of per-step differences, from contiguous blocks.

    Parameters
    ----------
    diff : ndarray of shape (n_steps,)
    min_block : int, default=1
        Shortest block: a free run's errors stay correlated for about as long
        as its inputs hold, so shorter blocks would overstate the evidence.

    Returns
    -------
    float
        The larger of ``std(block means, ddof=1) / sqrt(n_blocks)``, over up
        to :data:`N_BLOCKS` blocks of at least ``min_block`` steps (two at
        the least), and the i.i.d. estimate ``std(diff, ddof=1) / sqrt(n)``;
        0 with fewer than two steps.  The errors of a free run are positively
        correlated, which only raises the true standard error above the
        i.i.d. one, so that is a floor; and with two or three blocks the
        block estimate has one or two degrees of freedom and can be far too
        small: on a four-tank held-out stretch of 160 steps at 2% noise two
        blocks gave 1.1e-7 where the noise alone gives about 1e-5, and a
        correction 0.5% below the exact physics was taken for evidence
        (0.005 against 5e-7 over the test).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.training._rule import standard_error
    >>> standard_error(np.repeat([1.0, -1.0], 50))   # 10 blocks: five +1, five -1
    0.3333333333333333
    """
    if len(diff) < 2:
        return 0.0
    n_blocks = int(np.clip(len(diff) // max(int(min_block), 1), 2, N_BLOCKS))
    means = np.array([b.mean() for b in np.array_split(diff, n_blocks)])
    with np.errstate(invalid="ignore"):
        se = float(np.std(means, ddof=1) / np.sqrt(n_blocks))
        iid = float(np.std(diff, ddof=1) / np.sqrt(len(diff)))
    se = max(se, iid)
    return se if np.isfinite(se) else np.inf


def choose(candidates, penalty=None, step_errors=None, min_block=1):
    """Apply the rule: the simplest candidate within one standard error of the best.

    The bar is the best score plus the candidate's standard error, and at
    least :data:`EXACT_SCORE`.

    Parameters
    ----------
    candidates : sequence of CandidateScore
        At least one.  Without ``penalty`` their ``probe_penalty`` is given.
    penalty : callable, optional
        ``penalty(i)`` runs candidate ``i``'s stability probe and returns its
        ``probe_penalty``.  Candidates are then probed in order of held-out
        error, until the next held-out error alone is no lower than the best
        score so far (a probe only adds to a score), and then those whose
        held-out error alone is within their standard error of the best:
        the choice is the same as with every candidate probed.  Those not
        probed keep a NaN penalty.
    step_errors : ndarray of shape (n_candidates, n_steps), optional
        Each candidate's normalised squared error per held-out step (mean
        over the outputs), for the standard errors; without it the lowest
        score wins.
    min_block : int, default=1
        Shortest block of the standard errors (see :func:`standard_error`).

    Returns
    -------
    ModelChoice
    """
    candidates = list(candidates)
    held = np.array([c.held_out_error for c in candidates], dtype=float)
    held = np.where(np.isfinite(held), held, np.inf)
    if penalty is not None:
        best = np.inf
        for i in np.argsort(held, kind="stable"):
            if not held[i] < best:
                break
            candidates[i] = replace(candidates[i], probe_penalty=float(penalty(i)))
            best = min(best, candidates[i].score)
    scores = np.array([c.score if c.probed else np.inf for c in candidates], dtype=float)
    scores = np.where(np.isfinite(scores), scores, np.inf)
    i_best = int(np.argmin(scores))
    if step_errors is None or not np.isfinite(scores[i_best]):
        return ModelChoice(candidates[i_best], tuple(candidates), True)
    se_best = standard_error(step_errors[i_best], min_block)
    se = np.array([max(standard_error(step_errors[i] - step_errors[i_best], min_block), se_best)
                   for i in range(len(candidates))])
    bar = np.maximum(scores[i_best] + se, EXACT_SCORE)
    for i in np.flatnonzero(np.isfinite(held) & (held <= bar)):
        if penalty is not None and not candidates[i].probed:
            candidates[i] = replace(candidates[i], probe_penalty=float(penalty(i)))
    within = [i for i, c in enumerate(candidates)
              if c.probed and np.isfinite(c.score) and c.score <= bar[i]]
    winner = min(within, key=lambda i: (simplicity(candidates[i]), i))
    return ModelChoice(candidates[winner], tuple(candidates), True,
                       bars=tuple(float(b) for b in bar))


def penalised_error(Y, Y_pred, probe, lo, hi, probe_lo=None, probe_hi=None):
    """The score ``E`` of the module for a batch of candidates.

    Parameters
    ----------
    Y : ndarray of shape (n_rows, n_outputs)
        Held-out measurements.
    Y_pred : ndarray of shape (n_candidates, n_rows, n_outputs)
        Each candidate's free run over them.
    probe : ndarray of shape (n_candidates, n_probe, n_outputs)
        Each candidate's probe outputs.
    lo, hi : ndarray of shape (n_outputs,)
        The envelope; its spans ``c_j`` normalise the errors.
    probe_lo, probe_hi : ndarray of shape (n_outputs,), optional
        The envelope the probe is charged against (default ``lo, hi``): the
        fit widens it to where the physics alone goes on the probe.

    Returns
    -------
    held_out, penalty : ndarray of shape (n_candidates,)
        Non-finite runs score ``inf``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.training._rule import penalised_error
    >>> Y = np.zeros((4, 1))
    >>> pred = np.full((1, 4, 1), 0.5)
    >>> probe = np.array([[[0.0], [3.0]]])     # one probe step 2 above hi = 1
    >>> held, pen = penalised_error(Y, pred, probe, np.array([-1.0]), np.array([1.0]))
    >>> float(held[0]), float(pen[0])          # 0.25 / 2**2; 2**2 / (4 * 2**2)
    (0.0625, 0.25)
    """
    span2 = (hi - lo) ** 2
    n = len(Y)
    with np.errstate(all="ignore"):
        sse = np.sum((Y_pred - Y) ** 2, axis=1)
        p_lo = lo if probe_lo is None else probe_lo
        p_hi = hi if probe_hi is None else probe_hi
        d = np.maximum(np.maximum(p_lo - probe, probe - p_hi), 0.0)
        d = np.where(np.isfinite(probe), d, np.inf)
        charge = np.sum(d ** 2, axis=1)
        held = np.mean(sse / (n * span2), axis=-1)
        pen = np.mean(charge / (n * span2), axis=-1)
    held = np.where(np.isfinite(held), held, np.inf)
    pen = np.where(np.isfinite(pen), pen, np.inf)
    return held, pen


def warn_not_a_hybrid(choice):
    """Warn that the rule chose no hybrid, with its reasons in numbers.

    Parameters
    ----------
    choice : ModelChoice

    Examples
    --------
    >>> import warnings
    >>> from sklearn_piesn.training._rule import CandidateScore, ModelChoice, warn_not_a_hybrid
    >>> physics = CandidateScore("physics (estimated)", "physics", "estimated", None, 0.1, 0.0)
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     warn_not_a_hybrid(ModelChoice(physics, (physics,), True))
    >>> str(w[0].message)[:50]
    'The rule chose physics (estimated), not a hybrid: '
    """
    why = choice.decision()
    warnings.warn(
        f"The rule chose {choice.winner.label}, not a hybrid: {RULE}. "
        f"{why[:1].upper()}{why[1:]}. Scores (best of "
        f"each kind; '>=': a lower bound, the probe not run): {choice.summary()}. "
        "See model_choice_.",
        ModelChoiceWarning, stacklevel=user_stacklevel())
