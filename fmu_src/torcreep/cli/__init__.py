"""The ``torcreep`` command line: one module per subcommand, argument handling only.

Exit codes: 0 success, 1 bad input or an OS error (a one-line message naming
the option), 2 usage error (argparse), 130 interrupted (Ctrl-C), 141 output
pipe closed (``| head``). Warnings are one line each on stderr.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from torcreep import __version__

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from torcreep.cli.benchmark import add_benchmark_parser
    from torcreep.cli.build_fmu import add_build_fmu_parser
    from torcreep.cli.calibrate import add_calibrate_parser
    from torcreep.cli.demo import add_demo_parser
    from torcreep.cli.diagnose import add_diagnose_parser
    from torcreep.cli.explore import add_explore_parser
    from torcreep.cli.field import add_field_parser
    from torcreep.cli.fmu_run import add_fmu_parser
    from torcreep.cli.plan import add_plan_parser
    from torcreep.cli.sensitivity import add_sensitivity_parser
    from torcreep.cli.sweep import add_sweep_parser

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
    add_sweep_parser(sub)
    add_plan_parser(sub)
    add_sensitivity_parser(sub)
    add_calibrate_parser(sub)
    add_benchmark_parser(sub)
    return parser


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Option strings, over all subcommands, that take one value."""
    out = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sp in action.choices.values():
                out |= _value_options(sp)
        elif action.option_strings and action.nargs is None:
            out.update(action.option_strings)
    return out


def attach_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--dose -0.2g`` -> ``--dose=-0.2g``: argparse would read ``-0.2g`` as an option."""
    takes = _value_options(parser)
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok in takes and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        if tok == "--":
            out.extend(argv[i:])
            break
        out.append(tok)
        i += 1
    return out


def _one_line_warnings(prog: str):
    """A ``warnings.showwarning`` that prints ``prog: warning: message`` (no source line)."""
    from torcreep._validation import CalibrationRangeWarning, PlausibilityWarning

    def show(message, category, filename, lineno, file=None, line=None):
        ours = issubclass(category, (CalibrationRangeWarning, PlausibilityWarning))
        text = str(message).replace("\n", " ")
        if not ours:
            text += f" ({category.__name__} from {Path(filename).name})"
        print(f"{prog}: warning: {text}", file=sys.stderr)

    return show


def _os_error_text(exc: OSError) -> str:
    names = " -> ".join(f"'{f}'" for f in (exc.filename, exc.filename2) if f)
    return f"{exc.strerror or exc}" + (f": {names}" if names else "")


def main(argv: list[str] | None = None) -> int:
    import warnings

    prog = "torcreep"
    try:
        parser = build_parser()
        argv = attach_negative_values(parser, sys.argv[1:] if argv is None else list(argv))
        args = parser.parse_args(argv)
        prog = f"torcreep {args.command}"
        with warnings.catch_warnings():
            from torcreep._validation import CalibrationRangeWarning, PlausibilityWarning

            warnings.showwarning = _one_line_warnings(prog)
            warnings.simplefilter("always", PlausibilityWarning)
            warnings.simplefilter("always", CalibrationRangeWarning)  # once per cause: warn_once
            return int(args.func(args) or 0)
    except KeyboardInterrupt:  # Ctrl-C: no traceback; atomic_output removed any partial output
        return 130
    except BrokenPipeError:  # `torcreep ... | head`: the reader has gone; say nothing more
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # pragma: no cover - stdout without a file descriptor
            pass
        return 141
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as exc:  # an optional extra that is not installed
        from torcreep._extras import missing_extra_message

        print(f"{prog}: error: {missing_extra_message(exc)}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"{prog}: error: {_os_error_text(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
