"""Supervision of the graph's node processes: start, forward logs, watch, restart, stop.

Each child is a separate process. Its stdout and stderr lines are forwarded with a
``[name]`` prefix. Children run in their own session, so a Ctrl-C in the terminal reaches
only the supervisor, which then stops them in a defined order (see :class:`ProcessSpec`);
they also get SIGTERM from the kernel if the supervisor itself dies.

Failure policy:
    ``stop`` (default): a child that dies stops the whole graph with a non-zero exit code.
    ``restart``: a dead child is restarted at once, then with a doubling back-off (0.5 s up to
    10 s) while it keeps dying; a child that dies within :data:`QUICK_DEATH_S` of its start
    :data:`MAX_QUICK_DEATHS` times in a row is given up on and the graph stops, non-zero.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO, Literal

from mocap_ros.ros.dds_profile import apply_default_profile

FailurePolicy = Literal['stop', 'restart']
StopReason = Literal['signal', 'duration', 'input_finished', 'node_died', 'startup_failed']

QUICK_DEATH_S = 10.0
MAX_QUICK_DEATHS = 5
FIRST_BACKOFF_S = 0.5
MAX_BACKOFF_S = 10.0
POLL_S = 0.05
#: Signal on which a mocap_ros node writes every thread's stack to stderr (``faulthandler``).
#: A child that did not stop gets it before it is killed, so that the log says where it hung.
DUMP_STACKS_SIGNAL: signal.Signals | None = getattr(signal, 'SIGUSR1', None)
#: How long the stacks get to reach the log before the kill.
DUMP_STACKS_WAIT_S = 0.5

_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class ProcessSpec:
    """How to run one child.

    Attributes:
        name: log prefix and identifier.
        argv: the command line.
        node_name: ROS node name whose appearance in the graph means the child is up, or None
            to count it up as soon as it runs.
        stage: start order (lower first) and reverse stop order: the recorder is stage 0
            (first up, last down), processing nodes 1, sources 2 (stopped first so the last
            frames can drain through the graph).
        finite: the child ends by itself when its input ends (a bag without looping); its
            exit with status 0 is not a failure, and once every finite child has ended so,
            the graph stops cleanly.
        restartable: whether ``restart`` applies to it (a recorder is not restarted).
        stop_timeout: seconds it may take to exit after SIGINT, if longer than the
            supervisor's (a recorder draining its queues).
        finishes_when_forced: a forced stop (a second Ctrl-C) still gives it its time to exit
            after SIGINT, instead of killing it at once: a recorder closing its bag, which a
            kill would leave empty.

    """

    name: str
    argv: tuple[str, ...]
    node_name: str | None = None
    stage: int = 1
    finite: bool = False
    restartable: bool = True
    stop_timeout: float = 0.0
    finishes_when_forced: bool = False


@dataclass(frozen=True)
class Outcome:
    """How a supervised run ended.

    Attributes:
        reason: why the graph stopped.
        failed: the child that caused a failure, if any.
        message: one line for the user.
        restarts: restarts per child.
        killed: children that needed SIGKILL to stop.

    """

    reason: StopReason
    failed: str | None
    message: str
    restarts: dict[str, int]
    killed: tuple[str, ...]

    @property
    def exit_code(self) -> int:
        """0 for a requested or natural stop, 1 when a node died or did not come up."""
        return 1 if self.reason in ('node_died', 'startup_failed') else 0


@dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes] | None = None
    started_at: float = 0.0
    up: bool = False
    restarts: int = 0
    quick_deaths: int = 0
    restart_at: float | None = None
    tail: deque[str] = field(default_factory=lambda: deque(maxlen=20))
    readers: list[threading.Thread] = field(default_factory=list)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None


def _load_prctl() -> Callable[..., int] | None:
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


# Resolved here, not in the forked child: the child only makes the call before exec.
_PRCTL = _load_prctl()


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    # Orphaned nodes would keep publishing into the domain after the supervisor is gone.
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, signal.SIGTERM)


class Supervisor:
    """Runs a set of child processes as one graph.

    Args:
        specs: the children.
        env: environment for every child.
        is_up: ``is_up(node_name)`` tells whether a node is visible in the ROS graph.
        on_failure: ``stop`` or ``restart`` (see the module docstring).
        startup_timeout: seconds a child may take to come up.
        stop_timeout: seconds a child may take to exit after SIGINT before it gets SIGTERM,
            and after SIGTERM before SIGKILL.
        drain_s: pause between stopping one stage and the next, for in-flight messages.
        frames_in_flight: whether frames the sources published are still on their way to the
            graph's outputs. Once every finite source has ended, the graph runs on while this
            holds, for up to ``settle_timeout`` seconds, so that a graph slower than its input
            still delivers the frames its queues hold.
        settle_timeout: the longest the graph runs on so after its input ended.
        out: where child stdout lines and the supervisor's own lines go.
        err: where child stderr lines go.

    """

    def __init__(
        self,
        specs: Sequence[ProcessSpec],
        *,
        env: dict[str, str],
        is_up: Callable[[str], bool],
        on_failure: FailurePolicy = 'stop',
        startup_timeout: float = 30.0,
        stop_timeout: float = 5.0,
        drain_s: float = 0.5,
        frames_in_flight: Callable[[], bool] | None = None,
        settle_timeout: float = 30.0,
        out: IO[str] | None = None,
        err: IO[str] | None = None,
    ) -> None:
        names = [spec.name for spec in specs]
        if len(set(names)) != len(names):
            raise ValueError(f'duplicate child names: {names}')
        self._children = [_Child(spec) for spec in specs]
        self._env = {**env, 'PYTHONUNBUFFERED': '1'}
        self._is_up = is_up
        self._policy = on_failure
        self._startup_timeout = startup_timeout
        self._stop_timeout = stop_timeout
        self._drain_s = drain_s
        self._frames_in_flight = frames_in_flight
        self._settle_timeout = settle_timeout
        self._out = out or sys.stdout
        self._err = err or sys.stderr
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._force = threading.Event()
        self._stop_signal: str | None = None

    # -- control from signal handlers or other threads ---------------------------------

    def request_stop(self, why: str = 'signal') -> None:
        """Ask :meth:`run` to stop; another request while stopping kills the children.

        Except a second SIGINT, which is ignored as ros2 launch ignores it (an impatient
        Ctrl-C, or GNU ``timeout`` sending SIGINT to the child and then to its group), and
        except the children that finish when forced (the recorder), which still get their time.
        """
        if self._stop.is_set():
            if why == 'SIGINT':
                self.say('SIGINT again while stopping: ignored (SIGTERM stops at once)')
                return
            self._force.set()
        self._stop_signal = self._stop_signal or why
        self._stop.set()

    @property
    def stop_requested(self) -> bool:
        """Whether a stop was requested."""
        return self._stop.is_set()

    @property
    def stop_forced(self) -> bool:
        """Whether a second stop request cut the stop short."""
        return self._force.is_set()

    def say(self, line: str) -> None:
        """Print one line of the supervisor's own output."""
        self._write(self._out, f'[graph] {line}')

    def pid(self, name: str) -> int | None:
        """Process id of the running child ``name`` (tests kill nodes by it)."""
        child = self._child(name)
        return child.proc.pid if child.alive() and child.proc is not None else None

    # -- the run -----------------------------------------------------------------------

    def run(self, duration: float | None = None) -> Outcome:
        """Start every child, watch them until a stop, then stop them all.

        Args:
            duration: stop after this many seconds of running (after start-up), or never.

        """
        try:
            outcome = self._start_all()
            if outcome is None:
                outcome = self._watch(duration)
        finally:
            killed = self._stop_all()
        return Outcome(outcome.reason, outcome.failed, outcome.message,
                       {c.spec.name: c.restarts for c in self._children}, killed)

    def _start_all(self) -> Outcome | None:
        for stage in sorted({c.spec.stage for c in self._children}):
            group = [c for c in self._children if c.spec.stage == stage]
            for child in group:
                self._spawn(child)
            deadline = time.monotonic() + self._startup_timeout
            while not all(self._check_up(c) for c in group):
                if self._stop.is_set():
                    return self._requested_outcome()
                for child in group:
                    if self._finished(child):
                        child.up = True  # a short input may end before it shows up: fine
                    elif not child.alive():
                        return self._failure('startup_failed', child, self._death_text(child))
                if time.monotonic() > deadline:
                    late = next(c for c in group if not c.up)
                    return self._failure(
                        'startup_failed', late,
                        f'{late.spec.name} did not come up within {self._startup_timeout:g} s',
                    )
                time.sleep(POLL_S)
        self.say('all nodes up: ' + ', '.join(c.spec.name for c in self._children))
        return None

    def _watch(self, duration: float | None) -> Outcome:
        end = None if duration is None else time.monotonic() + duration
        while True:
            if self._stop.is_set():
                return self._requested_outcome()
            if end is not None and time.monotonic() >= end:
                return Outcome('duration', None, f'ran for {duration:g} s', {}, ())
            for child in self._children:
                outcome = self._tend(child)
                if outcome is not None:
                    return self._settle(outcome) if outcome.reason == 'input_finished' else outcome
            time.sleep(POLL_S)

    def _settle(self, finished: Outcome) -> Outcome:
        """Run on after the input ended while frames are still in flight (``frames_in_flight``)."""
        if self._frames_in_flight is None or not self._frames_in_flight():
            return finished
        self.say(f'input ended with frames still on their way: waiting for them (at most '
                 f'{self._settle_timeout:g} s)')
        deadline = time.monotonic() + self._settle_timeout
        while self._frames_in_flight():
            if self._stop.is_set():
                return self._requested_outcome()
            if time.monotonic() >= deadline:
                self.say(f'frames still in flight {self._settle_timeout:g} s after the input '
                         'ended: stopping all the same')
                break
            for child in self._children:
                if not self._finished(child):
                    outcome = self._tend(child)
                    if outcome is not None:
                        return outcome
            time.sleep(POLL_S)
        return finished

    def _tend(self, child: _Child) -> Outcome | None:
        now = time.monotonic()
        if child.restart_at is not None:
            if now >= child.restart_at:
                child.restart_at = None
                child.restarts += 1
                self.say(f'restarting {child.spec.name} (restart {child.restarts})')
                self._spawn(child)
            return None
        if child.alive():
            if not child.up and self._check_up(child):
                self.say(f'{child.spec.name} is up again')
            elif not child.up and now - child.started_at > self._startup_timeout:
                self._kill(child)
                return self._died(child, f'{child.spec.name} did not come up within '
                                         f'{self._startup_timeout:g} s after a restart')
            return None
        if self._finished(child):
            # Sources replaying one bag (images and ground truth) end together: wait for all.
            sources = [c.spec.name for c in self._children if c.spec.finite]
            if not all(self._finished(self._child(name)) for name in sources):
                return None
            return Outcome('input_finished', None,
                           f'end of input ({", ".join(sources)} finished)', {}, ())
        return self._died(child, self._death_text(child))

    def _died(self, child: _Child, text: str) -> Outcome | None:
        if self._policy != 'restart' or not child.spec.restartable:
            return self._failure('node_died', child, text)
        uptime = time.monotonic() - child.started_at
        child.quick_deaths = child.quick_deaths + 1 if uptime < QUICK_DEATH_S else 0
        if child.quick_deaths >= MAX_QUICK_DEATHS:
            return self._failure(
                'node_died', child,
                f'{text}; gave up after {MAX_QUICK_DEATHS} deaths within {QUICK_DEATH_S:g} s '
                'of starting',
            )
        delay = 0.0 if child.quick_deaths <= 1 else min(
            FIRST_BACKOFF_S * 2 ** (child.quick_deaths - 2), MAX_BACKOFF_S
        )
        self.say(f'{text}; restarting in {delay:g} s')
        child.up = False
        child.restart_at = time.monotonic() + delay
        return None

    def _requested_outcome(self) -> Outcome:
        why = self._stop_signal or 'signal'
        return Outcome('signal', None, f'stopped by {why}', {}, ())

    def _failure(self, reason: StopReason, child: _Child, text: str) -> Outcome:
        self.say(f'error: {text}')
        if child.tail:
            self.say(f'last lines of {child.spec.name}:')
            for line in child.tail:
                self._write(self._err, f'    {line}')
        return Outcome(reason, child.spec.name, text, {}, ())

    def _death_text(self, child: _Child) -> str:
        code = child.proc.returncode if child.proc is not None else None
        if code is not None and code < 0:
            try:
                how = f'was killed by {signal.Signals(-code).name}'
            except ValueError:
                how = f'was killed by signal {-code}'
        else:
            how = f'exited with status {code}'
        return f'{child.spec.name} {how}'

    def _finished(self, child: _Child) -> bool:
        """Whether a finite child ended normally (the end of its input)."""
        return child.spec.finite and child.proc is not None and child.proc.poll() == 0

    def _check_up(self, child: _Child) -> bool:
        if not child.up and child.alive():
            node = child.spec.node_name
            child.up = node is None or self._is_up(node)
        return child.up

    # -- processes ---------------------------------------------------------------------

    def _spawn(self, child: _Child) -> None:
        child.up = False
        child.started_at = time.monotonic()
        child.proc = subprocess.Popen(
            list(child.spec.argv),
            env=self._env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        assert child.proc.stdout is not None and child.proc.stderr is not None
        self.say(f'started {child.spec.name} (pid {child.proc.pid})')
        child.readers = [
            self._forward(child, child.proc.stdout, self._out),
            self._forward(child, child.proc.stderr, self._err),
        ]

    def _forward(self, child: _Child, stream: IO[bytes], sink: IO[str]) -> threading.Thread:
        prefix = f'[{child.spec.name}] '

        def pump() -> None:
            for raw in iter(stream.readline, b''):
                line = raw.decode('utf-8', 'replace').rstrip('\r\n')
                child.tail.append(line)
                self._write(sink, prefix + line)
            stream.close()

        thread = threading.Thread(target=pump, name=f'log-{child.spec.name}', daemon=True)
        thread.start()
        return thread

    def _write(self, sink: IO[str], line: str) -> None:
        with self._lock:
            try:
                sink.write(line + '\n')
                sink.flush()
            except (OSError, ValueError):
                pass  # a closed terminal must not take the graph down

    def _child(self, name: str) -> _Child:
        for child in self._children:
            if child.spec.name == name:
                return child
        raise KeyError(name)

    def _kill(self, child: _Child) -> None:
        if child.alive() and child.proc is not None:
            child.proc.kill()
            child.proc.wait()

    def _wait_for_exit(self, children: Sequence[_Child], timeout: float,
                       forceable: bool = True) -> bool:
        """Wait until ``children`` have exited; False on timeout or a forced stop."""
        deadline = time.monotonic() + timeout
        while any(c.alive() for c in children):
            if (forceable and self._force.is_set()) or time.monotonic() > deadline:
                return False
            time.sleep(POLL_S)
        return True

    def _stop_all(self) -> tuple[str, ...]:
        killed: list[str] = []
        stages = sorted({c.spec.stage for c in self._children}, reverse=True)
        for index, stage in enumerate(stages):
            group = [c for c in self._children if c.spec.stage == stage]
            for child in group:
                child.restart_at = None
            running = [c for c in group if c.alive()]
            if index > 0 and running and not self._force.is_set():
                time.sleep(self._drain_s)
            timeout = max([self._stop_timeout, *(c.spec.stop_timeout for c in running)])
            forceable = not any(c.spec.finishes_when_forced for c in running)
            # As ros2 launch does: SIGINT, then SIGTERM, then SIGKILL, each after a timeout.
            for sig in (signal.SIGINT, signal.SIGTERM):
                if sig != signal.SIGINT and forceable and self._force.is_set():
                    # Stopping at once: a SIGTERM first left it to chance whether a child was
                    # gone before the check below, so whether it counted as killed.
                    break
                for child in running:
                    if child.alive():
                        assert child.proc is not None
                        child.proc.send_signal(sig)
                if self._wait_for_exit(running, timeout, forceable):
                    break
            stuck = [c for c in running if c.alive()]
            if stuck and DUMP_STACKS_SIGNAL is not None and not self._force.is_set():
                for child in stuck:
                    assert child.proc is not None
                    child.proc.send_signal(DUMP_STACKS_SIGNAL)
                time.sleep(DUMP_STACKS_WAIT_S)
            for child in stuck:
                killed.append(child.spec.name)
                self.say(f'{child.spec.name} did not stop, killing it')
                self._kill(child)
        for child in self._children:
            for reader in child.readers:
                reader.join(timeout=1.0)
        return tuple(killed)


def child_env(
    base: dict[str, str] | None = None,
    *,
    domain_id: int | None = None,
    network: bool = False,
) -> dict[str, str]:
    """Return the environment of the graph's children.

    Localhost-only discovery unless ``network`` is set; then the caller's
    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is kept if it reaches other hosts (``SUBNET``), else
    ``SUBNET``. The legacy ``ROS_LOCALHOST_ONLY`` is dropped: Jazzy still lets it override the
    range, so ``--network`` stayed on localhost. The Fast DDS profile follows the range
    (:mod:`mocap_ros.ros.dds_profile`).
    """
    env = dict(os.environ if base is None else base)
    env.pop('ROS_LOCALHOST_ONLY', None)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if network:
        # OFF (no discovery at all) or LOCALHOST would keep the hosts of a --split apart.
        if env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'SUBNET':
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    else:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    apply_default_profile(env)  # transports that match the discovery range
    return env
