"""The suite's notebook client: a missed wake-up on a kernel channel costs one slice."""

from __future__ import annotations

import asyncio
import time
from queue import Empty

import nbformat
import pytest

from .notebook_client import SLICE_S, CourseNotebookClient, wait_in_slices


class MissedWakeUp:
    """A kernel channel whose message arrives ``arrives_after`` seconds from now, but
    whose poll only wakes at its timeout and then looks once more, as pyzmq's asyncio
    poll does when it misses the wake-up (nbclient issue #312)."""

    def __init__(self, arrives_after: float):
        self.arrival = time.monotonic() + arrives_after
        self.polls: list = []  # the timeout of every poll [s]

    async def get_msg(self, timeout=None):
        self.polls.append(timeout)
        if timeout is None:
            await asyncio.Event().wait()  # a missed wake-up with no timeout: forever
        await asyncio.sleep(timeout)
        if time.monotonic() >= self.arrival:
            return {"msg_type": "execute_reply"}
        raise Empty


def _timed(coro):
    t0 = time.monotonic()
    try:  # an unsliced wait with no timeout would wait forever: fail after 10 s instead
        return asyncio.run(asyncio.wait_for(coro, 10)), time.monotonic() - t0
    except Empty:
        return Empty, time.monotonic() - t0


def test_the_model_channel_holds_a_message_until_the_timeout():
    msg, waited = _timed(MissedWakeUp(0.1).get_msg(timeout=1.0))
    assert msg["msg_type"] == "execute_reply" and waited >= 1.0


@pytest.mark.parametrize("timeout", [30.0, None])
def test_a_missed_wake_up_costs_one_slice(timeout):
    ch = MissedWakeUp(0.1)
    wait_in_slices(ch)
    msg, waited = _timed(ch.get_msg(timeout=timeout))
    assert msg["msg_type"] == "execute_reply"
    assert all(p is not None and p <= SLICE_S for p in ch.polls), ch.polls
    assert waited < 0.1 + 2 * SLICE_S + 0.5, waited


def test_no_message_still_ends_at_the_deadline():
    ch = MissedWakeUp(1e9)
    wait_in_slices(ch)
    got, waited = _timed(ch.get_msg(timeout=0.6))
    assert got is Empty
    # No poll exceeds a slice, and together they ask no more than the caller's timeout
    # (the last poll waits what is left of it); the wait ends at the deadline, not before.
    assert max(ch.polls) <= SLICE_S and sum(ch.polls) <= 0.6 + 1e-9, ch.polls
    assert waited >= 0.6, waited


def test_the_course_client_slices_both_channels_it_reads(tmp_path):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print(6 * 7)")])
    client = CourseNotebookClient(nb, timeout=60, kernel_name="python3",
                                  resources={"metadata": {"path": str(tmp_path)}})
    seen = {}

    def record(**_):
        seen.update(shell=client.kc.shell_channel.get_msg,
                    iopub=client.kc.iopub_channel.get_msg)

    client.on_cell_executed = record
    client.execute()
    assert nb.cells[0].outputs[0]["text"] == "42\n"
    assert all(f.__qualname__.startswith("wait_in_slices") for f in seen.values()), seen
