"""The configuration: a TOML file, validated by pydantic models that reject unknown keys.

Every setting has a default, so an empty file (or none) is a valid configuration. Command-line
flags are merged into the file's table before validation, so a bad flag is reported by the key it
sets, exactly like a bad file. Any problem raises :class:`ConfigError` with one line that names
the key; the CLI prints it and exits with status 78 (EX_CONFIG), which systemd does not restart.
"""

from __future__ import annotations

import ipaddress
import math
import re
import socket
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from navbridge.tools.rotation import DEFAULT_MAX_BYTES, check_size, parse_size

EX_CONFIG = 78


class ConfigError(Exception):
    """A configuration problem, with a one-line message naming the key."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---------------------------------------------------------------------------------------------
# Endpoints


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A MAVLink UDP endpoint.

    ``udp:HOST:PORT`` sends to a ground station listening at HOST:PORT and takes its replies on
    the same socket (MAVProxy's ``--out udp:``, mavlink-router's Normal mode).
    ``udpin:HOST:PORT`` listens at HOST:PORT and sends to every peer heard from recently
    (mavlink-router's Server mode, pymavlink's ``udpin:``).
    """

    kind: Literal["udp", "udpin"]
    host: str
    port: int

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.kind}:{host}:{self.port}"

    def describe(self) -> str:
        if self.kind == "udp":
            return f"{self}: sending to a ground station listening on {self.host}:{self.port}"
        return f"{self}: listening on {self.host}:{self.port}, answering every peer heard"


_ENDPOINT_RE = re.compile(r"^(udp|udpout|udpin):(\[[^\]]+\]|[^:\[\]]+):(\d+)$")


def parse_endpoint(text: str) -> Endpoint:
    m = _ENDPOINT_RE.match(text.strip())
    if not m:
        raise ValueError(f"{text!r} is not udp:HOST:PORT or udpin:HOST:PORT")
    kind, host, port_text = m.groups()
    port = int(port_text)
    if not 1 <= port <= 65535:
        raise ValueError(f"port {port} in {text!r} is not 1..65535")
    return Endpoint("udpin" if kind == "udpin" else "udp", host.strip("[]"), port)


# ---------------------------------------------------------------------------------------------
# Sections

EVERY_FRAME = math.inf


def _parse_rate(value: Any) -> Any:
    if isinstance(value, str) and value.strip().lower() == "frame":
        return EVERY_FRAME
    return value


# A message rate: Hz (at most that often), 0 = off, or "frame" (inf) = with every device frame.
Rate = Annotated[float, BeforeValidator(_parse_rate), Field(ge=0)]


def _parse_baud(value: Any) -> int | str:
    # One message for every wrong value (pydantic's union errors name int and literal apart).
    if isinstance(value, str) and value.strip().lower() == "auto":
        return "auto"
    if isinstance(value, str) and value.strip().isdigit():
        value = int(value)
    if isinstance(value, int) and not isinstance(value, bool) and 50 <= value <= 4_000_000:
        return value
    raise ValueError(f'{value!r} is not a baud rate (a number such as 115200, or "auto")')


# A baud rate, or "auto": search the usual rates until frames decode (navbridge/nav/baud.py).
Baud = Annotated[int | Literal["auto"], BeforeValidator(_parse_baud)]
FACTORY_BAUD = 115200


class SerialConfig(_Model):
    port: str = Field("/dev/ttyUSB0", min_length=1)
    """A device path (prefer /dev/serial/by-id/...) or a pyserial URL (socket://, rfc2217://)."""
    baud: Baud = FACTORY_BAUD
    reconnect_interval: Annotated[float, Field(gt=0, le=60)] = 1.0

    @property
    def start_baud(self) -> int:
        """The rate to open the port at: the configured one, or the factory default for "auto"."""
        return FACTORY_BAUD if self.baud == "auto" else int(self.baud)


class DeviceConfig(_Model):
    dual_antenna: bool = False
    """A dual-antenna heading module is fitted: HDT = 0 then means north, not "no heading"."""
    silent_timeout: Annotated[float, Field(gt=0, le=60)] = 1.0
    """Seconds without a frame after which the device counts as silent."""
    attitude_base: Literal["primary", "vertical"] = "primary"
    """The mounting base ATTITUDE (and all that derives from it) reports: the unit's own, or
    the second ("vertical mode") one of 134-byte frames; AHRS2 carries the other."""


class RatesConfig(_Model):
    attitude: Rate = EVERY_FRAME
    global_position_int: Rate = EVERY_FRAME
    vfr_hud: Rate = EVERY_FRAME
    gps_raw_int: Rate = 5.0
    altitude: Rate = 5.0
    attitude_quaternion: Rate = 0.0
    ahrs2: Rate = 5.0
    """The other mounting base's attitude, only while frames carry both (134 bytes)."""
    scaled_pressure: Rate = 1.0
    heartbeat: Rate = 1.0
    sys_status: Rate = 1.0
    system_time: Rate = 1.0


class EndpointLimit(_Model):
    """Caps for one endpoint (Hz, 0 = never): a slow radio link can get less than the others.

    A message not named here goes to the endpoint at the bridge's rate; one named goes at most
    at this rate, whatever a ground station asks for."""

    endpoint: str
    """One of mavlink.endpoints, written the same way."""
    attitude: Rate | None = None
    global_position_int: Rate | None = None
    vfr_hud: Rate | None = None
    gps_raw_int: Rate | None = None
    altitude: Rate | None = None
    attitude_quaternion: Rate | None = None
    ahrs2: Rate | None = None
    scaled_pressure: Rate | None = None
    heartbeat: Rate | None = None
    sys_status: Rate | None = None
    system_time: Rate | None = None
    gps_input: Rate | None = None

    @field_validator("endpoint")
    @classmethod
    def _check_endpoint(cls, value: str) -> str:
        parse_endpoint(value)
        return value

    def caps(self) -> dict[str, float]:
        """The capped messages by rate name (RatesConfig's field names, and gps_input)."""
        return {k: v for k, v in self.model_dump(exclude={"endpoint"}).items() if v is not None}


class GpsInputConfig(_Model):
    enabled: bool = False
    """Send GPS_INPUT (an autopilot's MAVLink GPS: ArduPilot GPS1_TYPE = 14)."""
    rate: Annotated[float, Field(gt=0, le=50)] = 5.0
    gps_id: Annotated[int, Field(ge=0, le=255)] = 0
    endpoints: list[str] = Field(default_factory=list)
    """The endpoints toward the autopilot (GPS_INPUT has no target field); empty = all."""

    @field_validator("endpoints")
    @classmethod
    def _check_endpoints(cls, value: list[str]) -> list[str]:
        for text in value:
            parse_endpoint(text)
        return value


def _check_command_source(value: int | str) -> int | str:
    if isinstance(value, int):
        if not 1 <= value <= 255:
            raise ValueError(f"system id {value} is not 1..255")
        return value
    try:
        ipaddress.ip_network(value, strict=False)
    except ValueError:
        raise ValueError(f"{value!r} is neither a system id nor an IP network") from None
    return value


class MavlinkConfig(_Model):
    endpoints: list[str] = Field(default_factory=lambda: ["udp:127.0.0.1:14550"])
    identity: Literal["vehicle", "component"] = "vehicle"
    system_id: Annotated[int, Field(ge=1, le=255)] = 1
    component_id: Annotated[int, Field(ge=1, le=255)] | None = None
    """Default 1 (MAV_COMP_ID_AUTOPILOT1) as a vehicle, 220 (MAV_COMP_ID_GPS) as a component."""
    vehicle_type: str | int = "GENERIC"
    """The HEARTBEAT's MAV_TYPE as a vehicle: a name without MAV_TYPE_ (GENERIC, FIXED_WING,
    QUADROTOR, GROUND_ROVER, SURFACE_BOAT...) or a number."""
    peer_timeout: Annotated[float, Field(gt=0)] = 10.0
    """udpin endpoints stop sending to a peer not heard from for this many seconds."""
    rates: RatesConfig = Field(default_factory=RatesConfig)
    endpoint_limits: list[EndpointLimit] = Field(default_factory=list)
    signing_key_file: Path | None = None
    """MAVLink 2 signing with this key: 32 bytes, raw or as 64 hex digits."""
    signing_passphrase_file: Path | None = None
    """MAVLink 2 signing with the SHA-256 of the passphrase in this file (MAVProxy's key)."""
    allow_unsigned: bool | None = None
    """Answer unsigned read-only requests when signing; default true without a key, false with.
    Commands always need a good signature once a key is set."""
    state_dir: Path = Path("/var/lib/navbridge")
    """Where the signing timestamps are kept across restarts."""
    command_sources: list[Annotated[int | str, AfterValidator(_check_command_source)]] = Field(
        default_factory=list
    )
    """Who may command: system ids and IP networks; empty = anybody."""
    gps_input: GpsInputConfig = Field(default_factory=GpsInputConfig)
    batch_datagrams: bool = True
    """Put the packets sent together (a frame's messages) in one UDP datagram of up to 1024
    bytes, as QGroundControl, MAVProxy and mavlink-router accept; false: one packet each."""

    @model_validator(mode="after")
    def _check_references(self) -> MavlinkConfig:
        if self.signing_key_file is not None and self.signing_passphrase_file is not None:
            raise ValueError("signing_key_file and signing_passphrase_file: set one, not both")
        own = set(self.parsed_endpoints())
        for i, limit in enumerate(self.endpoint_limits):
            if parse_endpoint(limit.endpoint) not in own:
                raise ValueError(
                    f"endpoint_limits[{i}].endpoint: {limit.endpoint} is not one of the endpoints"
                )
        for text in self.gps_input.endpoints:
            if parse_endpoint(text) not in own:
                raise ValueError(f"gps_input.endpoints: {text} is not one of the endpoints")
        return self

    @property
    def signing(self) -> bool:
        return self.signing_key_file is not None or self.signing_passphrase_file is not None

    @property
    def effective_allow_unsigned(self) -> bool:
        return self.allow_unsigned if self.allow_unsigned is not None else not self.signing

    @field_validator("endpoints")
    @classmethod
    def _check_endpoints(cls, value: list[str]) -> list[str]:
        for text in value:
            parse_endpoint(text)
        return value

    @field_validator("vehicle_type")
    @classmethod
    def _check_vehicle_type(cls, value: str | int) -> str | int:
        mav_type_number(value)
        return value

    def parsed_endpoints(self) -> list[Endpoint]:
        return [parse_endpoint(e) for e in self.endpoints]

    @property
    def effective_component_id(self) -> int:
        if self.component_id is not None:
            return self.component_id
        return 1 if self.identity == "vehicle" else 220


class MqttConfig(_Model):
    url: str | None = None
    """mqtt://[user@]host[:port] or mqtts://...; unset = no MQTT."""
    topic_prefix: str = Field("navbridge", min_length=1)
    device_id: str | None = None
    """Default: this machine's host name."""
    rate: Annotated[float, Field(ge=0)] = 10.0
    """nav messages per second (decimated); 0 = every frame."""
    qos: Literal[0, 1, 2] = 0
    ca_file: Path | None = None
    username: str | None = None
    password_file: Path | None = None
    """A file holding the password; or set NAVBRIDGE_MQTT_PASSWORD in the environment."""
    queue_size: Annotated[int, Field(ge=1)] = 1000

    @field_validator("url")
    @classmethod
    def _check_url(cls, value: str | None) -> str | None:
        if value is not None and not re.match(r"^mqtts?://", value):
            raise ValueError(f"{value!r} is not mqtt://host[:port] or mqtts://host[:port]")
        return value

    @property
    def effective_device_id(self) -> str:
        return self.device_id or socket.gethostname()


class MagcalConfig(_Model):
    poll_rate: Annotated[float, Field(gt=0, le=50)] = 5.0
    """0x04 progress queries per second while a calibration runs."""
    timeout: Annotated[float, Field(gt=0)] = 5.0
    """A calibration whose device has not answered a poll for this long ends as failed."""


_LISTEN_RE = re.compile(r"^(\[[^\]]+\]|[^:\[\]]+):(\d+)$")


def parse_listen(text: str) -> tuple[str, int]:
    """HOST:PORT (or [IPv6]:PORT) to listen on: (host, port)."""
    m = _LISTEN_RE.match(text.strip())
    if not m or not 1 <= int(m.group(2)) <= 65535:
        raise ValueError(f"{text!r} is not HOST:PORT (e.g. 127.0.0.1:9108)")
    return m.group(1).strip("[]"), int(m.group(2))


class MetricsConfig(_Model):
    listen: str | None = None
    """HOST:PORT of the Prometheus endpoint (/metrics); unset = no endpoint."""

    @field_validator("listen")
    @classmethod
    def _check_listen(cls, value: str | None) -> str | None:
        if value is not None:
            parse_listen(value)
        return value


def _size(what: str) -> BeforeValidator:
    """A rotation size of ``what``, in the --record-max-size forms: bytes as a number, or a size
    such as "64M", "500k", "1G"."""

    def parse(value: Any) -> int:
        if isinstance(value, str):
            return parse_size(value, what)
        if isinstance(value, int) and not isinstance(value, bool):
            return check_size(value, what=what)
        raise ValueError(f'{value!r} is not a size (bytes, or e.g. "64M", "500k", "1G"; 0 = never)')

    return BeforeValidator(parse)


def _check_path(value: Any) -> Any:
    if isinstance(value, Path):  # from a command-line flag
        return value
    if not isinstance(value, str):
        raise ValueError(f'{value!r} is not a path (a string, e.g. "/var/lib/navbridge/x")')
    if not value.strip():
        raise ValueError("an empty path: leave the key out instead")
    return value


# A file to create; relative to the working directory, as on the command line.
OutputPath = Annotated[Path, BeforeValidator(_check_path)]


class RecordConfig(_Model):
    """``navbridge run --record/--record-max-size/--tlog/--tlog-max-size`` in the file; the flags
    override it."""

    capture: OutputPath | None = None
    """A capture of the serial bytes as read (navbridge decode, replay and plot read it); unset
    = none. Never overwritten: an existing file is kept and the next free STEM.N.SUFFIX used."""
    capture_max_size: Annotated[int, _size("a capture file")] = DEFAULT_MAX_BYTES
    """Past this size the capture goes on in the next numbered file; 0 = never."""
    tlog: OutputPath | None = None
    """A telemetry log of every MAVLink message sent (.tlog, as MAVProxy and QGroundControl
    write); unset = none. Never overwritten either."""
    tlog_max_size: Annotated[int, _size("a telemetry log")] = DEFAULT_MAX_BYTES
    """Past this size the tlog goes on in the next numbered file, between two messages; 0 =
    never."""


class Config(_Model):
    serial: SerialConfig = Field(default_factory=SerialConfig)
    device: DeviceConfig = Field(default_factory=DeviceConfig)
    mavlink: MavlinkConfig = Field(default_factory=MavlinkConfig)
    mqtt: MqttConfig = Field(default_factory=MqttConfig)
    magcal: MagcalConfig = Field(default_factory=MagcalConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    record: RecordConfig = Field(default_factory=RecordConfig)
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    summary_interval: Annotated[float, Field(ge=0)] = 60.0
    """Seconds between the one-line summaries in the log; 0 = none."""


# ---------------------------------------------------------------------------------------------
# MAV_TYPE names


def mav_type_number(value: str | int) -> int:
    """A MAV_TYPE given by name ("FIXED_WING" or "MAV_TYPE_FIXED_WING") or number."""
    from navbridge.mavlink.dialect import mavlink

    if isinstance(value, int):
        if value not in mavlink.enums["MAV_TYPE"]:
            raise ValueError(f"{value} is not a MAV_TYPE")
        return value
    name = value.upper()
    if not name.startswith("MAV_TYPE_"):
        name = "MAV_TYPE_" + name
    number = getattr(mavlink, name, None)
    if not isinstance(number, int):
        raise ValueError(f"{value!r} is not a MAV_TYPE name (GENERIC, FIXED_WING, QUADROTOR...)")
    return number


# ---------------------------------------------------------------------------------------------
# Loading


def _format_error(err: ValidationError, origin: str) -> str:
    first = err.errors()[0]
    key = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown key"
    elif msg.startswith("Value error, "):
        msg = msg.removeprefix("Value error, ")
    more = len(err.errors()) - 1
    tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    return f"{origin}: {key}: {msg}{tail}"


def read_toml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def _merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_config(path: Path | None = None, overrides: dict[str, Any] | None = None) -> Config:
    """The validated configuration from ``path`` (None: defaults) with ``overrides`` applied.

    ``overrides`` is a nested table like the file's, from command-line flags.
    """
    raw = read_toml(path) if path is not None else {}
    origin = str(path) if path is not None else "configuration"
    if overrides:
        # Validate the file alone first, so a bad file is blamed on the file.
        if path is not None:
            _validate(raw, origin)
        raw = _merge(raw, overrides)
        origin = "command line" if path is None else f"{path} with the command line"
    return _validate(raw, origin)


def _validate(raw: dict[str, Any], origin: str) -> Config:
    try:
        return Config.model_validate(raw)
    except ValidationError as err:
        raise ConfigError(_format_error(err, origin)) from None
