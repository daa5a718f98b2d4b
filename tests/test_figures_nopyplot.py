"""Issue 14: the report figures are drawn without pyplot and leave no figure open."""

import numpy as np

import torcreep.viz.figures as figures


def test_a_pyplot_figure_given_to_finish_is_closed(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    figures._finish(fig, tmp_path / "a.png", caption="a caption")
    assert len(plt.get_fignums()) == before  # viz.lanes hands its pyplot figures to _finish
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"


def test_module_figures_are_not_held_by_pyplot(tmp_path):
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    x = np.linspace(0.0, 100.0, 50)
    for i in range(25):  # more than pyplot's 20-figure warning
        figures.plot_curves([("a", x, 0.3 + 0.001 * x)], tmp_path / f"c{i}.png", "t",
                            mu_clean=0.58, caption="c")
    assert len(plt.get_fignums()) == before
