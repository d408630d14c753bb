"""The notebook client the suite (and tools/time_course.py) executes chapters with.

nbclient waits for a cell's reply with one ``get_msg(timeout=<the cell's limit>)`` on the
kernel's shell channel, and for its outputs with ``get_msg(timeout=None)`` on iopub.
pyzmq's asyncio poll can miss the wake-up of a message that has arrived (nbclient issue
#312, "when cell contains ipywidget, execute cell will sometimes blocks"); the poll then
returns only when its timeout fires, and, since it polls the socket once more at that
moment, hands over the waiting message as if nothing had happened. A chapter then stands
still, its kernel idle, for exactly the cell timeout, and goes on: chapter 05 did so
for 300 s after its widget cell in 3 of 5 runs beside a second pytest worker. Waiting in
short slices bounds what a missed wake-up costs to one slice; a wait that ends with no
message still raises ``queue.Empty`` at the caller's deadline, so a hung cell is still
reported at its limit.
"""

from __future__ import annotations

import inspect
import time
from queue import Empty

from nbclient import NotebookClient
from nbclient.util import run_sync

#: Longest single wait on a kernel channel [s]: what one missed wake-up can cost.
SLICE_S = 0.25


def wait_in_slices(channel, slice_s: float = SLICE_S) -> None:
    """Make ``channel.get_msg(timeout)`` poll in waits of at most ``slice_s`` seconds.

    Parameters
    ----------
    channel : jupyter_client channel
        An asynchronous kernel-client channel (``kc.shell_channel``, ``kc.iopub_channel``);
        its ``get_msg`` is replaced on the instance.
    slice_s : float
        Longest single poll [s].
    """
    get = channel.get_msg

    async def get_msg(timeout: float | None = None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else deadline - time.monotonic()
            try:
                msg = get(timeout=slice_s if left is None else max(0.0, min(slice_s, left)))
                return await msg if inspect.isawaitable(msg) else msg
            except Empty:
                if left is not None and left <= slice_s:
                    raise

    channel.get_msg = get_msg


class CourseNotebookClient(NotebookClient):
    """``nbclient.NotebookClient`` whose waits on the kernel's shell and iopub channels
    are sliced (`wait_in_slices`)."""

    async def async_start_new_kernel_client(self):
        kc = await super().async_start_new_kernel_client()
        wait_in_slices(kc.shell_channel)
        wait_in_slices(kc.iopub_channel)
        return kc

    # nbclient binds the blocking form to its own coroutine: bind it to this one.
    start_new_kernel_client = run_sync(async_start_new_kernel_client)
