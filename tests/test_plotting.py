"""The public plotting helpers."""

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sklearn_piesn.plotting import (  # noqa: E402
    plot_error_vs_size,
    plot_prediction,
    plot_training_history,
)


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def test_plot_prediction_panels_errors_and_boundaries():
    t = np.arange(200) * 0.1
    Y = np.column_stack([np.sin(t), np.cos(t)])
    fig = plot_prediction(t, Y, {"ESN": Y + 0.1, "PI-ESN-a": Y + 0.01, "failed": None},
                          boundaries={"collocation | test": 10.0}, output_names=["h1", "h2"],
                          output_units=["-", "cm"], time_unit="s")
    assert len(fig.axes) == 4  # two panels, each with its error axis
    ax = fig.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels[:3] == ["truth", "ESN", "PI-ESN-a"]
    boundary = [line for line in ax.get_lines() if line.get_label() == "collocation | test"]
    assert boundary and np.allclose(boundary[0].get_xdata(), 10.0)
    # the legend names the lines, the boundary and each model's error shading
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == ["truth", "ESN", "PI-ESN-a", "collocation | test", "|error| ESN",
                      "|error| PI-ESN-a"]
    panels, error_axes = fig.axes[:2], fig.axes[2:]
    assert [a.get_ylabel() for a in panels] == ["h1", "h2 [cm]"]
    assert [a.get_ylabel() for a in error_axes] == ["|error|", "|error| [cm]"]
    assert panels[1].get_xlabel() == "time [s]"


def test_two_labels_of_one_model_are_drawn_apart():
    # "PI-ESN-a, N_f=0" and "PI-ESN-a, N_f=2000" took the same blue, dashed
    t = np.arange(100) * 0.1
    Y = np.sin(t)[:, None]
    fig = plot_prediction(t, Y, {"ESN": Y + 0.1, "PI-ESN-a, N_f=0": Y + 0.2,
                                 "PI-ESN-a, N_f=2000": Y + 0.01})
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    a, b = lines["PI-ESN-a, N_f=0"], lines["PI-ESN-a, N_f=2000"]
    assert a.get_color() != b.get_color() and a.get_linestyle() != b.get_linestyle()
    assert len({lines[k].get_color() for k in ("ESN", "PI-ESN-a, N_f=0",
                                               "PI-ESN-a, N_f=2000")}) == 3


def test_plot_prediction_time_axis_without_a_unit():
    fig = plot_prediction(np.arange(10), np.arange(10.0), {"m": np.arange(10.0)}, boundaries=[5])
    assert fig.axes[0].get_xlabel() == "time step"
    assert "region boundary" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_plot_prediction_without_error_into_given_axes():
    fig, ax = plt.subplots()
    out = plot_prediction(np.arange(10), np.arange(10.0), {"m": np.arange(10.0)}, error=False,
                          axes=[ax])
    assert out is fig and len(fig.axes) == 1


def test_plot_prediction_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        plot_prediction(np.arange(10), np.zeros((10, 2)), {"m": np.zeros((10, 3))})


def test_plot_training_history_adaptive_fixed_and_curves():
    h = {"j_data": [1e-3, 1e-4, 5e-5], "j_physics": [1e-1, 1e-3, 1e-4],
         "s_d": [1.0, -2.0, -4.0], "s_f": [1.0, -1.0, -3.0]}
    fig = plot_training_history(h)
    assert "adaptive" in fig.axes[1].get_title()
    # the weights panel shows the factors that multiply the losses: e^{-s} / 2
    lines = fig.axes[1].get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), 0.5 * np.exp(-np.array(h["s_d"])))
    assert all(ax.get_ylabel() for ax in fig.axes)
    h_fixed = {"j_data": [1e-3, 1e-4], "j_physics": [1e-1, 1e-3], "s_d": [np.nan, np.nan],
               "s_f": [np.nan, np.nan], "lambda_data": [1, 1], "lambda_physics": [1, 1]}
    fig = plot_training_history(h_fixed, curves={"test MSE": [1.0, 0.5]})
    assert len(fig.axes) == 3 and "fixed" in fig.axes[1].get_title()


def test_plot_training_history_integer_ticks_and_rejected_steps():
    h = {"j_data": [1e-9, 1e-9, 1e-9], "j_physics": [1e-6, 1e-6, 1e-6],
         "s_d": [-20.6] * 3, "s_f": [-14.7] * 3, "accepted": [1.0, 0.0, 0.0]}
    fig = plot_training_history(h)
    fig.canvas.draw()
    for ax in fig.axes:
        ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "rejected step (2 of 2)" in legend
    crosses = [line for line in fig.axes[0].get_lines() if line.get_marker() == "x"]
    assert crosses and all(list(line.get_xdata()) == [1, 2] for line in crosses)


def test_plot_error_vs_size_with_baselines_published_and_nans():
    fig = plot_error_vs_size([1, 2, 3], {"ESN": ([1.0, np.nan, 0.5], [0.1, 0.1, 0.1])},
                             baselines={"ref": 0.7}, published={"ESN, published": [0.9, 0.8,
                                                                                    np.nan]},
                             xlabel="N_t", ylabel="test MSE [cm^2]")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "N_t" and ax.get_yscale() == "log"
    assert ax.get_ylabel() == "test MSE [cm^2]"
    assert list(ax.get_xticks()) == [1, 2, 3]
    assert any(len(line.get_ydata()) == 2 and np.allclose(line.get_ydata(), 0.7)
               for line in ax.get_lines())
    pub = [line for line in ax.get_lines() if line.get_label() == "ESN, published"]
    assert pub and list(pub[0].get_ydata()) == [0.9, 0.8]


def test_plot_training_history_of_a_fit_without_refinement_names_the_fix():
    with pytest.raises(ValueError, match="PhysicsLossESNRegressor"):
        plot_training_history({})


def test_noise_figure_draws_exact_runs_on_a_labelled_floor():
    # an exact 0 has no place on a log axis: the hybrid that keeps exact
    # physics vanished from the figure; it now sits on a floor line that says so
    from sklearn_piesn._experiments._greybox_figures import noise_figure

    records = [dict(table="four-tank", condition=f"noise {z:.0%}", model=m, run=k,
                    mse_test=v * (1 + k))
               for z in (0.0, 0.05) for k in range(3)
               for m, v in (("ESN", 10.0), ("PI-ESN-a", 0.1), ("hybrid", 0.0))]
    fig = noise_figure(records)
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    floor = 1e-12 * 20.0          # the largest median, the ESN's 10 * 2
    hybrid = lines["hybrid (median; points: runs)"]
    np.testing.assert_allclose(hybrid.get_ydata(), floor)
    assert any("exact to rounding" in t.get_text() for t in ax.texts)
    plt.close(fig)


@pytest.mark.parametrize("magnitude, lifted", [(1.0, False), (1e7, True)])
def test_the_legend_clears_the_top_panels_axis_multiplier(magnitude, lifted):
    # pressures in Pa: the axis writes '1e7' above itself, where the legend sat
    t = np.arange(50.0)
    truth = magnitude * (1.0 + 0.1 * np.sin(t / 5))[:, None]
    fig = plot_prediction(t, truth, {"model": 1.01 * truth}, output_units=["Pa"])
    ax = fig.axes[0]
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    offset = ax.yaxis.get_offset_text()
    assert bool(offset.get_text()) is lifted
    if lifted:
        assert legend.y0 >= offset.get_window_extent().y1
    plt.close(fig)


def test_closed_loops_that_agree_stay_apart_to_the_eye():
    # the true physics' loop lay exactly under the hybrid's, both thin and solid
    from sklearn_piesn.control import ClosedLoopResult, plot_closed_loop

    run = ClosedLoopResult(
        t=np.array([0.0, 0.5, 1.0]), Y=np.array([[1.0], [1.3], [1.5]]),
        U=np.array([[2.0], [2.0]]), set_points=np.full((3, 1), 1.5), controlled=(0,),
        input_bounds=np.array([[0.0], [2.0]]), output_bounds=np.array([[0.0], [2.0]]),
        cpu_time=np.zeros(2), wall_time=np.zeros(2), dt=0.5)
    fig = plot_closed_loop({"true physics": run, "hybrid": run, "ESN": run, "user's": run})
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() in
             ("true physics", "hybrid", "ESN", "user's")]
    styles = [(ln.get_linewidth(), ln.get_linestyle()) for ln in lines]
    assert len(set(styles)) == 4                       # each loop its own width and dash
    widths = [w for w, _ in styles]
    assert widths == sorted(widths, reverse=True)      # the first underneath, widest
