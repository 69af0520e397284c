"""The stream table (core/streams.py) is where a stream is defined: its name, message id and
parameter are written there and nowhere else in the bridge, and only its builder makes the
message. The tools (capture/, offline/, the ground-station clients in clients/), the simulator and
the benchmark read or count messages, so they are not looked at."""

from __future__ import annotations

import io
import tokenize
from pathlib import Path

import pytest

from navbridge.config import EndpointLimit, RatesConfig
from navbridge.core.streams import STREAMS, Stream

PACKAGE = Path(__file__).resolve().parent.parent / "navbridge"
NOT_THE_BRIDGE = {"capture", "offline", "clients", "sim", "bench"}


def _tokens() -> dict[str, list[tokenize.TokenInfo]]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in NOT_THE_BRIDGE:
            continue
        with io.StringIO(path.read_text(encoding="utf-8")) as text:
            found[rel.as_posix()] = list(tokenize.generate_tokens(text.readline))
    return found


TOKENS = _tokens()


def _where(names: set[str], strings: set[str]) -> set[str]:
    """The modules whose code (not comments) has one of ``names`` as a name, or one of
    ``strings`` as a string."""
    return {
        module
        for module, tokens in TOKENS.items()
        for tok in tokens
        if (tok.type == tokenize.NAME and tok.string in names)
        or (tok.type == tokenize.STRING and tok.string.strip("\"'") in strings)
    }


def _builder_module(stream: Stream) -> str:
    return stream.build.__module__.removeprefix("navbridge.").replace(".", "/") + ".py"


@pytest.mark.parametrize("stream", STREAMS, ids=lambda s: s.name)
def test_a_stream_is_written_in_its_row_and_made_by_its_builder(stream: Stream) -> None:
    message = stream.message
    row, builder = "core/streams.py", _builder_module(stream)
    allowed = {row, builder}
    if stream.optional:
        allowed.add("config.py")  # its own section, [mavlink.<name>]
    if message == "HEARTBEAT":
        allowed.add("mavlink/signing.py")  # a ground station's HEARTBEAT, let in unsigned
    names = {f"MAVLINK_MSG_ID_{message}"}
    if not stream.name.isalpha():
        # attitude, altitude, heartbeat are ordinary words too: only their strings count.
        names.add(stream.name)
    named = _where(names, {stream.name, stream.param})
    assert named <= allowed, named
    made = _where({f"MAVLink_{message.lower()}_message", f"{message.lower()}_send"}, set())
    # HEARTBEAT is made by the identity (mavlink/identity.py), which its builder asks for.
    assert made <= {builder, "mavlink/identity.py"}, made


def test_the_configuration_and_the_parameters_follow_the_table() -> None:
    assert list(RatesConfig.model_fields) == [s.name for s in STREAMS if not s.optional]
    assert list(EndpointLimit.model_fields) == ["endpoint", *(s.name for s in STREAMS)]
    assert [RatesConfig.model_fields[s.name].default for s in STREAMS if not s.optional] == [
        s.default for s in STREAMS if not s.optional
    ]
