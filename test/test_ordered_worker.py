"""Jobs on one worker thread, in order, at most ``depth`` behind (core.ordered_worker)."""

from __future__ import annotations

import threading

import pytest

from mocap_ros.core.ordered_worker import OrderedWorker


def test_jobs_run_in_order_on_one_thread_of_their_own() -> None:
    worker = OrderedWorker(depth=2)
    ran: list[tuple[int, int]] = []
    for k in range(20):
        worker.submit(lambda k=k: ran.append((k, threading.get_ident())))
    worker.close()
    assert [k for k, _ in ran] == list(range(20))
    threads = {thread for _, thread in ran}
    assert len(threads) == 1 and threading.get_ident() not in threads


def test_submit_waits_while_depth_jobs_are_unfinished() -> None:
    worker = OrderedWorker(depth=2)
    release = threading.Event()
    worker.submit(release.wait)
    worker.submit(lambda: None)
    assert worker.pending == 2
    third = threading.Thread(target=worker.submit, args=(lambda: None,))
    third.start()
    third.join(0.3)
    assert third.is_alive()  # held back until the first job ends
    release.set()
    third.join(10.0)
    assert not third.is_alive()
    worker.close()
    assert worker.pending == 0


def test_a_jobs_exception_reaches_the_caller_after_the_later_jobs_ran() -> None:
    worker = OrderedWorker(depth=3)
    ran: list[int] = []
    release = threading.Event()

    def fail() -> None:
        release.wait(10.0)  # still running when the next job is submitted
        raise RuntimeError('bad frame')

    worker.submit(fail)
    worker.submit(lambda: ran.append(1))
    release.set()
    with pytest.raises(RuntimeError, match='bad frame'):
        worker.drain()
    assert ran == [1]
    worker.submit(lambda: ran.append(2))  # the worker goes on after an error
    worker.close()
    assert ran == [1, 2]


def test_a_finished_jobs_exception_is_raised_by_the_next_submit() -> None:
    worker = OrderedWorker(depth=2)
    done = threading.Event()

    def fail() -> None:
        done.set()
        raise ValueError('late')

    worker.submit(fail)
    assert done.wait(10.0)
    while worker._jobs and not worker._jobs[0].done():  # the future settles just after
        threading.Event().wait(0.01)
    with pytest.raises(ValueError, match='late'):
        worker.submit(lambda: None)
    worker.close()


def test_a_closed_worker_refuses_jobs_and_depth_must_be_positive() -> None:
    worker = OrderedWorker()
    worker.close()
    with pytest.raises(RuntimeError):
        worker.submit(lambda: None)
    with pytest.raises(ValueError, match='depth'):
        OrderedWorker(depth=0)
