"""Node parameters: defaults from ``config/<node>.yaml``, descriptions and ranges from code.

The YAML file is the single place a default lives; each node lists a :class:`ParamSpec` per
parameter with its description and range. rclpy then rejects an out-of-range or wrong-typed
value at ``set_parameters`` time with a message naming the parameter and the accepted range,
and the node keeps its last good value.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from mocap_ros.config_paths import config_path


@dataclass(frozen=True)
class ParamSpec:
    """Description and accepted range of one parameter (its default lives in YAML).

    Attributes:
        name: parameter name.
        description: one line for ``ros2 param describe``.
        min_value: inclusive lower bound for numbers, or None.
        max_value: inclusive upper bound for numbers, or None.
        choices: accepted values for strings, or None for any string.
        read_only: whether it can only be set at start-up.
    """

    name: str
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def descriptor(self, default: Any) -> ParameterDescriptor:
        """Return the rclpy descriptor, with a range matching the default's type."""
        text = self.description
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        descriptor = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.min_value is not None and self.max_value is not None:
            if isinstance(default, bool):
                pass
            elif isinstance(default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.min_value), to_value=int(self.max_value))
                ]
            elif isinstance(default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.min_value), to_value=float(self.max_value)
                    )
                ]
        return descriptor


def load_defaults(node_name: str, path: Path | None = None) -> dict[str, Any]:
    """Read ``<node_name>: ros__parameters:`` from the node's YAML file.

    Raises:
        ValueError: the file is missing or malformed.
    """
    path = path or config_path(f'{node_name}.yaml')
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
        params = data[node_name]['ros__parameters']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ValueError(f'cannot read defaults of {node_name} from {path}: {exc}') from exc
    if not isinstance(params, dict):
        raise ValueError(f'{path}: {node_name}.ros__parameters is not a mapping')
    return dict(params)


def declare_parameters(
    node: Node, specs: Iterable[ParamSpec], defaults: Mapping[str, Any]
) -> dict[str, Any]:
    """Declare every spec on ``node`` with its YAML default; return the current values.

    Raises:
        ValueError: a spec has no default, a default lies outside its range or choices, or the
            YAML names a parameter no spec describes.
    """
    specs = list(specs)
    names = {spec.name for spec in specs}
    unknown = sorted(set(defaults) - names)
    if unknown:
        raise ValueError(f'{node.get_name()}: unknown parameters in config: {unknown}')
    values: dict[str, Any] = {}
    for spec in specs:
        if spec.name not in defaults:
            raise ValueError(f'{node.get_name()}: no default for parameter {spec.name!r}')
        default = defaults[spec.name]
        check_value(spec, default)
        param = node.declare_parameter(spec.name, default, spec.descriptor(default))
        values[spec.name] = param.value
        check_value(spec, param.value)
    return values


def check_value(spec: ParamSpec, value: Any) -> None:
    """Raise ValueError naming the parameter when ``value`` is outside its range or choices."""
    if spec.choices is not None and value not in spec.choices:
        raise ValueError(
            f'parameter {spec.name!r}: {value!r} is not one of {", ".join(spec.choices)}'
        )
    if (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and spec.min_value is not None
        and spec.max_value is not None
        and not spec.min_value <= value <= spec.max_value
    ):
        raise ValueError(
            f'parameter {spec.name!r}: {value!r} is outside [{spec.min_value}, {spec.max_value}]'
        )
