"""``--set FIELD=VALUE``: one field of a loaded scenario changed from the command line.

A parameter sweep should not need a copy of the scenario file per value::

    vf-drake simulate sinus_path --set task.approach_time=0.02 --set plant.pd.revolute_kp=1e4

``FIELD`` is the field's dotted name as the file spells it; ``VALUE`` is YAML (``0.02``,
``[0, 0, 1]``, ``true``, ``{translation: [0, 0, 0.3]}``). The setting is loaded by Drake's typed
YAML loader onto the scenario as it stands, so a value is typed and named exactly as in a file,
the task keeps its ``!Tag`` type, and a mapping field keeps the entries it does not name; a
list is set whole.
"""

import dataclasses
import re
import types
import typing

from vf_drake.errors import ScenarioError

#: A dotted field name: identifiers (or a map's keys) separated by dots.
_FIELD = re.compile(r"^[A-Za-z_][\w-]*(\.[A-Za-z_][\w-]*)*$")

#: A field name that goes on into a list's item (``task.fixtures[0].x``, ``task.fixtures.0``):
#: group 1 is the list's own name.
_LIST_ITEM = re.compile(r"^([A-Za-z_][\w-]*(?:\.[A-Za-z_][\w-]*)*)(?:\[|\.\d)")


def ApplySetting(scenario, setting: str):
    """The scenario with one ``FIELD=VALUE`` setting applied, as a new object.

    The result is not range-checked: call :func:`~vf_drake.scenario.CheckScenario` after the
    last setting.

    Raises:
        ScenarioError: The setting is malformed, names no field, or its value does not fit the
            field; the message quotes the setting and names the field.
    """
    from vf_drake.scenario import Scenario
    from vf_drake.yaml_errors import CheckYamlValue, load_typed

    name, equals, value = setting.partition("=")
    name = name.strip()
    if not equals or not _FIELD.match(name):
        raise ScenarioError(f"--set {setting!r}: {_Malformed(name, scenario)}")
    value = value.strip() or "null"
    CheckYamlValue(value, where=f"--set {setting!r}: the value")
    text = _Nested(scenario, name.split("."), value)
    return load_typed(text, Scenario, where=f"--set {setting!r}", defaults=scenario)


def _Malformed(name: str, scenario) -> str:
    """What to write instead of a malformed setting of the field ``name`` of ``scenario``."""
    item = _LIST_ITEM.match(name)
    if not item:
        return (
            "write FIELD=VALUE with FIELD a dotted field name (e.g. duration=2 or "
            "task.approach_time=0.01); a list is set whole (e.g. --set 'FIELD=[..., ...]')"
        )
    field = item[1]
    value = _Field(scenario, field.split("."))
    if isinstance(value, dict):
        key = next(iter(value), "NAME")
        return (
            f"'{field}' is a mapping, not a list: set one entry (e.g. --set '{field}.{key}=...')"
        )
    if not isinstance(value, (list, tuple)):
        return f"FIELD names an item of '{field}', which is not a list of this scenario"
    return (
        f"FIELD names an item of the list '{field}', and a list is set whole: write "
        f"all its items (e.g. --set '{field}={_ListExample(value)}')"
    )


def _Field(node, parts: list[str]):
    """The value of the dotted field ``parts`` under ``node`` (dataclass fields and mapping
    keys), or None where there is no such field."""
    for part in parts:
        if dataclasses.is_dataclass(node):
            node = getattr(node, part, None)
        elif isinstance(node, dict):
            node = node.get(part)
        else:
            return None
    return node


def _ListExample(items) -> str:
    """How a list like ``items`` is written whole: its own numbers, or the shape of its items."""
    if items and all(isinstance(v, bool) for v in items):
        return "[" + ", ".join("true" if v else "false" for v in items) + "]"
    if items and all(isinstance(v, (int, float)) for v in items):
        return "[" + ", ".join(repr(v) for v in items) + "]"
    if items and all(isinstance(v, str) for v in items):
        return "[" + ", ".join(items) + "]"
    if items and all(isinstance(v, (list, tuple)) for v in items):
        return "[[...], [...]]"
    return "[{...}, {...}]"


def _Nested(scenario, parts: list[str], value: str) -> str:
    """``a:\\n  b: VALUE`` for the field ``a.b``, with the ``!Tag`` of every variant on the way
    (the task's type) so that the loader merges into the value there instead of replacing it."""
    tags = []
    node = scenario
    for part in parts[:-1]:
        tag = ""
        if dataclasses.is_dataclass(node):
            if _IsVariant(type(node), part):
                tag = f"!{type(getattr(node, part)).__name__} "
            node = getattr(node, part, None)
        elif isinstance(node, dict):
            node = node.get(part)
        else:
            node = None  # past a leaf: the loader names the field that has no such entry
        tags.append(tag)
    # Block style, not {a: {b: VALUE}}: in a flow mapping a URL's "?" or "," ends the value.
    lines = [
        f"{'  ' * depth}{part}: {tag}".rstrip()
        for depth, (part, tag) in enumerate(zip(parts, tags))
    ]
    lines.append(f"{'  ' * (len(parts) - 1)}{parts[-1]}: {value}")
    return "\n".join(lines) + "\n"


def _IsVariant(cls, name: str) -> bool:
    """Whether the dataclass field ``name`` of ``cls`` is a union of several dataclass types."""
    hint = typing.get_type_hints(cls).get(name)
    if typing.get_origin(hint) not in (typing.Union, types.UnionType):
        return False
    return sum(dataclasses.is_dataclass(a) for a in typing.get_args(hint)) > 1
