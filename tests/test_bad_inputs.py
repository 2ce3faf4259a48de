"""Bad inputs to the run tools (docs/reliability.md#every-bad-input-caught-before-anything-starts): each is refused with one line before anything starts,
writes nothing, and never shows a traceback.  docs/reliability.md "Data and inputs" lists them."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ellipsoid_map.errors import ConfigError, EllipsoidGraphsError, MapFileError
from monitoring_bringup.launch.launcher import DomainLock, Mission, MissionConfig
from monitoring_bringup.launch.preflight import (
    NODE_MEMORY_MB,
    SHARED_HOST_MB,
    check_trackers,
    domain_id_from_env,
    memory_needed_mb,
)
from monitoring_bringup.launch.run_params import RunSettings, read_user_params

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "scripts"


def settings(**over: object) -> RunSettings:
    base = dict(map_file="spiral", method="dynamic-ellipsoid", num_trackers=2, num_targets=3, duration_s=5.0, seed=1)
    return RunSettings(**{**base, **over})  # type: ignore[arg-type]


def mission(tmp_path: Path, params: str | None = None, **over: object) -> Mission:
    cfg_over = {k: over.pop(k) for k in ("overwrite", "domain_id", "allow_unknown_params", "out_dir") if k in over}
    params_file = None
    if params is not None:
        params_file = tmp_path / "p.yaml"
        params_file.write_text(params)
    cfg = MissionConfig(settings=settings(**over), out_dir=cfg_over.pop("out_dir", tmp_path / "run"),
                        params_file=params_file, **cfg_over)  # type: ignore[arg-type]
    return Mission(cfg, stream=io.StringIO())


def polygon_map(tmp_path: Path, bounds: float, radius: float = 0.0) -> str:
    """A square map with one small obstacle near the corner."""
    path = tmp_path / "m.yaml"
    path.write_text(f"bounds: [[0, {bounds}], [0, {bounds}]]\nrobot_radius: {radius}\n"
                    f"obstacles:\n  - [[0.02, 0.02], [0.08, 0.02], [0.05, 0.08]]\n")
    return str(path)


def one_line_error(res: subprocess.CompletedProcess[str], message: str) -> None:
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert message in res.stderr, res.stderr


def run_script(name: str, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPTS / name), *args], capture_output=True, text=True,
                          timeout=120, env=env)


# ------------------------------------------------------------------ §4: caught before anything starts


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ('/**:\n  ros__parameters:\n    lattice_spacing: "x"\n', r"/\*\*\.lattice_spacing = 'x': expected a finite number"),
        ("/**:\n  ros__parameters:\n    lattice_spacing: -1.0\n", "map_node parameter 'lattice_spacing' = -1.0: must be >= 0"),
        ("world:\n  ros__parameters:\n    target_speeed_mps: 0.3\n",
         "world.target_speeed_mps: unknown parameter; did you mean 'target_speed_mps'"),
        ("/**:\n  ros__parameters:\n    r_max: 2.0\n", r"/\*\*\.r_max: unknown parameter; did you mean 'r_max_m'"),
        ("world:\n  ros__parameters:\n    lost_after: 0\n", "'lost_after' = 0: must be >= 1"),
        ("world:\n  ros__parameters:\n    target_speed_mps: -1\n", r"'target_speed_mps' = -1.0: must be >= 0 \(/world\)"),
        ("coordinator:\n  ros__parameters:\n    r_max_m: -1.0\n", r"coordinator parameter 'r_max_m' = -1.0: must be > 0 \(/coordinator\)"),
        ("/**/tracker_mpc:\n  ros__parameters:\n    collocation: 3\n", "collocation = 3: expected a string"),
        ("/**/tracker_mpc:\n  ros__parameters:\n    solver: cplex\n", "'solver' = 'cplex': expected one of fatrop, ipopt"),
        ("/**/tracker_mpc:\n  ros__parameters:\n    horizon_steps: 2.5\n", "expected an integer"),
        ("tracker_mpc:\n  ros__parameters:\n    v_max_mps: 1.0\n",
         "section 'tracker_mpc' matches no node of this run .*did you mean '/.*/tracker_mpc'"),
        ("coordinater:\n  ros__parameters:\n    r_max_m: 1.0\n", "did you mean 'coordinator'"),
        ("world:\n  ros__parameters:\n    tracker_initial_poses: [0.0, 0.0]\n", "tracker_initial_poses"),
        ("world:\n  ros__parameters:\n    eta_offsets_rad: [1, 'a']\n", r"expected a list of finite numbers"),
        ("/*:\n  ros__parameters:\n    r_maxx_m: 2.0\n", r"/\*\.r_maxx_m: unknown parameter; did you mean 'r_max_m'"),
    ],
)
def test_bad_parameters_are_refused_before_start(tmp_path: Path, params: str, message: str) -> None:
    m = mission(tmp_path, params)
    with pytest.raises(ConfigError, match=message):
        m.check()
    assert not (tmp_path / "run").exists()


def test_unknown_parameters_are_a_warning_when_allowed(tmp_path: Path) -> None:
    params = "world:\n  ros__parameters:\n    target_speeed_mps: 0.3\n"
    m = mission(tmp_path, params, allow_unknown_params=True)
    lines: list[str] = []
    m.say = lines.append  # type: ignore[method-assign]
    m.check()
    assert any("warning:" in line and "did you mean 'target_speed_mps'" in line for line in lines), lines


def test_good_parameters_pass(tmp_path: Path) -> None:
    params = ("/**:\n  ros__parameters:\n    lattice_spacing: 0.9\n    r_max_m: 2\n"  # an int for a float: every node
              "coordinator:\n  ros__parameters:\n    w_staleness_mps: 4\n"
              "world:\n  ros__parameters:\n    target_speed_mps: 1\n    eta_offsets_rad: [1]\n"
              "recorder:\n  ros__parameters:\n    flush_period_s: 1\n"
              "/**/tracker_mpc:\n  ros__parameters:\n    v_max_mps: 2\n    solver: ipopt\n"
              "/*:\n  ros__parameters:\n    view_half_angle_deg: 25.0\n")  # read by some of the nodes
    mission(tmp_path, params).check()


@pytest.mark.parametrize(
    ("what", "message"),
    [
        ("box3d", "map 'box3d' is 3D; the world simulates 2D maps only"),
        ("", "--map is empty"),
        ("huge-radius", "no free space: the obstacles cover the whole bounds"),
        ("tiny", "no free region has room for 2 tracker"),
        ("loop", "symlink loop"),
    ],
)
def test_bad_maps_are_refused_before_start(tmp_path: Path, what: str, message: str) -> None:
    if what == "huge-radius":
        what = polygon_map(tmp_path, 10.0, radius=20.0)
    elif what == "tiny":  # no point 0.5 m (initial_margin_m) away from bounds and obstacle
        what = polygon_map(tmp_path, 1.0)
    elif what == "loop":
        (tmp_path / "a.yaml").symlink_to(tmp_path / "b.yaml")
        (tmp_path / "b.yaml").symlink_to(tmp_path / "a.yaml")
        what = str(tmp_path / "a.yaml")
    with pytest.raises(EllipsoidGraphsError, match=message):
        mission(tmp_path, map_file=what).check()
    assert not (tmp_path / "run").exists()


def test_a_split_free_space_is_reported_by_the_launcher(tmp_path: Path) -> None:
    two_rooms = tmp_path / "rooms.yaml"  # a wall across the whole map: two free regions
    two_rooms.write_text("bounds: [[0, 12], [0, 6]]\nobstacles:\n  - [[5.8, 0], [6.2, 0], [6.2, 6], [5.8, 6]]\n")
    m = mission(tmp_path, map_file=str(two_rooms))
    lines: list[str] = []
    m.say = lines.append  # type: ignore[method-assign]
    m.check()
    assert any("2 separate free regions" in line for line in lines), lines


def test_run_settings_ranges(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"--domain-id 233: must be in 0..232"):
        mission(tmp_path, domain_id=233).check()
    with pytest.raises(ConfigError, match=r"--domain-id -1"):
        mission(tmp_path, domain_id=-1).check()
    with pytest.raises(ConfigError, match="--seed -3"):
        mission(tmp_path, seed=-3).check()
    with pytest.raises(ConfigError, match=r"--trackers 1000: needs about .* at most \d+ trackers .*--trackers-per-process"):
        check_trackers(1000, available_mb=8 * 1024)
    check_trackers(4, available_mb=8 * 1024)
    # Trackers sharing processes (--trackers-per-process): 100 fit in 8 GiB at 25 per process, not at 1.
    check_trackers(100, available_mb=8 * 1024, per_process=25)
    with pytest.raises(ConfigError, match=r"--trackers 100: needs about 19\.1 GiB .* \(one process per tracker"):
        check_trackers(100, available_mb=8 * 1024)
    # The map node, coordinator and world in their own processes (--separate-world-coordinator): 2 more.
    with pytest.raises(ConfigError, match=r"--trackers 100: needs about 19\.3 GiB .* \(one process per tracker"):
        check_trackers(100, available_mb=8 * 1024, separate=True)
    assert memory_needed_mb(4, 2, separate=True) - memory_needed_mb(4, 2) == 3 * NODE_MEMORY_MB - SHARED_HOST_MB
    with pytest.raises(ConfigError, match=r"--trackers 1000: .*MB per further tracker.* at most \d+ trackers here "
                                          r"\(25 trackers per process\)"):
        check_trackers(1000, available_mb=8 * 1024, per_process=25)
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID='abc': expected an integer"):
        domain_id_from_env({"ROS_DOMAIN_ID": "abc"})
    assert domain_id_from_env({"ROS_DOMAIN_ID": "7"}) == 7 and domain_id_from_env({}) is None


def test_a_refused_run_leaves_no_files(tmp_path: Path) -> None:
    held = DomainLock()
    try:
        m = mission(tmp_path, domain_id=held.domain_id)
        with pytest.raises(ConfigError, match=f"domain {held.domain_id} is in use"):
            m.run()
    finally:
        held.release()
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------ params files


def test_params_file_problems_are_one_line(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ConfigError, match="not a text file"):
        read_user_params(f)
    f.write_text("world:\n  ros__parameters:\n    a: 1\n   b: 2\n")
    with pytest.raises(ConfigError, match=r"p.yaml: line 4, column 4: not valid YAML"):
        read_user_params(f)
    loop = tmp_path / "loop.yaml"
    loop.symlink_to(loop)
    with pytest.raises(ConfigError, match="loop.yaml: symlink loop"):
        read_user_params(loop)


# ------------------------------------------------------------------ §5/§6: --out


def test_out_problems_are_refused(tmp_path: Path) -> None:
    existing = tmp_path / "file"
    existing.write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a directory"):
        mission(tmp_path, out_dir=existing).check()
    with pytest.raises(ConfigError, match="is not a directory"):
        mission(tmp_path, out_dir=existing / "sub").check()
    with pytest.raises(ConfigError, match=r"--out /proc/run: /proc is a kernel file system"):
        mission(tmp_path, out_dir=Path("/proc/run")).check()
    user = tmp_path / "mine"
    user.mkdir()
    (user / "thesis.tex").write_text("mine")
    with pytest.raises(ConfigError, match="holds other files and is not a run directory"):
        mission(tmp_path, out_dir=user).check()
    assert [p.name for p in user.iterdir()] == ["thesis.tex"]
    empty = tmp_path / "empty"
    empty.mkdir()
    mission(tmp_path, out_dir=empty).check()


def test_overwrite_keeps_user_files_in_logs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (out / "bag").mkdir(parents=True)
    (out / "bag" / "bag_0.mcap").write_bytes(b"old")
    (out / "logs").mkdir()
    for name in ("recorder.log", "tracker_12.log", "world.log", "my_notes.txt", "my.log"):
        (out / "logs" / name).write_text("x")
    (out / "params.yaml").write_text("{}")
    mission(tmp_path, overwrite=True).prepare()
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["my.log", "my_notes.txt"]
    assert not (out / "bag").exists()


@pytest.fixture
def readonly_dir(tmpfs):  # noqa: ANN001, ANN201
    """A read-only file system (tests/conftest.py tmpfs)."""
    return tmpfs("1m", readonly=True)


def test_a_bad_middleware_sched_is_caught_before_anything_starts(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MONITORING_MIDDLEWARE_SCHED", "fifo")
    with pytest.raises(ConfigError, match="MONITORING_MIDDLEWARE_SCHED='fifo': expected one of batch, normal"):
        mission(tmp_path).check()
    assert not (tmp_path / "run").exists()


def test_out_on_a_read_only_file_system(tmp_path: Path, readonly_dir: Path) -> None:
    with pytest.raises(ConfigError, match="read-only file system"):
        mission(tmp_path, out_dir=readonly_dir / "run").check()


def test_cli_bad_inputs_are_one_line(tmp_path: Path) -> None:
    """The entry points themselves (exit 2, one line): one subprocess per script keeps this fast."""
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\x00\xff\xfe" * 100)
    res = run_script("run_mission.py", "--map", "jagged", "--params", str(binary), "--out", str(tmp_path / "r"))
    one_line_error(res, "binary.yaml: not a text file")
    res = run_script("draw_map.py", "spiral", "--obstacles-only", "--out", "/proc/x.png")
    one_line_error(res, "--out /proc/x.png: cannot write")
    env = {**os.environ, "ROS_DOMAIN_ID": "abc"}
    res = run_script("replay_bag.py", str(tmp_path), env=env)
    one_line_error(res, "ROS_DOMAIN_ID='abc'")


def test_draw_map_reports_the_file_it_wrote(tmp_path: Path) -> None:
    res = run_script("draw_map.py", "spiral", "--obstacles-only", "--out", str(tmp_path / "pic"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "pic.png").is_file() and res.stdout.strip().endswith(f"-> {tmp_path / 'pic.png'}")
    res = run_script("draw_map.py", "spiral", "--obstacles-only", "--out", str(tmp_path / "pic.svgx"))
    one_line_error(res, "pic.svgx: expected a .png file")


def test_map_file_messages() -> None:
    from ellipsoid_map.map_loading import load_map

    with pytest.raises(MapFileError, match="map name is empty"):
        load_map("")
