"""The ``torcreep`` command line: one module per subcommand, argument handling only.

Exit codes: 0 success, 1 bad input (a one-line message naming the field),
2 usage error (argparse).
"""

from __future__ import annotations

import argparse
import sys

from torcreep import __version__

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from torcreep.cli.build_fmu import add_build_fmu_parser
    from torcreep.cli.demo import add_demo_parser
    from torcreep.cli.diagnose import add_diagnose_parser
    from torcreep.cli.explore import add_explore_parser
    from torcreep.cli.field import add_field_parser
    from torcreep.cli.fmu_run import add_fmu_parser

    parser = argparse.ArgumentParser(
        prog="torcreep",
        description="Wheel-rail creep forces with top-of-rail friction products "
                    "(friction modifiers, TOR oil, grease, hybrids).")
    parser.add_argument("--version", action="version", version=f"torcreep {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_demo_parser(sub)
    add_field_parser(sub)
    add_build_fmu_parser(sub)
    add_fmu_parser(sub)
    add_diagnose_parser(sub)
    add_explore_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"torcreep {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as exc:  # an optional extra that is not installed
        from torcreep._extras import missing_extra_message

        print(f"torcreep {args.command}: error: {missing_extra_message(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
