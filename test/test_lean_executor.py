"""LeanExecutor runs what a node needs as rclpy's SingleThreadedExecutor does.

Every node process spins on it (``mocap_ros.ros.runner``), so subscriptions (with and without
message info), timers, parameter services and clients, coroutine callbacks, tasks, entities
created or destroyed from callbacks, callback exceptions and shutdown are each checked here,
in-process over DDS.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from ros_harness import spin_executor_until

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Int32  # noqa: E402

from mocap_ros.ros import qos  # noqa: E402
from mocap_ros.ros.lean_executor import (  # noqa: E402
    EXECUTOR_VARIABLE,
    LeanExecutor,
    executor_choice,
    make_executor,
)


@pytest.fixture()
def lean(context: Any) -> Iterator[Callable[..., tuple[Any, LeanExecutor]]]:
    """Factory of (node, LeanExecutor spinning it); both are shut down after the test."""
    made: list[tuple[Any, LeanExecutor]] = []

    def make(name: str) -> tuple[Any, LeanExecutor]:
        node = rclpy.create_node(name, context=context)
        executor = LeanExecutor(context=context)
        executor.add_node(node)
        made.append((node, executor))
        return node, executor

    yield make
    for node, executor in made:
        executor.shutdown()
        node.destroy_node()


def _publish_until(executor: LeanExecutor, publisher: Any, received: list[Any],
                   count: int) -> bool:
    """Publish 0, 1, ... until ``received`` holds ``count`` items (discovery takes a moment)."""
    deadline = time.monotonic() + 5.0
    value = 0
    while time.monotonic() < deadline and len(received) < count:
        publisher.publish(Int32(data=value))
        value += 1
        executor.spin_once(timeout_sec=0.02)
    return len(received) >= count


def test_subscriptions_with_and_without_message_info(lean: Callable[..., Any]) -> None:
    node, executor = lean('lean_sub')
    plain: list[int] = []
    with_info: list[tuple[int, int]] = []
    node.create_subscription(Int32, '/lean/a', lambda m: plain.append(m.data), qos.RESULT_QOS)

    def on_info(msg: Int32, info: Any) -> None:
        with_info.append((msg.data, info['source_timestamp']))

    node.create_subscription(Int32, '/lean/a', on_info, qos.RESULT_QOS)
    pub = node.create_publisher(Int32, '/lean/a', qos.RESULT_QOS)
    assert _publish_until(executor, pub, plain, 5)
    assert spin_executor_until(executor, lambda: len(with_info) >= 5)
    assert plain == sorted(plain)  # in publish order, none twice
    assert all(stamp > 0 for _, stamp in with_info)


def test_timers_cancel_and_entities_made_in_callbacks(lean: Callable[..., Any]) -> None:
    node, executor = lean('lean_timer')
    ticks: list[str] = []
    late: list[int] = []

    def on_first() -> None:
        ticks.append('first')
        if len(ticks) == 3:
            first.cancel()
            # A subscription and a timer created in a callback join the next wait.
            node.create_subscription(Int32, '/lean/late', lambda m: late.append(m.data),
                                     qos.RESULT_QOS)
            node.create_timer(0.01, lambda: ticks.append('second'))

    first = node.create_timer(0.01, on_first)
    assert spin_executor_until(executor, lambda: ticks.count('second') >= 3)
    assert ticks.count('first') == 3  # cancelled: never again
    pub = node.create_publisher(Int32, '/lean/late', qos.RESULT_QOS)
    assert _publish_until(executor, pub, late, 1)


def test_a_subscription_destroyed_by_another_callback_is_skipped(lean: Callable[..., Any]) -> None:
    node, executor = lean('lean_destroy')
    seen: list[str] = []
    victim = None

    def killer(msg: Int32) -> None:
        seen.append('killer')
        if victim is not None:
            node.destroy_subscription(victim)

    node.create_subscription(Int32, '/lean/d', killer, qos.RESULT_QOS)
    victim = node.create_subscription(Int32, '/lean/d', lambda m: seen.append('victim'),
                                      qos.RESULT_QOS)
    pub = node.create_publisher(Int32, '/lean/d', qos.RESULT_QOS)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and seen.count('killer') < 3:
        pub.publish(Int32(data=1))
        executor.spin_once(timeout_sec=0.02)
    assert seen.count('killer') >= 3
    assert 'victim' not in seen[seen.index('killer') + 1:]


def test_parameter_services_and_clients(context: Any) -> None:
    from rclpy.parameter_client import AsyncParameterClient

    server = rclpy.create_node('lean_params', context=context)
    server.declare_parameter('gain', 1.0)
    client_node = rclpy.create_node('lean_param_client', context=context)
    executor = LeanExecutor(context=context)
    executor.add_node(server)
    executor.add_node(client_node)
    client = AsyncParameterClient(client_node, 'lean_params')
    assert spin_executor_until(executor, lambda: client.services_are_ready())
    future = client.set_parameters([Parameter('gain', value=2.5)])
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.done(), 'set_parameters got no answer'
    assert future.result().results[0].successful
    assert server.get_parameter('gain').value == 2.5
    executor.shutdown()
    client_node.destroy_node()
    server.destroy_node()


def test_coroutine_callbacks_and_tasks(lean: Callable[..., Any]) -> None:
    node, executor = lean('lean_async')
    done: list[str] = []

    async def on_message(msg: Int32) -> None:
        done.append(f'message {msg.data}')

    node.create_subscription(Int32, '/lean/c', on_message, qos.RESULT_QOS)

    async def task_body() -> str:
        done.append('task')
        return 'result'

    task = executor.create_task(task_body)
    pub = node.create_publisher(Int32, '/lean/c', qos.RESULT_QOS)
    assert _publish_until(executor, pub, done, 2)
    assert task.done() and task.result() == 'result'
    assert any(item.startswith('message') for item in done)


def test_a_callback_exception_leaves_spin_once(lean: Callable[..., Any]) -> None:
    node, executor = lean('lean_raise')

    def fail() -> None:
        raise RuntimeError('from the timer')

    node.create_timer(0.01, fail)
    with pytest.raises(RuntimeError, match='from the timer'):
        spin_executor_until(executor, lambda: False, timeout=2.0)


def test_shutdown_from_a_callback_ends_spin(context: Any) -> None:
    node = rclpy.create_node('lean_stop', context=context)
    executor = LeanExecutor(context=context)
    node.create_timer(0.05, lambda: rclpy.try_shutdown(context=context))
    started = time.monotonic()
    rclpy.spin(node, executor=executor)  # returns: the context is down
    assert time.monotonic() - started < 3.0
    assert not context.ok()


def test_executor_choice(context: Any) -> None:
    assert executor_choice({}) == 'lean'
    assert executor_choice({EXECUTOR_VARIABLE: 'Standard'}) == 'standard'
    with pytest.raises(ValueError, match='expected one of lean, standard'):
        executor_choice({EXECUTOR_VARIABLE: 'events'})
    assert isinstance(make_executor('lean', context), LeanExecutor)
    assert not isinstance(make_executor('standard', context), LeanExecutor)


def test_a_bad_choice_stops_a_node_with_one_line(monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from mocap_ros.ros.runner import run_node

    monkeypatch.setenv(EXECUTOR_VARIABLE, 'fast')
    assert run_node(lambda: pytest.fail('the node must not be built'), []) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {EXECUTOR_VARIABLE}='fast': expected one of lean, standard"]


def test_shutdown_from_another_thread_ends_spin(lean: Callable[..., Any]) -> None:
    # shutdown() destroys the guard condition the executor waits on: found when the transport
    # benchmark's executor never woke up.
    import threading

    _node, executor = lean('lean_thread_stop')
    stopper = threading.Timer(0.3, executor.shutdown, kwargs={'timeout_sec': 0})
    stopper.start()
    finished = threading.Event()
    spinner = threading.Thread(target=lambda: (executor.spin(), finished.set()), daemon=True)
    spinner.start()
    assert finished.wait(5.0), 'spin() did not return after shutdown()'
    stopper.join()


def test_a_task_awaiting_a_service_call_completes(lean: Callable[..., Any]) -> None:
    # The task is pending until the answer arrives: the executor must keep waiting for it
    # rather than resume the task in a loop.
    from std_srvs.srv import Trigger

    node, executor = lean('lean_await')
    node.create_service(Trigger, '/lean/trigger',
                        lambda request, response: Trigger.Response(success=True, message='ok'))
    client = node.create_client(Trigger, '/lean/trigger')
    assert client.wait_for_service(timeout_sec=5.0)

    async def call() -> str:
        answer = await client.call_async(Trigger.Request())
        return answer.message

    task = executor.create_task(call)
    started = time.process_time()
    executor.spin_until_future_complete(task, timeout_sec=5.0)
    assert task.done() and task.result() == 'ok'
    assert time.process_time() - started < 2.0
