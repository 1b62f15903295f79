"""pybullet, imported and connected without its chatter.

pybullet prints its build time on import and ``argv[0]=`` on every connect, at
C level (file descriptors 1 and 2), which would break dpkit's one-line error
messages and JSON outputs. Both are silenced here.
"""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def quiet_fds():
    """Silence C-level writes to stdout and stderr inside the block."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [devnull]:
            os.close(fd)


with quiet_fds():
    import pybullet as p  # noqa: E402
    import pybullet_data  # noqa: E402
    from pybullet_utils import bullet_client  # noqa: E402


def connect(mode: int | None = None, options: str = ""):
    """A new BulletClient (DIRECT unless ``mode`` says GUI)."""
    with quiet_fds():
        client = bullet_client.BulletClient(p.DIRECT if mode is None else mode, options=options)
    client.setAdditionalSearchPath(pybullet_data.getDataPath())
    return client


__all__ = ["p", "pybullet_data", "connect", "quiet_fds"]
