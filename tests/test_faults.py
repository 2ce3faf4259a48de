# --- full disk ---
# A full disk while recording (issue 12 §3): the recorder stops the run with one line naming the file
# system, what was flushed stays a valid bag, recovery never destroys an original or leaves 0 bytes.
# Real 2 MB tmpfs mounts where permitted (root), else skipped; plus a fake ENOSPC in the writer.
import errno as _errno
import io as _io
import os as _os
import sys as _sys
import textwrap as _textwrap
from pathlib import Path as _Path

import pytest as _pytest
from rclpy.serialization import serialize_message as _serialize
from std_msgs.msg import String as _String

import monitoring_bringup.bag_writer as _bag_writer
from ellipsoid_map.codec import qos as _qos
from ellipsoid_map.errors import BagError as _BagError
from monitoring_bringup.bag_reading import open_bag as _open_bag
from monitoring_bringup.bag_recovery import recover_bag as _recover_bag
from monitoring_bringup.qos_yaml import profile_to_dict as _profile_to_dict


@_pytest.fixture
def small_disk(tmpfs):  # noqa: ANN001, ANN201
    """A 2 MB disk (tests/conftest.py tmpfs)."""
    return tmpfs("2m")


def _noise(n: int, k: int) -> bytes:
    """An incompressible String message (zstd cannot shrink random text much)."""
    import base64

    return _serialize(_String(data=base64.b64encode(_os.urandom(n)).decode() + str(k)))


def _disk_full(fd: int, data: bytes) -> int:
    """os.write on a full disk."""
    raise OSError(_errno.ENOSPC, "No space left on device")


def _writer(bag_dir: _Path) -> "_bag_writer.BagWriter":
    w = _bag_writer.BagWriter(bag_dir, chunk_bytes=64 * 1024)
    w.add_topic("/noise", "std_msgs/msg/String", [_profile_to_dict(_qos.RELIABLE)])
    return w


def _flushed(bag_dir: _Path, count: int, size: int) -> "_bag_writer.BagWriter":
    """A writer with `count` messages of /noise (log times 0, 1, ...) flushed to disk."""
    w = _writer(bag_dir)
    for k in range(count):
        w.write("/noise", k, _noise(size, k))
    w.flush()
    return w


def test_fake_enospc_keeps_every_flushed_message(tmp_path: _Path, monkeypatch: _pytest.MonkeyPatch) -> None:
    bag = tmp_path / "bag"
    w = _flushed(bag, 20, 3000)
    monkeypatch.setattr(_bag_writer.os, "write", _disk_full)
    with _pytest.raises(_bag_writer.BagWriteError, match=r"cannot write .*bag_0.mcap \(No space left on device; "
                                                         r"file system at /.*, \d+ bytes free\).*keeps the 20"):
        for k in range(20, 200):
            w.write("/noise", k, _noise(3000, k))
        w.flush()
    monkeypatch.undo()
    with _pytest.raises(_bag_writer.BagWriteError):
        w.write("/noise", 500, _noise(10, 0))  # stays stopped
    w.close()  # what the recorder's shutdown does: harmless
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]  # reserve freed
    opened = _open_bag(bag)
    assert opened.message_count == 20 and [m.log_time_ns for m in opened.messages("/noise")] == list(range(20))
    assert _recover_bag(bag).already_valid


def test_fake_enospc_while_closing_keeps_the_last_flush(tmp_path: _Path, monkeypatch: _pytest.MonkeyPatch) -> None:
    bag = tmp_path / "bag"
    w = _flushed(bag, 7, 100)
    w.write("/noise", 7, _noise(100, 7))  # in memory only: lost with the failed close
    monkeypatch.setattr(_bag_writer.os, "write", _disk_full)
    with _pytest.raises(_bag_writer.BagWriteError, match="keeps the 7 messages"):
        w.close()
    monkeypatch.undo()
    assert _open_bag(bag).message_count == 7


def test_a_real_full_disk_leaves_a_valid_bag(small_disk: _Path) -> None:
    bag = small_disk / "bag"
    w = _writer(bag)
    k = 0
    with _pytest.raises(_bag_writer.BagWriteError, match="No space left on device"):
        while k < 10_000:
            w.write("/noise", k, _noise(20_000, k))
            k += 1
            if k % 5 == 0:
                w.flush()
    w.close()
    opened = _open_bag(bag)
    assert 0 < opened.message_count <= k and (bag / "bag_0.mcap").stat().st_size > 1_000_000
    assert [m.log_time_ns for m in opened.messages("/noise")] == list(range(opened.message_count))
    assert _recover_bag(bag).already_valid


def _unclosed_bag(bag: _Path, messages: int, size: int) -> None:
    """What a recorder killed mid-run leaves: flushed chunks, no footer, no metadata.yaml."""
    w = _writer(bag)
    for k in range(messages):
        w.write("/noise", k, _noise(size, k))
        if k % 5 == 4:
            w.flush()
    w.flush()
    _os.close(w._stream.fd)  # noqa: SLF001 (a kill: nothing more reaches the file)


def test_recovery_twice_keeps_both_originals(tmp_path: _Path) -> None:
    bag = tmp_path / "bag"
    _unclosed_bag(bag, 12, 500)
    first = _recover_bag(bag)
    assert first.messages == 12 and first.damaged_copy.name == "bag_0.mcap.damaged"
    original = first.damaged_copy.read_bytes()
    assert _recover_bag(bag).already_valid  # a second recovery of a valid bag does nothing
    assert first.damaged_copy.read_bytes() == original
    # The recovered bag damaged again (truncated, metadata lost): the first original stays.
    data = (bag / "bag_0.mcap").read_bytes()
    (bag / "bag_0.mcap").write_bytes(data[: len(data) - 40])
    (bag / "metadata.yaml").unlink()
    second = _recover_bag(bag)
    assert second.damaged_copy.name == "bag_0.mcap.damaged.1"
    assert first.damaged_copy.read_bytes() == original
    assert _open_bag(bag).message_count == 12


def test_an_empty_bag_file_is_not_sent_to_recovery(tmp_path: _Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(b"")
    for action in (_open_bag, _recover_bag):
        with _pytest.raises(_BagError, match="bag_0.mcap: empty file .*nothing to read or recover"):
            action(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap"]


def test_recovery_without_space_changes_nothing(small_disk: _Path) -> None:
    bag = small_disk / "bag"
    _unclosed_bag(bag, 70, 20_000)  # ~1.4 MB of the 2 MB: no room for a recovered copy
    before = (bag / "bag_0.mcap").read_bytes()
    with _pytest.raises(_BagError, match=r"cannot write the recovered bag \(No space left on device.*"
                                         r"bag_0.mcap is unchanged"):
        _recover_bag(bag)
    assert (bag / "bag_0.mcap").read_bytes() == before
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap"]


_FILLER = _textwrap.dedent(
    """
    import base64, os, sys, time
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    name = sys.argv[1]
    if name != "world":
        print(f"[INFO] {name} ready", flush=True)
        try:
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            sys.exit(0)
    rclpy.init()
    node = Node("world")
    pub = node.create_publisher(String, "/filler", 10)
    print("[INFO] world ready", flush=True)
    try:
        while True:
            pub.publish(String(data=base64.b64encode(os.urandom(60000)).decode()))
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    """
)


@_pytest.mark.ros
def test_disk_full_during_a_run_stops_it_cleanly(ros_env: dict, small_disk: _Path, tmp_path: _Path) -> None:
    """The real recorder records into a 2 MB tmpfs until it is full; stand-ins for the other nodes,
    the world floods /filler."""
    from monitoring_bringup.launcher import MissionConfig, Mission, node_specs
    from monitoring_bringup.processes import ChildSpec, StopTimeouts
    from monitoring_bringup.run_params import RunSettings

    script = tmp_path / "filler.py"
    script.write_text(_FILLER)

    def specs(cfg, params_path, bag_dir, status_path):  # noqa: ANN001, ANN202
        real = node_specs(cfg, params_path, bag_dir, status_path)
        return [real[0]] + [ChildSpec(s.name, [_sys.executable, str(script), s.name], s.essential) for s in real[1:]]

    settings = RunSettings(map_file="spiral", method="dynamic-ellipsoid", num_trackers=1, num_targets=2,
                           duration_s=600.0, seed=1)
    stream = _io.StringIO()
    cfg = MissionConfig(settings=settings, out_dir=small_disk / "run", score=True, animation=False,
                        stop_timeouts=StopTimeouts(sigint_s=3.0, sigterm_s=2.0), spec_factory=specs,
                        ready_timeout_s=60.0)
    result = Mission(cfg, stream).run()
    log = stream.getvalue()
    stop = [line for line in log.splitlines() if line.startswith("[run] stopping")]
    assert len(stop) == 1 and "No space left on device" in stop[0] and "bag_0.mcap" in stop[0], log
    assert f"file system at {small_disk}, " in stop[0] and result.exit_code == 1 and not result.recovered, log
    assert "Traceback" not in log
    bag = _open_bag(result.bag_dir)  # closed by the recorder itself, no recovery needed
    assert bag.message_count > 0 and "/filler" in bag.topics
    assert sorted(p.name for p in result.bag_dir.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    assert _recover_bag(result.bag_dir).already_valid
    assert "score skipped" in log, log  # the stand-ins publish no targets: one line, no traceback


def test_the_recovery_advice_works(tmp_path: _Path) -> None:
    """What score_run.py advises for an unclosed bag is a command that recovers it."""
    import shlex
    import subprocess

    bag = tmp_path / "run" / "bag"
    _unclosed_bag(bag, 10, 200)
    scripts = _Path(__file__).resolve().parents[1] / "scripts"
    res = subprocess.run([_sys.executable, str(scripts / "score_run.py"), str(bag.parent), "--no-figures"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "recover it with: python scripts/recover_bag.py" in res.stderr, res.stderr
    advice = shlex.split(res.stderr.split("recover it with: ", 1)[1].strip())
    assert advice[:2] == ["python", "scripts/recover_bag.py"]
    res = subprocess.run([_sys.executable, str(scripts / "recover_bag.py"), *advice[2:]], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and "recovered 10 messages" in res.stdout, res.stderr
    assert _open_bag(bag).message_count == 10
