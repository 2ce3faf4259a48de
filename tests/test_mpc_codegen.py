"""tracker_mpc.codegen: the disk cache of compiled NLP functions (tiny casadi functions: fast)."""

from __future__ import annotations

import casadi as ca
import pytest

from tracker_mpc import codegen

QUIET = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}}


def tiny() -> ca.Function:
    """min (x - 1)^2 + (y + 2)^2 + 0.1 sin(x): a solver whose functions compile in a second."""
    x = ca.SX.sym("x", 2)
    return ca.nlpsol("tiny", "ipopt", {"x": x, "f": (x[0] - 1) ** 2 + (x[1] + 2) ** 2 + 0.1 * ca.sin(x[0])}, QUIET)


@pytest.fixture
def cache(tmp_path, monkeypatch):  # type: ignore[no-untyped-def]
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    return tmp_path


def test_library_is_cached_and_solves_like_casadi(cache) -> None:  # type: ignore[no-untyped-def]
    first = codegen.compiled_library(tiny(), "tiny")
    assert first is not None and first.parent == cache
    assert codegen.compiled_library(tiny(), "tiny") == first  # from the cache
    loaded = ca.nlpsol("tiny_compiled", "ipopt", str(first), QUIET)
    x_compiled, x_casadi = loaded(x0=[0.0, 0.0])["x"], tiny()(x0=[0.0, 0.0])["x"]
    assert float(ca.norm_inf(x_compiled - x_casadi)) < 1e-9


def test_another_cpu_gets_its_own_library(cache, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Code built with -march=native must not be loaded on a CPU with other features (shared caches)."""
    here = codegen.compiled_library(tiny(), "tiny")
    monkeypatch.setattr(codegen, "cpu_signature", lambda: "some other cpu")
    other = codegen.compiled_library(tiny(), "tiny")
    assert here is not None and other is not None and here != other
    assert len(list(cache.glob("tiny_*.so"))) == 2


def test_cpu_signature_is_stable_and_not_empty() -> None:
    assert codegen.cpu_signature() == codegen.cpu_signature() != ""
