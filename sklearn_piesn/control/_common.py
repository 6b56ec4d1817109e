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


def export_dtype_and_device(dtype, device):
    """The torch dtype and device a torch export is built on, checked by name.

    Parameters
    ----------
    dtype : {"float64", "float32"} or torch.dtype
    device : str or torch.device

    Returns
    -------
    dtype : torch.dtype
    device : torch.device

    Raises
    ------
    ValueError
        Naming ``dtype`` or ``device``: another dtype, a device string torch
        does not know, or a CUDA device on a machine (or a torch build)
        without one, where torch's own error says only that it was not
        compiled with CUDA.

    Examples
    --------
    >>> from sklearn_piesn.control._common import export_dtype_and_device
    >>> export_dtype_and_device("float32", "cpu")
    (torch.float32, device(type='cpu'))
    """
    import torch

    dtypes = {"float64": torch.float64, "float32": torch.float32}
    if isinstance(dtype, torch.dtype) and dtype in dtypes.values():
        kind = dtype
    elif isinstance(dtype, str) and dtype in dtypes:
        kind = dtypes[dtype]
    else:
        raise ValueError(
            f"dtype must be 'float64' or 'float32' (or the torch dtype); got {dtype!r}.")
    try:
        where = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device must be a torch device such as 'cpu' or 'cuda:0'; got "
                         f"{device!r} ({err}).") from err
    if where.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            f"device={device!r}, but torch sees no CUDA device here (torch "
            f"{torch.__version__}, a {'CUDA' if torch.version.cuda else 'CPU-only'} build): "
            "export with device='cpu', or install a CUDA build of torch on a machine with a GPU.")
    return kind, where


def check_scenarios(rows, n_rows, what):
    """Refuse a state of ``rows`` scenarios for inputs of ``n_rows``, naming ``what`` holds them.

    Broadcast, one scenario's state would run under every row of the
    inputs.

    Examples
    --------
    >>> from sklearn_piesn.control._common import check_scenarios
    >>> check_scenarios(5, 5, "u holds")
    >>> check_scenarios(1, 5, "u holds")
    Traceback (most recent call last):
    ...
    ValueError: state holds 1 scenario(s) but u holds 5; build it with initial_state(U_past, Y_past, batch_size=5).
    """
    if rows != n_rows:
        raise ValueError(
            f"state holds {rows} scenario(s) but {what} {n_rows}; build it with "
            f"initial_state(U_past, Y_past, batch_size={n_rows}).")
