"""A single-threaded executor that runs the common callbacks without rclpy's per-callback tasks.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set from every entity of every node and
wraps each callback in a :class:`rclpy.task.Task` around a coroutine, every time it wakes up.
The nodes here wake up about a dozen times per camera frame, once per received message, and on
this machine that bookkeeping costs about as much CPU as the callbacks themselves
(``mocap_bench transport --executor standard`` against ``--executor lean``).

:class:`LeanExecutor` keeps one wait set while the entity counts stay the same (and what the
QoS event handlers add to it while they stay the same handlers) and calls subscription, timer,
service and guard-condition callbacks directly, in rclpy's order of kinds (waitables, timers,
subscriptions, guard conditions, clients, services; rclpy goes through that order node by
node, this executor once for all its nodes). The rest keeps rclpy's own
path: waitables (QoS event handlers), service clients, coroutine callbacks and tasks from
:meth:`create_task` run as rclpy tasks, so futures and ``spin_until_future_complete`` behave as
with the standard executor. Like it, a callback's exception leaves :meth:`spin_once`.

Given an :class:`~mocap_ros.ros.intra_process.IntraProcessBus`, it also runs each subscription's
callback on a message handed over in the process, after the one it took from DDS if any, and
does not block while an inbox holds one.
"""

from __future__ import annotations

import inspect
import os
import threading
from collections.abc import Callable
from typing import Any

from rclpy.context import Context
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ExternalShutdownException,
    SingleThreadedExecutor,
    TimeoutObject,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec

from mocap_ros.ros.intra_process import IntraProcessBus

#: Environment variable choosing the executor of mocap_ros node processes.
EXECUTOR_VARIABLE = 'MOCAP_EXECUTOR'
EXECUTORS = ('lean', 'standard')


def executor_choice(environ: dict[str, str] | None = None) -> str:
    """Return the executor :data:`EXECUTOR_VARIABLE` names (default ``lean``).

    Raises:
        ValueError: the variable names neither of :data:`EXECUTORS`.

    """
    value = (os.environ if environ is None else environ).get(EXECUTOR_VARIABLE, 'lean')
    choice = value.strip().lower() or 'lean'
    if choice not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_VARIABLE}={value!r}: expected one of {", ".join(EXECUTORS)}')
    return choice


def make_executor(choice: str, context: Context | None = None,
                  intra_process: bool = False) -> SingleThreadedExecutor:
    """The executor ``choice`` (one of :data:`EXECUTORS`) names.

    Args:
        choice: ``lean`` or ``standard``.
        context: the nodes' context (None: the global one).
        intra_process: hand messages between its nodes over as objects (``lean`` only;
            :mod:`mocap_ros.ros.intra_process`).

    """
    if choice == 'lean':
        return LeanExecutor(context=context, intra_process=intra_process)
    return SingleThreadedExecutor(context=context)


class LeanExecutor(SingleThreadedExecutor):
    """Single-threaded executor with a direct path for the callbacks a node runs per message."""

    def __init__(self, *, context: Context | None = None, intra_process: bool = False) -> None:
        """Create the executor (for ``context``, default the global one).

        Args:
            context: the nodes' context (None: the global one).
            intra_process: give the executor an :class:`IntraProcessBus` (:attr:`bus`).

        """
        super().__init__(context=context)
        self.bus = IntraProcessBus(self._context, self.wake) if intra_process else None
        self._wait_set: Any = None
        self._wait_set_sizes: tuple[int, ...] = ()
        self._routed_sizes: tuple[int, ...] = ()
        self._routed_subscriptions: list[Any] = []
        self._counted_waitables: list[Any] | None = None
        self._counted_events: int | None = 0

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Shut down as rclpy's executor does; publishers get their own publish back first."""
        if self.bus is not None:
            self.bus.close()
        return super().shutdown(timeout_sec)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait up to ``timeout_sec`` (None: forever) and run what became ready."""
        self._spin_once_impl(timeout_sec)

    def _spin_once_impl(
        self,
        timeout_sec: float | TimeoutObject | None = None,
        wait_condition: Callable[[], bool] = lambda: False,
    ) -> None:
        if self._is_shutdown or wait_condition():
            return
        # Tasks go first, as with rclpy; one that still awaits a future is resumed next round.
        self._run_tasks()
        if self._is_shutdown or wait_condition():
            return
        if isinstance(timeout_sec, TimeoutObject):
            timeout_sec = timeout_sec.timeout
        bus = self.bus
        if bus is not None:
            bus.executor_thread = threading.get_ident()
        nodes = self.get_nodes()
        subscriptions = [s for n in nodes for s in n.subscriptions]
        timers = [t for n in nodes for t in n.timers]
        services = [s for n in nodes for s in n.services]
        clients = [c for n in nodes for c in n.clients if not c._executor_event]
        waitables = [w for n in nodes for w in n.waitables if not w._executor_event]
        with self._shutdown_lock:  # shutdown() from another thread destroys these two
            if self._is_shutdown or self._guard is None or self._sigint_gc is None:
                return
            own_guards = [self._guard, self._sigint_gc]
        guards = [g for n in nodes for g in n.guards] + own_guards
        events = self._event_count(waitables)
        if events is None:  # a waitable owning entities of other kinds (an action server)
            return super()._spin_once_impl(timeout_sec, wait_condition)
        sizes = (len(subscriptions), len(guards), len(timers), len(clients), len(services),
                 events)
        if sizes != self._wait_set_sizes:
            self._wait_set = _rclpy.WaitSet(*sizes, self._context.handle)
            self._wait_set_sizes = sizes
        if bus is not None:
            # Entities came or went, or a subscription was replaced by another (the counts
            # stay): route the publishers anew.
            if sizes != self._routed_sizes or subscriptions != self._routed_subscriptions:
                bus.connect(nodes)
                self._routed_sizes, self._routed_subscriptions = sizes, subscriptions
            if bus.pending():
                timeout_sec = 0.0
        wait_set = self._wait_set
        handles = [e.handle for e in (*subscriptions, *guards, *timers, *clients, *services)]
        # Entered handles are destroyed only once the wait is over (shutdown() from another
        # thread destroys the executor's guard conditions while it waits on them). Entered in
        # a plain loop: an ExitStack doubled the cost of a round with a hundred entities.
        entered: list[Any] = []
        try:
            try:
                self._context.handle.__enter__()
                entered.append(self._context.handle)
                for handle in handles:
                    handle.__enter__()
                    entered.append(handle)
                for waitable in waitables:
                    waitable.__enter__()
                    entered.append(waitable)
                wait_set.clear_entities()
                for sub in subscriptions:
                    wait_set.add_subscription(sub.handle)
                for gc in guards:
                    wait_set.add_guard_condition(gc.handle)
                for tmr in timers:
                    wait_set.add_timer(tmr.handle)
                for cli in clients:
                    wait_set.add_client(cli.handle)
                for srv in services:
                    wait_set.add_service(srv.handle)
                for waitable in waitables:
                    waitable.add_to_wait_set(wait_set)
                wait_set.wait(timeout_sec_to_nsec(timeout_sec))
            finally:
                for item in reversed(entered):
                    item.__exit__(None, None, None)
        except InvalidHandle:
            return  # an entity went away meanwhile: the next round builds a new wait set
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        self._dispatch(wait_set, subscriptions, guards, timers, clients, services, waitables)

    def _event_count(self, waitables: list[Any]) -> int | None:
        """Events the waitables add to the wait set, or None if one owns other entities.

        Counted again only when the waitables change if they are all QoS event handlers (their
        counts are fixed), else every round as rclpy does.
        """
        if waitables == self._counted_waitables:
            return self._counted_events
        events: int | None = 0
        for waitable in waitables:
            counts = waitable.get_num_entities()
            # A waitable may own entities of any kind (an action server owns services).
            if (counts.num_subscriptions or counts.num_guard_conditions or counts.num_timers
                    or counts.num_clients or counts.num_services):
                events = None
                break
            events += counts.num_events
        fixed = all(isinstance(waitable, EventHandler) for waitable in waitables)
        self._counted_waitables = list(waitables) if fixed else None
        self._counted_events = events
        return events

    def _dispatch(self, wait_set: Any, subscriptions: list[Any], guards: list[Any],
                  timers: list[Any], clients: list[Any], services: list[Any],
                  waitables: list[Any]) -> None:
        ready_waitables = [w for w in waitables if w.is_ready(wait_set)]
        subs_ready = set(wait_set.get_ready_entities('subscription'))
        guards_ready = set(wait_set.get_ready_entities('guard_condition'))
        timers_ready = set(wait_set.get_ready_entities('timer'))
        clients_ready = set(wait_set.get_ready_entities('client'))
        services_ready = set(wait_set.get_ready_entities('service'))
        for waitable in ready_waitables:
            self._run_as_task(waitable, self._take_waitable)
        for tmr in timers:
            if tmr.handle.pointer in timers_ready:
                self._run_timer(tmr)
        take_local = self.bus.take if self.bus is not None else None
        for sub in subscriptions:
            if sub.handle.pointer in subs_ready:
                self._run_subscription(sub)
            if take_local is not None:
                msg = take_local(sub)
                if msg is not None:
                    self._run_callback(sub.callback, msg)
        for gc in guards:
            if gc.handle.pointer in guards_ready and gc.callback is not None:
                self._run_callback(gc.callback)
        for cli in clients:
            if cli.handle.pointer in clients_ready:
                self._run_as_task(cli, self._take_client)
        for srv in services:
            if srv.handle.pointer in services_ready:
                self._run_service(srv)

    def _run_tasks(self) -> None:
        """Run or resume each pending task once."""
        with self._tasks_lock:
            self._tasks = [entry for entry in self._tasks if not entry[0].done()]
            tasks = list(self._tasks)
        for task, _entity, _node in reversed(tasks):
            if not task.executing() and not task.done():
                task()
                if task.exception() is not None:
                    raise task.exception()  # type: ignore[misc]

    def _run_as_task(self, entity: Any, take: Callable[[Any], Any]) -> None:
        handler = self._make_handler(entity, None, take)  # type: ignore[arg-type]
        handler()
        if handler.exception() is not None:
            raise handler.exception()  # type: ignore[misc]

    def _run_callback(self, callback: Callable[..., Any], *args: Any) -> None:
        result = callback(*args)
        if inspect.iscoroutine(result):  # an async callback runs on as a task
            self.create_task(result)

    def _run_timer(self, tmr: Any) -> None:
        try:
            with tmr.handle:
                # rcl reports cancelled timers ready; rclpy checks the same way.
                if not tmr.handle.is_timer_ready():
                    return
                tmr.handle.call_timer()
        except InvalidHandle:
            return
        self._run_callback(tmr.callback)

    def _run_subscription(self, sub: Any) -> None:
        try:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
        except InvalidHandle:
            return
        if taken is None:
            return
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            self._run_callback(sub.callback, taken[0])
        else:
            self._run_callback(sub.callback, *taken)

    def _run_service(self, srv: Any) -> None:
        try:
            with srv.handle:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
        except InvalidHandle:
            return
        if header is None:
            return
        response = srv.callback(request, srv.srv_type.Response())
        if inspect.iscoroutine(response):
            async def respond() -> None:
                srv.send_response(await response, header)
            self.create_task(respond)
            return
        srv.send_response(response, header)
