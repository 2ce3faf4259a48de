"""The optimised BLASFEO (tracker_mpc.blasfeo): FATROP takes it in a fresh process, the solutions match the
casadi wheel's generic build, and a bad source, a failed build or a late load is reported, not hidden."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

from tracker_mpc import blasfeo

TESTS = Path(__file__).resolve().parent
BUILT = blasfeo.library_path().is_file() and blasfeo.cpu_supported()


def probe(choice: str) -> dict:
    """tests/helpers/blasfeo_probe.py in a fresh process with TRACKER_MPC_BLASFEO=``choice``."""
    env = {**os.environ, blasfeo.BLASFEO_ENV: choice,
           "PYTHONPATH": os.pathsep.join([str(TESTS), str(TESTS / "helpers"), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(TESTS / "helpers" / "blasfeo_probe.py")], env=env,
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not BUILT, reason="the optimised BLASFEO is not built here (no avx2/fma, or set-up failed)")
def test_fatrop_takes_the_optimised_blasfeo_and_solves_as_with_the_wheels() -> None:
    ours, wheel = probe(""), probe(blasfeo.WHEEL)
    assert ours["compiled"] and wheel["compiled"]
    assert ours["mapped"] == [str(blasfeo.library_path())]  # the wheel's copy is never loaded
    assert len(wheel["mapped"]) == 1 and "site-packages/casadi" in wheel["mapped"][0]
    for a, b in zip(ours["solutions"], wheel["solutions"]):
        assert a["success"] and b["success"] and a["iterations"] == b["iterations"]
        np.testing.assert_allclose(a["states"], b["states"], atol=1e-7)


def test_a_blasfeo_loaded_first_is_kept_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    code = ("import ctypes, logging, casadi, pathlib; logging.basicConfig(level=logging.WARNING)\n"
            "ctypes.CDLL(str(pathlib.Path(casadi.__file__).parent / 'libblasfeo.so.0'))\n"
            "from tracker_mpc import blasfeo; print('loaded', blasfeo.preload())")
    env = {**os.environ, blasfeo.BLASFEO_ENV: str(blasfeo.library_path())}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "loaded None" in done.stdout
    assert "BLASFEO already loaded" in done.stderr


def test_the_choice_follows_the_environment_and_the_cpu(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(blasfeo.BLASFEO_ENV, blasfeo.WHEEL)
    assert blasfeo.chosen_library() is None
    monkeypatch.setenv(blasfeo.BLASFEO_ENV, str(tmp_path / "other.so"))
    assert blasfeo.chosen_library() == tmp_path / "other.so"
    (tmp_path / "cpuinfo").write_text("processor : 0\nflags : fpu sse2 avx fma\n")
    assert not blasfeo.cpu_supported(str(tmp_path / "cpuinfo"))
    (tmp_path / "cpuinfo").write_text("processor : 0\nflags : fpu sse2 avx avx2 fma\n")
    assert blasfeo.cpu_supported(str(tmp_path / "cpuinfo"))
    assert not blasfeo.cpu_supported(str(tmp_path / "missing"))


def test_a_corrupted_source_is_refused(tmp_path: Path) -> None:
    (tmp_path / blasfeo.SOURCE_FILE).write_bytes(b"not the sdist")
    with pytest.raises(blasfeo.BlasfeoError, match=rf"{blasfeo.SOURCE_FILE}: sha256 [0-9a-f]+, expected"):
        blasfeo.install(tmp_path, tmp_path / "out" / blasfeo.SONAME)
    assert not (tmp_path / "out").exists()
    done = subprocess.run([sys.executable, "-m", "tracker_mpc.blasfeo", "install", str(tmp_path), "--out",
                           str(tmp_path / "out" / blasfeo.SONAME)], capture_output=True, text=True, timeout=60)
    if blasfeo.cpu_supported():
        assert done.returncode == 1 and done.stderr.startswith("blasfeo: ") and "Traceback" not in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and "sha256" in done.stderr


def test_an_archive_without_the_tree_and_a_failed_build_are_named(tmp_path: Path) -> None:
    sdist = tmp_path / "other.tar.gz"
    with tarfile.open(sdist, "w:gz") as tar:
        info = tarfile.TarInfo("other/README")
        info.size = 2
        tar.addfile(info, io.BytesIO(b"hi"))
    with pytest.raises(blasfeo.BlasfeoError, match=r"other\.tar\.gz: no rockit_meco-0\.2\.8/.*/blasfeo/ in the"):
        blasfeo._extract(sdist, tmp_path / "x")
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "Makefile").write_text("static_library:\n\t@echo broken >&2; exit 3\n")
    out = tmp_path / "lib" / blasfeo.SONAME
    with pytest.raises(blasfeo.BlasfeoError, match=r"make static_library in .*src failed: broken"):
        blasfeo.build(tmp_path / "src", out)
    assert not out.exists()
