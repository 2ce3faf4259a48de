"""TrackerController in closed loop with the RK4 plant on the paper's maps (tracker_mpc core, no ROS).

Every tick every RK4 substep position must lie inside the union of the two
ellipsoids the controller used that tick, and v, omega and the command inside
their bounds.  The default suite runs one start-to-goal run per map, a moving
target and the fallbacks; the slow suite runs eight start-to-goal runs per map.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.graph import build_graph
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.planning import Planner
from ellipsoid_map.viewing_cone import in_viewing_cone
from tracker_mpc.closed_loop import (
    ClosedLoopLog,
    run_closed_loop,
    start_goal_pairs,
    static_target,
    straight_moving_target,
)
from tracker_mpc.controller import (
    FALLBACK_CAUSES,
    STATUS_BRAKE,
    STATUS_OK,
    STATUS_SHIFTED,
    ControllerConfig,
    TargetObservation,
    TrackerController,
    Trajectory,
    _Applied,
)
from tracker_mpc.nlp import MpcConfig, MpcNlp, NlpSolution

DT = 0.125
CONFIG = ControllerConfig(mpc=MpcConfig(codegen=False))  # uncompiled: no compile step in the test suite


@pytest.fixture(scope="module")
def spaces() -> dict[str, FreeSpace]:
    return {name: build_free_space(load_map(name)) for name in ("jagged", "spiral")}


@pytest.fixture(scope="module")
def nlp() -> MpcNlp:
    return MpcNlp(CONFIG.mpc)  # one NLP shared by the controllers of this module (it is stateless)


def assert_safe(log: ClosedLoopLog, fs: FreeSpace) -> None:
    assert max(log.max_level) <= 1.0 + 1e-9, f"left the ellipsoid union: level {max(log.max_level):.6f}"
    assert all(log.bounds_ok)
    states = np.array(log.states)
    assert not fs.obstacle_map.in_obstacle(states[:, :2]).any()


def run_to_goal(fs: FreeSpace, nlp: MpcNlp, start, goal, heading: float, eta: float, ticks: int = 400):
    ctl = TrackerController(CONFIG, fs.planner, nlp)
    x0 = np.array([start[0], start[1], heading, 0.0, 0.0])
    return ctl, run_closed_loop(ctl, x0, static_target(goal, eta), ticks, stop_on_visit=True)


@pytest.mark.parametrize("map_name", ["jagged", "spiral"])
def test_start_to_goal_through_five_ellipsoids(spaces, nlp, map_name: str) -> None:
    fs = spaces[map_name]
    start, goal, heading, eta = start_goal_pairs(fs, seed=0, count=1)[0]
    ctl, log = run_to_goal(fs, nlp, start, goal, heading, eta)
    assert log.visit_tick is not None, f"goal not reached in {log.ticks} ticks"
    assert len(log.ellipsoids_visited()) >= 5
    assert_safe(log, fs)
    assert sum(s.status == STATUS_OK for s in log.stats) >= 0.95 * log.ticks
    assert {s.cost_mode for s in log.stats} >= {"waypoint", "viewpoint"}


@pytest.mark.slow
@pytest.mark.parametrize("map_name", ["jagged", "spiral"])
def test_start_to_goal_many(spaces, nlp, map_name: str) -> None:
    fs = spaces[map_name]
    for start, goal, heading, eta in start_goal_pairs(fs, seed=2, count=8):
        ctl, log = run_to_goal(fs, nlp, start, goal, heading, eta)
        assert log.visit_tick is not None, f"{map_name}: {start} -> {goal} not reached"
        assert len(log.ellipsoids_visited()) >= 5
        assert_safe(log, fs)


def free_straight_line(fs: FreeSpace, rng: np.random.Generator, length_m: float):
    """A start point and heading whose straight segment (plus 1.5 m) stays deep inside the free ellipsoids."""
    ells = fs.graph.ellipsoids
    while True:
        p = fs.obstacle_map.sample_free(rng, 1, margin=1.0)[0]
        heading = float(rng.uniform(-math.pi, math.pi))
        d = np.array([math.cos(heading), math.sin(heading)])
        pts = p + np.linspace(-1.5, length_m + 1.5, 40)[:, None] * d
        levels = np.array([e.level(pts) for e in ells]).min(axis=0)
        if levels.max() < 0.9 and fs.obstacle_map.clearance(pts).min() > 0.5:
            return p, heading


def test_reaches_a_moving_targets_viewing_cone_and_stays(spaces, nlp) -> None:
    fs = spaces["jagged"]
    rng = np.random.default_rng(5)
    ticks, speed = 120, 0.3
    p0, heading = free_straight_line(fs, rng, speed * ticks * DT)
    targets = straight_moving_target(p0, heading, speed, 0.0, DT)  # eta along the heading (docs/architecture.md#10-decisions-the-paper-leaves-open)
    # the tracker starts 5 m to the side of the target's start, at rest, facing away
    side = p0 + 5.0 * np.array([math.cos(heading + math.pi / 2), math.sin(heading + math.pi / 2)])
    if not fs.planner.containing(side).size:
        side = p0 - 5.0 * np.array([math.cos(heading + math.pi / 2), math.sin(heading + math.pi / 2)])
    ctl = TrackerController(CONFIG, fs.planner, nlp)
    log = run_closed_loop(ctl, np.array([side[0], side[1], heading + math.pi, 0.0, 0.0]), targets, ticks)
    assert log.visit_tick is not None and log.visit_tick < 70
    after = range(log.visit_tick, ticks + 1)
    inside = [bool(in_viewing_cone(log.states[k][:2], targets(k)[0].position, targets(k)[0].eta_rad)) for k in after]
    assert np.mean(inside) >= 0.95, f"in the cone only {np.mean(inside):.0%} of the time after the first visit"
    assert_safe(log, fs)


class FailingSolves:
    """Wraps MpcNlp.solve: on the chosen ticks every solve fails (or raises); braking solves too unless spared."""

    def __init__(self, nlp: MpcNlp, ticks: set[int], raise_error: bool = False, spare_braking: bool = False):
        self.nlp, self.ticks, self.raise_error, self.spare_braking, self.tick = nlp, ticks, raise_error, spare_braking, -1

    def __call__(self, prm, guess, max_iter=None) -> NlpSolution:
        sol = MpcNlp.solve(self.nlp, prm, guess, max_iter)
        if self.tick in self.ticks and not (self.spare_braking and prm.brake > 0):
            if self.raise_error:
                raise RuntimeError("injected solver crash")
            sol.success, sol.status = False, "injected failure"
        return sol


def injected_run(fs: FreeSpace, failing: set[int], raise_error: bool = False, ticks: int = 45,
                 config: ControllerConfig = CONFIG, spare_braking: bool = False):
    nlp = MpcNlp(config.mpc)
    injector = FailingSolves(nlp, failing, raise_error, spare_braking)
    nlp.solve = injector  # type: ignore[method-assign]
    ctl = TrackerController(config, fs.planner, nlp)
    start, goal, heading, eta = start_goal_pairs(fs, seed=0, count=1)[0]
    x0 = np.array([start[0], start[1], heading, 0.0, 0.0])
    injector.tick = 0
    return ctl, run_closed_loop(ctl, x0, static_target(goal, eta), ticks,
                                on_tick=lambda k, _r: setattr(injector, "tick", k + 1))


def test_injected_solver_failures_fall_back_to_the_shifted_plan(spaces) -> None:
    fs = spaces["jagged"]
    failing = set(range(15, 21))
    ctl, log = injected_run(fs, failing)
    status = [s.status for s in log.stats]
    assert all(status[k] == STATUS_SHIFTED for k in failing)
    assert all(status[k] == STATUS_OK for k in range(21, log.ticks))  # it recovers and keeps going
    assert ctl.fallbacks_by_cause["solver_failed"] == len(failing) == ctl.fallbacks_total
    assert log.stats[20].fallbacks_by_cause["solver_failed"] == len(failing)
    moved = np.linalg.norm(log.states[-1][:2] - log.states[21][:2])
    assert moved > 2.0
    assert_safe(log, fs)


def test_exhausted_plan_brakes_inside_the_ellipsoid(spaces) -> None:
    fs = spaces["jagged"]
    short = ControllerConfig(mpc=MpcConfig(codegen=False, horizon_steps=10))  # a 10-step plan runs out quickly
    failing = set(range(10, 38))  # the pursuit solves fail for 3.5 s: shifted plan, then braking solves
    ctl, log = injected_run(fs, failing, ticks=42, config=short, spare_braking=True)
    status = [s.status for s in log.stats]
    assert status[10:19] == [STATUS_SHIFTED] * 9 and status[19] == STATUS_BRAKE
    assert set(status[19:38]) <= {STATUS_SHIFTED, STATUS_BRAKE}
    assert {s.cost_mode for s in log.stats[19:38]} == {"hold"}
    speeds = np.array([w[3] for w in log.states[19:39]])
    assert np.all(np.diff(speeds) <= 1e-9) and speeds[0] > 1.0 and speeds[-1] < 0.01  # braked (nearly) to rest
    assert status[-1] == STATUS_OK and ctl.fallbacks_by_cause["solver_failed"] == len(failing)
    assert_safe(log, fs)


def test_failing_from_the_start_brakes_open_loop_then_recovers(spaces) -> None:
    fs = spaces["jagged"]
    ctl, log = injected_run(fs, set(range(0, 5)), ticks=12)
    assert [s.status for s in log.stats[:5]] == [STATUS_BRAKE] * 5  # no plan yet: the braking command
    np.testing.assert_array_equal(log.accels[0], [0.0, 0.0])  # at rest it stays at rest
    assert all(s.status == STATUS_OK for s in log.stats[5:]) and np.hypot(*(log.states[-1][:2] - log.states[5][:2])) > 0.05


def test_solver_exception_is_a_counted_fallback(spaces) -> None:
    ctl, log = injected_run(spaces["jagged"], {10, 11}, raise_error=True, ticks=20)
    assert [log.stats[k].status for k in (10, 11)] == [STATUS_SHIFTED, STATUS_SHIFTED]
    assert ctl.fallbacks_by_cause["solver_exception"] == 2
    assert set(ctl.fallbacks_by_cause) == set(FALLBACK_CAUSES)


def test_no_assignment_brakes_to_rest_inside(spaces, nlp) -> None:
    fs = spaces["spiral"]
    rng = np.random.default_rng(3)
    start = fs.obstacle_map.sample_free(rng, 1, margin=1.5)[0]
    assert fs.planner.containing(start).size
    ctl = TrackerController(CONFIG, fs.planner, nlp)
    x0 = np.array([start[0], start[1], float(rng.uniform(-3, 3)), 1.5, 0.5])
    log = run_closed_loop(ctl, x0, lambda _k: [], 30)
    assert {s.cost_mode for s in log.stats} == {"hold"} and all(s.status == STATUS_OK for s in log.stats)
    assert abs(log.states[-1][3]) < 0.01 and abs(log.states[-1][4]) < 0.01
    assert_safe(log, fs)


def test_unreachable_target_holds(nlp) -> None:
    # two free regions that do not touch: the target's viewing cone is out of the tracker's reach
    left = Ellipsoid.from_axes(np.array([-5.0, 0.0]), np.array([3.0, 2.0]))
    right = Ellipsoid.from_axes(np.array([6.0, 0.0]), np.array([2.0, 2.0]))
    planner = Planner(build_graph([left, right]))
    ctl = TrackerController(CONFIG, planner, nlp)
    log = run_closed_loop(ctl, np.array([-5.0, 0.0, 0.0, 1.0, 0.0]), static_target([6.0, 0.0], math.pi), 20)
    assert all(s.status == STATUS_BRAKE and s.cause == "unreachable_target" for s in log.stats)
    assert ctl.fallbacks_by_cause["unreachable_target"] == 20
    assert abs(log.states[-1][3]) < 0.01 and left.level(np.array(log.states)[:, :2]).max() <= 1.0


def test_runs_are_deterministic(spaces, nlp) -> None:
    fs = spaces["spiral"]
    start, goal, heading, eta = start_goal_pairs(fs, seed=0, count=1)[0]
    runs = [run_closed_loop(TrackerController(CONFIG, fs.planner, nlp), np.array([*start, heading, 0, 0]),
                            static_target(goal, eta), 20).states for _ in range(2)]
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_a_step_that_did_not_read_the_second_target_is_the_same_for_any_second_target(spaces) -> None:
    """ControlResult.second_read False (here: waypoint mode, far from the first target) means any other second
    target, or none, gives the same step: the tracker keeps its speculative result (TrackerLockstep._solve)."""
    fs = spaces["jagged"]
    pairs = start_goal_pairs(fs, seed=3, count=3)
    (start, goal, heading, eta), (_, other, _, eta2), (_, third, _, eta3) = pairs
    first = static_target(goal, eta)(0)
    seconds = [[], static_target(other, eta2)(0), static_target(third, eta3)(0)]
    controllers = [TrackerController(CONFIG, fs.planner, MpcNlp(CONFIG.mpc)) for _ in seconds]
    x = np.array([start[0], start[1], heading, 0.0, 0.0])
    unread = 0
    for _ in range(12):
        results = [c.step(x, [*first, *second]) for c, second in zip(controllers, seconds)]
        if any(r.second_read for r in results):
            break
        unread += 1
        for r in results[1:]:
            np.testing.assert_array_equal(r.accel, results[0].accel)
            np.testing.assert_array_equal(r.predicted_states, results[0].predicted_states)
            assert (r.stats.cost_mode, r.stats.h_t, r.stats.h_e, r.stats.ellipsoids, r.stats.iterations) == \
                (results[0].stats.cost_mode, results[0].stats.h_t, results[0].stats.h_e, results[0].stats.ellipsoids,
                 results[0].stats.iterations)
        x = results[0].predicted_states[1]
    assert unread >= 5, f"only {unread} ticks before the second target was read"
    near = TrackerController(CONFIG, fs.planner, MpcNlp(CONFIG.mpc))
    at_goal = np.array([goal[0], goal[1], eta, 0.0, 0.0])
    assert near.step(at_goal, [*first, *seconds[1]]).second_read  # next to the first target: it counts


def test_restore_undoes_a_discarded_step(spaces) -> None:
    """What the tracker node does when a speculative step was for the wrong target: restore the state,
    take a fresh solver, step again -- the same result as never having taken the discarded step."""
    fs = spaces["jagged"]
    (start, goal_a, heading, eta_a), (_, goal_b, _, eta_b) = start_goal_pairs(fs, seed=0, count=2)
    target_a, target_b = static_target(goal_a, eta_a)(0), static_target(goal_b, eta_b)(0)
    x0 = np.array([start[0], start[1], heading, 0.0, 0.0])
    with_discard, direct = (TrackerController(CONFIG, fs.planner, MpcNlp(CONFIG.mpc)) for _ in range(2))
    x1 = with_discard.step(x0, target_a).predicted_states[1]
    assert np.array_equal(direct.step(x0, target_a).predicted_states[1], x1)

    checkpoint = with_discard.checkpoint()
    with_discard.step(x1, target_a)  # the discarded step
    with_discard.restore(checkpoint)
    with_discard.nlp.renew_solver()
    direct.nlp.renew_solver()
    a, b = with_discard.step(x1, target_b), direct.step(x1, target_b)
    np.testing.assert_array_equal(a.accel, b.accel)
    np.testing.assert_array_equal(a.predicted_states, b.predicted_states)
    assert (a.stats.status, a.stats.iterations, a.stats.fallbacks_by_cause) == \
        (b.stats.status, b.stats.iterations, b.stats.fallbacks_by_cause)


@pytest.mark.parametrize("near", [True, False])
def test_second_target_shapes_the_plan_after_the_visit(spaces, nlp, near: bool) -> None:
    """Paper Sec. V-C: l^1 (first target) before h_t, l^2 (second target) after; off -> the first only."""

    fs = spaces["jagged"]
    ell = max(fs.graph.ellipsoids, key=lambda e: e.volume())  # the long corridor (30 m x 3 m)
    lengths, rotation = ell.principal_axes()
    u, half = rotation[:, int(np.argmax(lengths))], float(np.max(lengths))
    goal = ell.center + 0.4 * half * u
    eta = math.atan2(-u[1], -u[0])  # viewpoint towards the centre
    start = ell.center - 0.2 * half * u
    # near: the second target 3 m along the same corridor (its viewpoint cost); far: elsewhere on the map
    # (the first waypoint of its route)
    second = goal - 3.0 * u if near else start_goal_pairs(fs, seed=5, count=1)[0][1]
    both = lambda k: [*static_target(goal, eta)(k), *static_target(second, eta + math.pi)(k)]  # noqa: E731
    ends = {}
    for on in (True, False):
        cfg = dataclasses.replace(CONFIG, second_target=on)
        ctl = TrackerController(cfg, fs.planner, nlp)
        plans: list[np.ndarray] = []
        log = run_closed_loop(ctl, np.array([*start, 0.0, 0.0, 0.0]), both, 400, stop_on_visit=True,
                              on_tick=lambda _k, r: plans.append(r.predicted_states))  # noqa: B023 (used in this iteration)
        assert log.visit_tick is not None, f"first target not reached (second_target={on})"
        assert_safe(log, fs)
        ends[on] = np.linalg.norm(plans[-1][-1, :2] - second)
    assert ends[True] < ends[False] - 0.2, ends  # the plan's tail heads for the second target
    if near:
        assert ends[True] < 1.5, ends  # ... to its viewpoint (1 m from it)


def test_second_target_behind_does_not_keep_the_tracker_from_the_visit(spaces, nlp) -> None:
    # jagged, bench_mpc --second-target run 0: the tracker at rest 1.05 m from the first target, 38.5 degrees off
    # its viewing direction, the second target's route leading away.  A plan that visits gives h_t <= N, l^2
    # then pulls the next plan off the visit (h_t = N + 1 again): the tracker alternated between the two plans
    # at rest for ever.  Once l^2 made a plan skip the visit it stays off for this approach.
    fs = spaces["jagged"]
    (_, goal, _, eta), (_, second, _, eta2) = start_goal_pairs(fs, seed=2, count=2)
    both = lambda k: [*static_target(goal, eta)(k), *static_target(second, eta2)(k)]  # noqa: E731
    a = eta + math.radians(38.5)
    x0 = np.array([goal[0] + 1.05 * math.cos(a), goal[1] + 1.05 * math.sin(a), 9.635, 0.0, 0.0])
    ctl = TrackerController(CONFIG, fs.planner, nlp)
    log = run_closed_loop(ctl, x0, both, 40, stop_on_visit=True)
    assert log.visit_tick is not None, f"h_t alternated: {[s.h_t for s in log.stats[:12]]}"
    assert_safe(log, fs)
    assert {s.cost_mode for s in log.stats} == {"viewpoint"} and ctl.fallbacks_total == 0
    before = TrackerController(dataclasses.replace(CONFIG, second_term_hold=False), fs.planner, nlp)
    stuck = run_closed_loop(before, x0, both, 40, stop_on_visit=True)  # the rule off: the defect is back
    assert stuck.visit_tick is None and {s.h_t for s in stuck.stats[1::2]} == {41}


class CapRecorder:
    """Wraps MpcNlp.solve and records the iteration cap the controller asked for."""

    def __init__(self, nlp: MpcNlp) -> None:
        self.nlp, self.caps = nlp, []

    def __call__(self, prm, guess, max_iter=None) -> NlpSolution:
        self.caps.append(max_iter)
        return MpcNlp.solve(self.nlp, prm, guess)


@pytest.mark.parametrize("speed, heading, capped", [(3.0, 0.0, True), (3.0, math.pi, False), (0.5, 0.0, False)])
def test_a_solve_that_cannot_stay_in_its_ellipsoid_gets_the_lower_cap(speed: float, heading: float,
                                                                      capped: bool) -> None:
    # one ellipsoid, the tracker 1 m from its right end: at 3 m/s towards it no braking stops it inside (4.5 m),
    # and the plan it had (straight on) leaves it: a most likely infeasible solve, capped at hard_start_max_iter.
    # Heading away, or slow, braking stops it inside: the configured cap.
    room = Ellipsoid.from_axes(np.array([0.0, 0.0]), np.array([5.0, 2.0]))
    planner = Planner(build_graph([room], warn=False))
    nlp = MpcNlp(CONFIG.mpc)
    recorder = CapRecorder(nlp)
    nlp.solve = recorder  # type: ignore[method-assign]
    ctl = TrackerController(CONFIG, planner, nlp)
    x = np.array([4.0, 0.0, heading, speed, 0.0])
    straight = np.array([[x[0] + math.cos(heading) * speed * DT * k, 0.0, heading, speed, 0.0] for k in range(41)])
    traj = Trajectory(straight, np.zeros((40, 2)), np.vstack([nlp.scheme.helper_guess(s, np.zeros(2), 1)
                                                               for s in straight[:-1]]).reshape(40, nlp.nz))
    ctl._applied = _Applied(traj, 40, "viewpoint", (0, 0), 41, 41, np.zeros(2), solved=True)
    result = ctl.step(x, static_target(np.array([-1.0, 0.0]), 0.0)(0))
    assert recorder.caps[0] == (CONFIG.hard_start_max_iter if capped else None)
    assert max(room.level(result.predicted_states[:2, :2])) <= 1.0 + 1e-9 or result.stats.status != STATUS_OK
    off = dataclasses.replace(CONFIG, hard_start_max_iter=0)
    recorder.caps.clear()
    ctl = TrackerController(off, planner, nlp)
    ctl._applied = _Applied(traj, 40, "viewpoint", (0, 0), 41, 41, np.zeros(2), solved=True)
    ctl.step(x, static_target(np.array([-1.0, 0.0]), 0.0)(0))
    assert recorder.caps[0] is None


def test_small_far_ellipsoid_is_entered(nlp) -> None:
    # a pursuit guess sweeps through a 0.3 x 0.17 m M_2 too fast to stop in it; its h_e is infeasible, so the
    # controller solves with the horizon kept in M_1 instead of braking every tick (spiral edges (46, 106), (48, 100))
    big = Ellipsoid.from_axes(np.array([0.0, 0.0]), np.array([5.5, 1.25]))
    small = Ellipsoid.from_axes(np.array([5.6, 0.0]), np.array([0.32, 0.17]))
    planner = Planner(build_graph([big, small], warn=False))
    ctl = TrackerController(CONFIG, planner, nlp)
    target = small.center - np.array([CONFIG.mpc.view_distance_m, 0.0])  # viewpoint = the small centre
    log = run_closed_loop(ctl, np.array([-2.75, 0.0, 0.0, 0.0, 0.0]), static_target(target, 0.0), 80)
    inside = np.flatnonzero(small.level(np.array(log.states)[:, :2]) <= 0.994)
    assert inside.size, f"never entered the small ellipsoid (fallbacks {ctl.fallbacks_by_cause})"
    assert sum(s.status == STATUS_OK for s in log.stats[: inside[0]]) >= 0.9 * inside[0]
    assert max(log.max_level) <= 1.0 + 1e-9


def test_viewpoint_out_of_reach_routes_to_a_reachable_cone_point(nlp) -> None:
    # the target 0.5 m from the end of the free space with its viewpoint beyond it (a target at a wall):
    # the controller drives to a reachable cone point by the waypoint cost and visits
    room = Ellipsoid.from_axes(np.array([0.0, 0.0]), np.array([5.0, 3.0]))
    planner = Planner(build_graph([room], warn=False))
    ctl = TrackerController(CONFIG, planner, nlp)
    target, eta = np.array([4.5, 0.0]), 0.3
    setup = ctl._target_setups(np.array([1.5, 0.0, 0.0, 0.0, 0.0]), TargetObservation(target, 0.0, eta, 0.0))[0]
    aim = setup.aims[-1]
    assert setup.mode == "waypoint" and room.level(aim)[0] <= CONFIG.mpc.level_max
    assert in_viewing_cone(aim, target, eta, CONFIG.visit_radius_m, CONFIG.visit_half_angle_rad)
    ctl = TrackerController(CONFIG, planner, nlp)
    log = run_closed_loop(ctl, np.array([1.5, 0.0, 0.0, 0.0, 0.0]), static_target(target, eta), 120,
                          stop_on_visit=True)
    assert log.visit_tick is not None, f"cone not reached (fallbacks {ctl.fallbacks_by_cause})"
    assert ctl.fallbacks_total == 0 and max(log.max_level) <= 1.0 + 1e-9


def test_cone_offsets_are_remembered_with_the_same_bits(spaces, nlp) -> None:
    """_cone_offsets from its cache is the fresh formula's array, bit for bit, and read-only."""
    ctl = TrackerController(CONFIG, spaces["jagged"].planner, nlp)
    d, a = ctl._cone_polar[:, 0], ctl._cone_polar[:, 1]
    rng = np.random.default_rng(3)
    etas = list(rng.uniform(-4.0, 4.0, 20)) + [0.0, -0.0, math.pi]
    for eta in etas + etas[::-1]:
        got = ctl._cone_offsets(float(eta))
        fresh = np.stack([d * np.cos(eta + a), d * np.sin(eta + a)], axis=1)
        assert got.tobytes() == fresh.tobytes() and not got.flags.writeable
        assert len(ctl._recent_cones) <= 8
