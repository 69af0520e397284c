"""``python -m navbridge.bench.baseline pymavlink|bridge|sleep RATE FRAMES``: a paced loop in a
process of its own (``core.paced``: pymavlink building and packing; ``core.paced_bridge``:
navbridge's decode, translate and pack; ``core.paced_sleep``: the pacing alone); prints
``{"paced_us": ...}``."""

from __future__ import annotations

import json
import sys

from navbridge.bench.core import paced, paced_bridge, paced_sleep


def main(argv: list[str]) -> int:
    kind, rate, frames = argv[0], float(argv[1]), int(argv[2])
    loop = {"pymavlink": paced, "bridge": paced_bridge, "sleep": paced_sleep}[kind]

    def ready() -> None:
        print("ready", flush=True)

    print(json.dumps({"paced_us": loop(rate, frames, ready)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
