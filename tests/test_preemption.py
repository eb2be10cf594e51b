"""lrprl.runs.preemption: a signal held back until the loop can checkpoint, then handed on."""

import os
import signal

import pytest

from lrprl.runs.preemption import Deferred

pytestmark = pytest.mark.fast


def test_a_signal_is_recorded_not_acted_on_then_handed_to_the_previous_handler():
    seen = []

    def submitits(signum, frame):
        seen.append(signum)

    before = signal.signal(signal.SIGUSR2, submitits)
    try:
        with Deferred() as preemption:
            assert signal.getsignal(signal.SIGUSR2) == preemption._record  # (a new bound method each read)
            assert not preemption.pending()
            os.kill(os.getpid(), signal.SIGUSR2)
            assert preemption.pending() and seen == []  # held back
            assert preemption.status() == "preempted" and "SIGUSR2 received" in preemption.describe()
        assert signal.getsignal(signal.SIGUSR2) is submitits  # restored on exit
        preemption.hand_over()
        assert seen == [signal.SIGUSR2] and not preemption.pending()
    finally:
        signal.signal(signal.SIGUSR2, before)


def test_sigterm_is_checkpointed_then_ends_the_process_with_status_143():
    before = signal.getsignal(signal.SIGTERM)
    try:
        with Deferred() as preemption:
            os.kill(os.getpid(), signal.SIGTERM)  # recorded: the test process lives on
            assert preemption.pending()
        assert preemption.status() == "terminated" and signal.getsignal(signal.SIGTERM) is before
        with pytest.raises(SystemExit) as stop:
            preemption.hand_over()
        assert stop.value.code == 143
    finally:
        signal.signal(signal.SIGTERM, before)
