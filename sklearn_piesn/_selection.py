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

The physics is used only by a candidate that scores no worse than the ESN;
the best such candidate wins.  So on the held-out stretch the chosen readout
is never worse than the plain ESN on the same reservoir, and when no candidate
earns it the ESN readout is returned.  The physics itself may be wrong (wrong
parameters, a missing term): only measured data the candidates have not seen
decide.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Selection", "ExtrapolationCheck", "select"]


@dataclass(frozen=True)
class ExtrapolationCheck:
    """The physics-solved end of the collocation inputs, held out of the fit.

    The candidates are fitted without the last physics-solved rows; their
    free run over those inputs, from the physics teacher-forced state where
    they begin, is compared with the physics-solved trajectory.  This tests
    how a readout extrapolates to inputs whose rows it has not seen, which the
    fit's own rows cannot show (a weakly regularised readout fits them best
    and extrapolates worst).

    Attributes
    ----------
    network : Network
    x0, y0 : ndarray
        Reservoir state and scaled state where the held-out rows begin.
    U_s : ndarray
        Their scaled inputs.
    reference : ndarray
        The scaled physics-solved trajectory over them.
    """

    network: object
    x0: np.ndarray
    y0: np.ndarray
    U_s: np.ndarray
    reference: np.ndarray

    def deviation(self, W_out):
        _, Y = self.network.free_run(self.U_s, self.x0, self.y0, W_out)
        with np.errstate(all="ignore"):
            d = float(np.mean((Y - self.reference) ** 2))
        return d if np.isfinite(d) else np.inf


#: Candidates that keep at least this fraction of the best candidate's
#: held-out improvement over the ESN are tied on the measured data.
TIE_FRACTION = 0.9


@dataclass
class Selection:
    """Held-out scores and the choice.

    Attributes
    ----------
    esn_score : float
        Held-out error of the plain ESN readout (with its probe).
    scores : dict of str to float
        Held-out error of every candidate over the stretch alone (``inf`` when
        not finite).
    ranking : list of Candidate
        The candidates the measured data confirm, in the order to try.
    deviations : dict of str to float
        Extrapolation deviation of the tied candidates.
    """

    esn_score: float
    scores: dict = field(default_factory=dict)
    ranking: list = field(default_factory=list)
    deviations: dict = field(default_factory=dict)


def select(candidates, esn_W, esn_check, check, extrapolation=None):
    """Order the ``candidates`` the measured data confirm, against the ESN ``esn_W``.

    ``esn_check`` runs the plain ESN's network (which does not feed back
    unmeasured states), ``check`` the physics-informed one; both hold out the
    same stretch.  A candidate is confirmed by the measured data when its
    error over the held-out stretch is no worse than the ESN's held-out error
    (the ESN's charged for leaving the envelope along its probe).  Confirmed
    candidates that keep at least :data:`TIE_FRACTION` of the best one's
    improvement over the ESN cannot be told apart by the data; among them the
    physics decides: the one that extrapolates best to physics-solved rows it
    has not seen (``extrapolation``, an :class:`ExtrapolationCheck`) comes
    first, then the other confirmed candidates by their held-out error.

    The caller takes the first candidate of :attr:`Selection.ranking` whose
    probed held-out error (:meth:`HeldOutCheck.error`, with the probe) is
    still no worse than :attr:`Selection.esn_score`, which is what makes the
    choice never worse than the ESN on the held-out stretch.
    """
    esn_score = esn_check.error(esn_W)
    sel = Selection(esn_score)
    quick = {c.label: check.error(c.W_out, with_probe=False) for c in candidates}
    sel.scores = dict(quick)
    confirmed = [c for c in candidates if np.isfinite(quick[c.label])
                 and quick[c.label] <= esn_score]
    if not confirmed:
        return sel
    best = min(quick[c.label] for c in confirmed)
    band = best + (1.0 - TIE_FRACTION) * (esn_score - best)
    tied = [c for c in confirmed if quick[c.label] <= band]
    if extrapolation is not None:
        sel.deviations = {c.label: extrapolation.deviation(c.W_out) for c in tied}
        tied.sort(key=lambda c: sel.deviations[c.label])
    else:
        tied.sort(key=lambda c: quick[c.label])
    rest = sorted((c for c in confirmed if c not in tied), key=lambda c: quick[c.label])
    sel.ranking = tied + rest
    return sel
