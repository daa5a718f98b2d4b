"""Issue 14: what a short ``torcreep field`` run does not import (each is a tenth of a second)."""


def test_the_field_command_imports_no_scipy_linalg(tmp_path):
    # numba's BLAS probe would import scipy.linalg (0.2 s); the command needs none of it
    import subprocess
    import sys

    code = ("import sys; from torcreep.cli import main; "
            f"main(['field', '--passes', '3', '--length', '30', '--out', {str(tmp_path / 'o')!r}]); "
            "print('scipy.linalg' in sys.modules, 'pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False"


def test_numba_still_compiles_an_inner_product_after_the_scipy_free_import():
    import subprocess
    import sys

    code = ("from torcreep.sim._fastloop import import_numba_without_scipy; "
            "import_numba_without_scipy(); import numba, numpy as np; "
            "f = numba.njit(lambda a, b: np.dot(a, b)); x = np.arange(3.0); print(f(x, x))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "5.0"  # 0 + 1 + 4


def test_one_subcommand_builds_only_its_parser():
    # "torcreep field ..." loads neither the other subcommands nor the FMU's scenario table
    import subprocess
    import sys

    code = ("import sys; from torcreep.cli import main; main(['field', '--help'])")
    out = subprocess.run([sys.executable, "-c", code + "\n"], capture_output=True, text=True)
    assert out.returncode == 0 and "--compare-patterns" in out.stdout
    code = ("import sys; from torcreep.cli import build_parser; build_parser(only='field'); "
            "print('torcreep.fmu.reference' in sys.modules, 'torcreep.cli.fmu_run' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"


def test_every_subcommand_is_listed():
    import argparse

    from torcreep.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == list(COMMANDS)
    for name in COMMANDS:  # each alone gives the same subparser
        alone = next(a for a in build_parser(only=name)._actions
                     if isinstance(a, argparse._SubParsersAction))
        assert list(alone.choices) == [name]
        assert alone.choices[name].format_help() == sub.choices[name].format_help()


def test_field_help_lists_the_builtin_studies_without_loading_them():
    import subprocess
    import sys

    from torcreep.cli.field import _builtin_scenario_names
    from torcreep.studies.scenario import builtin_scenarios

    assert _builtin_scenario_names() == list(builtin_scenarios())
    code = ("import sys; from torcreep.cli import build_parser; build_parser(only='field'); "
            "print('numpy' in sys.modules, 'torcreep.studies.scenario' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"

