r"""The stage of a hybrid fit that chooses the physics its hybrids are built on.

A hybrid steps a physics model and its network learns what that model
misses (:mod:`~sklearn_piesn.training._hybrid_network`).  The better that
backbone, the less there is to learn: where the rule has also estimated the
physics with a linear error term
(:mod:`~sklearn_piesn.training._hybrid_error_term`), the hybrids step
whichever of it and the estimated physics has the lower held-out error of
its own free run over the rule's first fold:

.. math::

    b = \arg\min_{m \in \{\text{estimated},\ \text{linear error term}\}}
        E_{held}(m)

with :math:`E_{held}` the normalised mean squared error of the rule
(:class:`~sklearn_piesn.training._rule.CandidateScore`), a tie keeping the
estimated physics.  Only the first fold counts: its blocks are the held-out
ends of the sequences, which neither estimate on the heads has seen, where
the later folds' blocks are in the whole record both estimates were fitted to
(and the error term's 28 coefficients on a four-tank fit what they have seen
better than the two outlet areas do).  The physics alone decides because it
has no correction to hide a poor backbone behind.

On the four-tank with a leak its equations lack (the mismatch study's (c),
ten reservoirs, no noise), the hybrids on the estimated physics ended at a
mean test MSE of 0.0202 cm^2; the rule, choosing the physics with its error
term in most runs, at 8.96e-6; with the hybrids on the error term, at
4.6e-7, a hybrid winning the runs where the error term alone was not exact
(``benchmarks/bench_linear_error.py``).
"""

import numpy as np

from ._rule import LINEAR_ERROR, penalised_error

__all__ = ["ESTIMATED", "choose_backbone"]

#: The backbone that is the physics with the estimated parameters.
ESTIMATED = "estimated"


def choose_backbone(Y_held, estimated_run, error_term_run, envelope):
    """The physics the hybrids step: ``"estimated"`` or ``"linear error term"``.

    Parameters
    ----------
    Y_held : ndarray of shape (n_steps, n_observed)
        The first fold's held-out outputs, its blocks one after the other.
    estimated_run, error_term_run : ndarray of shape (n_steps, n_observed)
        The free runs of the physics alone over them, as the sensors read
        them: with the estimated parameters, and with its linear error term
        (both estimated on the heads).
    envelope : OutputEnvelope
        Of the measured outputs.

    Returns
    -------
    str
        :data:`ESTIMATED` or :data:`~sklearn_piesn.training._rule.LINEAR_ERROR`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.training._hybrid_backbone import choose_backbone
    >>> from sklearn_piesn._envelope import OutputEnvelope
    >>> Y = np.zeros((4, 1))
    >>> env = OutputEnvelope(np.array([-1.0]), np.array([1.0]), "output_range")
    >>> choose_backbone(Y, Y + 0.1, Y + 0.05, env), choose_backbone(Y, Y, Y, env)
    ('linear error term', 'estimated')
    """
    n_obs = Y_held.shape[1]
    held, _ = penalised_error(Y_held, np.stack([estimated_run, error_term_run]),
                              np.empty((2, 0, n_obs)), envelope.lo, envelope.hi)
    held = np.where(np.isfinite(held), held, np.inf)
    return LINEAR_ERROR if held[1] < held[0] else ESTIMATED
