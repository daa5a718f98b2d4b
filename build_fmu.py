"""Build the TorCreep FMU (FMI 2.0 co-simulation) with PythonFMU.

    python build_fmu.py                  # dist/TorCreep.fmu, 4 wheels
    python build_fmu.py --wheels 2 --out dist/TorCreep2.fmu

The FMU carries the torcreep package and a requirements.txt in its resources; the
host's Python needs numpy and scipy (`pythonfmu deploy -f dist/TorCreep.fmu`
installs them; numba is not needed inside the FMU). Exit code 0 on success,
1 if the built FMU fails fmpy's validation (the problems are printed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SRC = ROOT / "fmu_src"


def build(wheels: int = 4, out: Path | str = ROOT / "dist" / "TorCreep.fmu") -> Path:
    """Build the FMU and return its path."""
    from pythonfmu import FmuBuilder

    if wheels < 1:
        raise ValueError(f"wheels = {wheels} is outside the accepted range: whole number >= 1")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(SRC))
    try:
        path = FmuBuilder.build_FMU(
            SRC / "torcreep_slave.py", dest=out,
            project_files=[SRC / "torcreep", SRC / "fmu_resources" / "requirements.txt"],
            newargs={"n_wheels": wheels} if wheels != 4 else None,
            canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    finally:
        sys.path.remove(str(SRC))
    return Path(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--wheels", type=int, default=4, help="wheels on the rail (default 4)")
    ap.add_argument("--out", default=str(ROOT / "dist" / "TorCreep.fmu"), help="FMU file to write")
    args = ap.parse_args(argv)
    try:
        path = build(args.wheels, args.out)
    except ValueError as exc:
        print(f"build_fmu: error: {exc}", file=sys.stderr)
        return 1
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(path))
    for p in problems:
        print(f"build_fmu: validation problem: {p}", file=sys.stderr)
    print(f"built {path} ({args.wheels} wheels){'' if not problems else f', {len(problems)} problems'}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
