"""Drake's typed YAML loader, with a one-line message naming the field of any value that does
not fit.

``yaml_load_typed`` reports some errors without the field ("could not convert string to float:
'abc'"), and takes one kind of misfit silently: a scalar where a variant of dataclasses is due
(a scenario's ``task: 3``) goes to the first type's constructor (``FixtureListTask(fixtures=3)``),
to fail later with a traceback. So the raw YAML is also read with PyYAML's safe loader (unknown
``!Tags`` become mappings) and walked alongside the schema, with Drake's own conversions (a
number from a string such as ``2.0e5``, which YAML 1.1 leaves a string), to find the first value
that does not fit.
"""

import dataclasses
import re
import reprlib
import types
import typing

import yaml

from vf_drake.errors import ScenarioError, first_line, format_choices


class _TaggedLoader(yaml.SafeLoader):
    """A safe loader that keeps ``!Tag`` variant selectors as ``{'!': 'Tag', ...}``."""


def _tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        value = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = {"__items__": loader.construct_sequence(node, deep=True)}
    else:
        value = {"__scalar__": loader.construct_scalar(node)}
    return {"!": suffix, **value}


_TaggedLoader.add_multi_constructor("!", _tagged)


def load_typed(text: str, schema, *, where: str, defaults=None):
    """``yaml_load_typed(schema=schema, data=text, defaults=defaults)``, checked.

    Args:
        text: The YAML text.
        schema: The dataclass to load.
        where: What the text is, to begin a message with (a file's path, ``--set '...'``).
        defaults: The object to load onto, or None for the schema's defaults.

    Raises:
        ScenarioError: ``"WHERE: field 'a.b': <what is wrong>"``, where the loader fails or a
            value does not fit the schema.
    """
    from pydrake.common.yaml import yaml_load_typed

    try:
        loaded = yaml_load_typed(schema=schema, data=text, defaults=defaults)
    except Exception as e:  # the typed loader raises RuntimeError, ValueError, YAMLError, ...
        raise ScenarioError(f"{where}: {explain_yaml_error(e, text, schema)}") from None
    # The loader took it; a misfit it promoted silently (a scalar for the task) is found here.
    misfit = _find_problem(yaml.load(text, Loader=_TaggedLoader), schema, "")
    if misfit:
        raise ScenarioError(f"{where}: {misfit}")
    return loaded


def CheckYamlValue(text: str, *, where: str) -> None:
    """Raises ``ScenarioError("WHERE is not valid YAML at line 1, column c: ...")`` if ``text``
    does not parse (tags allowed): its own positions, not those of a text it is put in."""
    try:
        yaml.load(text, Loader=_TaggedLoader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{where} is {explain_yaml_error(e, text, None)}") from None


def explain_yaml_error(error: Exception, text: str, schema) -> str:
    """Returns ``"field 'a.b': <what is wrong>"`` for a failed load, or the loader's message."""
    if isinstance(error, yaml.YAMLError):
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        return f"not valid YAML{where}: {problem}"
    try:
        raw = yaml.load(text, Loader=_TaggedLoader)
        if raw is None:
            return "the file holds no settings (it is empty or only comments)"
        found = _find_problem(raw, schema, "")
        unknown = _UNKNOWN_FIELDS.search(str(error))
        if not found and unknown:
            found = _find_unknown(raw, unknown.group(1), "")
    except yaml.YAMLError as e:
        return explain_yaml_error(e, text, schema)
    except RecursionError:
        return "refused: lists or mappings nested too deeply (hundreds of levels)"
    if found:
        return found
    return first_line(error)


#: Drake's message for keys its own schema types (e.g. a Transform) do not know.
_UNKNOWN_FIELDS = re.compile(r"The fields \['([^']+)'")


def _find_unknown(value, key: str, path: str) -> str | None:
    """The path of the first mapping that holds ``key``, as an unknown-field message."""
    if isinstance(value, dict):
        if key in value:
            return f"field '{path + '.' if path else ''}{key}': unknown field"
        items = ((f"{path}.{k}" if path else str(k), v) for k, v in value.items() if k != "!")
    elif isinstance(value, list):
        items = ((f"{path}[{i}]", v) for i, v in enumerate(value))
    else:
        return None
    for where, item in items:
        found = _find_unknown(item, key, where)
        if found:
            return found
    return None


def _find_problem(value, schema, path: str) -> str | None:
    origin = typing.get_origin(schema)
    args = typing.get_args(schema)
    label = path or "(top level)"
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        if value is None and type(None) in args:
            return None
        if len(options) == 1:
            return _find_problem(value, options[0], path)
        by_name = {o.__name__: o for o in options}
        if not isinstance(value, dict):
            return (
                f"field '{label}': expected a mapping, of type "
                f"{format_choices('!' + n for n in by_name)}; got {_show(value)}"
            )
        tag = value.get("!")
        if tag is None:
            found = _find_problem(value, options[0], path)
            # Keys another type has: its tag is missing (YAML takes the first type untagged).
            fits = [
                n
                for n, o in by_name.items()
                if o is not options[0]
                and dataclasses.is_dataclass(o)
                and set(value) <= {f.name for f in dataclasses.fields(o)}
            ]
            if found and fits:
                found += (
                    f" (untagged, a mapping here is a {options[0].__name__}; for another type "
                    f"give its tag: {format_choices('!' + n for n in fits)})"
                )
            return found
        if tag not in by_name:
            return (
                f"field '{label}': unknown type tag '!{tag}'; valid choices: "
                f"{format_choices('!' + n for n in by_name)}"
            )
        body = {k: v for k, v in value.items() if k != "!"}
        return _find_problem(body, by_name[tag], path)
    if origin is list:
        if not isinstance(value, list):
            return f"field '{label}': expected a list; got {_show(value)}"
        for i, item in enumerate(value):
            found = _find_problem(item, args[0], f"{path}[{i}]")
            if found:
                return found
        return None
    if origin is dict:
        if not isinstance(value, dict):
            return f"field '{label}': expected a mapping; got {_show(value)}"
        for key, item in value.items():
            found = _find_problem(item, args[1], f"{path}.{key}" if path else str(key))
            if found:
                return found
        return None
    if dataclasses.is_dataclass(schema):
        if not isinstance(value, dict):
            return f"field '{label}': expected a mapping of {schema.__name__}; got {_show(value)}"
        hints = typing.get_type_hints(schema)
        known = [f.name for f in dataclasses.fields(schema)]
        for key, item in value.items():
            if key not in hints:
                return (
                    f"field '{path + '.' if path else ''}{key}': unknown field of "
                    f"{schema.__name__}; valid choices: {format_choices(known)}"
                )
            found = _find_problem(item, hints[key], f"{path}.{key}" if path else key)
            if found:
                return found
        return None
    if schema is bool:
        if not isinstance(value, bool):
            return f"field '{label}': expected true or false; got {_show(value)}"
        return None
    if schema is int:
        if not _converts(value, int):
            return f"field '{label}': expected an integer; got {_show(value)}"
        return None
    if schema is float:
        if not _converts(value, float):
            return f"field '{label}': expected a number; got {_show(value)}"
        return None
    if schema is str:
        if not isinstance(value, str):
            return f"field '{label}': expected a string; got {_show(value)}"
        return None
    return None  # a Drake schema type (e.g. Transform): its own message stands


def _converts(value, number: type) -> bool:
    """Whether Drake's loader takes ``value`` for a field of type ``number`` (int or float): a
    number (a float for an int only if it is integral), or a string Python parses as one."""
    if isinstance(value, bool):
        return False
    if isinstance(value, str):
        try:
            number(value)
        except ValueError:
            return False
        return True
    if isinstance(value, float) and number is int:
        return value.is_integer()
    return isinstance(value, (int, float))


def _show(value) -> str:
    if isinstance(value, dict) and "!" in value:
        return f"a '!{value['!']}' value"
    # Bounded: an alias bomb ("billion laughs") is small as YAML and astronomic as a repr.
    text = _SHORT.repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxdict = 3, 6, 6
_SHORT.maxstring = _SHORT.maxother = 60
