"""Trust the physics only as far as measured data confirm it.

The end of the measured training record is held out.  The plain ESN readout
and every physics-augmented candidate (:mod:`sklearn_piesn._pretraining`) are
trained without it, then free-run over it from the history before it, and the
run continues over the collocation inputs as a stability probe.  Each is
scored by :meth:`HeldOutCheck.error <sklearn_piesn._refinement.HeldOutCheck.error>`:
the mean squared error of the measured outputs over the held-out stretch, plus
the squared distance of any output outside the plant's envelope along the
run and the probe (the penalty of the free-run scorers, so a readout whose
feedback loop diverges after the stretch loses).

The physics is used only where the physics alone, and then a candidate,
reach the bar :data:`TRUST_MARGIN` sets between the ESN's held-out error
and the noise floor (at or below half the ESN's excess over the noise); the
best such candidate wins.  So on the held-out stretch the chosen readout is
no worse than the plain ESN on the same reservoir, and when no candidate
earns it the ESN readout is returned.  The physics itself may be wrong (wrong
parameters, a missing term): only measured data the candidates have not seen
decide.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Selection", "select", "TRUST_MARGIN"]


#: A candidate must halve the ESN's held-out error to be trusted: a smaller
#: gain over a stretch of a few hundred steps is within what chance and the
#: stretch's particular inputs give, and a partly wrong physics (parameters
#: 10% off) reaches it there while losing several-fold further out.
TRUST_MARGIN = 0.5

@dataclass
class Selection:
    """Held-out scores and the choice.

    Attributes
    ----------
    esn_score : float
        Error of the plain ESN readout over the held-out stretch.
    esn_penalty : float
        What the ESN's probe charges it for leaving the envelope (0 when it
        stays in); a candidate may be charged no more.
    physics_error : float
        Error of the physics alone over the held-out stretch.
    noise_floor : float
        The measurement noise's variance in the same units.
    bar : float
        The held-out error a candidate must reach to be trusted:
        ``noise_floor + TRUST_MARGIN * (esn_score - noise_floor)``.
    scores : dict of str to float
        Held-out error of every candidate over the stretch alone (``inf`` when
        not finite).
    ranking : list of Candidate
        The candidates the measured data confirm, in the order to try.
    deviations : dict of str to float
        With validated physics: each confirmed candidate's mean squared
        deviation (scaled) from the physics-solved trajectory along its free
        run.
    physics_validated : bool
        Whether the physics alone predicted the held-out stretch as well as
        the best confirmed candidate.
    runs : dict of str to HeldOutRun
        The confirmed candidates' whole free runs (stretch and probe), where
        the ranking needed them.
    esn_restart_excess : ndarray
        The ESN's excursion (spans) on each restarted probe segment
        (:meth:`HeldOutCheck.restart_excess
        <sklearn_piesn._refinement.HeldOutCheck.restart_excess>`).
    """

    esn_score: float
    esn_penalty: float = 0.0
    physics_error: float = np.inf
    noise_floor: float = 0.0
    bar: float = 0.0
    scores: dict = field(default_factory=dict)
    ranking: list = field(default_factory=list)
    deviations: dict = field(default_factory=dict)
    physics_validated: bool = False
    runs: dict = field(default_factory=dict)
    esn_restart_excess: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def accepts(self, run):
        """Whether a candidate's :class:`HeldOutRun` (with its probe) passes.

        Its error over the stretch within :attr:`bar`, and its probe's
        charge for leaving the envelope no more than the ESN's.
        """
        penalty = max(run.error - run.stretch_error, 0.0)
        return bool(run.stretch_error <= self.bar
                    and penalty <= self.esn_penalty * (1 + 1e-9) + 1e-300)

    def explain(self):
        """Why no candidate was trusted, with the numbers that decided (a sentence).

        Examples
        --------
        >>> from sklearn_piesn._selection import Selection
        >>> sel = Selection(2.27e-4, physics_error=1.62e-4, noise_floor=7.9e-5,
        ...                 bar=1.53e-4, scores={"w=1": 8.4e-5})
        >>> print(sel.explain())  # doctest: +NORMALIZE_WHITESPACE
        the physics alone scored 0.000162 on the held-out stretch against the bar 0.000153
        (the noise floor 7.9e-05 plus 0.5 of the ESN's excess over it, the ESN scoring
        0.000227); the rule asks the physics alone to reach the bar before any candidate
        is considered, so none was (the best candidate scored 8.4e-05)
        """
        finite = [v for k, v in self.scores.items()
                  if np.isfinite(v) and not k.endswith(")")]
        best = f"{min(finite):.3g}" if finite else "nothing finite"
        bar = (f"the bar {self.bar:.3g} (the noise floor {self.noise_floor:.3g} plus "
               f"{TRUST_MARGIN:g} of the ESN's excess over it, the ESN scoring "
               f"{self.esn_score:.3g})")
        if not self.physics_error <= self.bar:
            return (f"the physics alone scored {self.physics_error:.3g} on the held-out "
                    f"stretch against {bar}; the rule asks the physics alone to reach the "
                    f"bar before any candidate is considered, so none was (the best "
                    f"candidate scored {best})")
        if not self.ranking:
            return (f"the physics alone reached {bar} with {self.physics_error:.3g}, but no "
                    f"candidate did (the best scored {best})")
        return (f"{len(self.ranking)} candidate(s) reached {bar} (the best with {best}), "
                "but each left the plant's envelope on the stability probe, a restarted "
                "probe segment where the ESN stays in, or its collocation free run")

    def decision(self):
        """The numbers of the trust decision, as :attr:`trust_decision_` holds them."""
        return dict(esn_error=self.esn_score, physics_error=self.physics_error,
                    noise_floor=self.noise_floor, margin=TRUST_MARGIN, bar=self.bar,
                    confirmed=[c.label for c in self.ranking])

    def stable_where_the_esn_is(self, restart_excess, tolerance):
        """Whether a candidate stays in the envelope on every restarted probe
        segment where the ESN does (excursions in spans, at most ``tolerance``).

        A continuous probe cannot say this: a loop that left the envelope at
        one corner stays out for the rest, and is then charged as much as a
        candidate that diverges somewhere else.  A four-tank candidate that
        diverged on the test inputs, where the ESN did not, passed the
        continuous probe because the ESN had diverged at an earlier corner.
        """
        mine = np.asarray(restart_excess, float)
        esn = self.esn_restart_excess
        if mine.size == 0 or esn.size != mine.size:
            return True
        return not bool(np.any((mine > tolerance) & (esn <= tolerance)))


def select(candidates, esn_W, esn_check, check, physics_error=np.inf, noise_floor=0.0):
    """Order the ``candidates`` the measured data confirm, against the ESN ``esn_W``.

    ``esn_check`` runs the plain ESN, ``check`` the candidates; both hold out
    the same stretch, and the candidates' free run continues over the
    collocation inputs and a stability probe across the input range
    (:class:`~sklearn_piesn._refinement.HeldOutCheck`).  Two levels of
    evidence, both on measured data the candidates have not seen:

    1. the physics itself: solved forward from the last state before the
       stretch (``physics_error``), it must predict the stretch with at most
       :data:`TRUST_MARGIN` times the ESN's error.  Otherwise the physics does
       not earn trust and no candidate is confirmed (a network taught by it
       follows it beyond the data, where it is wrong);
    2. each candidate: its error over the stretch must be at most the same
       bar.

    When the physics alone predicts the stretch at least as well as the best
    confirmed candidate, it is *validated*, and the confirmed candidates are
    ranked by how closely their whole free run, over the stretch, the
    collocation inputs and the probe (whose physics-solved rows none of them
    was fitted on), follows the physics-solved trajectory: the accuracy of a
    long free run is what the stretch, a few hundred steps, cannot show.
    Otherwise the physics is only a rough prior, its trajectory no guide
    beyond the data, and the candidates are ranked by their error over the
    stretch.

    All errors are compared in excess of ``noise_floor``, the measurement
    noise's variance (scaled, mean over the measured outputs): on noisy data
    every model's error over the measured stretch contains it, and a margin
    on the raw errors would ask the physics to beat the noise.

    The caller takes the first candidate of :attr:`Selection.ranking` that
    :meth:`Selection.accepts`: its probe charges it no more for leaving the
    envelope than the ESN's charges the ESN, so it is at least as stable, and
    on the held-out stretch it is never worse than the ESN (at most half as
    bad beyond the noise).
    """
    esn_run = esn_check.run(esn_W)
    esn_score = esn_run.stretch_error
    sel = Selection(esn_score)
    # what the ESN's own probe charges it for leaving the envelope
    sel.esn_penalty = max(esn_run.error - esn_run.stretch_error, 0.0)
    # one run after another, not stepped together: see HeldOutCheck.restart_excess
    quick = {c.label: check.run(c.W_out, with_probe=False).stretch_error for c in candidates}
    sel.scores = dict(quick)
    # the bar on raw errors: the noise floor plus a fraction of the ESN's
    # excess; a floor estimated above the ESN's own error is no floor (the
    # noise estimate took the signal for noise), and the bar never exceeds
    # the ESN's error
    noise_floor = min(noise_floor, esn_score)
    bar = noise_floor + TRUST_MARGIN * max(esn_score - noise_floor, 0.0)
    sel.bar = bar
    sel.noise_floor = noise_floor
    sel.physics_error = physics_error
    if not physics_error <= bar:
        return sel  # the physics alone does not earn trust on the held-out data
    confirmed = [c for c in candidates if np.isfinite(quick[c.label]) and quick[c.label] <= bar]
    if not confirmed:
        return sel
    sel.esn_restart_excess = esn_check.restart_excess(esn_W, esn_run)
    best = min(quick[c.label] for c in confirmed)
    # validated: the physics alone within the noise of the best candidate
    sel.physics_validated = bool(physics_error - noise_floor
                                 <= max(best - noise_floor, 0.0) + 0.1 * noise_floor)
    if sel.physics_validated:
        sel.runs = {c.label: check.run(c.W_out) for c in confirmed}
        sel.deviations = {k: r.deviation for k, r in sel.runs.items()}
        confirmed.sort(key=lambda c: (sel.deviations[c.label]
                                      if np.isfinite(sel.deviations[c.label]) else np.inf))
    else:
        confirmed.sort(key=lambda c: quick[c.label])
    sel.ranking = confirmed
    return sel
