"""Plots of predictions, training curves and error studies.

These are the figures of the dissertation's chapter 5, for any plant:

- :func:`plot_prediction`: free-run predictions against the truth, with the
  absolute error of each model in the background and the region boundaries
  (collocation | test) as dashed lines (figs. 23, 29, 35, 41);
- :func:`plot_training_history`: the losses and the adaptive weights during
  physics-informed training, from ``history_`` (figs. 22, 28, 34, 40);
- :func:`plot_error_vs_size`: mean error with its spread against a size or
  parameter, with optional horizontal baselines (figs. 30, 31, 36).

matplotlib is an optional dependency (``pip install sklearn-piesn[plot]``).
Each function draws into the axes it is given, or creates a new figure with
:mod:`matplotlib.pyplot`, and returns the figure.
"""

import numpy as np

__all__ = ["plot_prediction", "plot_training_history", "plot_error_vs_size"]

_COLORS = {"truth": "black", "ESN": "tab:red", "PI-ESN": "tab:green", "PI-ESN-a": "tab:blue"}
_CYCLE = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "sklearn_piesn.plotting needs matplotlib: pip install 'sklearn-piesn[plot]'."
        ) from exc
    return plt


def _color(name, i):
    return _COLORS.get(name, _CYCLE[i % len(_CYCLE)])


def plot_prediction(
    t,
    Y_true,
    predictions,
    *,
    boundaries=(),
    output_names=None,
    output_units=None,
    error=True,
    title=None,
    axes=None,
):
    """Predictions against the truth, one panel per output, errors behind.

    Parameters
    ----------
    t : array-like of shape (n_steps,)
        Time of each row (or the step index).
    Y_true : array-like of shape (n_steps,) or (n_steps, n_outputs)
        The plant's outputs.
    predictions : dict of str to array-like
        ``model name -> predicted outputs`` of the same shape as ``Y_true``
        (e.g. ``{"ESN": ..., "PI-ESN-a": ...}``).  ``None`` values are
        skipped (a run that failed).
    boundaries : sequence of float, default=()
        Times at which a region ends (e.g. the end of the collocation region),
        drawn as dashed vertical lines.
    output_names, output_units : sequence of str, optional
        Axis labels per output.
    error : bool, default=True
        Draw the absolute error of each model as a shaded area on a secondary
        axis in the background, as the dissertation's figures do.
    title : str, optional
        Figure title.
    axes : sequence of matplotlib Axes, optional
        One per output; by default a new figure with stacked panels.

    Returns
    -------
    fig : matplotlib.figure.Figure

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.plotting import plot_prediction
    >>> t = np.arange(100) * 0.1
    >>> fig = plot_prediction(t, np.sin(t), {"model": np.sin(t) + 0.01}, boundaries=[5.0])
    >>> len(fig.axes)  # one panel and its error axis
    2
    """
    t = np.asarray(t, dtype=float)
    Y_true = np.asarray(Y_true, dtype=float)
    if Y_true.ndim == 1:
        Y_true = Y_true[:, None]
    n_out = Y_true.shape[1]
    preds = {}
    for k, v in predictions.items():
        if v is None:
            continue
        v = np.asarray(v, dtype=float).reshape(len(Y_true), -1)
        if v.shape != Y_true.shape:
            raise ValueError(f"prediction {k!r} has shape {v.shape}; expected {Y_true.shape}.")
        preds[k] = v
    if axes is None:
        plt = _pyplot()
        fig, axes = plt.subplots(n_out, 1, figsize=(9, 1.9 + 1.6 * n_out), sharex=True,
                                 squeeze=False)
        axes = axes[:, 0]
    else:
        axes = list(np.atleast_1d(axes))
        if len(axes) != n_out:
            raise ValueError(f"axes has {len(axes)} entries for {n_out} outputs.")
        fig = axes[0].figure
    names = output_names or [f"y{i}" for i in range(n_out)]
    units = output_units or [""] * n_out
    for j, ax in enumerate(axes):
        if error and preds:
            ax_err = ax.twinx()
            ax.set_zorder(ax_err.get_zorder() + 1)
            ax.patch.set_visible(False)
            for i, (k, v) in enumerate(preds.items()):
                ax_err.fill_between(t, np.abs(v[:, j] - Y_true[:, j]), color=_color(k, i),
                                    alpha=0.18, linewidth=0)
            ax_err.set_ylabel("|error|", fontsize=8, color="0.4")
            ax_err.tick_params(labelsize=7, colors="0.4")
            ax_err.set_ylim(bottom=0)
        ax.plot(t, Y_true[:, j], color="black", lw=1.4, label="truth")
        for i, (k, v) in enumerate(preds.items()):
            ax.plot(t, v[:, j], color=_color(k, i), lw=1.0, ls="--", label=k)
        for b in boundaries:
            ax.axvline(b, color="tab:blue", ls=":", lw=1.2)
        unit = f" [{units[j]}]" if units[j] and units[j] != "-" else ""
        ax.set_ylabel(f"{names[j]}{unit}")
    axes[0].legend(loc="upper right", fontsize=8, ncol=len(preds) + 1)
    axes[-1].set_xlabel("time")
    if title:
        fig.suptitle(title)
    return fig


def plot_training_history(history, *, curves=None, title=None, axes=None):
    """Loss terms and loss weights during physics-informed training.

    Parameters
    ----------
    history : dict of array-like
        A fitted :class:`~sklearn_piesn.PhysicsInformedESNRegressor`'s
        ``history_`` (keys ``j_data``, ``j_physics`` and ``s_d``, ``s_f``
        for the adaptive weighting or ``lambda_data``, ``lambda_physics``
        for the fixed one); row 0 is the pretrained ridge readout.
    curves : dict of str to array-like, optional
        Extra per-iteration curves (e.g. your own validation MSE) drawn in a
        third panel.
    title : str, optional
    axes : sequence of matplotlib Axes, optional
        Two axes (three with ``curves``); by default a new figure.

    Returns
    -------
    fig : matplotlib.figure.Figure

    Examples
    --------
    >>> from sklearn_piesn.plotting import plot_training_history
    >>> h = {"j_data": [1e-3, 5e-4], "j_physics": [1e-2, 1e-4],
    ...      "s_d": [1.0, -3.0], "s_f": [1.0, -2.0]}
    >>> fig = plot_training_history(h)
    >>> len(fig.axes)
    2
    """
    n_panels = 3 if curves else 2
    if axes is None:
        plt = _pyplot()
        fig, axes = plt.subplots(1, n_panels, figsize=(4.2 * n_panels, 3.2), squeeze=False)
        axes = axes[0]
    else:
        axes = list(np.atleast_1d(axes))
        if len(axes) != n_panels:
            raise ValueError(f"axes must have {n_panels} entries.")
        fig = axes[0].figure
    it = np.arange(len(history["j_data"]))
    ax = axes[0]
    ax.semilogy(it, np.asarray(history["j_data"], float), label=r"$J_{data}$", color="tab:red")
    ax.semilogy(it, np.asarray(history["j_physics"], float), label=r"$J_{phy}$",
                color="tab:blue")
    ax.set_xlabel("iteration")
    ax.set_title("losses")
    ax.legend(fontsize=8)
    ax = axes[1]
    s_d = np.asarray(history.get("s_d", []), float)
    if s_d.size and np.any(np.isfinite(s_d)):
        ax.plot(it, s_d, label=r"$s_d$", color="tab:red")
        ax.plot(it, np.asarray(history["s_f"], float), label=r"$s_f$", color="tab:blue")
        ax.set_title("adaptive weights (eq. 37)")
    else:
        ax.plot(it, np.asarray(history.get("lambda_data", np.ones(len(it))), float),
                label=r"$\lambda_{data}$", color="tab:red")
        ax.plot(it, np.asarray(history.get("lambda_physics", np.ones(len(it))), float),
                label=r"$\lambda_{phy}$", color="tab:blue")
        ax.set_title("fixed weights (eq. 31)")
    ax.set_xlabel("iteration")
    ax.legend(fontsize=8)
    if curves:
        ax = axes[2]
        for i, (k, v) in enumerate(curves.items()):
            v = np.asarray(v, float)
            ax.semilogy(np.arange(len(v)), v, label=k, color=_CYCLE[i % len(_CYCLE)])
        ax.set_xlabel("iteration")
        ax.set_title("MSE")
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_error_vs_size(
    sizes,
    results,
    *,
    baselines=None,
    xlabel="size",
    ylabel="MSE",
    logy=True,
    title=None,
    ax=None,
):
    """Mean error and its spread against a size (or any swept parameter).

    Parameters
    ----------
    sizes : array-like of shape (n,)
        The x values (reservoir size N_x, training length N_t, mu, ...).
    results : dict of str to (means, stds)
        ``label -> (mean per size, std per size)``; NaN entries are skipped.
    baselines : dict of str to float, optional
        Horizontal reference lines (e.g. the ESN's error in the
        mu-robustness study).
    xlabel, ylabel : str
    logy : bool, default=True
        Logarithmic error axis.
    title : str, optional
    ax : matplotlib Axes, optional

    Returns
    -------
    fig : matplotlib.figure.Figure

    Examples
    --------
    >>> from sklearn_piesn.plotting import plot_error_vs_size
    >>> fig = plot_error_vs_size([100, 200], {"ESN": ([1.0, 0.5], [0.2, 0.1])},
    ...                          xlabel="N_x")
    >>> fig.axes[0].get_xlabel()
    'N_x'
    """
    if ax is None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(6, 3.8))
    else:
        fig = ax.figure
    x = np.asarray(sizes, dtype=float)
    for i, (label, (means, stds)) in enumerate(results.items()):
        m = np.asarray(means, float)
        s = np.asarray(stds, float)
        ok = np.isfinite(m)
        ax.errorbar(x[ok], m[ok], yerr=np.nan_to_num(s[ok]), marker="o", ms=4, capsize=3,
                    label=label, color=_color(label, i))
    for i, (label, value) in enumerate((baselines or {}).items()):
        ax.axhline(value, ls="--", lw=1, color=_CYCLE[(i + 2) % len(_CYCLE)], label=label)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig
