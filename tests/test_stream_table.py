"""The stream table (core/streams.py) is where a stream is defined: the configuration's rates and
endpoint caps follow it. That a stream is named nowhere else in the bridge but its row and its
builder is checked with the rest of the package's structure, in test_layering.py."""

from __future__ import annotations

from navbridge.config import EndpointLimit, RatesConfig
from navbridge.core.streams import STREAMS


def test_the_configuration_and_the_parameters_follow_the_table() -> None:
    assert list(RatesConfig.model_fields) == [s.name for s in STREAMS if not s.optional]
    assert list(EndpointLimit.model_fields) == ["endpoint", *(s.name for s in STREAMS)]
    assert [RatesConfig.model_fields[s.name].default for s in STREAMS if not s.optional] == [
        s.default for s in STREAMS if not s.optional
    ]
