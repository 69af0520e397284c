"""What the daemon says about itself, unattended: systemd's ``STATUS=`` text, one log line per
change of state, and the periodic one-line summary for the journal.

No I/O and no clock: it reads the bridge's counters and summaries and is given the time. Nothing
here runs per frame; the bridge calls it about once a second, and on calibration events.
"""

from __future__ import annotations

import logging
from dataclasses import astuple, dataclass
from typing import TYPE_CHECKING

from navbridge.nav.names import FIX_NAMES

if TYPE_CHECKING:
    from navbridge.app import Bridge


@dataclass(frozen=True, slots=True)
class _State:
    """The state whose every change is worth a log line."""

    device: str  # waiting, open, streaming, silent
    fix: int | None
    attitude: str | None  # the base ATTITUDE reports (None before the first frame)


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


class Health:
    def __init__(self, bridge: Bridge) -> None:
        self.bridge = bridge
        self._state: _State | None = None
        self._magcal = bridge.magcal.state.value
        self._mark: tuple[float, _Counters] | None = None

    def _device_state(self) -> str:
        if not self.bridge.serial.connected:
            return "waiting"
        s = self.bridge.translator.summary
        if s["frames"] == 0:
            return "open"
        return "silent" if s["silent"] else "streaming"

    def status_text(self) -> str:
        """The live state in a few words: "device connected, 200 Hz, 3D fix, 14 satellites"."""
        bridge = self.bridge
        s = bridge.translator.summary
        state = self._device_state()
        if state == "waiting":
            text = f"waiting for {bridge.serial.port}"
        elif state == "open":
            text = f"{bridge.serial.port} open, no frames yet"
        elif state == "silent":
            age = s["last_frame_age"] or 0.0
            text = f"device silent for {age:.0f} s"
        else:
            text = f"device connected, {self._stream_text()}"
        magcal = bridge.magcal.state.value
        if magcal in ("waiting", "running"):
            text += f", compass calibration {magcal}"
        return text

    def _stream_text(self) -> str:
        s = self.bridge.translator.summary
        rate = s["frame_rate_hz"]
        parts = [f"{rate:.0f} Hz"] if rate else []  # unknown for the first second of frames
        parts.append(FIX_NAMES.get(s["fix_type"], "unknown fix"))
        parts.append(f"{s['satellites']} satellites")
        return ", ".join(parts)

    def changes(self) -> list[tuple[int, str]]:
        """(log level, line) for each change of state since the last call; none on the first."""
        bridge = self.bridge
        s = bridge.translator.summary
        device = self._device_state()
        fix = s["fix_type"] if device == "streaming" else None
        state = _State(device, fix, s["attitude_base"])
        before, self._state = self._state, state
        if before is None:
            return []
        out: list[tuple[int, str]] = []
        if state.device != before.device:
            if state.device == "streaming":
                out.append((logging.INFO, f"device streaming: {self._stream_text()}"))
            elif state.device == "silent":
                timeout = bridge.config.device.silent_timeout
                out.append((logging.WARNING, f"device silent: no frame for {timeout:g} s"))
            # waiting/open: the serial adapter logs the port's own comings and goings.
        elif state.fix != before.fix and state.fix is not None:
            name = FIX_NAMES.get(state.fix, f"fix type {state.fix}")
            # Losing a 3D fix is what a user wants to find in the journal afterwards.
            level = logging.WARNING if state.fix < 3 <= (before.fix or 0) else logging.INFO
            out.append((level, f"GPS: {name}, {s['satellites']} satellites"))
        if state.attitude != before.attitude and state.attitude is not None:
            wanted = bridge.translator.attitude_base
            if state.attitude != wanted:
                out.append(
                    (
                        logging.WARNING,
                        f"attitude: the frames carry no {wanted} attitude (only 134-byte frames"
                        f" do); ATTITUDE reports the {state.attitude} base",
                    )
                )
            elif before.attitude is not None:
                out.append((logging.INFO, f"attitude: ATTITUDE reports the {wanted} base"))
        return out

    def magcal_change(self) -> tuple[int, str] | None:
        """(log level, line) when the calibration's state changed since the last call.

        Asked by the bridge as the calibration moves (a command, an 0xA1, a poll's timeout),
        not on the periodic look at the state: the journal's line then comes with the event,
        not a second later than the ground station's report."""
        state = self.bridge.magcal.state.value
        if state == self._magcal:
            return None
        self._magcal = state
        level = logging.WARNING if state == "failed" else logging.INFO
        return level, f"compass calibration: {state}"

    def _counters(self) -> _Counters:
        bridge = self.bridge
        st = bridge.decoder.stats
        return _Counters(
            frames=st.frames_decoded,
            checksum=st.bad_checksum,
            length=st.bad_length,
            unknown=st.unknown_id,
            skipped=st.bytes_skipped,
            mavlink_out=sum(bridge.messages_out.values()),
            mavlink_in=bridge.inbound.messages,
            mavlink_bad=bridge.inbound.bad,
            refused=bridge.requests.stats.dropped + bridge.commands.stats.denied,
        )

    def summary_line(self, now: float) -> str:
        """The state and what happened since the previous summary (or since ``start``)."""
        counters = self._counters()
        since, before = self._mark or (now, _Counters(0, 0, 0, 0, 0, 0, 0, 0, 0))
        self._mark = (now, counters)
        d = counters - before
        dropped = d.checksum + d.length + d.unknown
        clients = sum(len(ep.peers()) for ep in self.bridge.endpoints)
        return (
            f"{self.status_text()}; last {now - since:.0f} s: {d.frames} frames, {dropped} dropped "
            f"(checksum {d.checksum}, length {d.length}, unknown {d.unknown}), "
            f"{d.skipped} B skipped; mavlink out {d.mavlink_out}, in {d.mavlink_in} "
            f"(bad {d.mavlink_bad}, refused {d.refused}); {clients} client(s)"
        )

    def start(self, now: float) -> None:
        """Start the first summary's period at ``now``, with the counters as they are."""
        self._mark = (now, self._counters())
