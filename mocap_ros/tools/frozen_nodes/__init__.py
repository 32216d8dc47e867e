"""The graph's nodes with their processing frozen: what the messaging alone costs.

``mocap_bench graph --frozen`` runs these modules in place of :mod:`mocap_ros.nodes`
(``mocap_graph --node-package mocap_ros.tools.frozen_nodes``). Each is the real node, with the
same parameters, subscriptions, pairing, conversions and publishers, but its processor computes
frames only until it has a representative result (attention: the first frame in which it found
a head) and returns that result for every later one. So every message is still taken,
converted and published as in the real graph, and the CPU such a graph takes is the floor that
the layout's messaging sets under the real graph's; the rest is the nodes' own work. The driver
is the real one: it reads and publishes the input either way.

Each module patches a processor class when imported: use these modules in benchmark processes
only.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_FROZEN_ATTRIBUTE = '_mocap_frozen_results'


def freeze_method(cls: type, name: str,
                  relabel: Callable[[Any, tuple[Any, ...]], Any] | None = None,
                  until: Callable[[Any], bool] | None = None) -> None:
    """Make ``cls.name`` compute until one result is kept per instance, then return that one.

    Args:
        cls: the processor class to patch (in this process).
        name: the method that does a frame's work.
        relabel: given the kept result and a later call's arguments, returns the result
            for that call (e.g. with its frame's stamp); None returns the kept result as is.
        until: whether a computed result is the one to keep (None: the first one is).

    """
    compute: Callable[..., Any] = getattr(cls, name)
    if getattr(compute, '_mocap_frozen', False):
        return

    def kept_result(self: Any, *args: Any, **kwargs: Any) -> Any:
        results = self.__dict__.setdefault(_FROZEN_ATTRIBUTE, {})
        if name not in results:
            result = compute(self, *args, **kwargs)
            if until is None or until(result):
                results[name] = result
            return result
        return results[name] if relabel is None else relabel(results[name], args)

    kept_result._mocap_frozen = True  # type: ignore[attr-defined]
    kept_result.__doc__ = compute.__doc__
    setattr(cls, name, kept_result)
