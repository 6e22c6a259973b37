"""RSM Render: a Blender render engine with direct light and one bounce of indirect light from
reflective shadow maps, computed by a native C core.

This file must stay importable without bpy: tests and benchmarks import ``rsm_render.core``
from plain Python, which runs this file first. Everything that touches Blender is imported
inside register()/unregister().
"""

bl_info = {
    "name": "RSM Render",
    "author": "rsm-render developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Properties > Render > Render Engine > RSM",
    "description": "Direct light plus one bounce of indirect light from reflective shadow maps",
    "category": "Render",
}

# Submodule names in registration order; unregistered in reverse.
_SUBMODULES = ("props", "engine", "ui")
_registered = []
_exit_hook = False


def _import_core():
    """Import the core, turning a missing or broken C extension into one clear message."""
    try:
        from . import core  # noqa: F401 (imported to check it loads)
    except ImportError as error:
        raise ImportError(
            "RSM Render: the C core (rsm_render/_core) is not built or cannot be loaded "
            f"({error}). Build it with 'cmake -S <checkout> -B <checkout>/build && "
            "cmake --build <checkout>/build -j2', which places _core*.so into "
            "addon/rsm_render/.") from error


def register():
    import atexit
    import importlib

    import bpy

    global _exit_hook
    if _registered:  # a second register() without unregister(): start from a clean state
        unregister()
    _import_core()
    if not bpy.app.binary_path and not _exit_hook:
        # Blender as a Python module (bpy 4.5) hangs at interpreter exit while Python panels
        # are still registered, so unregister before it shuts down. Not in the Blender program,
        # which frees its window manager before Python's exit handlers run.
        atexit.register(unregister)
        _exit_hook = True
    try:
        for name in _SUBMODULES:
            module = importlib.import_module(f"{__name__}.{name}")
            module.register()
            _registered.append(module)
    except Exception:
        unregister()  # leave Blender as it was, not half registered
        raise


def unregister():
    while _registered:
        _registered.pop().unregister()
