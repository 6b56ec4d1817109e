"""What every export of a fitted network reads from the estimator."""

import numpy as np
from sklearn.utils.validation import check_is_fitted

#: How to get the optional solvers, named in every error about them.
CONTROL_EXTRA = 'pip install "sklearn-piesn[control]"'


def fitted_network(estimator):
    """The fitted network, its readout and the network output of each measured column.

    Raises :class:`~sklearn.exceptions.NotFittedError` before ``fit``.

    Returns
    -------
    network : Network
    W_out : ndarray of shape (n_network_outputs, n_readout_features)
    observed : ndarray of int of shape (n_outputs,)
        Column ``j`` of ``Y`` measures network output ``observed[j]``
        (``observed_states_`` of a PI-ESN; all outputs, in order, otherwise).
    """
    check_is_fitted(estimator, "W_out_")
    refuse = getattr(estimator, "_refuse_export", None)
    if refuse is not None:
        refuse("The export")
    observed = getattr(estimator, "observed_states_", None)
    if observed is None:
        observed = np.arange(estimator.n_outputs_)
    return estimator._network(), estimator.W_out_, np.asarray(observed, dtype=int)


def import_casadi():
    """``casadi``, or an ImportError that says which extra installs it."""
    try:
        import casadi
    except ImportError as err:
        raise ImportError(
            "The CasADi export needs the optional package casadi, which is not installed; "
            f"install the control extra: {CONTROL_EXTRA}"
        ) from err
    return casadi
