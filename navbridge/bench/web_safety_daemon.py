"""The daemon the web console's safety figures are measured on (bench/web_safety.py,
bench/half_open.py): ``navbridge run --simulate`` with its console on a free loopback port, and
one HTTP request to it.
"""

from __future__ import annotations

import http.client
import json
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from navbridge.bench.children import stop_child, then_die_with_parent
from navbridge.bench.daemon import STARTUP_TIMEOUT, free_port


class SimDaemon:
    """``navbridge run --simulate`` with its console on a free loopback port and its MAVLink to
    ``out``; ``nofile``: its RLIMIT_NOFILE, set in its process before it starts."""

    def __init__(
        self, workdir: Path, out: str, rate: float = 10.0, nofile: int | None = None
    ) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = workdir / "daemon.log"
        self.recordings = workdir / "recordings"  # the default: <state_dir>/recordings
        limit: Callable[[], None] | None = None
        if nofile is not None:

            def limit() -> None:
                resource.setrlimit(resource.RLIMIT_NOFILE, (nofile, nofile))

        self._log = open(self.log_path, "wb")  # noqa: SIM115 (closed in close())
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "navbridge", "run", "--simulate", "--sim-rate", f"{rate:g}",
             "--out", out, "--web", f"127.0.0.1:{self.port}", "--state-dir", str(workdir)],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            preexec_fn=then_die_with_parent(limit),
        )  # fmt: skip
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while request(self.port, "GET", "/api/state")[0] != 200:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the console did not answer; see {self.log_path}")
            time.sleep(0.1)

    def log_lines(self) -> list[str]:
        return self.log_path.read_text(errors="replace").splitlines()

    def state(self) -> dict[str, Any]:
        status, body = request(self.port, "GET", "/api/state")
        if status != 200:
            raise RuntimeError(f"GET /api/state answered {status}")
        return json.loads(body)

    def close(self) -> int:
        status = stop_child(self.proc)
        self._log.close()
        return status


def request(
    port: int,
    method: str,
    path: str,
    body: Any = None,
    headers: dict[str, str] | None = None,
    conn: http.client.HTTPConnection | None = None,
) -> tuple[int | str, bytes]:
    """One request: (status, body), or (the name of the error it met, b""). A ``Host`` in
    ``headers`` replaces http.client's own; ``conn``: a kept-alive connection to reuse."""
    own = conn is None
    conn = conn or http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    sent = dict(headers or {})
    data = None
    if body is not None:
        data = json.dumps(body).encode()
        sent["Content-Type"] = "application/json"
    try:
        conn.request(method, path, body=data, headers=sent)
        response = conn.getresponse()
        return response.status, response.read()
    except OSError as exc:
        return type(exc).__name__, b""
    finally:
        if own:
            conn.close()
