"""The configuration and the command line, through the real ``navbridge`` process."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import REPO, navbridge, write_config

from navbridge import __version__
from navbridge.addresses import parse_endpoint
from navbridge.config import EVERY_FRAME, ConfigError, load_config
from navbridge.exits import EX_CONFIG


def test_example_config_passes_check_config() -> None:
    result = navbridge("check-config", str(REPO / "config" / "navbridge.toml"))
    assert result.returncode == 0, result.stderr
    assert "valid" in result.stdout


def test_version() -> None:
    result = navbridge("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"navbridge {__version__}"


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[serial]\nbaud = 'fast'\n", "serial.baud"),
        ("[serial]\nspeed = 9600\n", "serial.speed: unknown key"),
        ("[mavlink]\nendpoints = ['tcp:localhost:5760']\n", "mavlink.endpoints"),
        ("[mavlink]\nsystem_id = 0\n", "mavlink.system_id"),
        ("[mavlink]\nidentity = 'autopilot'\n", "mavlink.identity"),
        ("[mavlink]\nvehicle_type = 'SPACESHIP'\n", "mavlink.vehicle_type"),
        ("[mavlink.rates]\nattitude = -1\n", "mavlink.rates.attitude"),
        ("[mqtt]\nurl = 'http://broker'\n", "mqtt.url"),
        ("[magcal]\npoll_rate = 0\n", "magcal.poll_rate"),
        ("[nonsense]\n", "nonsense: unknown key"),
        ("[mqtt]\nurl = 'mqtt://u:secret@broker'\n", "mqtt.url: do not put the password"),
        ("[mqtt]\nurl = 'mqtt://broker'\npassword_file = '/nonexistent'\n", "mqtt.password_file"),
        ("[serial\nport=1", "not valid TOML"),
    ],
)
def test_bad_file_gets_one_line_naming_the_key(tmp_path: Path, text: str, key: str) -> None:
    path = write_config(tmp_path, text, "bad.toml")
    result = navbridge("check-config", str(path))
    assert result.returncode == EX_CONFIG
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert key in lines[0]
    assert "Traceback" not in result.stderr


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    result = navbridge("check-config", str(tmp_path / "nope.toml"))
    assert result.returncode == EX_CONFIG
    assert "no such file" in result.stderr


@pytest.mark.parametrize(
    ("args", "key"),
    [
        (["--baud", "fast"], "serial.baud"),
        (["--out", "udp:localhost"], "mavlink.endpoints"),
        (["--out", "udp:127.0.0.1:99999"], "mavlink.endpoints"),
        (["--mqtt", "localhost"], "mqtt.url"),
        (["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_bad_flag_gets_one_line_naming_the_key(args: list[str], key: str) -> None:
    result = navbridge("run", "--serial", "/dev/null-nav", *args)
    assert result.returncode == EX_CONFIG
    assert key in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_flags_override_the_file(tmp_path: Path) -> None:
    path = write_config(tmp_path, "[serial]\nport = '/dev/ttyS0'\nbaud = 9600\n", "c.toml")
    config = load_config(path, {"serial": {"baud": "460800"}})
    assert config.serial.port == "/dev/ttyS0"
    assert config.serial.baud == 460800


def test_a_bad_file_is_blamed_on_the_file_even_with_flags(tmp_path: Path) -> None:
    path = write_config(tmp_path, "[serial]\nbaud = 'x'\n", "c.toml")
    with pytest.raises(ConfigError, match=r"c\.toml: serial\.baud"):
        load_config(path, {"serial": {"baud": "9600"}})


def test_defaults_and_rates() -> None:
    config = load_config(None)
    assert config.mavlink.endpoints == ["udp:127.0.0.1:14550"]
    assert config.mavlink.effective_component_id == 1
    assert config.mavlink.rates.attitude == EVERY_FRAME
    component = load_config(None, {"mavlink": {"identity": "component", "rates": {"vfr_hud": 0}}})
    assert component.mavlink.effective_component_id == 220
    assert component.mavlink.rates.vfr_hud == 0
    assert (
        load_config(None, {"mavlink": {"rates": {"altitude": "frame"}}}).mavlink.rates.altitude
        == EVERY_FRAME
    )


def test_endpoint_forms() -> None:
    assert str(parse_endpoint("udp:127.0.0.1:14550")) == "udp:127.0.0.1:14550"
    assert parse_endpoint("udpout:10.0.0.2:14550").kind == "udp"
    ep = parse_endpoint("udpin:[::1]:14551")
    assert (ep.kind, ep.host, ep.port) == ("udpin", "::1", 14551)
    assert str(ep) == "udpin:[::1]:14551"
    with pytest.raises(ValueError):
        parse_endpoint("serial:/dev/ttyUSB0")
