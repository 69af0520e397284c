"""What the daemon says about itself, unattended: systemd's ``STATUS=`` text, one log line per
change of state, and the periodic one-line summary for the journal.

No I/O: it reads the device's state (core/state.py: a snapshot, and the events of its changes,
which the core tells as they come) and nothing of the daemon itself. Nothing here runs per
frame (its ``on_frames`` does nothing); the daemon asks for STATUS= and the summary about once a
second. A refused parameter change (from a
ground station or the web console) is a line too, but a flood of them is counted instead
(log_summary.py keeps the time for that).
"""

from __future__ import annotations

import logging
from dataclasses import astuple, dataclass

from navbridge.core.params import ParamRefused
from navbridge.core.state import (
    OPEN,
    SILENT,
    STREAMING,
    WAITING,
    ActivityChanged,
    AttitudeBaseChanged,
    CalibrationChanged,
    DeviceNews,
    DeviceState,
    FixChanged,
    Snapshot,
    StateView,
    TranslatedFrame,
)
from navbridge.log_summary import LogSummary
from navbridge.mavlink.statustext import WARNING
from navbridge.nav.names import FIX_NAMES

log = logging.getLogger("navbridge")


@dataclass(frozen=True, slots=True)
class _Counters:
    frames: int
    checksum: int
    length: int
    unknown: int
    skipped: int
    mavlink_out: int
    mavlink_in: int
    mavlink_bad: int
    refused: int  # requests over the rate limit, commands denied for their sender or signature

    def __sub__(self, other: _Counters) -> _Counters:
        return _Counters(*(a - b for a, b in zip(astuple(self), astuple(other), strict=True)))

    @classmethod
    def of(cls, s: Snapshot) -> _Counters:
        d, m = s.decoder, s.mavlink
        return cls(
            frames=d.frames_decoded,
            checksum=d.bad_checksum,
            length=d.bad_length,
            unknown=d.unknown_id,
            skipped=d.bytes_skipped,
            mavlink_out=sum(m.sent.values()),
            mavlink_in=m.messages_in,
            mavlink_bad=m.bad_in,
            refused=m.requests_dropped + m.denied,
        )


def status_text(s: Snapshot) -> str:
    """The live state in a few words: "device connected, 200 Hz, 3D fix, 14 satellites"."""
    activity = s.activity
    if activity == WAITING:
        text = f"waiting for {s.serial.port}"
    elif activity == OPEN:
        text = f"{s.serial.port} open, no frames yet"
    elif activity == SILENT:
        text = f"device silent for {s.last_frame_age or 0.0:.0f} s"
    else:
        text = f"device connected, {_stream_text(s.device)}"
    magcal = s.calibration.state
    if magcal in ("waiting", "running"):
        text += f", compass calibration {magcal}"
    return text


def _stream_text(d: DeviceState) -> str:
    rate = d.frame_rate_hz
    parts = [f"{rate:.0f} Hz"] if rate else []  # unknown for the first second of frames
    fix = d.fix_type
    parts.append("unknown fix" if fix is None else FIX_NAMES.get(fix, "unknown fix"))
    parts.append(f"{d.satellites} satellites")
    return ", ".join(parts)


def event_line(event: object) -> tuple[int, str] | None:
    """(log level, line) for an event of the device's state; None for one not worth a line."""
    if isinstance(event, ActivityChanged):
        if event.after == STREAMING:
            return logging.INFO, f"device streaming: {_stream_text(event.device)}"
        if event.after == SILENT:
            timeout = event.device.silent_timeout
            return logging.WARNING, f"device silent: no frame for {timeout:g} s"
        return None  # waiting/open: the serial adapter logs the port's own comings and goings
    if isinstance(event, FixChanged):
        name = FIX_NAMES.get(event.after, f"fix type {event.after}")
        # Losing a 3D fix is what a user wants to find in the journal afterwards.
        level = logging.WARNING if event.after < 3 <= (event.before or 0) else logging.INFO
        return level, f"GPS: {name}, {event.satellites} satellites"
    if isinstance(event, DeviceNews):
        # A fault, an error, a re-initialisation: a problem; a fault cleared, a switch: news.
        level = logging.WARNING if event.severity <= WARNING else logging.INFO
        return level, f"device: {event.text}"
    if isinstance(event, AttitudeBaseChanged):
        if event.after != event.wanted:
            return (
                logging.WARNING,
                f"attitude: the frames carry no {event.wanted} attitude (only 134-byte frames"
                f" do); ATTITUDE reports the {event.after} base",
            )
        if event.before is not None:
            return logging.INFO, f"attitude: ATTITUDE reports the {event.wanted} base"
    return None


class Health:
    """The journal's observer of the core's events, and the texts made from a snapshot."""

    def __init__(self, state: StateView) -> None:
        self.state = state
        self._magcal: str | None = None
        self._mark: tuple[float, _Counters] | None = None
        # A ground station retries a refused PARAM_SET: the reason once, then a count.
        self._refused_params = LogSummary(
            log,
            logging.INFO,
            lambda count, seconds: (
                f"parameters: refused {count} more changes in the last {seconds:.0f} s"
            ),
            first=1,
        )

    def on_event(self, event: object) -> None:
        if isinstance(event, CalibrationChanged):
            if self._magcal is None:
                self._magcal = "idle"
            if event.state != self._magcal:
                self._magcal = event.state
                level = logging.WARNING if event.state == "failed" else logging.INFO
                log.log(level, "compass calibration: %s", event.state)
            return
        if isinstance(event, ParamRefused):
            self._refused_params.event(
                "parameter %s = %g refused: %s", event.name, event.value, event.reason
            )
            return
        line = event_line(event)
        if line is not None:
            log.log(line[0], "%s", line[1])

    def on_frames(self, frames: list[TranslatedFrame], now: float, unix_now: float) -> None:
        pass  # nothing of the journal's is per frame

    def status_text(self, s: Snapshot | None = None) -> str:
        return status_text(s if s is not None else self.state.snapshot())

    def summary_line(self, s: Snapshot) -> str:
        """The state and what happened since the previous summary (or since ``start``)."""
        counters = _Counters.of(s)
        now = s.now
        since, before = self._mark or (now, _Counters(0, 0, 0, 0, 0, 0, 0, 0, 0))
        self._mark = (now, counters)
        d = counters - before
        dropped = d.checksum + d.length + d.unknown
        clients = sum(ep.peers for ep in s.endpoints)
        return (
            f"{status_text(s)}; last {now - since:.0f} s: {d.frames} frames, {dropped} dropped "
            f"(checksum {d.checksum}, length {d.length}, unknown {d.unknown}), "
            f"{d.skipped} B skipped; mavlink out {d.mavlink_out}, in {d.mavlink_in} "
            f"(bad {d.mavlink_bad}, refused {d.refused}); {clients} client(s)"
        )

    def start(self, s: Snapshot) -> None:
        """Start the first summary's period at the snapshot's time, with its counters."""
        self._mark = (s.now, _Counters.of(s))
        self._magcal = s.calibration.state
