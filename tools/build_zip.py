"""Build the installable add-on zip, with the compiled C core inside, into dist/.

    python tools/build_zip.py [--python /usr/bin/python3] [--build-dir build] [--no-build]
                              [--output dist/NAME.zip]
    cmake --build build --target addon_zip          (the same, through CMake)

The zip holds one folder, ``rsm_render/``, with the add-on's Python files, its
``blender_manifest.toml`` and the core ``_core.<python tag>.so`` built for ``--python`` (by
default this interpreter). It installs both ways:
- as a legacy add-on (Blender 3.x and 4.x): Preferences > Add-ons > Install from Disk, or
  ``bpy.ops.preferences.addon_install(filepath=ZIP)``;
- as an extension (Blender 4.2+): Preferences > Get Extensions > Install from Disk, or
  ``bpy.ops.extensions.package_install_files(filepath=ZIP, repo='user_default')``.

Before writing, it checks that the core imports in ``--python`` and that bl_info and the
manifest agree on the version. The zip is reproducible: entries sorted, fixed timestamps.
Prints the zip's path on its last line.
"""

import argparse
import ast
import os
import re
import subprocess
import sys
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON = os.path.join(REPO, "addon", "rsm_render")
PACKAGE = "rsm_render"
# What never goes into the zip (the manifest's [build] paths_exclude_pattern says the same for
# Blender's own 'extension build').
EXCLUDED_DIRS = {"__pycache__", ".git"}
EXCLUDED_SUFFIXES = (".pyc", ".blend1")
ZIP_DATE = (2024, 1, 1, 0, 0, 0)  # fixed, so that the same sources give the same zip bytes


class BuildError(Exception):
    pass


def python_facts(python):
    """(EXT_SUFFIX, cache_tag, platform tag, version) of a Python interpreter."""
    code = ("import sys, sysconfig; print(sysconfig.get_config_var('EXT_SUFFIX')); "
            "print(sys.implementation.cache_tag); print(sysconfig.get_platform()); "
            "print('%d.%d' % sys.version_info[:2])")
    out = subprocess.run([python, "-c", code], capture_output=True, text=True, check=True)
    suffix, tag, platform, version = out.stdout.split()
    return suffix, tag, platform, version


def manifest_version(path):
    """The version string of blender_manifest.toml (tomllib is in Python 3.11)."""
    import tomllib
    with open(path, "rb") as f:
        return tomllib.load(f)["version"]


def bl_info_version(path):
    """bl_info['version'] of __init__.py as 'X.Y.Z', read without importing it."""
    with open(path) as f:
        tree = ast.parse(f.read())
    for node in tree.body:
        if (isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "bl_info"
                                                  for t in node.targets)):
            info = ast.literal_eval(node.value)
            return ".".join(str(v) for v in info["version"])
    raise BuildError(f"{path} has no bl_info")


def build_core(build_dir, python):
    """Configure (if needed) and build the core's extension into addon/rsm_render/."""
    if not os.path.exists(os.path.join(build_dir, "CMakeCache.txt")):
        subprocess.run(["cmake", "-S", REPO, "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
                        f"-DPython3_EXECUTABLE={python}"], check=True)
    subprocess.run(["cmake", "--build", build_dir, "--target", "_core", "-j2"], check=True)


def check_core_imports(python, suffix):
    """The core in addon/ must import in the target Python (a core that does not load there
    would only fail when the user enables the add-on)."""
    # The extension alone (it needs no numpy, which the target Blender brings but the Python
    # that builds may lack).
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import rsm_render._core as c; "
            "print(c.__file__)")
    run = subprocess.run([python, "-c", code, os.path.dirname(ADDON)], capture_output=True,
                         text=True)
    if run.returncode != 0 or not run.stdout.strip().endswith(suffix):
        raise BuildError(f"the core does not import in {python}:\n{run.stderr[-2000:]}")


def addon_files(core_name):
    """(path on disk, name in the zip) of every file of the add-on that ships, sorted."""
    files = []
    for root, dirs, names in os.walk(ADDON):
        dirs[:] = sorted(d for d in dirs if d not in EXCLUDED_DIRS)
        for name in sorted(names):
            if name.endswith(EXCLUDED_SUFFIXES):
                continue
            if name.startswith("_core.") and name != core_name:
                continue  # a core built for another Python: not this zip's
            path = os.path.join(root, name)
            files.append((path, PACKAGE + "/" + os.path.relpath(path, ADDON).replace(os.sep, "/")))
    return files


def write_zip(output, files):
    os.makedirs(os.path.dirname(os.path.abspath(output)), exist_ok=True)
    tmp = output + ".tmp"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for path, arcname in files:
            info = zipfile.ZipInfo(arcname, ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (os.stat(path).st_mode & 0o777 | 0o100000) << 16
            with open(path, "rb") as f:
                z.writestr(info, f.read())
    os.replace(tmp, output)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--python", default=sys.executable,
                   help="the Python the core is built for: the one of the target Blender "
                        "(default: this interpreter)")
    p.add_argument("--build-dir", default=os.path.join(REPO, "build"))
    p.add_argument("--no-build", action="store_true", help="package the core as it is built")
    p.add_argument("--output", help="zip path (default dist/rsm_render-VERSION-TAG-PLATFORM.zip)")
    a = p.parse_args(argv)

    version = manifest_version(os.path.join(ADDON, "blender_manifest.toml"))
    info_version = bl_info_version(os.path.join(ADDON, "__init__.py"))
    if version != info_version:
        raise BuildError(f"blender_manifest.toml has version {version}, bl_info {info_version}")
    suffix, tag, platform, py_version = python_facts(a.python)
    if not a.no_build:
        build_core(a.build_dir, a.python)
    core_name = "_core" + suffix
    if not os.path.exists(os.path.join(ADDON, core_name)):
        raise BuildError(f"{core_name} is not in {ADDON}: build the core for Python "
                         f"{py_version} first (without --no-build this script does)")
    check_core_imports(a.python, suffix)
    platform_tag = re.sub(r"^linux-x86_64$", "linux-x64", platform)
    output = a.output or os.path.join(
        REPO, "dist", f"{PACKAGE}-{version}-{tag.replace('cpython-', 'cp')}-{platform_tag}.zip")
    files = addon_files(core_name)
    write_zip(output, files)
    print(f"{len(files)} files, core {core_name} (Python {py_version})")
    print(os.path.abspath(output))


if __name__ == "__main__":
    try:
        main()
    except (BuildError, subprocess.CalledProcessError) as error:
        print(f"build_zip: {error}", file=sys.stderr)
        sys.exit(1)
