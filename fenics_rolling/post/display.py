"""A display for VTK where its build can draw only on an X server.

PyPI's VTK wheels (Debian 12's venv) render off-screen through EGL or OSMesa and need no
display. Debian 13's ``python3-vtk9`` is built for X alone: with no ``DISPLAY`` it aborts the
process ("bad X server connection"). For that build, ``ensure_display`` starts a private,
headless X server (``Xvfb``, Debian's ``xvfb``, which ``make setup`` installs there) once per
process, sets ``DISPLAY`` for this process and its children (the drawing child of
``pictures._draw``), and stops it at exit.

The check is on the feature, not the release: a build with an EGL or OSMesa render window
draws off-screen by itself.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess

#: Render-window classes that draw without an X server.
_HEADLESS_WINDOWS = ("vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow")


def needs_x_server() -> bool:
    """True if this VTK build renders on X only and no display is set."""
    if os.environ.get("DISPLAY"):
        return False
    from vtkmodules import vtkRenderingOpenGL2
    return not any(hasattr(vtkRenderingOpenGL2, name) for name in _HEADLESS_WINDOWS)


def ensure_display() -> None:
    """Make sure VTK can draw: start a private Xvfb where the build needs an X server."""
    if not needs_x_server():
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise RuntimeError("this VTK build draws on an X display only and none is set: install "
                           "Debian's xvfb (make setup does) or set DISPLAY")
    read, write = os.pipe()
    server = subprocess.Popen([xvfb, "-displayfd", str(write), "-screen", "0", "1600x1200x24",
                               "-nolisten", "tcp"], pass_fds=(write,),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()     # Xvfb writes its display number when it is ready
    if not number:
        server.kill()
        raise RuntimeError(f"{xvfb} did not start (exit status {server.wait()})")
    os.environ["DISPLAY"] = f":{number}"
    atexit.register(_stop, server)


def _stop(server: subprocess.Popen) -> None:
    server.terminate()
    try:
        server.wait(timeout=5)
    except subprocess.TimeoutExpired:
        server.kill()
