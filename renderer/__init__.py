"""Renderer: avatars (parametric default figure, rigged .glb), retargeting, offscreen pyrender scenes,
single-view clips and side-by-side pair videos, content-addressed render jobs (see docs/renderer.md).

Imports only ``motion``. pyrender is imported lazily through :mod:`renderer.gl`, which chooses the GL
platform first, so importing this package needs no OpenGL.
"""
