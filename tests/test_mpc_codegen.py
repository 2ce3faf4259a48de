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


# ---------------------------------------------------------------------- the whole FATROP solver in C
@pytest.fixture(scope="module")
def fatrop_source() -> tuple[str, str]:
    """casadi's generated C of the MPC's FATROP solver (generation only, no compile: ~1 s)."""
    import os
    import tempfile

    from tracker_mpc.nlp import MpcConfig, MpcNlp

    nlp = MpcNlp(MpcConfig(codegen=False))
    plugin, opts = nlp._solver_options(direct=True)
    solver = ca.nlpsol("mpc_test_solver", plugin, nlp._nlp, opts)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            solver.generate("mpc_test_solver.c", {"with_header": False})
        finally:
            os.chdir(cwd)
        with open(os.path.join(tmp, "mpc_test_solver.c")) as fh:
            return fh.read(), solver.name()


def test_patch_sets_options_before_every_solve(fatrop_source) -> None:  # type: ignore[no-untyped-def]
    source, prefix = fatrop_source
    assert "int new_solver = (d->solver == 0);" in source  # what casadi 3.8 generates (the bug patched)
    patched = codegen.patch_fatrop_source(source, prefix)
    assert "new_solver" not in patched
    assert (f"{prefix}_created = 0;\n    casadi_fatrop_presolve(d);\n    {prefix}_apply_options(d->solver, mem);"
            in patched)
    # options go to every new FATROP solver object, including one presolve re-creates for other row counts
    assert f"{prefix}_created = 1;\n    ++{prefix}_creations;\n    d->solver = fatrop_ocp_c_create(" in patched
    assert codegen.DEAD_IDENTITY_CHECK in source and codegen.DEAD_IDENTITY_CHECK not in patched
    for entry in ("_set_options(int mem", "_run(int mem", "_reset(int mem", "_timings(int mem"):
        assert f"CASADI_SYMBOL_EXPORT int {prefix}{entry}" in patched or f"CASADI_SYMBOL_EXPORT void {prefix}{entry}" in patched
    assert "memset(w, 0, n_w * sizeof(casadi_real));" in patched  # a solve starts from zeroed work vectors


def test_patch_refuses_an_unknown_driver(fatrop_source, cache, monkeypatch, caplog) -> None:  # type: ignore[no-untyped-def]
    source, prefix = fatrop_source
    with pytest.raises(codegen.SolverPatchError, match="expected option block"):
        codegen.patch_fatrop_source(source.replace("int new_solver = (d->solver == 0);", ""), prefix)
    extra = source.replace('"tol", ', '"bound_push", ')
    with pytest.raises(codegen.SolverPatchError, match="unexpected FATROP options"):
        codegen.patch_fatrop_source(extra, prefix)

    def refuse(src: str, pre: str) -> str:
        raise codegen.SolverPatchError("a driver from another casadi")

    monkeypatch.setattr(codegen, "patch_fatrop_source", refuse)

    class Fake:  # generates nothing the compiler would see: the patch refuses first
        def name(self) -> str:
            return "fake_solver"

        def generate(self, path: str, _opts: dict) -> None:
            with open(path, "w") as fh:
                fh.write("int x;\n")

    assert codegen.compiled_fatrop_solver(Fake(), "fake") is None  # type: ignore[arg-type]
    assert "another casadi" in caplog.text
    assert not list(cache.glob("*.so"))
