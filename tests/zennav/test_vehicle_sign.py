"""`zennav vehicle sign` against the rover emulator (in a thread, on a loopback TCP port),
which takes SETUP_SIGNING as ArduPilot does; the exit codes and their one lines."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from common.stack import free_port_base
from sim.rover_emulator import EmulatorConfig, EmulatorServer, RoverModel
from zennav.cli import main


@pytest.fixture
def vehicle() -> Iterator[tuple[EmulatorServer, str]]:
    port = free_port_base(1)
    cfg = EmulatorConfig(arm_delay=0.0, boot_time=0.0, rc_switch_delay=0.0)
    server = EmulatorServer(RoverModel(cfg), ("127.0.0.1", port), None)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    yield server, f"tcp:127.0.0.1:{port}"
    server.stop = True
    thread.join(timeout=2.0)
    server.close()


def keys(tmp_path: Path) -> tuple[Path, Path]:
    one, two = tmp_path / "one.key", tmp_path / "two.key"
    one.write_text("the first passphrase\n")
    two.write_bytes(bytes(range(32)))
    return one, two


def test_it_sets_changes_and_clears_the_key_each_time_checked(
    vehicle: tuple[EmulatorServer, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    server, conn = vehicle
    one, two = keys(tmp_path)
    assert main(["vehicle", "sign", "--connection", conn, "--key", str(one)]) == 0
    assert capsys.readouterr().out.startswith("signing on: the vehicle answered")
    assert server.key is not None
    first = server.key
    # keyed, the vehicle takes a new key only signed with the one it has
    argv = ["vehicle", "sign", "--connection", conn, "--key", str(two), "--timeout", "1"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "the vehicle still signs with another key" in err
    assert server.key == first
    assert main([*argv, "--current", str(one)]) == 0
    assert server.key == bytes(range(32))
    assert capsys.readouterr().out.startswith("signing on")
    assert main(["vehicle", "sign", "--connection", conn, "--off", "--current", str(two)]) == 0
    assert capsys.readouterr().out.startswith("signing off")
    assert server.key is None


def test_an_armed_vehicle_is_left_alone(
    vehicle: tuple[EmulatorServer, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    server, conn = vehicle
    server.model.armed = True
    one, _ = keys(tmp_path)
    assert main(["vehicle", "sign", "--connection", conn, "--key", str(one)]) == 3
    assert "the vehicle is armed" in capsys.readouterr().err
    assert server.key is None


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--key", "{missing}"], "--key {missing}: No such file or directory"),
        (["--key", "{empty}"], "empty signing key file"),
        (["--off"], "--off needs --current FILE"),
        (["--key", "{empty}", "--timeout", "0"], "--timeout must be > 0 s"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], says: str
) -> None:
    names = {"missing": str(tmp_path / "missing.key"), "empty": str(tmp_path / "empty.key")}
    (tmp_path / "empty.key").write_text("\n")
    args = [a.format(**names) for a in argv]
    assert main(["vehicle", "sign", "--connection", "tcp:127.0.0.1:1", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert says.format(**names) in err[0]


def test_no_vehicle_is_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    one, _ = keys(tmp_path)
    port = free_port_base(1)  # nobody listens there
    argv = ["vehicle", "sign", "--connection", f"tcp:127.0.0.1:{port}", "--key", str(one)]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"zennav vehicle sign: tcp:127.0.0.1:{port}: ")
