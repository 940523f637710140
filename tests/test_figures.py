"""What the figures promise a reader: no legend over the data, coinciding curves still told apart, integer counts."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from usps import sim  # noqa: E402
from usps.analysis import plots  # noqa: E402


@pytest.fixture(scope="module")
def runs():
    return {("fig2a", c): sim.simulate("fig2a", c, duration=8.0, dt=0.01) for c in ("sat-pd", "nested-sat2")}


def drawn(monkeypatch, draw):
    """The figure a plotting function made, kept open instead of saved."""
    made = []
    monkeypatch.setattr(plots, "_finish", lambda plt_, fig, path: (fig.canvas.draw(), made.append(fig)))
    draw()
    return made[0]


def test_fig2_legends_sit_beside_the_data_and_controllers_differ_in_style(runs, monkeypatch):
    fig = drawn(monkeypatch, lambda: plots.fig2(runs, "unused.png"))
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        legend = ax.get_legend()
        assert legend is not None
        assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
        styles = {line.get_linestyle() for line in ax.get_lines() if not line.get_label().startswith("_")}
        assert len(styles) == 2  # one per controller
    plt.close(fig)


def test_sweep_histogram_counts_are_whole_runs(monkeypatch):
    import pyarrow as pa

    t = pa.table({"converged": np.array([True] * 7), "settling_time": np.linspace(1, 2, 7),
                  "final_error": np.full(7, 1e-3), "max_swing": np.linspace(0.01, 0.1, 7)})
    fig = drawn(monkeypatch, lambda: plots.sweep_histograms(t, "unused.png"))
    for ax in fig.axes:
        ticks = ax.get_yticks()
        assert np.allclose(ticks, np.round(ticks))
    assert "[rad]" in fig.axes[2].get_xlabel()
    plt.close(fig)
