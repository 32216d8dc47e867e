"""Node parameters: defaults from ``config/<node>.yaml``, descriptions and ranges from code.

The YAML file is the single place a default lives; each node lists a :class:`ParamSpec` per
parameter with its description and range. rclpy then rejects an out-of-range or wrong-typed
value at ``set_parameters`` time with a message naming the parameter and the accepted range,
and the node keeps its last good value.

A node built on :class:`ValidatedNode` (``declare_validated``) also rejects, with such a
message, a wrongly typed value (rclpy's own message names neither), a string outside its
``choices`` and a value its processor refuses (``apply`` raising ValueError); the parameters
that are not read-only then take effect at run time.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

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
        step: integers only: accepted values are ``min_value`` plus multiples of it (0: any).
    """

    name: str
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False
    step: int = 0

    def descriptor(self, default: Any) -> ParameterDescriptor:
        """Return the rclpy descriptor, with a range matching the default's type."""
        text = self.description
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        if self.read_only:
            text += ' [read-only: restart the node to change it]'
        descriptor = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.min_value is not None and self.max_value is not None:
            if isinstance(default, bool):
                pass
            elif isinstance(default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.min_value), to_value=int(self.max_value),
                                 step=self.step)
                ]
            elif isinstance(default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.min_value), to_value=float(self.max_value)
                    )
                ]
        return descriptor


def node_section_key(data: Mapping[str, Any], node_name: str) -> str:
    """The key of ``node_name``'s section in a parameter file's ``data``.

    The package's files key it ``/**/<node_name>``, which rcl applies to that node in any
    namespace; a bare ``<node_name>`` applies to ``/<node_name>`` alone (under
    ``-r __ns:=/cam2`` rcl silently ignores it), and is read too.

    Raises:
        KeyError: no section for the node.
    """
    for key in (f'/**/{node_name}', node_name, f'/{node_name}'):
        if key in data:
            return key
    raise KeyError(f'/**/{node_name}')


def load_defaults(node_name: str, path: Path | None = None) -> dict[str, Any]:
    """Read ``/**/<node_name>: ros__parameters:`` from the node's YAML file.

    Raises:
        ValueError: the file is missing or malformed.
    """
    path = path or config_path(f'{node_name}.yaml')
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
        params = data[node_section_key(data, node_name)]['ros__parameters']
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
        _integer_override_as_double(node, spec.name, default)
        param = node.declare_parameter(spec.name, default, spec.descriptor(default))
        values[spec.name] = param.value
        check_value(spec, param.value)
    return values


def _integer_as_double(parameter: Parameter, current: Any) -> Parameter:
    """``parameter`` as a double when it holds an integer and ``current`` is a double."""
    if type(current) is float and type(parameter.value) is int:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    return parameter


def _integer_override_as_double(node: Node, name: str, default: Any) -> None:
    """Give a double parameter an integer override (``-p reach_m:=1``) as that double.

    rclpy refuses the integer at declaration, where a change at run time converts it
    (:meth:`ValidatedNode.set_parameters_atomically`): both take it now.
    """
    overrides = getattr(node, '_parameter_overrides', None)  # rclpy has no public accessor
    given = overrides.get(name) if isinstance(overrides, dict) else None
    if given is not None:
        overrides[name] = _integer_as_double(given, default)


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
    if spec.step and isinstance(value, int) and spec.min_value is not None \
            and (value - int(spec.min_value)) % spec.step:
        raise ValueError(f'parameter {spec.name!r}: {value!r} is not {int(spec.min_value)} plus '
                         f'a multiple of {spec.step}')


_TYPE_NAMES = {bool: 'a bool', int: 'an integer', float: 'a double', str: 'a string'}


def accepted_values(spec: ParamSpec, current: Any) -> str:
    """What ``spec`` accepts, e.g. ``a double in [0.0, 60.0]`` (``current`` gives the type)."""
    text = _TYPE_NAMES.get(type(current), type(current).__name__)
    if spec.choices:
        text += f' (one of: {", ".join(spec.choices)})'
    elif spec.min_value is not None and spec.max_value is not None and not isinstance(
            current, bool) and isinstance(current, (int, float)):
        low, high = (spec.min_value, spec.max_value)
        if isinstance(current, int):
            low, high = int(low), int(high)
        text += f' in [{low}, {high}]'
        if spec.step and isinstance(current, int):
            text += f' in steps of {spec.step}'
    return text


ApplyCallback = Callable[[dict[str, Any], dict[str, Any]], None]


@functools.cache
def package_parameter_names() -> frozenset[str]:
    """Every parameter some node of this package has: the keys of the ``config/*.yaml`` files."""
    names: set[str] = set()
    for path in config_path('stereo_driver.yaml').parent.glob('*.yaml'):
        try:
            data = yaml.safe_load(path.read_text(encoding='utf-8'))
        except (OSError, yaml.YAMLError):
            continue
        for section in data.values() if isinstance(data, dict) else ():
            params = section.get('ros__parameters') if isinstance(section, dict) else None
            if isinstance(params, dict):
                names.update(params)
    return frozenset(names)


def ignored_overrides(node: Node) -> list[str]:
    """The parameters given to ``node`` (a params file, ``-p``) that no node of this package has.

    ROS ignores them without a word, so a misspelt or renamed parameter silently keeps its
    default. A parameter of another node is not named: a params file's ``/**:`` section gives
    every node the camera pitch that two of them use. ``qos_overrides.*`` are left out too: a
    node declares those as it creates its endpoints, some only once its outputs are subscribed.
    """
    given = getattr(node, '_parameter_overrides', {})  # rclpy has no public accessor
    known = package_parameter_names() | set(getattr(node, 'RENAMED_PARAMS', {}))
    return sorted(name for name in given
                  if not name.startswith('qos_overrides.') and not node.has_parameter(name)
                  and name not in known)


def renamed_overrides(node: Node) -> list[tuple[str, str]]:
    """(old, new) for each parameter given to ``node`` under a name it had before a rename.

    Those are told apart from misspelt names: another node of the package may still have a
    parameter of the old name (attention's ``min_depth_m`` is ``band_min_depth_m``, the
    disparity node's is its own), so :func:`ignored_overrides` would pass it by.
    """
    given = getattr(node, '_parameter_overrides', {})
    renamed: Mapping[str, str] = getattr(node, 'RENAMED_PARAMS', {})
    return sorted((old, new) for old, new in renamed.items()
                  if old in given and not node.has_parameter(old))


class ValidatedNode(Node):
    """A node whose run-time parameter changes are checked against their specs, then applied.

    Call :meth:`declare_validated` once in ``__init__``. A change (through the
    ``set_parameters`` services or :meth:`set_parameters`) is refused with a reason naming the
    parameter and what it accepts when it is wrongly typed (an integer for a double is
    converted, at start too), out of range, not one of the choices, read-only, or when
    ``apply`` raises ValueError; the node then keeps its last good values.
    """

    #: Parameters this node had under another name: old name -> new name.
    RENAMED_PARAMS: ClassVar[Mapping[str, str]] = {}

    _validated_specs: dict[str, ParamSpec]
    _validated_values: dict[str, Any]
    _validated_apply: ApplyCallback | None

    def diagnostic_name(self, what: str) -> str:
        """``'<node>: what'``, the node's namespace included (``cam2/attention: ...``).

        ``/diagnostics`` is shared by every graph of a domain: the name must tell whose it is.
        """
        return f'{self.get_fully_qualified_name().lstrip("/")}: {what}'

    def declare_validated(
        self, specs: Iterable[ParamSpec], defaults: Mapping[str, Any],
        apply: ApplyCallback | None = None,
    ) -> dict[str, Any]:
        """Declare ``specs`` like :func:`declare_parameters` and watch their changes.

        Args:
            specs: the node's parameters.
            defaults: their YAML defaults.
            apply: called as ``apply(values, changed)`` with every parameter's value after the
                change and the changed ones; it makes them take effect, or raises ValueError
                (its message is the reason given to the caller) to refuse them.

        Returns:
            The current values.
        """
        specs = list(specs)
        values = declare_parameters(self, specs, defaults)
        self._validated_specs = {spec.name: spec for spec in specs}
        self._validated_values = dict(values)
        self._validated_apply = apply
        self.add_on_set_parameters_callback(self._on_set_validated)
        return dict(values)

    def _typed(self, parameter: Parameter) -> tuple[Parameter, str | None]:
        """The parameter with an integer for a double converted, or why its type is wrong."""
        specs = getattr(self, '_validated_specs', {})
        spec = specs.get(parameter.name)
        if spec is None:
            return parameter, None
        current = self._validated_values[parameter.name]
        parameter = _integer_as_double(parameter, current)
        value = parameter.value
        if type(value) is not type(current):
            got = _TYPE_NAMES.get(type(value), type(value).__name__)
            return parameter, (f'parameter {parameter.name!r}: expected '
                               f'{accepted_values(spec, current)}, got {got} {value!r}')
        return parameter, None

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Set parameters all at once; wrongly typed values are refused naming the parameter."""
        typed = []
        for parameter in parameter_list:
            parameter, reason = self._typed(parameter)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            typed.append(parameter)
        return super().set_parameters_atomically(typed)

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """Set parameters one by one; wrongly typed values are refused naming the parameter."""
        return [self.set_parameters_atomically([parameter]) for parameter in parameter_list]

    def _on_set_validated(self, parameters: list[Parameter]) -> SetParametersResult:
        changed = {p.name: p.value for p in parameters if p.name in self._validated_specs}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            for name, value in changed.items():
                check_value(self._validated_specs[name], value)
            values = {**self._validated_values, **changed}
            if self._validated_apply is not None:
                self._validated_apply(values, changed)
        except ValueError as exc:
            reason = ' '.join(str(exc).split())
            self.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        self._validated_values = values
        self.get_logger().info(
            'parameters changed: ' + ', '.join(f'{k}={v!r}' for k, v in changed.items()))
        return SetParametersResult(successful=True)
