"""``python -m navbridge.bench.baseline RATE FRAMES``: the paced pymavlink baseline in a process
of its own (``core.paced``); prints ``{"paced_us": ...}``."""

from __future__ import annotations

import json
import sys

from navbridge.bench.core import paced


def main(argv: list[str]) -> int:
    rate, frames = float(argv[0]), int(argv[1])

    def ready() -> None:
        print("ready", flush=True)

    print(json.dumps({"paced_us": paced(rate, frames, ready)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
