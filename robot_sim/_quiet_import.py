"""Import pybullet without its C-level build banner (it would clutter one-line errors and --json runs)."""
from __future__ import annotations

import ctypes
import os
import sys


def import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no usable fds (embedded interpreters): the banner is harmless there
        import pybullet  # noqa: F401
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    try:
        import pybullet  # noqa: F401
    finally:
        ctypes.CDLL(None).fflush(None)  # anything still in C's stdio buffers goes to /dev/null too
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [devnull]:
            os.close(fd)
