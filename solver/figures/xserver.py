"""A private X server for off-screen rendering.

Debian's VTK renders off screen only through X: :func:`display` starts a private Xvfb
(``pyvista.start_xvfb`` leaves orphans and ``xvfb-run`` needs xauth) and stops it at exit;
:func:`offscreen` gives the caller back its ``$DISPLAY`` and ``pyvista.OFF_SCREEN``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

__all__ = ["display", "offscreen", "show_in_notebook"]

_xvfb: subprocess.Popen | None = None


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Ask Linux to SIGTERM the child when this process dies, even by SIGKILL."""
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _stop_xvfb() -> None:
    global _xvfb
    if _xvfb is not None and _xvfb.poll() is None:
        _xvfb.terminate()
        try:
            _xvfb.wait(timeout=5)
        except subprocess.TimeoutExpired:
            _xvfb.kill()
            _xvfb.wait()
    _xvfb = None


def display() -> str:
    """A usable X display for off-screen rendering: $DISPLAY if it answers, else our own Xvfb."""
    global _xvfb
    current = os.environ.get("DISPLAY", "")
    if _xvfb is not None and _xvfb.poll() is None:
        os.environ["DISPLAY"] = _xvfb.args[1]  # ours again (offscreen() restores the caller's)
        return _xvfb.args[1]
    if current.startswith(":") and Path(f"/tmp/.X11-unix/X{current[1:].split('.')[0]}").exists():
        return current
    for n in range(90, 400):
        if Path(f"/tmp/.X{n}-lock").exists() or Path(f"/tmp/.X11-unix/X{n}").exists():
            continue
        proc = subprocess.Popen(
            ["Xvfb", f":{n}", "-screen", "0", "1600x1200x24", "-nolisten", "tcp"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=_die_with_parent,
        )
        deadline = time.monotonic() + 10.0
        while proc.poll() is None and time.monotonic() < deadline:
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                _xvfb = proc
                atexit.register(_stop_xvfb)
                os.environ["DISPLAY"] = f":{n}"
                return os.environ["DISPLAY"]
            time.sleep(0.05)
        if proc.poll() is None:  # never came up: give up on this number
            proc.kill()
            proc.wait()
    raise RuntimeError("no X display for off-screen rendering: Xvfb did not start")


@contextlib.contextmanager
def offscreen() -> Iterator[None]:
    """Draw inside this block: ``$DISPLAY`` and ``pyvista.OFF_SCREEN`` are the caller's again
    afterwards (the pictures use a private display and off-screen plotters)."""
    import pyvista

    saved = os.environ.get("DISPLAY"), pyvista.OFF_SCREEN
    try:
        yield
    finally:
        if saved[0] is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = saved[0]
        pyvista.OFF_SCREEN = saved[1]


def show_in_notebook(*pictures) -> None:
    """Show PNGs where this runs as a notebook (the documentation's build runs the demos so),
    on rank 0; as a script, do nothing (the pictures are written already).

    Args:
        pictures: paths of PNG files.
    """
    try:
        from IPython import get_ipython
        from IPython.display import Image, display
    except ImportError:
        return
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0 and get_ipython() is not None:
        for picture in pictures:
            display(Image(filename=str(picture)))
