"""How a command stops on SIGINT (Ctrl-C) or SIGTERM: one line, exit 128 + the signal's number (130, 143).

Never by a KeyboardInterrupt raised into JAX. jaxlib compiles on a thread of XLA's own while the main
thread polls for signals; Python's default handler then raises KeyboardInterrupt inside
`backend.compile_and_load`, which abandons the compile but not its thread. The interpreter's exit
then tears the XLA backend down (jax's atexit `clean_up`, then the modules' finalisation) under that
thread still compiling: a segmentation fault, exit 139 (issue 40; a 13-s compile interrupted at 0.5 s
segfaults at exit, and exits cleanly if the process waits for the compile first). So a stop installs
its own handler, which raises nothing, and a stop at once ends the process with os._exit: the kernel
ends XLA's threads with it, and no teardown runs under them.

This module imports nothing heavy: an entry point installs `stop_at_once_while_starting` before the
imports of its command (seconds of JAX), which replaces it with its own handler (`Stops`).
"""
from __future__ import annotations

import os
import signal
import sys
import threading

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
NOTHING_WRITTEN = "stopped while starting, before the first chunk; nothing was written"


def exit_code(signum: int) -> int:
    """The shell's convention for a process ended by a signal: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + int(signum)


def stop_at_once(signum: int, what: str = NOTHING_WRITTEN):
    """Prints `SIGNAME: what` and ends the process now (see the module's docstring for why os._exit).
    sys.__stderr__: a checkpoint being written holds sys.stderr back (checkpoint._orbax_quiet)."""
    print(f"{signal.Signals(signum).name}: {what}", file=sys.__stderr__, flush=True)
    exit_now(signum)


def exit_now(signum: int):
    """Ends the process at once, with the signal's exit code (os._exit: see the module's docstring)."""
    os._exit(exit_code(signum))


def stop_at_once_while_starting(what: str = NOTHING_WRITTEN) -> None:
    """Until the command installs its own handler (if it does): a stop is `SIGNAME: what`, at once, not a
    KeyboardInterrupt's traceback (or, inside a compile, a segmentation fault)."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, lambda signum, frame: stop_at_once(signum, what))


class Stops:
    """SIGINT and SIGTERM from here to close(): `on_stop(signum, frame)` is called once per delivery, which the
    command replaces as it goes (stop at once while starting; after the first chunk, stop after the chunk).

    It is called from a thread of its own, woken by the byte that Python's C-level handler writes to the
    wakeup fd at each delivery: Python runs a handler only when the main thread returns to Python, and a
    CPU run's main thread can wait inside XLA (a compile, a chunk) for minutes; with the GIL released
    there, the watcher acts at once. Python's own handler is left doing nothing (never KeyboardInterrupt)."""

    def __init__(self, on_stop=None):
        self.on_stop = on_stop or (lambda signum, frame: stop_at_once(signum))
        self.read, self.write = os.pipe()
        os.set_blocking(self.write, False)  # the C-level handler must never block
        self.previous_fd = signal.set_wakeup_fd(self.write, warn_on_full_buffer=False)
        self.previous = {sig: signal.signal(sig, lambda signum, frame: None) for sig in STOP_SIGNALS}
        self.watcher = threading.Thread(target=self._watch, name="stop-signals", daemon=True)
        self.watcher.start()

    def _watch(self):
        while True:
            try:
                data = os.read(self.read, 1)
            except OSError:
                return
            if not data:  # close(): the write end is gone
                return
            if data[0] in STOP_SIGNALS:
                self.on_stop(data[0], None)

    def close(self):
        signal.set_wakeup_fd(self.previous_fd)
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        os.close(self.write)
        self.watcher.join(timeout=5)
        os.close(self.read)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
