"""TOML for the page's campaign editor: write a `[campaign]` table, read one back."""

from __future__ import annotations

import json
import math
import re
from typing import Any

from microdex.errors import InputError
from microdex.io.scene_file import parse_toml

BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if BARE_KEY.match(k) else json.dumps(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                  ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + " }"
    raise InputError("campaign", type(v).__name__, "is not a TOML value")


def table_toml(name: str, table: dict[str, Any]) -> str:
    """`[name]` with its plain keys, then one `[name.sub]` per sub-table whose own
    sub-tables are written inline (the layout of the shipped campaign files)."""
    plain = [f"{_key(k)} = {_value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    out = [f"[{name}]", *plain]
    for k, v in table.items():
        if isinstance(v, dict):
            out += ["", f"[{name}.{_key(k)}]"]
            out += [f"{_key(str(sk))} = {_value(sv)}" for sk, sv in v.items()]
    return "\n".join(out) + "\n"


def campaign_from_toml(text: str) -> dict[str, Any]:
    """The `[campaign]` table of a TOML text: a campaign file (its `scene` left out), a
    `[campaign]` table, or its keys without the header; InputError naming the field."""
    data = parse_toml(text, "campaign")
    table = data.pop("campaign", {})
    if not isinstance(table, dict):
        raise InputError("campaign", type(table).__name__, "must be a table")
    data.pop("scene", None)  # a campaign file's scene: the page's own scene is used
    for key in data.keys() & table.keys():
        raise InputError(f"campaign.{key}", None, "is given twice")
    return {**data, **table}
