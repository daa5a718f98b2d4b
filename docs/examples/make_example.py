"""Regenerate the worked example of docs/measured.md: a twin-disc log with two hidden effects.

    python docs/examples/make_example.py

Writes docs/examples/twin_disc_fm_a.csv and .toml (synthetic: the model with a
measurement gain of 1.15 and a clean-friction drift of +0.06 over ~1500 cycles,
plus noise 0.005), then runs `torcreep diagnose` into docs/examples/diagnosis/.
"""

from pathlib import Path

from torcreep.cli import main
from torcreep.diagnosis.synthetic import make_experiment, write_experiment

HERE = Path(__file__).resolve().parent

exp = make_experiment("twin-disc", {"gain": 1.15, "offset": 0.0, "drift": 0.06,
                                    "drift_cycles": 1500.0}, noise=0.005, seed=42, n=5000,
                      covariates=("temperature",))
write_experiment(exp, HERE / "twin_disc_fm_a.csv", HERE / "twin_disc_fm_a.toml")
raise SystemExit(main(["diagnose", str(HERE / "twin_disc_fm_a.csv"), "--meta",
                       str(HERE / "twin_disc_fm_a.toml"), "--out", str(HERE / "diagnosis")]))
