"""ROS messages to and from the YAML that `ros2 topic pub` takes and `ros2 topic echo` prints, for the
`stewart-ros topic` and `service` verbs (rosidl_runtime_py, which ros2cli uses for this, is not on
PyPI): from the field types each message class names (get_fields_and_field_types).

* ``message_class("geometry_msgs/msg/WrenchStamped")``: the rclpy class of a type name (``/srv/``
  names give the service class).
* ``fill_message(message, values)``: set fields from a mapping (YAML loaded), nested messages and
  sequences of them included; integers are taken for floating-point fields, as YAML writes ``5``
  for 5.0. ``now`` for a ``builtin_interfaces/Time`` and ``auto`` for a ``std_msgs/Header`` (the
  stamp now, frame_id empty) take the clock given, as ros2 topic pub does.
* ``message_to_data(message)``: plain Python (dicts, lists, numbers, strings) for yaml.safe_dump.

No node, no graph: the messages only.
"""

from __future__ import annotations

import array
import importlib
from collections.abc import Callable
from typing import Any

import numpy as np
import yaml

FLOATING = ("float", "double", "long double")
# The range of each integer type (the generated setters check the type, not always the range).
INTEGER = {
    "char": (0, 255),
    "octet": (0, 255),
    "byte": (0, 255),
    **{f"int{bits}": (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) for bits in (8, 16, 32, 64)},
    **{f"uint{bits}": (0, 2**bits - 1) for bits in (8, 16, 32, 64)},
}
TIME, HEADER = "builtin_interfaces/Time", "std_msgs/Header"


class MessageFieldError(ValueError):
    """Values that do not fit a message's fields; the message names the field."""


def message_class(type_name: str):
    """The class of ``package/msg/Name`` (also ``package/srv/Name``, ``package/Name`` as msg);
    MessageFieldError naming the type when there is none."""
    parts = type_name.strip("/").split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or not all(parts):
        raise MessageFieldError(f"{type_name!r} is not a type name: expected package/msg/Name")
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError):
        raise MessageFieldError(f"unknown type {type_name} (is the package {package} installed?)") from None


def element_type(field_type: str) -> tuple[str, bool]:
    """(the type of one element, whether the field is a sequence or an array) of a field's type as
    get_fields_and_field_types() names it: ``double``, ``string<8>``, ``sequence<double>``,
    ``sequence<pkg/Name, 1>``, ``double[36]``, ``pkg/Name``."""
    if field_type.startswith("sequence<"):
        return field_type[len("sequence<") : -1].split(",")[0].strip(), True
    if field_type.endswith("]"):
        return field_type[: field_type.rindex("[")], True
    return field_type, False


def fill_message(message, values: Any, now: Callable[[], Any] | None = None, path: str = ""):
    """Set the fields of ``message`` named in the mapping ``values``; returns the message.
    ``now()``: a builtin_interfaces/Time, for the keywords ``now`` and ``auto``."""
    if values is None:
        return message
    if not isinstance(values, dict):
        raise MessageFieldError(
            f"{path.rstrip('.') or 'the message'}: expected a mapping of field names (YAML {{field: value}}), "
            f"got {values!r}"
        )
    fields = message.get_fields_and_field_types()
    for name, value in values.items():
        where = f"{path}{name}"
        if name not in fields:
            raise MessageFieldError(f"{where}: {type(message).__name__} has no such field (it has {', '.join(fields)})")
        try:
            setattr(message, name, _value(fields[name], getattr(message, name), value, now, where))
        except (AssertionError, TypeError, ValueError, OverflowError) as error:
            if isinstance(error, MessageFieldError):
                raise
            raise MessageFieldError(f"{where}: {value!r} does not fit this field ({error or 'out of range'})") from None
    return message


def _value(field_type: str, current, value, now, where: str):
    element, nested = element_type(field_type)
    if nested:
        if not isinstance(value, list):
            raise MessageFieldError(f"{where}: expected a list, got {value!r}")
        if "/" in element:
            cls = message_class(element)
            return [fill_message(cls(), item, now, f"{where}[{k}].") for k, item in enumerate(value)]
        return [_scalar(element, item, f"{where}[{k}]") for k, item in enumerate(value)]
    if "/" in element:
        if value == "now" and element == TIME:
            return _now(now, where)
        if value == "auto" and element == HEADER:
            current.stamp, current.frame_id = _now(now, where), ""
            return current
        return fill_message(current, value, now, where + ".")
    return _scalar(element, value, where)


def _scalar(element: str, value, where: str):
    if element.startswith(("string", "wstring")):
        if not isinstance(value, str):
            raise MessageFieldError(f"{where}: expected a string, got {value!r}")
        return value
    if element == "boolean":
        if not isinstance(value, bool):
            raise MessageFieldError(f"{where}: expected true or false, got {value!r}")
        return value
    if element in FLOATING:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MessageFieldError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if element in INTEGER:
        if isinstance(value, bool) or not isinstance(value, int):
            raise MessageFieldError(f"{where}: expected an integer, got {value!r}")
        low, high = INTEGER[element]
        if not low <= value <= high:
            raise MessageFieldError(f"{where}: {value} does not fit this field ({element}: {low} to {high})")
        return value
    raise MessageFieldError(f"{where}: fields of type {element} cannot be given")


def _now(now, where: str):
    if now is None:
        raise MessageFieldError(f"{where}: 'now' needs a clock")
    return now()


def message_to_data(message) -> Any:
    """The message as plain Python: a dict per message (fields in order), lists for arrays."""
    if hasattr(message, "get_fields_and_field_types"):
        return {name: message_to_data(getattr(message, name)) for name in message.get_fields_and_field_types()}
    if isinstance(message, (list, tuple, array.array, np.ndarray)):
        return [message_to_data(item) for item in message]
    if isinstance(message, bytes):
        return list(message)
    if isinstance(message, np.generic):
        return message.item()
    return message


class _Dumper(yaml.SafeDumper):
    """Mappings in block style, as ros2 topic echo prints them; a list of numbers or strings on one
    line (a covariance is 36 numbers)."""


def _represent_list(dumper: yaml.SafeDumper, data: list):
    flat = all(not isinstance(item, (dict, list)) for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_Dumper.add_representer(list, _represent_list)


def to_yaml(data: Any) -> str:
    """YAML as ros2 topic echo prints it, with lists of numbers on one line."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=160, allow_unicode=True)


def load_values(text: str) -> Any:
    """The YAML of a message's values (``"{wrench: {force: {x: 5.0}}}"``); MessageFieldError if it is
    not YAML."""
    try:
        return yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as error:
        raise MessageFieldError(f"the values are not YAML: {error}") from None
