"""What both processes of the wire need to keep time: waiting on LCM's file descriptor to the
microsecond, no collector pauses inside the loop, real-time scheduling when asked.

pydrake's ``DrakeLcm.HandleSubscriptions(timeout_millis)`` waits in whole milliseconds (an
empty wait of 1 ms lasts 1.08 ms here) and has no file descriptor to wait on; at 1 kHz a
process must wait for a sample's time to within tens of microseconds while handling the
messages as they come. So both ends use the ``lcm`` package's ``LCM`` (the C library under
``DrakeLcm``, the same URLs: ``memq://``, ``udpm://...``) and ``select`` on its
``fileno()``.
"""

from __future__ import annotations

import contextlib
import gc
import os
import select
import time


class WireError(RuntimeError):
    """A process of the wire that cannot go on: its one-line reason."""


def pump(lc) -> int:
    """Handle every message ``lc`` has waiting (none: return at once); how many."""
    handled = 0
    fd = lc.fileno()
    while select.select([fd], [], [], 0.0)[0]:
        lc.handle()
        handled += 1
    return handled


def wait_until(lc, deadline_s: float, clock=time.perf_counter) -> None:
    """Handle ``lc``'s messages as they arrive until ``clock()`` reads ``deadline_s``, then
    those already waiting."""
    fd = lc.fileno()
    while (remaining := deadline_s - clock()) > 0:
        if select.select([fd], [], [], remaining)[0]:
            lc.handle()
    pump(lc)


@contextlib.contextmanager
def no_collector_pauses():
    """Inside: the objects made so far frozen out of the garbage collector's way and
    collection off (the loops make no reference cycles: reference counting frees their
    temporaries), so that no collection pause lands in a period; both restored after."""
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()


def set_fifo_priority(priority: int) -> None:
    """Run this thread under ``SCHED_FIFO`` at ``priority`` (1-99; 0: leave the ordinary
    scheduling). A one-line ``ValueError`` when the system refuses (it needs root or
    CAP_SYS_NICE). The kernel keeps 5 % of each second for other processes
    (``/proc/sys/kernel/sched_rt_runtime_us``), so a process that never sleeps cannot take
    a core entirely."""
    if priority == 0:
        return
    if not 1 <= priority <= 99:
        raise ValueError(f"--rt-priority {priority}: expected 0 (ordinary scheduling) or a "
                         "SCHED_FIFO priority in 1..99")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as error:
        raise ValueError(f"--rt-priority {priority}: the system refuses SCHED_FIFO "
                         f"({error.strerror}; it needs root or CAP_SYS_NICE): give "
                         "--rt-priority 0") from None
