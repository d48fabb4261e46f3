"""Tracking writes that wait out a busy store instead of killing training.

A ``sqlite:///`` store is locked while another process writes (a dashboard, a second run, a
sweep runner); a tracking server can be briefly unreachable. MLflow raises at once (after
sqlite's 5 s busy timeout), and inside Lightning's loop that would end the fit.

* :class:`RetryingClient` wraps an ``MlflowClient``: a call that meets an unavailable store is
  retried with growing pauses for up to ``INTENTLAB_STORE_WAIT_S`` seconds (default 300),
  saying so once on stderr; after that it raises :class:`TrackingStoreUnavailable` naming the
  store. Any other error (a bad metric name, a missing run) is raised at once, unchanged.
* :class:`PendingMetrics` keeps the metric values that could not be written yet; the logger
  tries them again at its next write and, patiently, when the run ends. If the store never
  returns they are written to ``unwritten_metrics-<run id>.jsonl`` before the run fails, so no
  value is lost.
* :func:`sigint_deferred` holds a Ctrl-C that arrives during one store write until the write is
  done. Raised inside SQLAlchemy, the KeyboardInterrupt would leave a transaction open on a pooled
  sqlite connection: the process keeps the database locked, and its own next write (the run's
  KILLED status) waits for itself until the store wait runs out.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

WAIT_ENV = "INTENTLAB_STORE_WAIT_S"
DEFAULT_WAIT_S = 300.0
UNAVAILABLE_MARKERS = (
    "database is locked",
    "database is busy",
    "unable to open database",
    "disk i/o error",
    "api request to",
    "connection refused",
    "max retries exceeded",
    "temporarily unavailable",
)


class TrackingStoreUnavailable(RuntimeError):
    """The MLflow store stayed unavailable for longer than the wait allows."""


def store_wait_s() -> float:
    """Seconds a tracking write waits for an unavailable store (``$INTENTLAB_STORE_WAIT_S``)."""
    raw = os.environ.get(WAIT_ENV)
    if raw is None:
        return DEFAULT_WAIT_S
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"${WAIT_ENV}={raw!r} is not a number of seconds") from None
    if value < 0:
        raise ValueError(f"${WAIT_ENV}={raw!r} must be >= 0 seconds")
    return value


def store_unavailable(err: BaseException) -> bool:
    """Whether ``err`` says the store is busy or unreachable (worth waiting for), not a bad request."""
    if isinstance(err, (ConnectionError, TimeoutError)):
        return True
    text = f"{type(err).__name__}: {err}".lower()
    return any(marker in text for marker in UNAVAILABLE_MARKERS)


def first_line(err: BaseException) -> str:
    """The error's first line, shortened (SQLAlchemy appends the whole statement)."""
    lines = str(err).strip().splitlines()
    return (lines[0] if lines else type(err).__name__)[:160]


@contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold SIGINT (Ctrl-C) for the length of the block, then deliver it to the handler that was
    there before (Python's default raises KeyboardInterrupt; a nested block's is the outer block's
    hold, which keeps it in turn). A second Ctrl-C within the block is not held. Outside the main
    thread (where no signal arrives), or when SIGINT is ignored or handled outside Python, the
    block runs as it is."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or previous in (
        signal.SIG_IGN,
        None,
    ):
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        if held:  # pressed again: the user does not want to wait for the write
            signal.signal(signal.SIGINT, previous)
            if callable(previous):
                previous(signum, frame)
            else:
                signal.raise_signal(signum)
            return
        held.append(signum)

    signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGINT) is hold:
            signal.signal(signal.SIGINT, previous)
            if held:
                signal.raise_signal(signal.SIGINT)


def call_with_retry(
    fn: Callable[..., Any],
    store: str,
    what: str,
    wait_s: float | None = None,
    *args: Any,
    **kwargs: Any,
) -> Any:
    """``fn(*args, **kwargs)``, retried while the store is unavailable, for up to ``wait_s`` seconds.
    Each attempt holds Ctrl-C until it returns (:func:`sigint_deferred`); the pauses between
    attempts do not."""
    wait_s = store_wait_s() if wait_s is None else wait_s
    started, pause, said = time.monotonic(), 0.5, False
    while True:
        try:
            with sigint_deferred():
                result = fn(*args, **kwargs)
        except Exception as err:
            if not store_unavailable(err):
                raise
            waited = time.monotonic() - started
            if waited >= wait_s:
                raise TrackingStoreUnavailable(
                    f"MLflow store {store} unavailable for {waited:.0f} s during {what} ({first_line(err)}); "
                    f"free it (close the process holding it) or raise ${WAIT_ENV}"
                ) from err
            if not said:
                print(
                    f"MLflow store {store} is unavailable during {what} ({first_line(err)}); "
                    f"retrying for up to {wait_s:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
                said = True
            time.sleep(min(pause, max(0.0, wait_s - waited)))
            pause = min(pause * 2, 8.0)
            continue
        if said:
            print(
                f"MLflow store {store} available again after {time.monotonic() - started:.0f} s "
                f"({what})",
                file=sys.stderr,
                flush=True,
            )
        return result


class RetryingClient:
    """An ``MlflowClient`` whose every call waits out an unavailable store (see module doc)."""

    def __init__(self, client: Any, store: str) -> None:
        self._client, self._store = client, store

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._client, name)
        if not callable(attr):
            return attr

        def retried(*args: Any, **kwargs: Any) -> Any:
            return call_with_retry(attr, self._store, f"MlflowClient.{name}", None, *args, **kwargs)

        return retried


class PendingMetrics:
    """Metric values waiting for the store; written in order once it answers again."""

    def __init__(self, store: str, retry_every_s: float = 10.0) -> None:
        self.store, self.retry_every_s = store, retry_every_s
        self.values: list = []  # mlflow.entities.Metric
        self._last_try = 0.0
        self._said = False

    def flush(self, write: Callable[[list], None], patient: bool, chunk: int = 1000) -> None:
        """Write the pending values with ``write(values)``, ``chunk`` at a time (each chunk is
        dropped from the queue once written). Not patient (during training): one attempt, none
        while the last failure is under ``retry_every_s`` old, so that training goes on; patient
        (the run's end): wait as :func:`call_with_retry` does."""
        while self.values:
            batch = self.values[:chunk]
            if patient:
                call_with_retry(
                    write, self.store, f"writing {len(self.values)} metric values", None, batch
                )
            else:
                if time.monotonic() - self._last_try < self.retry_every_s:
                    return
                try:
                    with sigint_deferred():
                        write(batch)
                except Exception as err:
                    if not store_unavailable(err):
                        raise
                    self._last_try = time.monotonic()
                    if not self._said:
                        print(
                            f"MLflow store {self.store} is unavailable ({first_line(err)}); "
                            f"training goes on and {len(self.values)} metric value(s) wait to be written",
                            file=sys.stderr,
                            flush=True,
                        )
                        self._said = True
                    return
            del self.values[: len(batch)]
        if self._said:
            print(
                f"MLflow store {self.store} available again; the waiting metric values were written",
                file=sys.stderr,
                flush=True,
            )
            self._said = False

    def save(self, path: Path) -> Path:
        """Write the pending values as JSON lines (key, value, step, timestamp) to ``path``."""
        with open(path, "w") as handle:
            for m in self.values:
                handle.write(
                    json.dumps(
                        {"key": m.key, "value": m.value, "step": m.step, "timestamp": m.timestamp}
                    )
                    + "\n"
                )
        return path
