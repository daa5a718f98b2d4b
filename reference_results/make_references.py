"""Check or regenerate the TorCreep reference results (FMI cross-check layout).

    python reference_results/make_references.py           # check: exit code = scenarios that differ
    python reference_results/make_references.py --write   # regenerate on purpose (review the diff!)
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import build_fmu  # noqa: E402

from torcreep.fmu.reference import SCENARIOS, band_outside, read_csv, simulate_scenario, write_scenario  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help="overwrite the reference files")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu.build(4, Path(tmp) / "TorCreep.fmu")
        if args.write:
            rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                                 capture_output=True, text=True).stdout.strip() or "unknown"
            for sc in SCENARIOS.values():
                out = write_scenario(fmu, sc, HERE, f"torcreep at git {rev}, built by build_fmu.py")
                print(f"wrote {out.relative_to(ROOT)}")
            return 0
        failed = 0
        for sc in SCENARIOS.values():
            ref = read_csv(HERE / sc.name / "TorCreep_ref.csv")
            res = simulate_scenario(fmu, sc)
            bad = [n for n in sc.outputs
                   if band_outside(res["time"], res[n], ref["time"], ref[n]) > 0]
            print(f"{sc.name}: {'ok' if not bad else 'outside the band: ' + ', '.join(bad)}")
            failed += bool(bad)
        return failed


if __name__ == "__main__":
    sys.exit(main())
