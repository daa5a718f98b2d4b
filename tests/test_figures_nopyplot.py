"""Issue 14: the report figures are drawn without pyplot and leave no figure open."""

import numpy as np

import torcreep.viz.figures as figures


def test_the_lane_figures_need_no_pyplot(tmp_path):
    # review M5: viz.lanes imported pyplot and set the Agg backend at import (every
    # torcreep field run); now its figures are figures.figure's, without pyplot
    import subprocess
    import sys

    code = ("import sys, numpy as np; import matplotlib; backend = matplotlib.rcParams._get("
            "'backend'); from torcreep.viz.lanes import plot_damage; x = np.linspace(0, 10, 5); "
            f"plot_damage(x, [('a', x, x / 10)], (1.0, 0.5), {str(tmp_path / 'd.png')!r}, 't'); "
            f"plot_damage(x, [('a', x, x / 10)], (1.0, 0.5), {str(tmp_path / 'e.svg')!r}, 't', "
            "caption='c'); print('matplotlib.pyplot' in sys.modules, "
            "matplotlib.rcParams._get('backend') == backend)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False True"
    assert (tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"
    assert b"<svg" in (tmp_path / "e.svg").read_bytes()[:500]


def test_module_figures_are_not_held_by_pyplot(tmp_path):
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    x = np.linspace(0.0, 100.0, 50)
    for i in range(25):  # more than pyplot's 20-figure warning
        figures.plot_curves([("a", x, 0.3 + 0.001 * x)], tmp_path / f"c{i}.png", "t",
                            mu_clean=0.58, caption="c")
    assert len(plt.get_fignums()) == before
