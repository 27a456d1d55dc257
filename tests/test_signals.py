"""worker/signals.py's ``noted`` and the worker's ``graceful_signals`` on real signals: what
a handler may do when it runs inside the main thread's own critical section."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading

from live_server import REPO

from regrow.worker.signals import handling, noted


def run_python(code: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter: a hang shows as TimeoutExpired, an exit as its code."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_noted_acts_on_every_signal_in_order_and_restores_the_handlers():
    acts: list[int] = []
    before = signal.getsignal(signal.SIGUSR1)
    with noted(acts.append, (signal.SIGUSR1, signal.SIGUSR2)):
        for s in (signal.SIGUSR1, signal.SIGUSR2, signal.SIGUSR1):
            signal.raise_signal(s)
    assert acts == [signal.SIGUSR1, signal.SIGUSR2, signal.SIGUSR1]  # acted on by the exit
    assert signal.getsignal(signal.SIGUSR1) == before


def test_noted_acts_outside_the_handler_so_a_lock_the_main_thread_holds_cannot_hang_it():
    """The act waits for the lock the interrupted main thread holds, in its own thread."""
    lock = threading.Lock()
    acted = threading.Event()

    def act(_signum: int) -> None:
        with lock:
            acted.set()

    with noted(act, (signal.SIGUSR1,)):
        with lock:  # as a handler calling ``act`` itself would find it: held by its thread
            signal.raise_signal(signal.SIGUSR1)
            assert not acted.is_set()
        assert acted.wait(10)


def test_a_stop_arriving_inside_the_stop_events_own_lock_still_stops_the_worker():
    """The hang CI met: a child's main thread inside ``stop``'s lock (``Event.wait``/``set``)
    when the group's SIGTERM and the parent's SIGUSR1 come. A handler calling ``stop.set()``
    there waited for itself forever; the test's timeout would show that as a hang."""
    done = run_python("""
        import signal, threading
        from regrow.worker.main import graceful_signals
        stop = threading.Event()
        with graceful_signals(stop, "w"):
            with stop._cond:  # the main thread inside Event.wait or Event.set
                signal.raise_signal(signal.SIGTERM)
                signal.raise_signal(signal.SIGUSR1)
            print("stopped" if stop.wait(10) else "not stopped", flush=True)
    """)
    assert done.returncode == 0 and done.stdout.strip() == "stopped", done
    assert done.stderr.count("finishing the current iteration") == 1, done.stderr


def test_passed_on_stops_are_never_counted_and_a_second_own_signal_exits_at_once():
    done = run_python("""
        import signal, threading, time
        from regrow.worker.main import graceful_signals
        stop = threading.Event()
        with graceful_signals(stop, "w"):
            for s in (signal.SIGUSR1, signal.SIGUSR1, signal.SIGINT, signal.SIGUSR1):
                signal.raise_signal(s)
            time.sleep(1)  # a second own signal would have ended the process by now
            print("still here", stop.is_set(), flush=True)
            signal.raise_signal(signal.SIGINT)
            time.sleep(10)
        print("not forced", flush=True)
    """)
    assert done.stdout.strip() == "still here True", done
    assert done.returncode == 128 + signal.SIGINT, done
    assert "second SIGINT: exiting now" in done.stderr, done.stderr


def test_handling_restores_what_was_there():
    before = signal.getsignal(signal.SIGUSR2)
    with handling(lambda *_: None, (signal.SIGUSR2,)):
        assert signal.getsignal(signal.SIGUSR2) is not before
    assert signal.getsignal(signal.SIGUSR2) == before
