"""The benchmark picture says what it shows: one labelled row per method, a log latency axis,
every reference line in the legend."""

from __future__ import annotations

import numpy as np

from lstm_planner_core.plotting import benchmark_figure, pyplot, save_figure

NAMES = ["learned (network only)", "learned (guarantee)", "RRT-Connect + shortcut",
         "RRT* (fixed time)"]


def test_benchmark_figure_labels_rows_axes_and_reference_lines(tmp_path):
    rng = np.random.default_rng(0)
    latencies = [list(rng.lognormal(-1.0, 0.3, 50)) for _ in NAMES[:-1]] + [[50.0] * 50]
    ratios = [list(1.0 + rng.exponential(0.05, 50)) for _ in NAMES[:-1]] + [[]]
    fig = benchmark_figure(NAMES, latencies, [100.0, 100.0, 100.0, 99.4], ratios,
                           "a title", length_target=1.05)
    latency, success, length = fig.axes
    assert [t.get_text() for t in latency.get_yticklabels()] == NAMES
    assert latency.get_xscale() == "log" and "latency" in latency.get_xlabel()
    assert success.get_xlim() == (0.0, 100.0)
    assert any("99.4%" in t.get_text() for t in success.texts)
    legend = [t.get_text() for t in length.get_legend().get_texts()]
    assert legend == ["shortest path (1.0)", "target: median <= 1.05x shortest"]
    assert fig._suptitle.get_text() == "a title"
    out = save_figure(fig, tmp_path / "b.png")
    assert out.stat().st_size > 1000
    assert not pyplot().get_fignums()  # closed after saving
