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
                          boundaries=[10.0], output_names=["h1", "h2"], output_units=["-", "cm"])
    assert len(fig.axes) == 4  # two panels, each with its error axis
    ax = fig.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels[:3] == ["truth", "ESN", "PI-ESN-a"]
    assert any(len(line.get_xdata()) == 2 and np.allclose(line.get_xdata(), 10.0)
               for line in ax.get_lines())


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
    h_fixed = {"j_data": [1e-3, 1e-4], "j_physics": [1e-1, 1e-3], "s_d": [np.nan, np.nan],
               "s_f": [np.nan, np.nan], "lambda_data": [1, 1], "lambda_physics": [1, 1]}
    fig = plot_training_history(h_fixed, curves={"test MSE": [1.0, 0.5]})
    assert len(fig.axes) == 3 and "fixed" in fig.axes[1].get_title()


def test_plot_error_vs_size_with_baselines_and_nans():
    fig = plot_error_vs_size([1, 2, 3], {"ESN": ([1.0, np.nan, 0.5], [0.1, 0.1, 0.1])},
                             baselines={"ref": 0.7}, xlabel="N_t")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "N_t" and ax.get_yscale() == "log"
    assert any(len(line.get_ydata()) == 2 and np.allclose(line.get_ydata(), 0.7)
               for line in ax.get_lines())
