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

_COLORS = {"truth": "black", "ESN": "tab:red", "PI-ESN": "tab:green", "PI-ESN-a": "tab:blue",
           "physics alone": "tab:gray", "PI-ESN-a, Alg. 1 (L-BFGS)": "tab:purple",
           "PI-ESN, Alg. 1 (L-BFGS)": "tab:olive", "PI-ESN, Alg. 1 (Adam)": "tab:olive",
           # the closed loops' ideal and the hybrid, alike in every figure
           "true physics": "0.3", "hybrid": "tab:green"}
_CYCLE = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "sklearn_piesn.plotting needs matplotlib: pip install 'sklearn-piesn[plot]'."
        ) from exc
    return plt


_LINESTYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "D", "v")


def _color(name, i):
    """The colour of a model, or of a label that starts with a model's name ("ESN, test")."""
    known = [k for k in _COLORS if name == k or name.startswith(k + ",")]
    return _COLORS[max(known, key=len)] if known else _CYCLE[i % len(_CYCLE)]


def _distinct_colors(names):
    """One colour per name: its model's (:func:`_color`), unless an earlier name took it.

    Two labels of one model ("PI-ESN-a, N_f=0", "PI-ESN-a, N_f=2000") would
    otherwise be drawn alike; the later ones take the first cycle colours no
    other name uses.
    """
    wanted = [_color(k, i) for i, k in enumerate(names)]
    spare = [c for c in _CYCLE if c not in wanted]
    out = []
    for c in wanted:
        out.append(c if c not in out else (spare.pop(0) if spare else c))
    return out


def _boundaries(boundaries):
    """``{label: time}`` from a mapping or a plain sequence of times."""
    if isinstance(boundaries, dict):
        return {str(k): float(v) for k, v in boundaries.items()}
    times = [float(b) for b in boundaries]
    if len(times) == 1:
        return {"region boundary": times[0]}
    return {f"region boundary {i + 1}": b for i, b in enumerate(times)}


def plot_prediction(
    t,
    Y_true,
    predictions,
    *,
    boundaries=(),
    output_names=None,
    output_units=None,
    time_unit=None,
    error=True,
    title=None,
    axes=None,
):
    """Plot predictions against the truth, one panel per output, errors behind.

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
    boundaries : dict of str to float, or sequence of float, default=()
        Times at which a region ends, drawn as labelled dotted vertical lines
        (e.g. ``{"colloc | test": 2800.0}`` for the end of the collocation
        region); a plain sequence gets generic labels.
    output_names, output_units : sequence of str, optional
        Axis labels per output.
    time_unit : str, optional
        Unit of ``t`` for the time axis label (``"s"``); without it the axis
        reads "time step" when ``t`` holds integers, else "time".
    error : bool, default=True
        Draw the absolute error of each model as a shaded area on a secondary
        axis in the background, as the dissertation's figures do; the legend
        names each shading.
    title : str, optional
        Figure title.
    axes : sequence of matplotlib Axes, optional
        One per output; by default a new figure with stacked panels.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure of the panels (new, or the one ``axes`` belong to).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.plotting import plot_prediction
    >>> t = np.arange(100) * 0.1
    >>> fig = plot_prediction(t, np.sin(t), {"model": np.sin(t) + 0.01},
    ...                       boundaries={"colloc | test": 5.0}, time_unit="s")
    >>> len(fig.axes)  # one panel and its error axis
    2
    >>> fig.axes[0].get_xlabel()
    'time [s]'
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
        fig, axes = plt.subplots(n_out, 1, figsize=(9, 2.3 + 1.6 * n_out), sharex=True,
                                 squeeze=False, layout="constrained")
        axes = axes[:, 0]
    else:
        axes = list(np.atleast_1d(axes))
        if len(axes) != n_out:
            raise ValueError(f"axes has {len(axes)} entries for {n_out} outputs.")
        fig = axes[0].figure
    names = output_names or [f"y{i}" for i in range(n_out)]
    units = output_units or [""] * n_out
    marks = _boundaries(boundaries)
    colors = _distinct_colors(list(preds))
    shading = []
    for j, ax in enumerate(axes):
        unit = f" [{units[j]}]" if units[j] and units[j] != "-" else ""
        if error and preds:
            ax_err = ax.twinx()
            ax.set_zorder(ax_err.get_zorder() + 1)
            ax.patch.set_visible(False)
            shading = [
                ax_err.fill_between(t, np.abs(v[:, j] - Y_true[:, j]), color=colors[i],
                                    alpha=0.18, linewidth=0, label=f"|error| {k}")
                for i, (k, v) in enumerate(preds.items())
            ]
            ax_err.set_ylabel(f"|error|{unit}", fontsize=8, color="0.4")
            ax_err.tick_params(labelsize=7, colors="0.4")
            ax_err.set_ylim(bottom=0)
        ax.plot(t, Y_true[:, j], color="black", lw=1.4, label="truth")
        for i, (k, v) in enumerate(preds.items()):
            ax.plot(t, v[:, j], color=colors[i], lw=1.0, ls=_LINESTYLES[1 + i % 3], label=k)
        for i, (label, b) in enumerate(marks.items()):
            ax.axvline(b, color="0.25", ls=":", lw=1.4, label=label)
            if j == 0:
                # on a white patch: a curve's peak may pass under the label
                ax.annotate(label, (b, 1.0), xycoords=("data", "axes fraction"),
                            xytext=(3, -3), textcoords="offset points", va="top",
                            fontsize=7, color="0.25", zorder=5,
                            bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none",
                                      alpha=0.85))
        ax.set_ylabel(f"{names[j]}{unit}")
    handles, labels = axes[0].get_legend_handles_labels()
    handles += shading
    labels += [h.get_label() for h in shading]
    # above the panels, so that it hides no data, and above the top panel's
    # axis multipliers ("1e7" for pressures in Pa) where it has them
    top = [a for a in axes[0].figure.axes if a.bbox.bounds == axes[0].bbox.bounds]
    lift = 0.07 if any(_axis_offset(a) for a in top) else 0.0
    axes[0].legend(handles, labels, loc="lower left",
                   bbox_to_anchor=(0.0, 1.02 + lift, 1.0, 0.1), mode="expand",
                   ncol=min(len(labels), 4), fontsize=8, borderaxespad=0.0)
    if time_unit:
        axes[-1].set_xlabel(f"time [{time_unit}]")
    else:
        integer = t.size and np.all(t == np.round(t))
        axes[-1].set_xlabel("time step" if integer else "time")
    if title:
        fig.suptitle(title)
    return fig



def _axis_offset(ax):
    """The multiplier or offset that the y axis writes above itself ("1e7"), or ""."""
    fmt = ax.yaxis.get_major_formatter()
    if not hasattr(fmt, "get_offset"):
        return ""
    fmt.set_locs(ax.yaxis.get_majorticklocs())
    return fmt.get_offset()

def _mark_rejected(ax, it, values, accepted, color):
    """Crosses at the iterations whose step was rejected."""
    if accepted is None:
        return
    bad = ~accepted
    if bad.any():
        ax.plot(it[bad], values[bad], ls="none", marker="x", ms=6, color=color)


def plot_training_history(history, *, curves=None, title=None, axes=None):
    r"""Plot the loss terms and loss weights during physics-informed training.

    Iteration 0 is the starting readout; a marker per outer iteration shows
    how many there were, and a cross marks an iteration whose step was
    rejected (``history_["accepted"]`` false: the readout stayed where it
    was, so a flat stretch of the curves is a run of rejected steps, not a
    drawing error).  Each weight is drawn as the factor that multiplies its
    loss: :math:`\tfrac12 e^{-s}` for the adaptive weighting (eq. 37),
    :math:`\lambda` for the fixed one (eq. 31).

    Parameters
    ----------
    history : dict of array-like
        A fitted :class:`~sklearn_piesn.PhysicsLossESNRegressor`'s
        ``history_`` (keys ``j_data``, ``j_physics`` and ``s_d``, ``s_f``
        for the adaptive weighting or ``lambda_data``, ``lambda_physics``
        for the fixed one; ``accepted`` optional).
    curves : dict of str to array-like, optional
        Extra per-iteration curves (e.g. your own validation MSE) drawn in a
        third panel.
    title : str, optional
        Figure title (e.g. the model and the plant).
    axes : sequence of matplotlib Axes, optional
        Two axes (three with ``curves``); by default a new figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure of the loss and weight panels.

    Examples
    --------
    >>> from sklearn_piesn.plotting import plot_training_history
    >>> h = {"j_data": [1e-3, 5e-4], "j_physics": [1e-2, 1e-4],
    ...      "s_d": [1.0, -3.0], "s_f": [1.0, -2.0]}
    >>> fig = plot_training_history(h)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['loss (scaled units)', 'weight of the loss']
    """
    from matplotlib.ticker import MaxNLocator

    n_panels = 3 if curves else 2
    if axes is None:
        plt = _pyplot()
        fig, axes = plt.subplots(1, n_panels, figsize=(4.4 * n_panels, 3.4), squeeze=False)
        axes = axes[0]
    else:
        axes = list(np.atleast_1d(axes))
        if len(axes) != n_panels:
            raise ValueError(f"axes must have {n_panels} entries.")
        fig = axes[0].figure
    if len(history.get("j_data", ())) == 0:
        raise ValueError(
            "history has no refinement iterations to draw: the fit ran none "
            "(PhysicsInformedESNRegressor runs Algorithm 1 only where its physics "
            "cannot be solved forward); fit a PhysicsLossESNRegressor to record them.")
    it = np.arange(len(history["j_data"]))
    acc = history.get("accepted")
    acc = None if acc is None else np.asarray(acc, dtype=float) > 0.5
    if acc is not None and acc.size:
        acc[0] = True  # the starting readout is no step
    style = dict(marker="o", ms=3.5)
    ax = axes[0]
    for key, label, color in (("j_data", r"$J_{data}$", "tab:red"),
                              ("j_physics", r"$J_{phy}$", "tab:blue")):
        v = np.asarray(history[key], float)
        ax.semilogy(it, v, label=label, color=color, **style)
        _mark_rejected(ax, it, v, acc, color)
    ax.set_title("losses")
    ax.set_ylabel("loss (scaled units)")
    ax = axes[1]
    s_d = np.asarray(history.get("s_d", []), float)
    if s_d.size and np.any(np.isfinite(s_d)):
        weights = (0.5 * np.exp(-s_d), 0.5 * np.exp(-np.asarray(history["s_f"], float)))
        labels = (r"$\frac{1}{2}e^{-s_d}$", r"$\frac{1}{2}e^{-s_f}$")
        ax.set_title("adaptive weights (eq. 37)")
    else:
        n = len(it)
        weights = (np.asarray(history.get("lambda_data", np.ones(n)), float),
                   np.asarray(history.get("lambda_physics", np.ones(n)), float))
        labels = (r"$\lambda_{data}$", r"$\lambda_{phy}$")
        ax.set_title("fixed weights (eq. 31)")
    for w, label, color in zip(weights, labels, ("tab:red", "tab:blue")):
        ax.plot(it, w, label=label, color=color, **style)
        _mark_rejected(ax, it, w, acc, color)
    if all(np.all(w > 0) for w in weights) and max(w.max() for w in weights) > 10 * min(
            w.min() for w in weights):
        ax.set_yscale("log")
    ax.set_ylabel("weight of the loss")
    if curves:
        ax = axes[2]
        for i, (k, v) in enumerate(curves.items()):
            v = np.asarray(v, float)
            ax.semilogy(np.arange(len(v)), v, label=k, color=_CYCLE[i % len(_CYCLE)], **style)
        ax.set_title("MSE")
        ax.set_ylabel("MSE")
    for ax in axes:
        ax.set_xlabel("outer iteration (0 = start)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        # a lone start (no step run) would get fractional ticks around 0
        ax.set_xlim(-0.3, max(len(it) - 1, 1) + 0.3)
        ax.grid(alpha=0.3)
    if acc is not None and (~acc).any():
        from matplotlib.lines import Line2D

        handles, lbls = axes[0].get_legend_handles_labels()
        handles.append(Line2D([], [], ls="none", marker="x", color="0.3"))
        lbls.append(f"rejected step ({int((~acc).sum())} of {len(it) - 1})")
        axes[0].legend(handles, lbls, fontsize=8)
    else:
        axes[0].legend(fontsize=8)
    for ax in axes[1:]:
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_error_vs_size(sizes, results, *, baselines=None, published=None, xlabel="size",
                       ylabel="MSE", logy=True, title=None, ax=None):
    """Plot the mean error and its spread against a size (or any swept parameter).

    Parameters
    ----------
    sizes : array-like of shape (n,)
        The x values (reservoir size N_x, training length N_t, mu, ...).
    results : dict of str to (means, stds)
        ``label -> (mean per size, std per size)``; NaN entries are skipped.
    baselines : dict of str to float, optional
        Horizontal reference lines (e.g. the ESN's error in the
        mu-robustness study).
    published : dict of str to array-like, optional
        ``label -> value per size`` of published numbers, drawn as hollow
        markers on dotted lines; NaN entries are skipped.
    xlabel, ylabel : str
        Axis labels; name the unit (``"test MSE [cm^2]"``).
    logy : bool, default=True
        Logarithmic error axis.
    title : str, optional
        Axes title.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure of ``ax`` (or a new one).

    Examples
    --------
    >>> from sklearn_piesn.plotting import plot_error_vs_size
    >>> fig = plot_error_vs_size([100, 200], {"ESN": ([1.0, 0.5], [0.2, 0.1])},
    ...                          published={"ESN, published": [0.8, 0.4]}, xlabel="N_x")
    >>> fig.axes[0].get_xlabel()
    'N_x'
    """
    if ax is None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(6, 3.8))
    else:
        fig = ax.figure
    x = np.asarray(sizes, dtype=float)
    # a line style and marker per curve, so that curves that coincide (a variant
    # that ends where its start was) stay visible
    for i, (label, (means, stds)) in enumerate(results.items()):
        m = np.asarray(means, float)
        s = np.asarray(stds, float)
        ok = np.isfinite(m) & (m > 0 if logy else True)
        if ok.any():
            ax.errorbar(x[ok], m[ok], yerr=np.nan_to_num(s[ok]), capsize=3, label=label,
                        color=_color(label, i), ls=_LINESTYLES[i % len(_LINESTYLES)],
                        marker=_MARKERS[i % len(_MARKERS)], ms=4 + (i % 3))
    for i, (label, values) in enumerate((published or {}).items()):
        v = np.asarray(values, float)
        ok = np.isfinite(v)
        if ok.any():
            ax.plot(x[ok], v[ok], ls=":", marker="o", mfc="none", ms=7,
                    color=_color(label, i), label=label)
    for i, (label, value) in enumerate((baselines or {}).items()):
        ax.axhline(value, ls=_LINESTYLES[(i + 1) % len(_LINESTYLES)], lw=1,
                   color=_color(label, i + 2), label=label)
    if logy:
        ax.set_yscale("log")
    if x.size <= 12:
        ax.set_xticks(x)
        ax.set_xticklabels([f"{v:g}" for v in x])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig
