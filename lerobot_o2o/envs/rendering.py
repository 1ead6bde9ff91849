"""MuJoCo renderers that share one GL context per process.

``mujoco.Renderer`` makes a GL context of its own, and the first MuJoCo render context made in a fresh GL
context costs ~0.6–0.9 s with Mesa's software GL against ~0.25 s for each further one in the same GL
context (``benchmarks/env_throughput.py --part renderers``). A process renders many envs (an evaluation
keeps one env per episode: 20), so every renderer of a process is made in one GL context; each keeps its
own render context and offscreen buffer, and draws the same pixels as a ``mujoco.Renderer``
(tests/test_envs.py).

The context is made at the first render, so a process that forks before rendering hands none to its
children, and a forked child makes its own. It is freed at exit, after the renderers made in it.
"""

from __future__ import annotations

import atexit
import os
import threading
import weakref

import mujoco
from mujoco.rendering.classic import gl_context

_context: tuple[int, object] | None = None  # (pid, GLContext) of this process
_renderers: weakref.WeakSet[SharedContextRenderer] = weakref.WeakSet()
_making = threading.Lock()  # mujoco.Renderer's GL-context factory is swapped while one is made


def _process_context():
    global _context
    if _context is None or _context[0] != os.getpid():
        _context = (os.getpid(), gl_context.GLContext(1, 1))  # (renders go to each renderer's own buffer)
        atexit.register(_free_at_exit, os.getpid())
    return _context[1]


def _free_at_exit(pid: int) -> None:
    global _context
    if _context is None or _context[0] != pid or os.getpid() != pid:
        return  # a forked child's copy of its parent's context: the parent frees it
    for renderer in list(_renderers):
        renderer.close()  # (a renderer's own finalizer may come later: closing twice is a no-op)
    _context[1].free()
    _context = None


class SharedContextRenderer(mujoco.Renderer):
    """A ``mujoco.Renderer`` in this process's shared GL context (same calls, same pixels)."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        self._pid = os.getpid()
        with _making:
            context = _process_context()
            own = gl_context.GLContext
            gl_context.GLContext = lambda width, height: context  # what mujoco.Renderer makes its own with
            try:
                super().__init__(model, height, width)
            finally:
                gl_context.GLContext = own
        _renderers.add(self)

    def render(self, *, out=None):
        # Every renderer's offscreen buffer lives in the one GL context: bind this one's first.
        self._gl_context.make_current()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._mjr_context)
        return super().render(out=out)

    def close(self) -> None:
        if getattr(self, "_pid", None) != os.getpid():
            return  # a forked child's copy: its GL objects are the parent's to free
        if self._mjr_context is not None and self._gl_context is not None:
            self._gl_context.make_current()  # its GL objects are deleted in the context they live in
        self._gl_context = None  # shared: never freed with one renderer
        super().close()
