"""A stop asked for by Ctrl-C or SIGTERM, taken where the work can stop cleanly rather than where the signal lands.

A handler that raises interrupts whatever runs; inside compiled code (the native envs' numba call, MuJoCo) that
surfaces as ``SystemError`` ("returned a result with an exception set"), not ``KeyboardInterrupt``, and the
caller's saving is skipped. :class:`StopRequest` sets a flag instead, which the long loop polls
(``agents.training.callback.TrainingCallback``'s ``should_stop``).
"""

from __future__ import annotations

import signal


class StopRequest:
    """The handler of Ctrl-C and SIGTERM: the first sets :attr:`requested`, a second raises ``KeyboardInterrupt``
    (stop at once)."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"\n{signal.Signals(signum).name}: stopping at the next step (again to stop at once)", flush=True)
