"""The README's fmpy example runs as printed and fmpy warns of no missing input (issue 15)."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_fmpy_example_runs_without_warnings(fmu_path, tmp_path):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"Copy-paste example with fmpy.*?```python\n(.*?)```", text, re.S).group(1)
    assert "simulate_fmu" in block
    script = tmp_path / "example.py"
    script.write_text(block.replace('"dist/TorCreep.fmu"', repr(str(fmu_path))))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "Warning" not in r.stdout + r.stderr, r.stdout + r.stderr
    lowest, force = map(float, r.stdout.split())
    # FM-A on the rail: friction falls well below clean (0.58, R4) and the wheel
    # at 5 % creepage feels a force opposing it (Kalker's sign: Fx < 0 for cx > 0)
    assert 0.2 < lowest < 0.5
    assert force < 0
