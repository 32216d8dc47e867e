"""The frozen nodes of ``mocap_bench graph --frozen``: the real nodes, with their work done once.

Importing a frozen node module patches a processor class for the whole process, so the checks
that import them run in a subprocess.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from typing import Any

import pytest

from mocap_ros.tools.frozen_nodes import freeze_method
from mocap_ros.tools.graph_spec import NODE_NAMES


class _Counting:
    def __init__(self) -> None:
        self.calls = 0

    def process(self, value: int) -> dict[str, Any]:
        self.calls += 1
        return {'value': value, 'call': self.calls}


def test_a_frozen_method_computes_once_per_instance() -> None:
    class Processor(_Counting):
        pass

    freeze_method(Processor, 'process')
    first, second = Processor(), Processor()
    result = first.process(1)
    assert first.process(2) is result and first.process(3) is result
    assert first.calls == 1
    assert second.process(7) == {'value': 7, 'call': 1}  # its own first frame
    freeze_method(Processor, 'process')  # a second freeze does not wrap again
    assert first.process(4) is result and first.calls == 1
    assert _Counting().process(5) == {'value': 5, 'call': 1}  # the base class is untouched


def test_a_frozen_method_can_relabel_its_first_result_per_call() -> None:
    class Processor(_Counting):
        pass

    freeze_method(Processor, 'process', lambda first, args: {**first, 'value': args[0]})
    processor = Processor()
    assert processor.process(1) == {'value': 1, 'call': 1}
    assert processor.process(9) == {'value': 9, 'call': 1}
    assert processor.calls == 1


def test_a_frozen_method_keeps_computing_until_a_result_is_worth_keeping() -> None:
    class Processor(_Counting):
        pass

    freeze_method(Processor, 'process', until=lambda result: result['value'] > 2)
    processor = Processor()
    assert [processor.process(v)['call'] for v in (1, 2)] == [1, 2]  # neither kept
    kept = processor.process(3)
    assert processor.process(0) is kept and processor.process(1) is kept
    assert processor.calls == 3


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=120, check=False)


#: The processor class and the methods each frozen module patches (the driver and the model
#: scaler are real); the ones each node calls per frame.
_FROZEN_PROCESSORS = {
    'disparity': ('mocap_ros.core.disparity', 'DisparityProcessor', ('match',)),
    'attention': ('mocap_ros.core.attention', 'AttentionProcessor', ('find_head', 'locate')),
    'pose_generator': ('mocap_ros.core.pose_pipeline', 'PosePipeline', ('process',)),
}


@pytest.mark.parametrize('name', NODE_NAMES)
def test_each_frozen_module_is_the_real_node(name: str) -> None:
    result = _run(f"""
        import importlib
        frozen = importlib.import_module('mocap_ros.tools.frozen_nodes.{name}')
        real = importlib.import_module('mocap_ros.nodes.{name}')
        assert frozen.NODE_CLASS is real.NODE_CLASS and frozen.main is real.main
        processor = {_FROZEN_PROCESSORS.get(name)!r}
        if processor is not None:
            cls = getattr(importlib.import_module(processor[0]), processor[1])
            for method in processor[2]:
                assert getattr(getattr(cls, method), '_mocap_frozen', False), method
        print('ok')
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'


def test_the_frozen_pose_generator_answers_each_frame_under_its_stamp() -> None:
    result = _run("""
        import numpy as np
        import mocap_ros.tools.frozen_nodes.pose_generator  # noqa: F401  (freezes the pipeline)
        from mocap_ros.core.body_model import load_body_model
        from mocap_ros.core.pose_pipeline import PointFrame, PosePipeline
        from mocap_ros.ros.params import load_defaults

        pipeline = PosePipeline.from_params(load_body_model(), load_defaults('pose_generator'))
        head = np.array([0.0, -0.3, 2.0])
        first = pipeline.process(PointFrame(stamp_ns=100, frame_id='cam', head=head))
        later = pipeline.process(PointFrame(stamp_ns=200, frame_id='cam2', head=head + 0.5))
        assert (first.stamp_ns, first.frame_id) == (100, 'cam'), first.stamp_ns
        assert (later.stamp_ns, later.frame_id) == (200, 'cam2'), later.stamp_ns
        assert later.solution is first.solution
        print('ok')
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'
