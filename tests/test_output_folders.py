"""Issue 15: output folders are checked before any computation, written all-or-nothing,
foreign files are never touched, our own stale files go; OS errors, Ctrl-C and closed pipes
end quietly with one line (or none) and the documented exit codes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import torcreep.studies.run as run_mod
from torcreep._files import MANIFEST, atomic_output
from torcreep.cli import main

SMALL = ["field", "--passes", "4", "--length", "30"]
ROOT = Path(__file__).resolve().parents[1]


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def no_computation(monkeypatch):
    """Fail the test if the simulation starts (the folder must be refused before it)."""
    def boom(*a, **k):
        raise AssertionError("the computation ran before the output folder was checked")

    monkeypatch.setattr(run_mod, "run_study", boom)


def _refused(argv, capsys, message, code=1):
    assert main(argv) == code
    err = capsys.readouterr().err
    assert err == f"torcreep field: error: {message}\n"


def test_a_foreign_folder_is_refused_and_untouched(tmp_path, capsys, no_computation):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "data").mkdir()
    (out / "data" / "x.csv").write_text("1,2\n")
    before = _tree(out)
    _refused(SMALL + ["--out", str(out)], capsys,
             f"--out = '{out}' holds files torcreep did not write (data, notes.txt); choose a new or "
             "empty folder, or add --force to write beside them")
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # no staging folder left


def test_force_writes_beside_foreign_files_and_never_removes_them(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    assert main(SMALL + ["--compare-products", "FM-B", "--out", str(out), "--force"]) == 0
    assert (out / "notes.txt").read_text() == "my notes"
    assert (out / "products.png").is_file()
    manifest = json.loads((out / MANIFEST).read_text())
    assert "notes.txt" not in manifest["files"] and "profiles.csv" in manifest["files"]
    # a rerun without comparisons removes our products.png, never notes.txt
    assert main(SMALL + ["--out", str(out), "--force"]) == 0
    stdout = capsys.readouterr().out
    assert not (out / "products.png").exists() and (out / "notes.txt").read_text() == "my notes"
    assert "  removed products.png (from an earlier run, not written this time)" in stdout.splitlines()


def test_our_own_folder_is_rewritten_and_stale_files_removed(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(SMALL + ["--out", str(out)]) == 0
    assert main(SMALL + ["--fig-format", "svg", "--out", str(out)]) == 0  # no --force needed
    names = sorted(p.name for p in out.iterdir())
    assert names == [MANIFEST, "damage.svg", "ledger.json", "passes.svg", "profiles.csv",
                     "scenario.toml", "summary.csv", "track.svg"]
    assert "removed damage.png, passes.png, track.png" in capsys.readouterr().out


def test_an_empty_folder_is_fine(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert main(SMALL + ["--out", str(out)]) == 0


def test_out_is_a_file(tmp_path, capsys, no_computation):
    f = tmp_path / "results"
    f.write_text("keep me")
    _refused(SMALL + ["--out", str(f)], capsys, f"--out = '{f}' is a file, not a folder")
    assert f.read_text() == "keep me"
    _refused(SMALL + ["--out", str(f / "sub")], capsys,
             f"--out = '{f / 'sub'}': '{f}' is a file, not a folder")


@pytest.mark.parametrize("where", ["/proc/torcreep-out", "/sys/torcreep/out"])
def test_an_unwritable_place_is_one_line_before_the_computation(where, capsys, no_computation):
    if not Path(where.split("/")[1] and "/" + where.split("/")[1]).is_dir():
        pytest.skip(f"no {where.split('/')[1]} here")
    assert main(SMALL + ["--out", where]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"torcreep field: error: --out = '{where}' cannot be written: ")
    assert err.count("\n") == 1 and ".torcreep-out-" not in err


def test_read_only_folder(tmp_path, capsys, no_computation):
    if os.geteuid() == 0:
        # root writes through permission bits: a read-only bind mount needs privileges we do
        # not take in a test; os.access is what the check uses, so test it through a stub
        import torcreep._files as files

        ro = tmp_path / "ro"
        ro.mkdir()
        real = os.access
        try:
            files.os.access = lambda p, mode: False if Path(p) == ro else real(p, mode)
            _refused(SMALL + ["--out", str(ro)], capsys,
                     f"--out = '{ro}' cannot be written: permission denied or a read-only file system")
        finally:
            files.os.access = real
        return
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _refused(SMALL + ["--out", str(ro / "x")], capsys, f"--out = '{ro / 'x'}' cannot be written: "
                 f"Permission denied ('{ro}')")
    finally:
        ro.chmod(0o755)


def test_os_error_while_writing_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    def fail(*a, **k):
        raise PermissionError(13, "Permission denied", "/somewhere/profiles.csv")

    monkeypatch.setattr(run_mod, "write_table", fail)
    out = tmp_path / "a" / "b" / "run"
    assert main(SMALL + ["--out", str(out)]) == 1
    assert capsys.readouterr().err == ("torcreep field: error: Permission denied: "
                                       "'/somewhere/profiles.csv'\n")
    assert list(tmp_path.iterdir()) == []  # the parents created for it are gone too


def test_ctrl_c_exits_130_quietly_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "run_study", interrupted)
    out = tmp_path / "run"
    assert main(SMALL + ["--out", str(out)]) == 130
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out == ""
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_keeps_an_earlier_run(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert main(SMALL + ["--out", str(out)]) == 0
    before = _tree(out)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "run_study", interrupted)
    assert main(SMALL + ["--passes", "9", "--out", str(out)]) == 130
    assert _tree(out) == before


def test_a_closed_pipe_exits_141_without_a_traceback(tmp_path):
    # `torcreep field ... | head -0`: the reader is gone before we print
    r, w = os.pipe()
    os.close(r)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT / "fmu_src")] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    proc = subprocess.run([sys.executable, "-m", "torcreep", *SMALL, "--out", str(tmp_path / "o")],
                          stdout=w, stderr=subprocess.PIPE, text=True, env=env, timeout=300)
    os.close(w)
    assert proc.returncode == 141
    assert proc.stderr == ""
    assert (tmp_path / "o" / "profiles.csv").is_file()  # the files were written before the print


def test_atomic_output_nests_into_a_staging_folder(tmp_path):
    out = tmp_path / "o"
    with atomic_output(out) as tmp:
        with atomic_output(tmp) as inner:  # write_outputs(..., tmp) inside the CLI's block
            assert inner is tmp
            (inner / "a.txt").write_text("a")
    assert [p.name for p in tmp.written] == ["a.txt"]
    assert (out / "a.txt").read_text() == "a"


def test_diagnose_refuses_a_foreign_folder_before_fitting(tmp_path, capsys, monkeypatch):
    import torcreep.diagnosis.diagnose as dg

    monkeypatch.setattr(dg, "diagnose", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("fitted before checking --out")))
    out = tmp_path / "o"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    ex = ROOT / "docs" / "examples"
    assert main(["diagnose", str(ex / "twin_disc_fm_a.csv"), "--meta", str(ex / "twin_disc_fm_a.toml"),
                 "--out", str(out)]) == 1
    assert capsys.readouterr().err == (
        f"torcreep diagnose: error: --out = '{out}' holds files torcreep did not write (mine.txt); "
        "choose a new or empty folder, or add --force to write beside them\n")


def test_parquet_without_pyarrow_is_the_extra_message(tmp_path, capsys, monkeypatch, no_computation):
    for mod in [m for m in sys.modules if m == "pyarrow" or m.startswith("pyarrow.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ModuleNotFoundError
    _refused(SMALL + ["--format", "parquet", "--out", str(tmp_path / "o")], capsys,
             "Parquet output needs the optional package 'pyarrow', which is not installed: "
             "pip install 'torcreep[studies]'")
    assert not (tmp_path / "o").exists()


def test_parquet_with_pyarrow(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "o"
    assert main(SMALL + ["--format", "parquet", "--out", str(out)]) == 0
    t = pq.read_table(out / "profiles.parquet")
    assert t.column_names == ["pass", "x_m", "mu", "adhesion", "m_rail_kg", "m_wheel_kg"]
