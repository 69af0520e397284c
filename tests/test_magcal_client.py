"""``navbridge magcal``'s parts without a network: options, endpoints, what it makes of messages."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

from navbridge.cli import build_parser
from navbridge.clients.link import check_endpoint, result_name
from navbridge.clients.magcal import Watch
from navbridge.clients.magcal_options import DEFAULT_CONNECT, MagcalOptions
from navbridge.clients.magcal_view import PlainView, make_view, status_name
from navbridge.mavlink.dialect import mavlink


def options(*argv: str) -> MagcalOptions:
    return MagcalOptions.from_args(build_parser().parse_args(["magcal", *argv]))


def test_defaults_are_a_ground_station_on_the_demo_port_with_autosave():
    o = options("start")
    assert o == MagcalOptions("start", DEFAULT_CONNECT, 0, True, False, 0.0, None, None, None)
    assert DEFAULT_CONNECT == "udpin:127.0.0.1:14550"


def test_every_flag_reaches_the_options():
    o = options(
        "start",
        "--connect",
        "udpout:10.0.0.2:14560",
        "--mask",
        "0b101",
        "--no-autosave",
        "--retry",
        "--delay",
        "2.5",
        "--timeout",
        "60",
        "--system",
        "3",
        "--component",
        "220",
    )
    assert o == MagcalOptions("start", "udpout:10.0.0.2:14560", 5, False, True, 2.5, 60.0, 3, 220)


@pytest.mark.parametrize(
    "argv",
    [
        ["launch"],
        ["start", "--mask", "256"],
        ["start", "--mask", "x"],
        ["start", "--delay", "-1"],
        ["start", "--timeout", "nan"],
        ["start", "--system", "0"],
    ],
)
def test_bad_options_exit_78(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["magcal", *argv])
    assert exc.value.code == 78
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.parametrize(
    "endpoint", ["udpin:127.0.0.1:14550", "udpout:10.0.0.2:14560", "tcp:localhost:5760"]
)
def test_network_endpoints_are_accepted(endpoint):
    check_endpoint(endpoint)


@pytest.mark.parametrize("endpoint", ["/dev/ttyUSB0", "udp:127.0.0.1", "serial:/dev/ttyS0:57600"])
def test_anything_but_a_network_endpoint_is_refused(endpoint):
    with pytest.raises(ValueError, match="not a network endpoint"):
        check_endpoint(endpoint)


def progress(compass: int, status: int, pct: int, mask: int = 0b011, attempt: int = 1):
    return mavlink.MAVLink_mag_cal_progress_message(
        compass, mask, status, attempt, pct, [0] * 10, 0.0, 0.0, 1.0
    )


def report(compass: int, status: int, autosaved: int, mask: int = 0b011):
    nan = float("nan")
    return mavlink.MAVLink_mag_cal_report_message(
        compass, mask, status, autosaved, *([nan] * 10), 0, 0, nan
    )


def statustext(text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE):
    return mavlink.MAVLink_statustext_message(severity, text.encode())


def plain() -> tuple[PlainView, io.StringIO]:
    out = io.StringIO()
    return PlainView(Console(file=out, width=200)), out


def test_watch_is_done_when_every_compass_of_the_mask_has_its_report():
    view, out = plain()
    watch = Watch()
    for msg in (progress(0, 2, 10), progress(1, 2, 5), report(0, 4, 1)):
        watch.on_message(msg, view)
    assert watch.mask == 0b011 and not watch.done
    watch.on_message(report(1, 4, 1), view)
    assert watch.done and watch.succeeded
    assert "compass 0:  10% running step one (attempt 1)" in out.getvalue()


def test_one_failed_compass_fails_the_calibration():
    view, _ = plain()
    watch = Watch()
    for msg in (report(0, 4, 0), report(1, 5, 0)):
        watch.on_message(msg, view)
    assert watch.done and not watch.succeeded


def test_the_daemons_cancel_text_marks_the_calibration_cancelled():
    view, out = plain()
    watch = Watch()
    watch.on_message(statustext("Compass calibration started", mavlink.MAV_SEVERITY_INFO), view)
    assert not watch.cancelled
    watch.on_message(statustext("Compass calibration cancelled"), view)
    assert watch.cancelled
    assert "NOTICE: Compass calibration cancelled" in out.getvalue()


def test_plain_progress_prints_a_line_per_status_change_or_step():
    view, out = plain()
    for pct in range(0, 40):
        view.progress(0, 2 if pct < 33 else 3, pct, 1)
    lines = out.getvalue().splitlines()
    assert lines == [
        "compass 0:   0% running step one (attempt 1)",
        "compass 0:  10% running step one (attempt 1)",
        "compass 0:  20% running step one (attempt 1)",
        "compass 0:  30% running step one (attempt 1)",
        "compass 0:  33% running step two (attempt 1)",
    ]


def test_without_a_terminal_the_view_is_plain():
    assert isinstance(make_view(Console(file=io.StringIO())), PlainView)


def test_names():
    assert status_name(mavlink.MAG_CAL_RUNNING_STEP_TWO) == "running step two"
    assert status_name(99) == "status 99"
    assert result_name(mavlink.MAV_RESULT_TEMPORARILY_REJECTED) == "TEMPORARILY_REJECTED"
    assert result_name(None) == "no answer"
