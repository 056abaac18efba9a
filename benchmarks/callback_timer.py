"""Exclusive time per Python callback, for the benchmarks' per-block tables.

``CallbackTimer.wrap(name, f)`` returns ``f`` timed: each call's wall time less the time of
the timed calls nested inside it, summed per name, with the number of calls.
"""

from __future__ import annotations

import time
from collections import defaultdict


class CallbackTimer:
    """Exclusive-time accounting for nested callbacks."""

    def __init__(self):
        self.calls = defaultdict(int)
        self.exclusive = defaultdict(float)
        self._stack = []

    def reset(self) -> None:
        """Forget every call counted so far (e.g. a setup's, before the loop to be timed)."""
        self.calls.clear()
        self.exclusive.clear()

    def wrap(self, name, function):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            self._stack.append(0.0)
            try:
                return function(*args, **kwargs)
            finally:
                inner = self._stack.pop()
                elapsed = time.perf_counter() - start
                self.calls[name] += 1
                self.exclusive[name] += elapsed - inner
                if self._stack:
                    self._stack[-1] += elapsed

        return timed
