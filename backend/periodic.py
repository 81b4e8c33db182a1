"""A round run in a daemon thread of the API process: once at start, then every interval, until
stopped. The scheduler (`backend.scheduler`) and the retention sweep (`backend.retention`) are two.

A round never ends the loop: an exception (a Redis or database outage) is logged and the next round
comes at the next interval. `stop` waits up to 10 s for the round in progress.
"""

from __future__ import annotations

import logging
import threading


class Periodic:
    """Subclasses give `name`, `interval_s()` and `round()`; `finish()` runs once as the loop ends."""

    name = "nacrelab-periodic"
    log = logging.getLogger("nacrelab")

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def interval_s(self) -> float:
        raise NotImplementedError

    def round(self) -> None:
        raise NotImplementedError

    def finish(self) -> None:
        """After the last round (the scheduler gives its lock back)."""

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.round()
            except Exception:  # keep the loop alive through outages
                self.log.exception("%s round failed", self.name)
            self._stop.wait(self.interval_s())
        self.finish()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
