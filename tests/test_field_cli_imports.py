"""Issue 14: what a short ``torcreep field`` run does not import (each is a tenth of a second)."""


def test_the_field_command_imports_no_scipy_linalg(tmp_path):
    # numba's BLAS probe would import scipy.linalg (0.2 s); the command needs none of it
    import subprocess
    import sys

    code = ("import sys; from torcreep.cli import main; "
            f"main(['field', '--passes', '3', '--length', '30', '--out', {str(tmp_path / 'o')!r}]); "
            "print('scipy.linalg' in sys.modules, 'pint' in sys.modules, "
            "'matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False False"


def test_numba_still_compiles_an_inner_product_after_the_scipy_free_import():
    import subprocess
    import sys

    code = ("from torcreep.sim._fastloop import import_numba_without_scipy; "
            "import_numba_without_scipy(); import numba, numpy as np; "
            "f = numba.njit(lambda a, b: np.dot(a, b)); x = np.arange(3.0); print(f(x, x))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "5.0"  # 0 + 1 + 4
