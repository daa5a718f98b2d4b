"""Issue 15: report-ready figures: titles, the clean level in the legend, coinciding curves
told apart, a caption line, PNG/SVG/PDF, 200 dpi, a colour scale for many passes."""

import pytest

import torcreep.viz.figures as figures
from torcreep.cli import main


@pytest.fixture
def drawn(monkeypatch):
    """The figures the command draws, (figure, path, caption), kept open for inspection."""
    import matplotlib.pyplot as plt

    kept = []
    real = figures.finish

    def keep(fig, path, caption=""):
        kept.append((fig, path, caption))
        return path

    monkeypatch.setattr(figures, "finish", keep)
    yield kept
    for fig, *_ in kept:
        plt.close(fig)
    assert real


def _by_name(drawn):
    return {p.name.split(".")[0]: (fig, cap) for fig, p, cap in drawn}


def _legend(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def test_fig47_study_titles_say_which_report_figure(tmp_path, drawn):
    assert main(["field", "--scenario", "fig47", "--out", str(tmp_path / "o")]) == 0
    figs = _by_name(drawn)
    track, cap = figs["track"]
    assert track._suptitle.get_text() == "Figure 47 (fig47): FM-A, 0.2 g before every axle"
    passes, _ = figs["passes"]
    assert passes.axes[0].get_title() == \
        "Figure 49 (fig47): friction along the track for selected passes"  # was "fig47: ..."
    assert cap == ("Q = 80 kN; v = 10 m/s; creepage 5 %; FM-A; 0.2 g before every axle; "
                   "100 passes, 298 m")
    assert "clean rail (mu = 0.58)" in _legend(passes.axes[0])
    assert "clean rail (mu = 0.58)" in _legend(track.axes[1])


def test_command_line_track_title_does_not_repeat_the_product(tmp_path, drawn):
    assert main(["field", "--passes", "5", "--length", "30", "--every", "2", "--load", "90kN",
                 "--creepage", "1%", "--out", str(tmp_path / "o")]) == 0
    track, cap = _by_name(drawn)["track"]
    assert track._suptitle.get_text() == "FM-A, 0.2 g before every 2nd axle"  # was "FM-A: FM-A, ..."
    assert cap == ("Q = 90 kN; v = 10 m/s; creepage 1 %; FM-A; 0.2 g before every 2nd axle; "
                   "5 passes, 29 m")


def test_fig52_coinciding_curves_are_told_apart(tmp_path, drawn):
    assert main(["field", "--scenario", "fig52", "--out", str(tmp_path / "o")]) == 0
    fig, cap = _by_name(drawn)["patterns"]
    ax = fig.axes[0]
    assert ax.get_title() == "Figure 52 (fig52): application patterns compared"
    labels = _legend(ax)
    # case A reaches a steady state: passes 100 and 101 coincide (4 entries, 3 visible lines)
    assert labels == ["A: 0.05 g every pass, pass 100",
                      "A: 0.05 g every pass, pass 101 (same as pass 100)",
                      "B: 0.2 g every 4th pass, pass 100", "B: 0.2 g every 4th pass, pass 101",
                      "clean rail (mu = 0.58)"]
    styles = [line.get_linestyle() for line in ax.get_lines()[:4]]
    assert styles[0] != styles[1]  # the coinciding one is dashed over the solid one
    assert cap == "Q = 80 kN; v = 10 m/s; creepage 5 %; FM-A; 101 passes, 298 m"  # no pattern


def test_coinciding_is_a_tolerance_on_the_plotted_values():
    import numpy as np

    x = np.linspace(0, 1, 5)
    y = np.linspace(0.3, 0.5, 5)
    curves = [("a", x, y), ("b", x, y + 1e-4), ("c", x, y + 1e-2), ("d", x, y - 2e-4)]
    assert figures.coinciding(curves) == [None, 0, None, 0]


def test_many_passes_get_a_colour_scale_not_a_legend(tmp_path, drawn):
    assert main(["field", "--passes", "40", "--length", "30", "--keep", "all",
                 "--out", str(tmp_path / "o")]) == 0
    fig, _ = _by_name(drawn)["passes"]
    ax = fig.axes[0]
    assert _legend(ax) == ["clean rail (mu = 0.58)"]  # not 40 entries
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "pass (40 passes drawn)"  # colour bar
    assert len(ax.collections[0].get_segments()) == 40


def test_few_passes_keep_their_legend(tmp_path, drawn):
    assert main(["field", "--passes", "12", "--length", "30", "--keep", "all",
                 "--out", str(tmp_path / "o")]) == 0
    fig, _ = _by_name(drawn)["passes"]
    assert len(_legend(fig.axes[0])) == 13  # 12 passes and the clean rail


@pytest.mark.parametrize("fmt,magic", [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_figure_formats(tmp_path, fmt, magic):
    out = tmp_path / "o"
    assert main(["field", "--passes", "3", "--length", "30", "--fig-format", fmt,
                 "--out", str(out)]) == 0
    for name in ("track", "passes"):
        assert (out / f"{name}.{fmt}").read_bytes()[:len(magic)] == magic


def test_png_is_200_dpi(tmp_path):
    from PIL import Image

    out = tmp_path / "o"
    assert main(["field", "--passes", "3", "--length", "30", "--out", str(out)]) == 0
    img = Image.open(out / "passes.png")
    # 7.5 x 4.6 in at 200 dpi = 1500 x 920 px; matplotlib versions round the height either way
    assert img.size[0] == 1500 and abs(img.size[1] - 920) <= 1
    assert img.info["dpi"] == pytest.approx((200, 200), abs=0.01)


def test_fig_format_is_checked_by_argparse(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["field", "--fig-format", "jpg", "--out", "x"])
    assert exc.value.code == 2
    assert "argument --fig-format: invalid choice: 'jpg'" in capsys.readouterr().err
