"""The JSON Schema of every MQTT payload, from the pydantic models.

    python -m navbridge.mqtt.schema            # the schemas, one JSON object keyed by topic
    python -m navbridge.mqtt.schema --markdown # the section of docs/mqtt.md they make
    python -m navbridge.mqtt.schema --update   # rewrite that section of docs/mqtt.md in place

The docs carry the generated section between two markers; a test fails when it is stale.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from navbridge.mqtt.commands import MagCalCommandPayload
from navbridge.mqtt.payloads import PAYLOADS

DOC = Path(__file__).resolve().parents[2] / "docs" / "mqtt.md"
BEGIN = "<!-- BEGIN GENERATED SCHEMAS: python -m navbridge.mqtt.schema --update -->"
END = "<!-- END GENERATED SCHEMAS -->"

TOPICS: dict[str, Any] = {**PAYLOADS, "cmd/magcal": MagCalCommandPayload}


def schemas() -> dict[str, dict[str, Any]]:
    """The JSON Schema of each topic's payload (topics relative to <prefix>/<device_id>/)."""
    return {topic: model.model_json_schema() for topic, model in TOPICS.items()}


def generated_section() -> str:
    parts = [BEGIN]
    for topic, schema in schemas().items():
        parts += [
            "",
            f"### `{topic}`",
            "",
            "```json",
            json.dumps(schema, indent=2, ensure_ascii=False),
            "```",
        ]
    parts += ["", END]
    return "\n".join(parts)


def update(path: Path) -> bool:
    """Replace the generated section of ``path``; True if it changed."""
    text = path.read_text(encoding="utf-8")
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise SystemExit(f"{path}: no generated section ({BEGIN} ... {END})")
    new = text[:start] + generated_section() + text[end + len(END) :]
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m navbridge.mqtt.schema", description=__doc__)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--markdown", action="store_true", help="print the docs section")
    group.add_argument(
        "--update", nargs="?", const=DOC, type=Path, metavar="FILE", help=f"default {DOC}"
    )
    args = parser.parse_args(argv)
    if args.update:
        changed = update(args.update)
        print(f"{args.update}: {'updated' if changed else 'up to date'}")
    elif args.markdown:
        print(generated_section())
    else:
        json.dump(schemas(), sys.stdout, indent=2, ensure_ascii=False)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
