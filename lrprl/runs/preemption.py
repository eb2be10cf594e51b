"""A scheduler's signals, acted on where the loop can checkpoint.

A cluster warns a job before it stops it: SLURM sends ``--signal=USR2@<lead seconds>`` before the
time limit, and a preemption or ``scancel --signal=USR2`` sends it at once. submitit's handler for
it requeues the job and exits where the signal lands, which loses every frame since the last
periodic checkpoint. ``SIGTERM`` (``scancel``, ``scontrol requeue``, a preemption that requeues,
the time limit; ``kill`` on a laptop) comes ``KillWait`` seconds before ``SIGKILL``.

:class:`Deferred` holds both back: its handler only records the signal; the loop asks
:meth:`Deferred.pending` after each batch, checkpoints every run it trains (the state a periodic
checkpoint holds, so a relaunched or requeued job resumes bit for bit), records each run
:data:`STATUS` of the signal with the reason, and only then hands the signal on
(:meth:`Deferred.hand_over`): USR2 to the handler that was there before — submitit's (requeue,
exit) or the default (terminate); SIGTERM ends the process (exit status 143). The lead time must
cover one batch and a checkpoint.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

SIGNALS = (signal.SIGUSR2, signal.SIGTERM)
STATUS = {signal.SIGUSR2: "preempted", signal.SIGTERM: "terminated"}  # result.json's status


class Deferred:
    """``with Deferred() as preemption:`` — records :data:`SIGNALS` while the block runs (in the
    main thread; elsewhere signals cannot be caught and it does nothing)."""

    def __init__(self, signals=SIGNALS):
        self.signals, self.caught, self._previous = tuple(signals), None, {}

    def __enter__(self) -> Deferred:
        if threading.current_thread() is threading.main_thread():
            for s in self.signals:
                self._previous[s] = signal.signal(s, self._record)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():  # (kept: hand_over may follow)
            if signal.getsignal(s) == self._record:
                signal.signal(s, handler)

    def _record(self, signum, frame) -> None:
        self.caught = signum

    def pending(self) -> bool:
        return self.caught is not None

    def status(self) -> str:
        return STATUS.get(self.caught, "terminated")

    def describe(self) -> str:
        if self.caught == signal.SIGTERM:
            return "SIGTERM received (scancel, a requeue, the time limit or kill)"
        return f"{signal.Signals(self.caught).name} received (a preemption or the time limit ahead)"

    def hand_over(self) -> None:
        """Give the caught signal on (module docstring): submitit's USR2 handler requeues the job
        and exits, the default terminates the process; SIGTERM exits with status 143."""
        signum, previous = self.caught, self._previous.get(self.caught, signal.SIG_DFL)
        self.caught = None
        self.__exit__()
        if signum == signal.SIGTERM:
            sys.exit(128 + signum)
        if callable(previous):
            previous(signum, None)
        elif previous == signal.SIG_DFL:
            os.kill(os.getpid(), signum)
