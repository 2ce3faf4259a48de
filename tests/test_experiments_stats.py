"""Statistics, claim logic and the report of the experiment runner, on synthetic per-run values."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from ellipsoid_map.errors import ConfigError
from helpers.fake_runs import fake_run
from monitoring_bringup.experiments.claims import FAILS, HOLDS, INCONCLUSIVE, judge, paper_claims
from monitoring_bringup.experiments.executors import LocalExecutor
from monitoring_bringup.experiments.matrix import build_matrix
from monitoring_bringup.experiments.report import collect_values, write_report
from monitoring_bringup.experiments.runner import run_matrix
from monitoring_bringup.experiments.stats import bootstrap_ci, paired_difference, wilcoxon_p
from monitoring_bringup.launch.run_params import METHODS


def test_bootstrap_ci_is_seeded_and_covers_the_median() -> None:
    x = np.random.default_rng(1).normal(50.0, 5.0, size=60)
    a, b = bootstrap_ci(x, np.median), bootstrap_ci(x, np.median)
    assert a == b  # deterministic
    assert a.lo < np.median(x) < a.hi and a.lo < 50.0 < a.hi
    m = bootstrap_ci(x, np.mean)
    assert m.value == pytest.approx(x.mean()) and (m.hi - m.lo) == pytest.approx(2 * 1.96 * 5 / 60**0.5, rel=0.2)
    one = bootstrap_ci([3.0])
    assert (one.value, one.lo, one.hi) == (3.0, None, None)
    with pytest.raises(ValueError, match="no values"):
        bootstrap_ci([])


def test_wilcoxon_matches_scipy_and_handles_ties() -> None:
    d = np.array([-1.2, -0.4, -2.5, 0.3, -1.1, -0.9, -1.7, -0.2])
    assert wilcoxon_p(d) == pytest.approx(sps.wilcoxon(d).pvalue)
    assert wilcoxon_p(np.zeros(7)) == 1.0
    assert wilcoxon_p(-np.arange(1, 11)) < 0.01


def test_paired_difference_uses_common_seeds_only() -> None:
    a = {0: 10.0, 1: 11.0, 2: 12.0, 5: 99.0}
    b = {0: 11.0, 1: 13.0, 2: 15.0, 7: 0.0}
    d = paired_difference(a, b)
    assert d.n == 3 and d.seeds == [0, 1, 2] and d.median == -2.0 and d.a_lower == 3 and d.b_lower == 0
    assert paired_difference(a, {}).n == 0 and paired_difference(a, {}).p_value is None


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 100), st.floats(0, 100)), min_size=1, max_size=15))
def test_paired_difference_is_antisymmetric(pairs: list[tuple[float, float]]) -> None:
    a = {k: p[0] for k, p in enumerate(pairs)}
    b = {k: p[1] for k, p in enumerate(pairs)}
    ab, ba = paired_difference(a, b), paired_difference(b, a)
    assert ab.median == pytest.approx(-ba.median, abs=1e-9)
    assert ab.p_value == pytest.approx(ba.p_value)
    assert (ab.a_lower, ab.b_lower) == (ba.b_lower, ba.a_lower)
    assert 0.0 <= ab.p_value <= 1.0


def _shift(n: int, delta: float, noise: float = 0.5, seed: int = 0) -> tuple[dict, dict]:
    rng = np.random.default_rng(seed)
    base = rng.uniform(20, 40, size=n)
    return ({k: float(base[k] + delta + rng.normal(0, noise)) for k in range(n)},
            {k: float(base[k]) for k in range(n)})


def test_judge_needs_enough_pairs_and_significance() -> None:
    assert judge(paired_difference(*_shift(5, -5.0))) == INCONCLUSIVE  # small n: never conclusive
    assert judge(paired_difference(*_shift(10, -5.0))) == HOLDS
    assert judge(paired_difference(*_shift(10, +5.0))) == FAILS
    assert judge(paired_difference(*_shift(30, 0.0, noise=1.0))) == INCONCLUSIVE
    assert judge(None) == INCONCLUSIVE


def _paper_like(n: int, jagged_static: float = -2.0) -> dict:
    """Values where the paper's claims hold: dynamic-ellipsoid < dynamic-voronoi < static-*;
    static-ellipsoid vs static-voronoi: better on jagged (by `jagged_static`), worse on spiral."""
    rng = np.random.default_rng(3)
    out: dict = {}
    for map_name, static_ell in (("jagged", jagged_static), ("spiral", +2.0)):
        out[map_name] = {}
        level = {"dynamic-ellipsoid": 0.0, "dynamic-voronoi": 3.0, "static-voronoi": 10.0,
                 "static-voronoi+": 10.0 + static_ell}
        for method, shift in level.items():
            name = "static-ellipsoid" if method == "static-voronoi+" else method
            out[map_name][name] = {m: {s: 30.0 * (1 + 3 * (m == "age_max_s")) + shift + rng.normal(0, 0.3)
                                       for s in range(n)} for m in ("age_mean_s", "age_max_s")}
    return out


def test_paper_claims_hold_fail_or_are_inconclusive() -> None:
    verdicts = [c.verdict for c in paper_claims(_paper_like(12))]
    assert verdicts == [HOLDS, HOLDS, HOLDS]
    assert [c.verdict for c in paper_claims(_paper_like(4))] == [INCONCLUSIVE] * 3
    flipped = [c.verdict for c in paper_claims(_paper_like(12, jagged_static=+2.0))]
    assert flipped == [HOLDS, HOLDS, FAILS]
    values = _paper_like(12)
    del values["spiral"]
    assert [c.verdict for c in paper_claims(values)] == [INCONCLUSIVE] * 3  # no spiral runs: cannot hold
    claim = paper_claims(_paper_like(12))[1]
    assert [(c.map, c.metric) for c in claim.comparisons] == [
        ("jagged", "age_mean_s"), ("jagged", "age_max_s"), ("spiral", "age_mean_s"), ("spiral", "age_max_s")]


def test_report_from_a_matrix(tmp_path: Path) -> None:
    specs = build_matrix({"jagged": "jagged", "spiral": "spiral"}, list(METHODS), list(range(8)), 10.0)
    run_matrix(specs, tmp_path, LocalExecutor(2), workers=2, parameters={"duration_s": 10.0, "seeds": list(range(8))},
               run_fn=fake_run, stream=io.StringIO())
    values = collect_values([__import__("json").loads(p.read_text()) for p in (tmp_path / "results").rglob("*.json")])
    assert sorted(values) == ["jagged", "spiral"] and len(values["jagged"]["static-voronoi"]["age_max_s"]) == 8
    path = write_report(tmp_path)
    text = path.read_text()
    assert (tmp_path / "fig5_mean_age.png").stat().st_size > 10_000 and (tmp_path / "fig6_max_age.png").exists()
    assert "## jagged" in text and "## spiral" in text and "Wilcoxon" in text and "seeds 0-7 (8)" in text
    # fake values: dynamic-ellipsoid < dynamic-voronoi < static-ellipsoid < static-voronoi on every seed
    assert "### Claim 1" in text and text.count("**holds**") == 2 and text.count("**does not hold**") == 1
    # rescored per rule: dynamic-ellipsoid on jagged, seeds 0..7 -> base 10 + 0.1 * (seed % 7)
    med = float(np.median([10.0 + 0.1 * (s % 7) for s in range(8)]))
    row = next(line for line in text.splitlines() if line.startswith("| jagged | dynamic-ellipsoid | "))
    assert row == f"| jagged | dynamic-ellipsoid | {med - 1:.2f} / {4 * med - 2:.2f} | {med:.2f} / {4 * med:.2f} |"
    assert write_report(tmp_path).read_text() == text  # deterministic


def test_report_of_a_directory_without_results_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no results/ directory"):
        write_report(tmp_path)
    (tmp_path / "results").mkdir()
    with pytest.raises(ConfigError, match="no finished runs"):
        write_report(tmp_path)
