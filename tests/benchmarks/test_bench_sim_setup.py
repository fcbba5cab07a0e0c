"""bench_sim.py's ir-sim venv: never in the repository; created on a fresh clone whatever is in its way."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.bench_sim import IRSIM_VENV, prepare_venv_dir

ROOT = Path(__file__).resolve().parents[2]


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="not a git checkout")
def test_irsim_venv_is_neither_tracked_nor_trackable():
    rel = str(IRSIM_VENV.relative_to(ROOT))
    assert _git("ls-files", "--", rel).stdout == ""
    # .gitignore keeps it out as a symlink (a file to git) as well as as a directory
    assert _git("check-ignore", "--no-index", "-q", rel).returncode == 0
    assert _git("check-ignore", "--no-index", "-q", rel + "/bin/python").returncode == 0


def test_dangling_symlink_is_replaced_by_a_fresh_venv(tmp_path):
    venv = tmp_path / ".venv-irsim"
    venv.symlink_to(tmp_path / "elsewhere" / "venv-irsim")
    assert prepare_venv_dir(venv) is False
    assert not venv.is_symlink()
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    assert (venv / "bin" / "python").exists()


def test_existing_venv_or_empty_dir_is_used_in_place(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert prepare_venv_dir(empty) is False and empty.is_dir()
    real = tmp_path / "real"
    (real / "bin").mkdir(parents=True)
    (real / "bin" / "python").touch()
    link = tmp_path / "link"
    link.symlink_to(real)
    assert prepare_venv_dir(link) is True and link.is_symlink()


def test_a_file_in_the_way_is_refused_by_name(tmp_path):
    venv = tmp_path / ".venv-irsim"
    venv.write_text("")
    with pytest.raises(SystemExit, match=r"\.venv-irsim is a file"):
        prepare_venv_dir(venv)
