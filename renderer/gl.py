"""Headless OpenGL: platform choice (EGL default, OSMesa fallback), the start-up check and one
pyrender ``OffscreenRenderer`` per (width, height) per process.

``PYOPENGL_PLATFORM`` must be set before pyrender (or PyOpenGL) is first imported, so every module
of the renderer imports pyrender through :func:`pyrender_module`. Under EGL, deleting one of several
renderers breaks the others, so renderers are created once and kept for the life of the process.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from pathlib import Path
from types import ModuleType

from motion.errors import GaitwebError

PLATFORMS = ("egl", "osmesa")
INSTALL_HINT = {
    "egl": "apt-get install libegl1 libgl1 libegl-mesa0 libgbm1 (Mesa EGL), or set GAITWEB_GL=osmesa",
    "osmesa": "apt-get install libosmesa6 libgl1, or set GAITWEB_GL=egl",
}


class OpenGLUnavailableError(GaitwebError):
    """Headless OpenGL cannot render here; the message says what to install."""


def platform() -> str:
    """The GL platform in use: ``GAITWEB_GL`` (egl|osmesa), else an already set ``PYOPENGL_PLATFORM``, else egl."""
    chosen = os.environ.get("GAITWEB_GL") or os.environ.get("PYOPENGL_PLATFORM") or "egl"
    chosen = chosen.strip().lower()
    if chosen not in PLATFORMS:
        raise OpenGLUnavailableError(f"GAITWEB_GL={chosen!r} is not one of {', '.join(PLATFORMS)}")
    return chosen


_pyrender: ModuleType | None = None
_renderers: dict[tuple[int, int], SharedRenderer] = {}


def pyrender_module() -> ModuleType:
    """Import pyrender on the chosen platform (once per process)."""
    global _pyrender
    if _pyrender is None:
        chosen = platform()
        already = os.environ.get("PYOPENGL_PLATFORM")
        if already and already != chosen and "OpenGL" in sys.modules:
            raise OpenGLUnavailableError(
                f"PyOpenGL was already imported for platform {already!r}; set GAITWEB_GL before starting")
        os.environ["PYOPENGL_PLATFORM"] = chosen
        try:
            import pyrender
        except Exception as err:  # missing system libraries surface as ImportError or OSError
            raise OpenGLUnavailableError(
                f"cannot load OpenGL for {chosen}: {err}; install: {INSTALL_HINT[chosen]}") from err
        _pyrender = pyrender
    return _pyrender


SHADER_DIR = Path(__file__).parent / "shaders"

def ordered_scene(**kwargs):
    """A ``pyrender.Scene`` (same arguments) that hands its mesh and light nodes to the renderer in the order
    they were added. pyrender keeps them in sets, which iterate in the order of the nodes' ids (memory
    addresses, different in every process): the lights' order in the shader changes the rounding of their
    sum, and meshes at equal camera distance or depth are drawn in a different order, so the same scene
    rendered in two processes differed in a few pixels a frame. After H.264 and the pose model that was
    enough to change a captured walk from 9 of 9 gait cycles to 3 (tests/test_capture_video.py)."""
    return _ordered_scene_class()(**kwargs)


@functools.cache
def _ordered_scene_class() -> type:
    """The scene class of :func:`ordered_scene`, made once pyrender is imported (it is imported lazily)."""
    pyrender = pyrender_module()

    class OrderedScene(pyrender.Scene):
        def __init__(self, *args, **kw):
            self._added: dict = {}
            self._next_index = 0
            super().__init__(*args, **kw)

        def add_node(self, node, parent_node=None):
            if node not in self._added:
                self._added[node] = self._next_index
                self._next_index += 1
            return super().add_node(node, parent_node)

        def remove_node(self, node):
            super().remove_node(node)
            for gone in [n for n in self._added if n not in self.nodes]:
                del self._added[gone]

        def _in_order(self, nodes) -> list:
            return sorted(nodes, key=lambda n: self._added.get(n, -1))

        @property
        def mesh_nodes(self) -> list:
            return self._in_order(super().mesh_nodes)

        @property
        def light_nodes(self) -> list:
            return self._in_order(super().light_nodes)

    return OrderedScene


class SharedRenderer:
    """The process's ``OffscreenRenderer`` for one frame size, safe to use from several threads.

    A GL context is current in one thread at a time (EGL answers EGL_BAD_ACCESS otherwise, e.g. when a
    study's render job ran in a worker thread and the main thread renders next), so renders are
    serialized by a lock and the context is released after each one.
    """

    def __init__(self, renderer):
        self._renderer = renderer
        self._lock = threading.Lock()

    def render(self, scene, *args, **kwargs):
        with self._lock:
            try:
                return self._renderer.render(scene, *args, **kwargs)
            finally:
                self.release()

    def release(self) -> None:
        """Leave the context current in no thread (pyrender's EGL ``make_uncurrent`` does nothing)."""
        gl_platform = self._renderer._platform
        display = getattr(gl_platform, "_egl_display", None)
        if display is None:
            gl_platform.make_uncurrent()
            return
        from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglMakeCurrent

        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)


def offscreen_renderer(width: int, height: int) -> SharedRenderer:
    """The process's renderer for this frame size, created on first use and never deleted. Its mesh
    program is gaitweb's per-vertex soft diffuse shader (renderer/shaders): pyrender's per-pixel PBR made
    llvmpipe fragment-bound (about 20 fps at 640×360, over 2× faster with per-vertex lighting)."""
    key = (int(width), int(height))
    if key not in _renderers:
        pyrender = pyrender_module()
        try:
            renderer = pyrender.OffscreenRenderer(*key)
            renderer._renderer._program_cache = pyrender.shader_program.ShaderProgramCache(shader_dir=str(SHADER_DIR))
            _renderers[key] = SharedRenderer(renderer)
            _renderers[key].release()
        except Exception as err:
            chosen = platform()
            raise OpenGLUnavailableError(
                f"headless OpenGL ({chosen}) failed to start: {type(err).__name__}: {err}; "
                f"install: {INSTALL_HINT[chosen]}") from err
    return _renderers[key]


def check_gl(width: int = 64, height: int = 48) -> dict:
    """Render one lit cube and verify the pixels; returns platform and GL strings, or raises
    :class:`OpenGLUnavailableError` saying what to install."""
    import numpy as np
    import trimesh

    pyrender = pyrender_module()
    renderer = offscreen_renderer(width, height)
    scene = ordered_scene(bg_color=[0.0, 0.0, 0.0, 1.0], ambient_light=[0.2, 0.2, 0.2])
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0, 0.2, 0.2, 1.0])
    scene.add(pyrender.Mesh.from_trimesh(trimesh.creation.box((1.0, 1.0, 1.0)), material=material))
    pose = np.eye(4)
    pose[2, 3] = 3.0
    scene.add(pyrender.PerspectiveCamera(yfov=0.8, aspectRatio=width / height), pose=pose)
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=pose)
    try:
        color, _ = renderer.render(scene)
    except Exception as err:
        raise OpenGLUnavailableError(
            f"headless OpenGL ({platform()}) could not render: {err}; install: {INSTALL_HINT[platform()]}") from err
    centre = color[height // 2, width // 2].astype(int)
    if not (centre[0] > 100 and centre[0] > centre[1] + 40):
        raise OpenGLUnavailableError(
            f"headless OpenGL ({platform()}) rendered wrong pixels {centre.tolist()}; "
            f"install: {INSTALL_HINT[platform()]}")
    from OpenGL import GL

    def text(name: int) -> str:
        value = GL.glGetString(name)
        return value.decode() if value else "?"

    return {"platform": platform(), "vendor": text(GL.GL_VENDOR), "renderer": text(GL.GL_RENDERER),
            "version": text(GL.GL_VERSION), "pyrender": getattr(pyrender, "__version__", "?")}
