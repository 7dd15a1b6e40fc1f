"""agents/training/stop_request.py: the first signal asks to stop, a second stops at once."""

import signal

import pytest

from agents.training.stop_request import StopRequest


def test_a_first_signal_asks_to_stop_and_a_second_stops_at_once():
    stop = StopRequest()
    assert not stop.requested
    stop(signal.SIGTERM, None)
    assert stop.requested
    with pytest.raises(KeyboardInterrupt):
        stop(signal.SIGINT, None)
