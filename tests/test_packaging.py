"""Packaging: the add-on zip (tools/build_zip.py) installs into a fresh Blender user config and
renders, as a legacy add-on in Blender 3.4 and 4.5 and as an extension in 4.5; the manifest
passes Blender's own validator; a core built for another Python is refused at register time
with a message that says so, and nothing of the engine is left registered.

The zip carries the shared libraries the core links that are not on every Linux system
(libembree3.so.3 and libtbb.so.12, beside the core under their sonames). Which file of each
soname a process loaded is read from its /proc/self/maps: one the process had loaded before the
add-on is reused (Debian's Blender 3.4 links both; bpy 4.5 brings its own libtbb.so.12), any
other must be the copy beside the installed core, even though the system has one too (the
core's DT_RPATH $ORIGIN comes first). A plain Python process, which loads neither, maps both
bundled copies and renders with them.

Each install is one Blender process whose user config, scripts and resources are a temporary
directory (BLENDER_USER_CONFIG/SCRIPTS/RESOURCES), so nothing of the checkout is on its path:
the module that renders is the one the zip installed (checked by its file path).
"""

import json
import os
import re
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest

import blender_harness as bh

REPO = bh.REPO
ADDON = os.path.join(REPO, "addon", "rsm_render")
BUILD_ZIP = os.path.join(REPO, "tools", "build_zip.py")
sys.path.insert(0, os.path.dirname(BUILD_ZIP))
import build_zip  # noqa: E402  (its ELF reader)

BUNDLED = ("libembree3.so.3", "libtbb.so.12")  # what the core links today, beside it in the zip
BPY_SCRIPTS = None  # the bpy module's scripts folder, found below when bpy is installed
RES = 64

# Runs inside Blender: install the zip, enable it, render scenes.build_plane_point at 64x64
# with the installed engine, save the pixels. Prints INSTALLED <module file>, MAPPED_BEFORE and
# MAPPED_AFTER <json list of the shared objects in /proc/self/maps> (before the install, after
# the render), RAYS <seconds of the ray tracer's build> <visibility rays traced> and exits 0,
# or prints ENABLE FAILED: <message> and what is left registered, and exits 5.
INSTALL_SCRIPT = textwrap.dedent('''
    import json, os, sys, traceback
    import bpy
    argv = sys.argv[sys.argv.index("--") + 1:]
    zip_path, mode, out, tests_blender = argv
    sys.path.insert(0, tests_blender)

    def leave(code):
        sys.stdout.flush(); sys.stderr.flush(); os._exit(code)

    def mapped():
        with open("/proc/self/maps") as maps:
            fields = [line.split(None, 5) for line in maps]
        paths = {f[5].strip() for f in fields if len(f) == 6}
        return sorted(p for p in paths if p.startswith("/") and ".so" in os.path.basename(p))

    def left_registered():
        engines = [getattr(c, "bl_idname", "") for c in bpy.types.RenderEngine.__subclasses__()]
        return (f"engine={'RSM' in engines} scene_rsm={hasattr(bpy.types.Scene, 'rsm')} "
                f"addons={[k for k in bpy.context.preferences.addons.keys() if 'rsm' in k]}")

    try:
        if bpy.app.binary_path == "" or "--factory-startup" not in sys.argv:
            bpy.ops.wm.read_factory_settings(use_empty=False)
        print("MAPPED_BEFORE " + json.dumps(mapped()))
        try:
            if mode == "legacy":
                bpy.ops.preferences.addon_install(filepath=zip_path)
                bpy.ops.preferences.addon_enable(module="rsm_render")
            else:
                bpy.ops.extensions.package_install_files(
                    filepath=zip_path, repo="user_default", enable_on_install=True)
        except RuntimeError as error:
            print("ENABLE FAILED: " + str(error).replace("\\n", " | "))
            print("LEFT " + left_registered())
            leave(5)
        module = next(m for name, m in sys.modules.items()
                      if name.split(".")[-1] == "rsm_render")
        print("INSTALLED " + module.__file__)
        print("LEFT " + left_registered())
        import scenes
        import render_scene
        scenes.build_plane_point(%(res)d)
        scene = bpy.context.scene
        scene.render.engine = "RSM"
        exr = out + ".exr"
        render_scene.setup_output(scene, exr)
        bpy.ops.render.render(write_still=True)
        print("MAPPED_AFTER " + json.dumps(mapped()))
        timing = sys.modules[module.__name__ + ".engine"].last_timing
        print("RAYS %%r %%d" %% (timing["stats"]["time_rays"], timing["stats"]["visibility_rays"]))
        image = render_scene.load_exr(exr, %(res)d, %(res)d)
        os.remove(exr)
        import numpy as np
        np.save(out, image)
        leave(0)
    except BaseException:
        traceback.print_exc()
        leave(3)
''') % {"res": RES}


def _bpy_scripts():
    import importlib.util
    spec = importlib.util.find_spec("bpy")
    if spec is None:
        return None
    root = os.path.dirname(spec.origin)
    for name in sorted(os.listdir(root)):
        if re.fullmatch(r"\d+\.\d+", name):
            return os.path.join(root, name, "scripts")
    return None


@pytest.fixture(scope="module")
def addon_zip(tmp_path_factory):
    """The zip as tools/build_zip.py makes it (the core is built already: --no-build)."""
    out = tmp_path_factory.mktemp("dist") / "rsm_render.zip"
    run = subprocess.run([sys.executable, BUILD_ZIP, "--no-build", "--output", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().splitlines()[-1] == str(out)
    return str(out)


def _install_and_render(blender, zip_path, mode, tmp_path):
    """Run INSTALL_SCRIPT in a fresh user config; returns (CompletedProcess, image or None)."""
    script = tmp_path / "install.py"
    script.write_text(INSTALL_SCRIPT)
    user = tmp_path / "user"
    env = dict(os.environ, BLENDER_USER_CONFIG=str(user / "config"),
               BLENDER_USER_SCRIPTS=str(user / "scripts"),
               BLENDER_USER_RESOURCES=str(user / "resources"))
    env.pop("PYTHONPATH", None)
    out = str(tmp_path / "image.npy")
    args = ["--", zip_path, mode, out, os.path.join(bh.TESTS, "blender")]
    if blender == "bpy":
        cmd = [sys.executable, str(script)] + args
    else:
        cmd = [bh.BLENDERS["blender3"][0], "-b", "--factory-startup", "--python",
               str(script)] + args
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env,
                         cwd=str(tmp_path))
    image = np.load(out) if run.returncode == 0 and os.path.exists(out) else None
    return run, image, str(user)


def _line(run, prefix):
    lines = [ln[len(prefix):] for ln in run.stdout.splitlines() if ln.startswith(prefix)]
    return lines[-1] if lines else None


def _by_soname(paths, sonames):
    """{soname: [mapped files carrying it]} for the given sonames (read from each file's ELF
    dynamic section: a file's name need not be its soname, e.g. libtbb.so.12.8)."""
    out = {name: [] for name in sonames}
    for path in paths:
        try:
            soname = build_zip.elf_dynamic(path)["soname"]
        except (OSError, build_zip.BuildError):
            continue
        if soname in out:
            out[soname].append(path)
    return out


def _check_loaded_libraries(before, after, core_dir):
    """Each bundled soname is mapped from exactly one file after the render: the one mapped
    before the add-on was installed if there was one (the loader reuses a loaded soname), else
    the copy beside the installed core. Returns {soname: 'bundled' | 'process'}."""
    before, after = _by_soname(before, BUNDLED), _by_soname(after, BUNDLED)
    origin = {}
    for name in BUNDLED:
        assert len(after[name]) == 1, f"{name} is mapped from {after[name]}"
        if before[name]:
            assert after[name] == before[name], (
                f"{name}: the process had {before[name]} loaded, yet {after[name]} is mapped")
            origin[name] = "process"
        else:
            beside = os.path.join(core_dir, name)
            assert os.path.realpath(after[name][0]) == os.path.realpath(beside), (
                f"{name} was loaded from {after[name][0]}, not from beside the core ({beside})")
            origin[name] = "bundled"
    return origin


# ----------------------------------------------------------------------------- no Blender

def test_zip_contents(addon_zip):
    with zipfile.ZipFile(addon_zip) as z:
        names = z.namelist()
    assert all(n.startswith("rsm_render/") for n in names), names
    cores = [n for n in names if n.startswith("rsm_render/_core.")]
    import sysconfig
    assert cores == ["rsm_render/_core" + sysconfig.get_config_var("EXT_SUFFIX")], cores
    for needed in ("__init__.py", "blender_manifest.toml", "engine.py", "export.py", "core.py",
                   "props.py", "ui.py", "viewport.py"):
        assert f"rsm_render/{needed}" in names, f"{needed} is not in the zip"
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]


def test_zip_carries_the_libraries_the_core_links(addon_zip, tmp_path):
    """The libraries the core needs beyond the system's, and those they need, are beside the
    core under their sonames, byte for byte the files the loader resolves here, with their
    copyright files; nothing any of them needs is missing from the zip or the system."""
    with zipfile.ZipFile(addon_zip) as z:
        z.extractall(tmp_path)
    folder = tmp_path / "rsm_render"
    core = next(folder.glob("_core.*.so"))
    libraries = sorted(p.name for p in folder.glob("lib*.so*"))
    assert libraries == sorted(BUNDLED), libraries
    system = build_zip.resolve_libraries(os.path.join(ADDON, core.name))
    for name in BUNDLED:
        dyn = build_zip.elf_dynamic(str(folder / name))
        assert dyn["soname"] == name
        with open(folder / name, "rb") as a, open(os.path.realpath(system[name]), "rb") as b:
            assert a.read() == b.read(), f"{name} is not the file the loader finds here"
        missing = [n for n in dyn["needed"]
                   if n not in BUNDLED and not build_zip.is_system_library(n)]
        assert not missing, f"{name} needs {missing}, neither bundled nor system"
        assert (folder / "licenses" / f"{name}.copyright").stat().st_size > 0
    dyn = build_zip.elf_dynamic(str(core))
    assert "libembree3.so.3" in dyn["needed"] and dyn["rpath"] == "$ORIGIN", dyn


def test_bundled_libraries_load_where_nothing_else_has(addon_zip, tmp_path):
    """A plain Python process (no Blender: no Embree, no TBB of its own) imports the core from
    the unpacked zip and renders a small scene with visibility rays: it maps the bundled
    libembree3.so.3 and libtbb.so.12, not the system's (which are there too)."""
    with zipfile.ZipFile(addon_zip) as z:
        z.extractall(tmp_path)
    code = textwrap.dedent('''
        import json, os, sys
        sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2])
        def mapped():
            with open("/proc/self/maps") as maps:
                fields = [line.split(None, 5) for line in maps]
            return sorted({f[5].strip() for f in fields if len(f) == 6 and f[5].startswith("/")})
        before = mapped()
        from rsm_render import core
        import core_scenes
        result = core.render(core_scenes.cornell_box("spot"),
                             {"width": 32, "height": 32, "samples": 16, "visibility": 1},
                             outputs=["combined"])
        print("RESULT " + json.dumps({"core": core.__file__, "before": before, "after": mapped(),
                                      "rays": result["stats"]["visibility_rays"],
                                      "mean": float(result["combined"][..., :3].mean())}))
    ''')
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env.pop("LD_LIBRARY_PATH", None)
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path), bh.TESTS],
                         capture_output=True, text=True, timeout=120, env=env, cwd=str(tmp_path))
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    out = json.loads(_line(run, "RESULT "))
    assert out["core"].startswith(str(tmp_path)), out["core"]
    origin = _check_loaded_libraries(out["before"], out["after"], str(tmp_path / "rsm_render"))
    assert origin == {name: "bundled" for name in BUNDLED}, origin
    assert out["rays"] > 0 and out["mean"] > 0.0, out


def test_zip_is_reproducible(addon_zip, tmp_path):
    again = tmp_path / "again.zip"
    subprocess.run([sys.executable, BUILD_ZIP, "--no-build", "--output", str(again)],
                   check=True, capture_output=True, timeout=120)
    with open(addon_zip, "rb") as a, open(again, "rb") as b:
        assert a.read() == b.read()


def test_manifest_and_bl_info_agree():
    import tomllib
    with open(os.path.join(ADDON, "blender_manifest.toml"), "rb") as f:
        manifest = tomllib.load(f)
    import rsm_render
    assert manifest["id"] == "rsm_render"
    assert manifest["name"] == rsm_render.bl_info["name"]
    assert manifest["version"] == ".".join(map(str, rsm_render.bl_info["version"]))
    assert manifest["type"] == "add-on"
    assert manifest["platforms"] == ["linux-x64"]


def test_manifest_passes_blenders_validator():
    """Blender 4.5's own extension validator (the CLI behind 'blender --command extension
    validate'), run on the source folder and on the zip."""
    scripts = _bpy_scripts()
    if scripts is None:
        pytest.fail("the bpy module (Blender 4.5) is needed for its extension validator")
    cli = os.path.join(scripts, "addons_core", "bl_pkg", "cli", "blender_ext.py")
    run = subprocess.run([sys.executable, cli, "validate", ADDON], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0 and "Success" in run.stdout, run.stdout + run.stderr


def test_core_problem_names_the_python(tmp_path):
    """The register-time check, from plain Python: missing core, core for another Python,
    core for this one."""
    import rsm_render
    suffixes = [".cpython-311-x86_64-linux-gnu.so", ".abi3.so", ".so"]
    (tmp_path / "__init__.py").write_text("")
    missing = rsm_render.core_problem(str(tmp_path), suffixes, "cpython-311")
    assert missing and "missing" in missing and "build_zip" in missing
    (tmp_path / "_core.cpython-310-x86_64-linux-gnu.so").write_bytes(b"")
    other = rsm_render.core_problem(str(tmp_path), suffixes, "cpython-311")
    assert other and "cpython-310" in other and "cpython-311" in other, other
    (tmp_path / "_core.cpython-311-x86_64-linux-gnu.so").write_bytes(b"")
    assert rsm_render.core_problem(str(tmp_path), suffixes, "cpython-311") is None
    # The add-on as it is in the checkout: built for this interpreter.
    assert rsm_render.core_problem() is None


# ----------------------------------------------------------------------------- in Blender

@pytest.mark.blender
@pytest.mark.parametrize("mode", ["legacy", "extension"])
def test_zip_installs_and_renders(blender, mode, addon_zip, tmp_path):
    """The zip, installed into an empty user config, renders the same pixels as the checkout.

    Blender 3.4 has no extensions (they start in 4.2): there only the legacy install runs,
    and the extension case checks that 3.4 really lacks the operator.
    """
    if blender == "blender3" and mode == "extension":
        run, image, _ = _install_and_render(blender, addon_zip, mode, tmp_path)
        assert image is None and "package_install_files" in run.stdout + run.stderr
        return
    run, image, user = _install_and_render(blender, addon_zip, mode, tmp_path)
    output = run.stdout + run.stderr
    assert run.returncode == 0, f"exit {run.returncode}\n{output[-4000:]}"
    installed = _line(run, "INSTALLED ")
    assert installed and installed.startswith(user), (
        f"the engine that rendered is not the installed one: {installed}")
    assert _line(run, "LEFT ").startswith("engine=True scene_rsm=True")
    # Which Embree and TBB the render ran on: Blender's own if it had loaded one (3.4 links
    # both; 4.5's bpy brings libtbb.so.12), else the copy beside the installed core. 4.5 has no
    # Embree 3 (it uses Embree 4): its libembree3.so.3 must be the bundled one.
    origin = _check_loaded_libraries(json.loads(_line(run, "MAPPED_BEFORE ")),
                                     json.loads(_line(run, "MAPPED_AFTER ")),
                                     os.path.dirname(installed))
    if blender == "bpy":
        assert origin["libembree3.so.3"] == "bundled", origin
    # The plane's bounce needs no ray (it cannot light itself), but the ray tracer was built.
    build_s, rays = _line(run, "RAYS ").split()
    assert float(build_s) > 0.0, "the render built no ray tracer: Embree did not run"
    reference = bh.render_result(blender, "plane_point", "RSM", res=RES)
    bh.record(f"zip_install[{blender},{mode}]", module=installed[len(user):],
              mean=float(image[..., :3].mean()), libraries=origin, rays_build_s=float(build_s))
    assert image[..., :3].mean() > 0.01, "the installed engine rendered black"
    assert np.array_equal(image, reference.image), (
        "the installed engine renders other pixels than the checkout's")


@pytest.mark.blender
def test_core_for_another_python_is_refused(blender, addon_zip, tmp_path):
    """A zip whose core is tagged for CPython 3.10: enabling fails with the check's message,
    and neither the engine nor its settings stay registered."""
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(addon_zip) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            name = re.sub(r"_core\.cpython-\d+-", "_core.cpython-310-", item.filename)
            dst.writestr(name, src.read(item))
    run, image, _ = _install_and_render(blender, str(bad), "legacy", tmp_path)
    output = run.stdout + run.stderr
    assert run.returncode == 5, f"exit {run.returncode}\n{output[-4000:]}"
    message = _line(run, "ENABLE FAILED: ")
    bh.record(f"abi_refused[{blender}]", message=message)
    assert re.search(r"built for another Python: _core\.cpython-310-.*cpython-311", message), (
        message)
    # Blender 4.5 shows the exception's message alone; 3.4's operator adds the traceback.
    if blender == "bpy":
        assert "Traceback" not in message, message
    assert _line(run, "LEFT ") == "engine=False scene_rsm=False addons=[]", _line(run, "LEFT ")
