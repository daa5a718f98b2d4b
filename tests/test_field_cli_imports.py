"""Issue 14: what a short ``torcreep field`` run does not import (each is a tenth of a second)."""

import pytest


def test_the_field_command_imports_no_scipy_linalg(tmp_path):
    # numba's BLAS probe would import scipy.linalg (0.2 s); the command needs none of it,
    # nor pint, nor pyplot (its figures, the damage one too, are drawn without it: review M5)
    import subprocess
    import sys

    code = ("import sys; from torcreep.cli import main; "
            f"main(['field', '--passes', '3', '--length', '30', '--out', {str(tmp_path / 'o')!r}]); "
            "print('scipy.linalg' in sys.modules, 'pint' in sys.modules, "
            "'matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False False"
    assert (tmp_path / "o" / "damage.png").exists()  # the damage figure was drawn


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
    from pathlib import Path

    import torcreep.studies as studies
    from torcreep.studies import _names, scenario

    # one listing (review L6): the study module re-exports the stdlib-only one the CLI uses,
    # and it names every shipped TOML file (read here from the folder directly)
    assert scenario.builtin_scenarios is _names.builtin_scenarios
    shipped = sorted(Path(studies.__file__).parent.joinpath("scenarios").glob("*.toml"))
    assert scenario.builtin_scenarios() == {f.stem: f for f in shipped}
    code = ("import sys; from torcreep.cli import build_parser; build_parser(only='field'); "
            "print('numpy' in sys.modules, 'torcreep.studies.scenario' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"



@pytest.mark.parametrize("error", [ImportError, AttributeError])
def test_a_failing_scipy_free_numba_import_falls_back_to_the_plain_import(monkeypatch, error):
    # review L4: if a future numba stops catching the ImportError of its BLAS probe (or
    # probes otherwise), import_numba_without_scipy must not raise: it imports numba's
    # numpy support the plain way (the probe module no longer blocked) instead
    import builtins
    import sys
    import types

    pytest.importorskip("numba")
    from torcreep.sim import _fastloop

    monkeypatch.delitem(sys.modules, "numba.np.arraymath", raising=False)
    monkeypatch.delitem(sys.modules, "scipy.linalg", raising=False)
    blocked = []  # per import of numba.np.arraymath: was the BLAS probe blocked?
    real = builtins.__import__

    def fake(name, *args, **kw):
        if name == "numba.np.arraymath":
            blocked.append(sys.modules.get("scipy.linalg.cython_blas", 0) is None)
            if len(blocked) == 1:
                raise error("numba's probe did not take the blocked module")
            return types.ModuleType("numba")
        return real(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    _fastloop.import_numba_without_scipy()  # no exception
    assert blocked == [True, False]  # the trick, then the plain import
    assert "scipy.linalg.cython_blas" not in sys.modules or \
        sys.modules["scipy.linalg.cython_blas"] is not None
