"""Papermill's command line with the kernel on the IPC transport: ``python -m flatfoot.execute <papermill args>``.

``make`` runs two notebooks at a time. Over TCP, jupyter_client chooses a kernel's five ports by binding sockets to
port 0 and closing them, and the kernel binds those ports a moment later; two kernels started at the same moment
can therefore be given the same port. Seen once, in a fresh clone's book at ``c5da472`` (AMD, chapters 0 and 2
started together when chapter 1 ended): chapter 0's kernel got messages that were not Jupyter's on its control
port ("DELIM not in msg_list" in the stderr of every cell), most likely the other kernel's heartbeat pings, and
the build stopped there. Over IPC each channel is a socket file; here they lie in a folder of this process's own,
so no two kernels can share one. The folder is removed afterwards (jupyter_client removes the socket files).
"""

from __future__ import annotations

import functools
import os
import shutil
import sys
import tempfile

from traitlets.config import Config


def ipc_config(folder: str) -> Config:
    """Kernel managers on the IPC transport, their socket files ``<folder>/kernel-1`` … in ``folder``."""
    return Config({"KernelManager": {"transport": "ipc", "ip": os.path.join(folder, "kernel")}})


def main(argv: list[str] | None = None) -> None:
    """Run papermill's command line on ``argv`` (default: this process's arguments) with :func:`ipc_config`."""
    import papermill.cli  # noqa: PLC0415
    import papermill.execute  # noqa: PLC0415

    folder = tempfile.mkdtemp(prefix="flatfoot-kernel-")
    # papermill's command line hands everything it parsed to execute_notebook, whose extra keywords reach nbclient's
    # NotebookClient; its ``config`` configures the kernel manager it creates
    papermill.cli.execute_notebook = functools.partial(papermill.execute.execute_notebook, config=ipc_config(folder))
    try:
        papermill.cli.papermill.main(args=sys.argv[1:] if argv is None else argv, prog_name="papermill")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
