"""Build the installable add-on zip, with the compiled C core inside, into dist/.

    python tools/build_zip.py [--python /usr/bin/python3] [--build-dir build] [--no-build]
                              [--output dist/NAME.zip]
    cmake --build build --target addon_zip          (the same, through CMake)

The zip holds one folder, ``rsm_render/``, with the add-on's Python files, its
``blender_manifest.toml``, the core ``_core.<python tag>.so`` built for ``--python`` (by
default this interpreter) and, beside the core under their sonames, the shared libraries it
links that are not part of every Linux system (Embree's libembree3.so.3 and, through it, TBB's
libtbb.so.12; not glibc, libstdc++ or libgcc_s), with their copyright files in
``rsm_render/licenses/``. The core's DT_RPATH is ``$ORIGIN``, which the loader also searches for
the libraries its dependencies need, so the bundled copies are the ones loaded unless the
process has one of that soname loaded already (Debian's Blender 3.4 links both itself; the
``bpy`` module of 4.5 brings its own libtbb.so.12): then the loader reuses that one. It
installs both ways:
- as a legacy add-on (Blender 3.x and 4.x): Preferences > Add-ons > Install from Disk, or
  ``bpy.ops.preferences.addon_install(filepath=ZIP)``;
- as an extension (Blender 4.2+): Preferences > Get Extensions > Install from Disk, or
  ``bpy.ops.extensions.package_install_files(filepath=ZIP, repo='user_default')``.

Before writing, it checks that the core imports in ``--python``, that bl_info and the
manifest agree on the version, and that every library a bundled one needs is either bundled or
a system one. The zip is reproducible: entries sorted, fixed timestamps.
Prints the zip's path on its last line.
"""

import argparse
import ast
import os
import re
import struct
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
# Libraries every Linux Blender runs with (glibc, the C++ and GCC runtimes, the loader): never
# bundled. Any other library the core needs, directly or through another, goes into the zip.
SYSTEM_LIBRARIES = re.compile(
    r"(linux-vdso|linux-gate|ld-linux(-x86-64)?|libc|libm|libmvec|libpthread|libdl|librt|"
    r"libutil|libresolv|libanl|libnsl|libstdc\+\+|libgcc_s)\.so(\.\d+)*")
LICENSES = "licenses"


class BuildError(Exception):
    pass


# ----------------------------------------------------------------------------- ELF

def elf_dynamic(path):
    """{'needed': [...], 'soname': str or None, 'rpath': ..., 'runpath': ..., 'versions': [...]}
    from the dynamic section of a 64-bit little-endian ELF file (what readelf -d shows); the
    versions are the GLIBC_/GLIBCXX_/CXXABI_ names in its dynamic string table (the symbol
    versions it needs or defines)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise BuildError(f"{path} is not a 64-bit little-endian ELF file")
    phoff, = struct.unpack_from("<Q", data, 0x20)
    phentsize, phnum = struct.unpack_from("<HH", data, 0x36)
    loads, dynamic = [], None
    for i in range(phnum):
        p_type, _, p_offset, p_vaddr, _, p_filesz, _, _ = struct.unpack_from(
            "<IIQQQQQQ", data, phoff + i * phentsize)
        if p_type == 1:  # PT_LOAD
            loads.append((p_vaddr, p_offset, p_filesz))
        elif p_type == 2:  # PT_DYNAMIC
            dynamic = (p_offset, p_filesz)
    if dynamic is None:
        raise BuildError(f"{path} has no dynamic section")
    entries = []
    for off in range(dynamic[0], dynamic[0] + dynamic[1], 16):
        tag, value = struct.unpack_from("<qQ", data, off)
        if tag == 0:  # DT_NULL
            break
        entries.append((tag, value))
    tags = dict((t, v) for t, v in entries if t in (5, 10))  # DT_STRTAB, DT_STRSZ
    strtab = next((off + tags[5] - vaddr for vaddr, off, size in loads
                   if vaddr <= tags[5] < vaddr + size), None)
    if strtab is None:
        raise BuildError(f"{path}: its string table is in no loaded segment")
    table = data[strtab:strtab + tags.get(10, len(data) - strtab)]

    def string(offset):
        return table[offset:table.index(b"\0", offset)].decode()

    out = {"needed": [], "soname": None, "rpath": None, "runpath": None}
    for tag, value in entries:
        if tag == 1:
            out["needed"].append(string(value))
        elif tag in (14, 15, 29):  # DT_SONAME, DT_RPATH, DT_RUNPATH
            out[{14: "soname", 15: "rpath", 29: "runpath"}[tag]] = string(value)
    out["versions"] = sorted(set(m.decode() for m in re.findall(
        rb"(?:GLIBC|GLIBCXX|CXXABI)_\d+(?:\.\d+)*", table)))
    return out


def newest_version(names, prefix):
    """The newest of the symbol versions `prefix`_X.Y.Z in `names`, or None."""
    found = [tuple(int(x) for x in n[len(prefix) + 1:].split("."))
             for n in names if n.startswith(prefix + "_")]
    return ".".join(map(str, max(found))) if found else None


def is_system_library(name):
    return SYSTEM_LIBRARIES.fullmatch(name) is not None


def resolve_libraries(core):
    """{soname: path} of every library the core loads, directly or through others, as the
    loader finds them here (ldd). A library it does not find is an error."""
    run = subprocess.run(["ldd", core], capture_output=True, text=True)
    if run.returncode != 0:
        raise BuildError(f"ldd {core} failed:\n{run.stdout}{run.stderr}")
    found = {}
    for line in run.stdout.splitlines():
        m = re.match(r"\s*(\S+) => (.*?)(?: \(0x[0-9a-f]+\))?$", line)
        if not m:
            continue  # the vdso and the loader itself, without '=>'
        name, where = m.groups()
        if where == "not found":
            raise BuildError(f"the core needs {name}, which the loader does not find here")
        found[name] = where
    return found


def bundled_libraries(core):
    """[(path on disk, soname)] of the libraries to put beside the core: the closure of its
    DT_NEEDED entries without the system ones, each the real file (not the symlink) that the
    loader resolves the soname to, checked to carry that soname."""
    resolved = resolve_libraries(core)
    bundle, todo, seen = {}, list(elf_dynamic(core)["needed"]), set()
    while todo:
        name = todo.pop(0)
        if name in seen or is_system_library(name):
            continue
        seen.add(name)
        if name not in resolved:
            raise BuildError(f"{name} is needed but ldd of the core did not list it")
        path = os.path.realpath(resolved[name])
        dyn = elf_dynamic(path)
        if dyn["soname"] != name:
            raise BuildError(f"{path}, found for {name}, has the soname {dyn['soname']}")
        bundle[name] = path
        todo.extend(dyn["needed"])
    return sorted((path, name) for name, path in bundle.items())


def license_files(libraries):
    """[(path, name in the zip)] of the Debian copyright file of each bundled library's package
    (dpkg -S), when there is one: Embree and TBB are Apache-2.0, which asks for their notice."""
    out = []
    for path, soname in libraries:
        run = subprocess.run(["dpkg", "-S", path], capture_output=True, text=True)
        if run.returncode != 0:
            continue  # not from a Debian package: nothing known to add
        package = run.stdout.split(":")[0]
        copyright = os.path.join("/usr/share/doc", package, "copyright")
        if os.path.exists(copyright):
            out.append((copyright, f"{PACKAGE}/{LICENSES}/{soname}.copyright"))
    return out


# ----------------------------------------------------------------------------- the zip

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
    stray = [arc for _, arc in files if arc.startswith(f"{PACKAGE}/{LICENSES}/")
             or re.fullmatch(rf"{PACKAGE}/lib[^/]*\.so(\.\d+)*", arc)]
    if stray:
        raise BuildError(f"{ADDON} holds files the zip makes itself: {stray}")
    core_path = os.path.join(ADDON, core_name)
    libraries = bundled_libraries(core_path)
    names = {name for _, name in libraries}
    versions = set(elf_dynamic(core_path)["versions"])
    for path, name in libraries:
        dyn = elf_dynamic(path)
        versions |= set(dyn["versions"])
        missing = [n for n in dyn["needed"] if n not in names and not is_system_library(n)]
        if missing:
            raise BuildError(f"{name} needs {missing}, which are not bundled")
    files = sorted(files + [(path, f"{PACKAGE}/{name}") for path, name in libraries]
                   + license_files(libraries), key=lambda f: f[1])
    write_zip(output, files)
    print(f"{len(files)} files, core {core_name} (Python {py_version})")
    print("bundled: " + (", ".join(f"{name} ({path}, {os.path.getsize(path) / 2**20:.1f} MiB)"
                                   for path, name in libraries) or "nothing"))
    print(f"they and the core need glibc >= {newest_version(versions, 'GLIBC')}, libstdc++ "
          f"with GLIBCXX >= {newest_version(versions, 'GLIBCXX')}")
    print(os.path.abspath(output))


if __name__ == "__main__":
    try:
        main()
    except (BuildError, subprocess.CalledProcessError) as error:
        print(f"build_zip: {error}", file=sys.stderr)
        sys.exit(1)
