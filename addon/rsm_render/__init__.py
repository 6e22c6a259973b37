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


# The C extension's file name stem; its suffix names the Python it was built for.
_CORE_STEM = "_core"


class CoreError(ImportError):
    """The C core is missing, built for another Python, or does not load; the message says
    which and how to fix it."""


def _python_tag(suffix):
    """'.cpython-311-x86_64-linux-gnu.so' -> 'cpython-311-x86_64-linux-gnu' ('' for '.so')."""
    parts = suffix.split(".")
    return parts[1] if len(parts) > 2 else ""


def core_problem(package_dir=None, suffixes=None, cache_tag=None):
    """Why the C core cannot load in this Python, as a message for the user, or None.

    Checks the file before importing it: a core built for another Python (its ABI tag, e.g.
    cpython-310, is not one this interpreter loads) fails with an unhelpful ImportError or
    not at all when imported, so it is named first. Needs no bpy (tested from plain Python).
    package_dir, suffixes (importlib's EXTENSION_SUFFIXES) and cache_tag
    (sys.implementation.cache_tag) default to this add-on and this interpreter.
    """
    import importlib.machinery
    import os
    import sys

    package_dir = package_dir or os.path.dirname(os.path.abspath(__file__))
    suffixes = list(importlib.machinery.EXTENSION_SUFFIXES if suffixes is None else suffixes)
    cache_tag = cache_tag or sys.implementation.cache_tag
    here = (f"this Blender's Python is {sys.version.split()[0]} ({cache_tag}, "
            f"extension suffix {suffixes[0] if suffixes else '?'})")
    cores = sorted(name for name in os.listdir(package_dir)
                   if name.startswith(_CORE_STEM + ".") and name.endswith((".so", ".pyd")))
    if not cores:
        return (f"RSM Render: the C core ({_CORE_STEM}*.so) is missing from {package_dir}. "
                "Install the zip made by 'python tools/build_zip.py' (it has the core inside), "
                "or build the core with 'cmake -S <checkout> -B <checkout>/build && "
                "cmake --build <checkout>/build -j2'.")
    loadable = [name for name in cores if any(name == _CORE_STEM + s for s in suffixes)]
    if not loadable:
        built = ", ".join(f"{name} ({_python_tag(name[len(_CORE_STEM):]) or 'untagged'})"
                          for name in cores)
        return (f"RSM Render: the C core was built for another Python: {built}; {here}. "
                "Rebuild the core with this Blender's Python (cmake -DPython3_EXECUTABLE=...) "
                "or install the add-on zip made for this Blender.")
    return None


def _import_core():
    """Check and import the core, turning any failure into one CoreError with a clear message."""
    import sys

    problem = core_problem()
    if problem is not None:
        raise CoreError(problem)
    try:
        from . import core  # noqa: F401 (imported to check it loads)
    except ImportError as error:
        if error.name and not error.name.endswith(_CORE_STEM):  # e.g. numpy, not the core
            raise CoreError(
                f"RSM Render needs the Python module '{error.name}', which this Blender's "
                f"Python ({sys.executable}, {sys.version.split()[0]}) cannot import: {error}"
            ) from None
        raise CoreError(
            f"RSM Render: the C core is built for this Python but does not load ({error}). "
            "Rebuild it with 'cmake --build <checkout>/build -j2' or reinstall the add-on zip."
        ) from None


def register():
    import atexit
    import importlib

    import bpy

    global _exit_hook
    if _registered:  # a second register() without unregister(): start from a clean state
        unregister()
    # Before anything is registered: a core that cannot load leaves Blender as it was. The
    # error's message is what Blender shows (4.x reports str(error); 3.x the short traceback).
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
