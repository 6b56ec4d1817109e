"""The figure of closed-loop runs: controlled outputs with their set points, and inputs."""

import numpy as np

from ..plotting import _distinct_colors

__all__ = ["plot_closed_loop"]


def _changes(set_points):
    """Indices where the set point changes (the first row included)."""
    moved = np.any(np.diff(set_points, axis=0) != 0, axis=1)
    return np.r_[0, np.flatnonzero(moved) + 1]


def plot_closed_loop(results, output_names=None, output_units=None, input_names=None,
                     input_units=None, time_unit="s", title=None):
    """Plot the controlled outputs, set points and inputs of closed-loop runs, a panel each.

    Each controlled output gets a panel with every model's run and the set
    point (dashed black); each input a panel with its bounds (grey).  The
    first run is drawn as a wide pale band and the later ones thinner, each
    in its own dash pattern, so that runs that agree stay apart to the eye.  Set-point
    changes are dotted vertical lines labelled with the new targets.

    Parameters
    ----------
    results : dict of str to ClosedLoopResult
        Runs of the same set points, by the name of the controller's model.
    output_names, output_units : sequence of str, optional
        Of every plant output (the controlled ones are picked), for the
        output panels' labels; default ``y0, y1, ...`` without units.
    input_names, input_units : sequence of str, optional
        Of every plant input, for the input panels' labels; default
        ``u0, u1, ...`` without units.
    time_unit : str, default="s"
        Unit of ``ClosedLoopResult.t``, for the time axis's label.
    title : str, optional
        The figure's title; none by default.

    Returns
    -------
    fig : matplotlib.figure.Figure
        One panel per controlled output, then one per input, sharing the
        time axis; the legend below the panels.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.control import (PhysicsPredictor, TrackingMPC, closed_loop,
    ...                                    plot_closed_loop)
    >>> plant = FourTank()
    >>> U0 = np.full((5, 2), 2.0)
    >>> Y0 = plant.simulate(U0, y0=plant.steady_state(2.0, 2.0), dt=1.0)
    >>> mpc = TrackingMPC(PhysicsPredictor(plant, 1.0), plant.input_bounds, horizon=5,
    ...                   controlled=(0, 1))
    >>> res = closed_loop(plant, mpc, np.tile(plant.steady_state(3, 2)[:2], (20, 1)), U0, Y0)
    >>> fig = plot_closed_loop({"true physics": res}, plant.state_names, plant.state_units,
    ...                        plant.input_names, plant.input_units)
    >>> len(fig.axes)
    4
    """
    import matplotlib.pyplot as plt

    first = next(iter(results.values()))
    controlled = list(first.controlled)
    n_out = first.Y.shape[1]
    n_in = first.U.shape[1]
    output_names = list(output_names or [f"y{j}" for j in range(n_out)])
    output_units = list(output_units or [""] * n_out)
    input_names = list(input_names or [f"u{j}" for j in range(n_in)])
    input_units = list(input_units or [""] * n_in)
    n_panels = len(controlled) + n_in
    fig, axes = plt.subplots(n_panels, 1, figsize=(9, 2.1 * n_panels + 0.6), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    # a model keeps its colour from figure to figure (the ESN red, the PI-ESN-a blue)
    colors = _distinct_colors(list(results))
    t = first.t
    for m, (name, res) in enumerate(results.items()):
        # loops that track alike lie on top of each other: the first is a wide
        # pale band and the later ones thinner, each in its own dash, so that
        # every loop stays visible where they agree
        style = dict(color=colors[m], lw=max(1.4, 3.2 - 0.6 * m),
                     alpha=0.5 if m == 0 else 0.95,
                     ls="-" if m == 0 else ("-", "--", "-.", ":")[m % 4], label=name)
        for i, c in enumerate(controlled):
            axes[i].plot(res.t, res.Y[:, c], **style)
        for j in range(n_in):
            axes[len(controlled) + j].step(res.t[:-1], res.U[:, j], where="post", **style)
    for i, c in enumerate(controlled):
        ax = axes[i]
        ax.plot(t, first.set_points[:, i], "k--", lw=1.2, label="set point")
        unit = f" [{output_units[c]}]" if output_units[c] else ""
        ax.set_ylabel(f"{output_names[c]}{unit}")
    lo, hi = first.input_bounds
    for j in range(n_in):
        ax = axes[len(controlled) + j]
        for b, label in ((lo[j], "input bounds"), (hi[j], None)):
            ax.axhline(b, color="0.6", lw=1.0, ls="-", label=label)
        unit = f" [{input_units[j]}]" if input_units[j] else ""
        ax.set_ylabel(f"{input_names[j]}{unit}")
    changes = _changes(first.set_points)
    for k, idx in enumerate(changes):
        for ax in axes:
            if idx > 0:
                ax.axvline(t[idx], color="0.3", ls=":", lw=1.0)
        units = {output_units[c] for c in controlled}
        shared = f" {units.pop()}" if len(units) == 1 and "" not in units else ""
        target = ", ".join(
            f"{output_names[c]} {first.set_points[idx, i]:.3g}"
            + ("" if shared else f" {output_units[c]}".rstrip())
            for i, c in enumerate(controlled)) + shared
        axes[0].annotate(f"set point {k + 1}\n{target}", xy=(t[idx], 1.0),
                         xycoords=("data", "axes fraction"), xytext=(3, 3),
                         textcoords="offset points", fontsize=7, va="bottom")
    axes[-1].set_xlabel(f"time [{time_unit}]")
    handles, labels = [], []
    for ax in (axes[0], axes[-1]):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    ncol = min(len(labels), 4)
    rows = -(-len(labels) // ncol)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.012 + 0.022 * rows, 1, 0.97 if title else 1))
    return fig
