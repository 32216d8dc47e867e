"""A frame's second half run on a thread of its own, in order, a bounded number of frames behind.

The disparity node publishes the rectified image and then matches. When it shares its executor
thread with other nodes (``mocap_container``), the match, which runs in OpenCV with the GIL
released, holds up every other node for its whole length; on that thread the next frame's
attention and pose work cannot start until it ends. :class:`OrderedWorker` runs such jobs on one
worker thread instead, so that they overlap with the caller's next work, and keeps the caller
at most ``depth`` jobs ahead, so that a slow worker makes the caller wait rather than a queue
grow. Jobs run one at a time, in the order submitted: a job may use state the previous one
left (a processor's work buffers), and its outputs leave in frame order.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class OrderedWorker:
    """One worker thread running submitted jobs in order, at most ``depth`` unfinished.

    An exception a job raises is raised again in the caller, by the :meth:`submit` or
    :meth:`drain` that collects the job (as it would have been had the caller run the job).

    Args:
        depth: jobs submitted and unfinished at most; :meth:`submit` waits below that first.
        name: prefix of the worker thread's name.

    """

    def __init__(self, depth: int = 2, name: str = 'worker') -> None:
        if depth < 1:
            raise ValueError(f'depth {depth} must be at least 1')
        self._depth = depth
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._jobs: deque[Future[None]] = deque()

    @property
    def pending(self) -> int:
        """Jobs submitted and not yet finished."""
        self._collect_finished()
        return len(self._jobs)

    def submit(self, job: Callable[..., None], *args: Any) -> None:
        """Run ``job(*args)`` after the jobs before it, once fewer than ``depth`` are unfinished.

        Raises:
            RuntimeError: the worker was closed.
            Exception: what an earlier job raised.

        """
        self._collect_finished()
        while len(self._jobs) >= self._depth:
            self._jobs.popleft().result()
        self._jobs.append(self._pool.submit(job, *args))

    def drain(self) -> None:
        """Wait for every submitted job (before the caller runs such work itself).

        Raises:
            Exception: what a job raised (the later ones are still waited for).

        """
        error: BaseException | None = None
        while self._jobs:
            try:
                self._jobs.popleft().result()
            except Exception as exc:  # raised below, once the rest have finished
                error = error or exc
        if error is not None:
            raise error

    def close(self) -> None:
        """Wait for the submitted jobs and stop the thread; a job's exception is raised."""
        try:
            self.drain()
        finally:
            self._pool.shutdown(wait=True)

    def _collect_finished(self) -> None:
        while self._jobs and self._jobs[0].done():
            self._jobs.popleft().result()
