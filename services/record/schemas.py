"""JSON Schemas of the wire messages, embedded in each recording's channels.

A channel's messages stay the raw msgpack maps (message encoding ``msgpack``); the schema
(encoding ``jsonschema``) describes that map: field names, JSON types, units and meaning,
generated from ``shared/messages.py`` so it can never drift from the code.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from shared.messages import SCHEMA_VERSION, Message

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "msgpack"

_KINDS: dict[str, dict[str, Any]] = {
    "float": {"type": "number"},
    "int": {"type": "integer"},
    "str": {"type": "string"},
    "bytes": {"type": "string", "contentEncoding": "binary"},
    "np.ndarray": {"type": "string", "contentEncoding": "binary",
                   "x-layout": "n x 3 little-endian float32 (x, y, z)"},
}


def json_schema(message: type[Message]) -> dict[str, Any]:
    """The JSON Schema of one message type's msgpack map."""
    properties: dict[str, Any] = {}
    required: list[str] = []
    kinds = message.field_kinds()
    for f in dataclasses.fields(message):
        prop = dict(_KINDS[kinds[f.name]])
        if f.metadata.get("doc"):
            prop["description"] = f.metadata["doc"]
        if f.metadata.get("unit"):
            prop["x-unit"] = f.metadata["unit"]
        properties[f.name] = prop
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            required.append(f.name)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": f"zencomp.{message.__name__}", "type": "object",
            "x-schema-version": SCHEMA_VERSION, "properties": properties,
            "required": required}


def schema_bytes(message: type[Message]) -> bytes:
    """The schema as stored in the file: compact, sorted JSON."""
    return json.dumps(json_schema(message), sort_keys=True, separators=(",", ":")).encode()
