"""The visit rule (coordinator.visits): current | assigned | any, in the coordinator and the scorer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_coordinator_core import fix, make_core
from test_scorer import write_run_bag

from coordinator.visits import VISIT_RULES, check_visit_rule, counted_visits, counts_as_visit
from ellipsoid_map.errors import BagError, ConfigError
from helpers.target_sim_worlds import wall_free_space
from monitoring_bringup.analysis.run_data import load_run
from monitoring_bringup.analysis.scoring import score_run
from monitoring_bringup.analysis.visit_rules import events_under_rule, visit_rule_of
from target_sim.config import WorldConfig
from target_sim.world import World


def test_rule_semantics() -> None:
    assert counts_as_visit("any", 3, []) and counts_as_visit("any", 3, [1])
    assert counts_as_visit("current", 3, [3, 1]) and not counts_as_visit("current", 1, [3, 1])
    assert not counts_as_visit("current", 3, [])
    assert counts_as_visit("assigned", 1, [3, 1]) and not counts_as_visit("assigned", 2, [3, 1])
    pairs = [(0, 0), (0, 1), (1, 1), (1, 2)]
    following = [[1, 0], [1]]
    assert counted_visits(pairs, following, "any") == pairs
    assert counted_visits(pairs, following, "assigned") == [(0, 0), (0, 1), (1, 1)]
    assert counted_visits(pairs, following, "current") == [(0, 1), (1, 1)]
    with pytest.raises(ConfigError, match="visit_rule 'first': expected one of current, assigned, any"):
        check_visit_rule("first")


TARGETS = np.array([[-5.0, 3.0], [4.6, 2.6], [5.4, 2.6]])  # targets 1 and 2 close together
UP = np.full(3, math.pi / 2)  # eta up: a tracker just above a target is in its cone


def test_coordinator_counts_only_what_the_rule_allows() -> None:
    results = {}
    for rule in VISIT_RULES:
        core = make_core(trackers=2, targets=3, visit_rule=rule)
        out = []
        for tick in range(4):
            # tracker 1 sits above targets 1 and 2 (in both cones); tracker 0 sees nothing
            res = core.step(tick, [fix(tick, -5.0, -2.0), fix(tick, 5.0, 3.6)], TARGETS, UP)
            out.append(res)
        results[rule] = out
    anyr, assigned, current = results["any"], results["assigned"], results["current"]
    assert all(sorted(r.visits) == [(1, 1), (1, 2)] for r in anyr)
    assert assigned[0].visits == [] and current[0].visits == []  # no assignment followed at tick 0
    for k in range(1, 4):
        prev = current[k - 1].assignments[1]
        assert prev[:1] and set(prev) >= {1, 2}
        assert current[k].visits == [(1, prev[0])]  # only the first of the visit order
        assert sorted(assigned[k].visits) == [(1, 1), (1, 2)]


def test_scorer_rescores_a_bag_under_each_rule(tmp_path: Path) -> None:
    # tracker 0 sits in target 0's cone at ticks 5..9 while following [1, 0] (target 0 not current)
    bag = tmp_path / "bag"
    write_run_bag(bag, visit_rule="current", assignments=([1, 0], [1]))
    score = score_run(load_run(bag))
    assert score.visit_rule == "current"
    by = score.monitoring_by_rule
    assert by["any"].per_target[0].visited_ticks == 5 and by["assigned"].per_target[0].visited_ticks == 5
    assert by["current"].per_target[0].visited_ticks == 0
    assert score.monitoring_recomputed == by["current"]
    old = tmp_path / "old"
    write_run_bag(old)  # no visit_rule in /run/config: a bag from before the rule -> any
    assert score_run(load_run(old)).visit_rule == "any"


def test_events_use_the_assignment_sent_before_the_tick() -> None:
    assignment = [{0: [1, 0], 3: [0, 1]}]
    events = {(k, 0, 0) for k in range(6)}
    assert events_under_rule(events, assignment, "current") == {(4, 0, 0), (5, 0, 0)}
    assert events_under_rule(events, assignment, "assigned") == {(k, 0, 0) for k in range(1, 6)}
    assert events_under_rule(events, assignment, "any") == events
    with pytest.raises(BagError, match="/run/config: visit_rule 'x'"):
        visit_rule_of({"visit_rule": "x"})


def test_fixed_tracker_starts_hold_across_seeds_targets_vary() -> None:
    fs = wall_free_space()

    def starts(seed: int, fixed: int) -> tuple[np.ndarray, np.ndarray]:
        w = World(WorldConfig(num_trackers=2, num_targets=3, seed=seed, tracker_start_seed=fixed),
                  fs.obstacle_map, fs.planner)
        return np.array(w.tracker_states[:, :3]), np.array(w.target_positions)

    t1, g1 = starts(1, 0)
    t2, g2 = starts(2, 0)
    assert np.array_equal(t1, t2) and not np.array_equal(g1, g2)
    d1, _ = starts(1, -1)
    d2, _ = starts(2, -1)
    assert not np.array_equal(d1, d2)  # default: the starts vary with the seed
