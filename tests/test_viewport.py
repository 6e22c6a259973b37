"""Viewport rendering (addon/rsm_render/viewport.py), headless: the 3D View's matrices to the
core's camera, the refinement schedule, the RGBA16F clamp, the passes in a background thread
(cancelled when the view changes), and frames made from a Blender depsgraph that match the
final render of the same view. The GPU upload needs a window: it was looked at under Xvfb
(see the report of the viewport work), not here.
"""

import os
import textwrap
import threading

import numpy as np
import pytest

import blender_harness as bh
import core_scenes
from rsm_render import core, viewport

RES = 64


def gl_perspective(left, right, bottom, top, near, far):
    """OpenGL's glFrustum matrix, the form of RegionView3D.window_matrix (perspective)."""
    return np.array([
        [2 * near / (right - left), 0, (right + left) / (right - left), 0],
        [0, 2 * near / (top - bottom), (top + bottom) / (top - bottom), 0],
        [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0, 0, -1, 0]])


def gl_ortho(left, right, bottom, top, near, far):
    """OpenGL's glOrtho matrix (orthographic RegionView3D.window_matrix)."""
    return np.array([
        [2 / (right - left), 0, 0, -(right + left) / (right - left)],
        [0, 2 / (top - bottom), 0, -(top + bottom) / (top - bottom)],
        [0, 0, -2 / (far - near), -(far + near) / (far - near)],
        [0, 0, 0, 1]])


# ----------------------------------------------------------------------------- camera

def test_perspective_view_to_camera():
    to_world = core_scenes.look_at((1.0, -3.0, 2.0), (0.2, 0.5, 0.7))
    n, f = 0.05, 120.0
    # An off-centre frustum (a shifted view), not square: catches swapped or flipped axes.
    plane = (-0.3, 0.5, -0.2, 0.25)
    P = gl_perspective(plane[0] * n, plane[1] * n, plane[2] * n, plane[3] * n, n, f)
    cam = viewport.camera_from_view(np.linalg.inv(to_world), P)
    assert cam["ortho"] is False
    np.testing.assert_allclose(cam["to_world"], to_world, atol=1e-12)
    np.testing.assert_allclose(cam["plane"], plane, rtol=1e-12)
    np.testing.assert_allclose(cam["clip"], (n, f), rtol=1e-9)


def test_orthographic_view_to_camera():
    to_world = core_scenes.look_at((0.0, -5.0, 1.0), (0.0, 0.0, 1.0))
    plane = (-2.0, 3.0, -1.5, 1.0)
    cam = viewport.camera_from_view(np.linalg.inv(to_world), gl_ortho(*plane, 0.5, 40.0))
    assert cam["ortho"] is True
    np.testing.assert_allclose(cam["to_world"], to_world, atol=1e-12)
    np.testing.assert_allclose(cam["plane"], plane, rtol=1e-12)
    np.testing.assert_allclose(cam["clip"], (0.5, 40.0), rtol=1e-9)


def test_orthographic_view_with_near_behind_the_eye():
    """Blender's orthographic views clip from -clip_end/2: the eye moves back along its axis
    so the same slab of space is seen with a positive near plane."""
    to_world = core_scenes.look_at((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    cam = viewport.camera_from_view(np.linalg.inv(to_world), gl_ortho(-1, 1, -1, 1, -50.0, 50.0))
    near, far = cam["clip"]
    assert 0.0 < near < 0.01 and far - near == pytest.approx(100.0)
    eye = cam["to_world"][:3, 3]
    np.testing.assert_allclose(eye, (0.0, 0.0, 10.0 + 50.0 + near), atol=1e-9)
    # The slab seen is the same: world z from 10 + 50 down to 10 - 50.
    assert eye[2] - near == pytest.approx(60.0) and eye[2] - far == pytest.approx(-40.0)


def test_degenerate_view_is_refused():
    with pytest.raises(ValueError, match="degenerate|finite"):
        viewport.camera_from_view(np.eye(4), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="finite"):
        viewport.camera_from_view(np.full((4, 4), np.nan), np.eye(4))


# ----------------------------------------------------------------------------- schedule

def test_refinement_schedule():
    user = dict(core.DEFAULT_SETTINGS, width=400, height=300, aa_samples=16, samples=400,
                map_size=512, shadow_map_size=2048, interp_step=4, seed=3)
    passes = viewport.refinement_schedule(user, max_accumulated=4)
    scales = [scale for scale, _ in passes]
    assert scales == [0.25, 0.5, 1.0, 1.0, 1.0, 1.0]
    first = passes[0][1]
    # The first image: a sixteenth of the pixels, 1 AA sample, 1/16 of the gather samples,
    # small maps, the interpolation grid scaled with the image.
    assert viewport.pass_size(400, 300, 0.25) == (100, 75)
    assert (first["aa_samples"], first["samples"], first["map_size"],
            first["shadow_map_size"], first["interp_step"]) == (1, 25, 64, 256, 1)
    # Every setting grows (or stays) from pass to pass up to the user's.
    for key in ("aa_samples", "samples", "map_size", "shadow_map_size"):
        values = [s[key] for _, s in passes[:3]]
        assert values == sorted(values) and values[-1] == user[key], (key, values)
    # The full-resolution pass is the final render's settings; later ones change the seed only.
    assert passes[2][1] == user
    for k, (_, s) in enumerate(passes[3:], start=1):
        assert s == dict(user, seed=3 + k)
    # Never more than the user asked for.
    small = dict(user, aa_samples=1, samples=8, map_size=32, shadow_map_size=64)
    for _, s in viewport.refinement_schedule(small):
        assert s["samples"] <= 8 and s["map_size"] <= 32 and s["shadow_map_size"] <= 64


# ----------------------------------------------------------------------------- clamp

def test_clamp_for_half_float():
    pixels = np.array([[1.0, 65504.0, 65505.0, 1e6], [np.inf, -np.inf, np.nan, -1e9],
                       [0.25, 3.0e4, 7.0, 0.0]], dtype=np.float32)
    out = viewport.clamp_for_half_float(pixels)
    np.testing.assert_array_equal(out, [[1.0, 65504.0, 65504.0, 65504.0],
                                        [65504.0, -65504.0, 0.0, -65504.0],
                                        [0.25, 3.0e4, 7.0, 0.0]])
    assert np.isfinite(out.astype(np.float16)).all()
    # Without the clamp these overflow to infinity in a half float (what RGBA16F stores).
    with np.errstate(over="ignore"):
        assert not np.isfinite(pixels.astype(np.float16)).all()
    assert out.dtype == np.float32 and out.flags.c_contiguous


# ----------------------------------------------------------------------------- session

def _small_scene():
    return core_scenes.cornell_box("point", boxes=True)


def _settings(w=48, h=40):
    return dict(core.DEFAULT_SETTINGS, width=w, height=h, aa_samples=2, samples=64,
                map_size=64, shadow_map_size=256, threads=2)


def test_session_passes_refine_to_the_final_render():
    scene, settings = _small_scene(), _settings()
    threads, sizes = [], []

    def render(scene_, settings_, **kwargs):
        threads.append(threading.get_ident())
        result = core.render(scene_, settings_, **kwargs)
        sizes.append(result["combined"].shape[:2])
        return result

    session = viewport.ViewportSession(render_fn=render, max_accumulated=3)
    frames = []
    session.start(scene, settings)
    while True:
        frame, error, busy = session.newest()
        assert error is None
        if frame is not None and (not frames or frames[-1] is not frame):
            frames.append(frame)
        if not busy:
            break
        session.wait(0.001)
    session.stop(wait=True)
    frame, _, _ = session.newest()
    assert frame.final and frame.accumulated == 3 and frame.index == 4
    # Every pass ran in the worker thread, none in the caller's (the UI's).
    assert threading.get_ident() not in threads and len(threads) == 5
    assert sizes == [(10, 12), (20, 24), (40, 48), (40, 48), (40, 48)]
    # The third pass alone is the final render of this view; the last averages three seeds.
    final = core.render(scene, settings, outputs=["combined"])["combined"]
    seeds = [core.render(scene, dict(settings, seed=k), outputs=["combined"])["combined"]
             for k in (1, 2)]
    expected = ((final.astype(np.float64) + seeds[0] + seeds[1]) / 3).astype(np.float32)
    np.testing.assert_allclose(frame.pixels, expected, rtol=1e-6, atol=1e-7)
    assert not np.array_equal(final, seeds[0]), "another seed gave the same image"


def test_session_restart_cancels_the_running_pass():
    """A changed view (start() again) cancels the pass in progress through the core's progress
    callback; no frame of the old view appears after the new job's first."""
    scene, settings = _small_scene(), _settings(96, 96)
    entered, release = threading.Event(), threading.Event()
    cancelled = []

    def render(scene_, settings_, progress=None, **kwargs):
        if settings_.get("seed") == 99:  # the old view's job: wait inside its pass
            entered.set()
            release.wait(10)
            if progress(0.5):
                cancelled.append(True)
                raise core.Cancelled("cancelled")
        return core.render(scene_, settings_, progress=progress, **kwargs)

    session = viewport.ViewportSession(render_fn=render, max_accumulated=1)
    session.start(scene, dict(settings, seed=99))
    assert entered.wait(10)
    other = dict(scene, camera=core_scenes.perspective((0.3, -0.9, 1.2), (0.0, 1.0, 0.8)))
    session.start(other, settings)
    release.set()
    assert session.wait(60)
    frame, error, busy = session.newest()
    session.stop(wait=True)
    assert error is None and not busy and cancelled == [True]
    assert frame.final and frame.generation == 2
    expected = core.render(other, settings, outputs=["combined"])["combined"]
    np.testing.assert_array_equal(frame.pixels, expected)


def test_passes_stop_when_the_engine_goes():
    """Leaving Rendered shading frees the engine and with it the viewport state: the worker
    stops after the pass in progress instead of rendering the passes still to come."""
    class Engine:  # stands in for a RenderEngine instance
        pass

    entered, release, calls = threading.Event(), threading.Event(), []

    def render(scene_, settings_, **kwargs):
        calls.append(settings_["width"])
        entered.set()
        release.wait(10)
        return core.render(scene_, settings_, **kwargs)

    engine = Engine()
    state = viewport._state(engine)
    state.session = viewport.ViewportSession(render_fn=render)
    session = state.session
    session.start(_small_scene(), _settings())
    assert entered.wait(10)
    thread = session._thread
    del engine, state  # what Blender does when it frees the engine
    release.set()
    thread.join(30)
    assert not thread.is_alive() and len(calls) == 1, calls


def test_session_reports_errors():
    scene, settings = _small_scene(), _settings()
    session = viewport.ViewportSession()
    session.start(scene, dict(settings, samples=0))  # out of range: refused by the core
    assert session.wait(30)
    frame, error, busy = session.newest()
    session.stop(wait=True)
    assert frame is None and not busy and error and "samples" in error


# ----------------------------------------------------------------------------- in Blender

# How both scripts below start, in a Blender: the addon registered, the Cornell box with its
# point light, the RSM engine on two threads; `repo` and `out` from the command line.
SCENE_HEAD = textwrap.dedent('''
    import os, sys
    import bpy
    import numpy as np
    repo, out = sys.argv[sys.argv.index("--") + 1:]
    sys.path[:0] = [os.path.join(repo, "addon"), os.path.join(repo, "tests", "blender")]
    if "--factory-startup" not in sys.argv:
        bpy.ops.wm.read_factory_settings(use_empty=False)
    import rsm_render, scenes
    rsm_render.register()
    scenes.build_cornell_point(%(res)d)
    scene = bpy.context.scene
    scene.render.engine = "RSM"
    scene.rsm.threads = 2
''') % {"res": RES}

VIEW_SCRIPT = SCENE_HEAD + textwrap.dedent('''
    import render_scene
    from rsm_render import export, viewport
    depsgraph = bpy.context.evaluated_depsgraph_get()
    cam = scene.camera.evaluated_get(depsgraph)
    # What RegionView3D holds when the view looks through this camera and the region is
    # exactly the camera frame: the inverse camera matrix and the camera's projection.
    view = np.array(cam.matrix_world.inverted())
    window = np.array(cam.calc_matrix_camera(depsgraph, x=%(res)d, y=%(res)d))
    camera = viewport.camera_from_view(view, window)
    warnings = []
    scene_dict = viewport.export_view(depsgraph, camera, warnings.append)
    settings = viewport.frame_settings(scene, %(res)d, %(res)d)
    session = viewport.ViewportSession(max_accumulated=1)
    session.start(scene_dict, settings)
    assert session.wait(120)
    frame, error, busy = session.newest()
    session.stop(wait=True)
    assert error is None, error
    exported = export.export_camera(scene.camera, depsgraph)
    exr = out + ".exr"
    render_scene.setup_output(scene, exr)
    bpy.ops.render.render(write_still=True)
    final = render_scene.load_exr(exr, %(res)d, %(res)d)
    os.remove(exr)
    np.savez(out, view=frame.pixels, final=final, n_passes=frame.n_passes,
             view_plane=camera["plane"], export_plane=exported["plane"],
             view_clip=camera["clip"], export_clip=exported["clip"],
             view_to_world=camera["to_world"], export_to_world=exported["to_world"])
    sys.stdout.flush(); os._exit(0)
''') % {"res": RES}


@pytest.mark.blender
def test_viewport_frame_from_a_depsgraph(blender, tmp_path):
    """Through a camera view, the viewport's full-resolution pass is the final render: the
    same camera from the 3D View's matrices as export gives from the camera object, and the
    same pixels from the depsgraph as the F12 render."""
    d = np.load(bh.run_script(blender, tmp_path, VIEW_SCRIPT, "view.npz"))
    np.testing.assert_allclose(d["view_plane"], d["export_plane"], rtol=1e-5, atol=1e-6)
    # Blender's matrices are float32: far = P23 / (P22 + 1) with P22 close to -1 carries a
    # relative error of about eps32 * far / near (6e-8 * 1e4 = 6e-4 here; measured 6.6e-5).
    near, far = d["export_clip"]
    np.testing.assert_allclose(d["view_clip"][0], near, rtol=1e-5)
    np.testing.assert_allclose(d["view_clip"][1], far, rtol=6e-8 * far / near)
    np.testing.assert_allclose(d["view_to_world"], d["export_to_world"], atol=1e-5)
    view, final = d["view"], d["final"]
    rel = bh.rel_rmse(view, final)
    bh.record(f"viewport_vs_final[{blender}]", rel_rmse=rel, identical=bool(np.array_equal(view, final)),
              mean_view=float(view[..., :3].mean()), mean_final=float(final[..., :3].mean()))
    assert view.shape == final.shape == (RES, RES, 4)
    assert final[..., :3].mean() > 0.01
    # float32 rounding of the camera (from the float32 matrices instead of the camera's frame)
    # moves sample positions very slightly; measured 2026-12-14: rel RMSE 6.4e-6 in
    # both Blenders (record 'viewport_vs_final'). Measured on the core's Cornell box at 64 x 64:
    # the image plane shifted by 1 pixel gives 0.13, by a tenth of a pixel 0.024.
    assert rel < 1e-4, f"viewport frame differs from the final render: rel RMSE {rel:.2e}"


DRAW_SCRIPT = SCENE_HEAD + textwrap.dedent('''
    import time
    from rsm_render import engine as engine_module, viewport
    # Small maps and few samples: eight full passes at 64 x 64 in about a second.
    scene.rsm.aa_samples, scene.rsm.samples = 2, 64
    scene.rsm.map_size, scene.rsm.shadow_map_size = 64, 256
    depsgraph = bpy.context.evaluated_depsgraph_get()
    cam = scene.camera.evaluated_get(depsgraph)

    class Region:  # what context.region and context.region_data give view_update/view_draw
        width = height = %(res)d
    class RegionData:
        view_matrix = cam.matrix_world.inverted()
        window_matrix = cam.calc_matrix_camera(depsgraph, x=%(res)d, y=%(res)d)
    class Context:
        region, region_data = Region(), RegionData()
    class Engine:  # records what RSMRenderEngine's methods ask of Blender
        def __init__(self):
            self.stats, self.redraws = [], 0
        def update_stats(self, a, b):
            self.stats.append(b)
        def tag_redraw(self):
            self.redraws += 1
    drawn, made = [], []  # the frames drawn, and every frame the passes made
    viewport.draw_pixels = lambda engine, state, frame, scene, region: drawn.append(frame)

    class Frame(viewport.Frame):
        def __init__(self, *args):
            super().__init__(*args)
            made.append(self)
    viewport.Frame = Frame

    engine, context = Engine(), Context()
    engine_module.RSMRenderEngine.view_update(engine, context, depsgraph)
    restarts = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        engine_module.RSMRenderEngine.view_draw(engine, context, depsgraph)
        if drawn and drawn[-1].final and restarts:
            break
        if len(drawn) >= 2 and not restarts:  # the view changes: orbit a little
            from mathutils import Matrix
            RegionData.view_matrix = RegionData.view_matrix @ Matrix.Rotation(0.05, 4, "Z")
            restarts = 1
        time.sleep(0.01)
    final = drawn[-1]
    np.savez(out, final=final.pixels, generation=final.generation, n_frames=len(drawn),
             redraws=engine.redraws, stats=np.array(engine.stats[-3:], dtype=str),
             generations=np.array([f.generation for f in drawn]),
             shapes=np.array([f.pixels.shape[:2] for f in drawn]),
             made_shapes=np.array([f.pixels.shape[:2] for f in made]),
             made_generations=np.array([f.generation for f in made]),
             drawn_in_made=all(any(f is m for m in made) for f in drawn))
    sys.stdout.flush(); os._exit(0)
''') % {"res": RES}


@pytest.mark.blender
def test_engine_view_update_and_draw(blender, tmp_path):
    """RSMRenderEngine.view_update / view_draw with a stand-in context (the GPU draw call
    recorded instead of made): the first image comes at a quarter of the resolution, redraws
    are asked for while passes run, an orbit restarts the passes, the last image is final.

    A draw shows the newest frame, so which passes get drawn depends on timing (on a loaded
    machine the 16 x 16 and 32 x 32 passes can both finish between two draws): the order of
    the passes is checked on the frames the passes made, the drawing on the frames drawn."""
    d = np.load(bh.run_script(blender, tmp_path, DRAW_SCRIPT, "draw.npz"))
    shapes, generations = d["shapes"], d["generations"]
    bh.record(f"viewport_engine[{blender}]", frames_drawn=int(d["n_frames"]),
              redraws=int(d["redraws"]), last_stats=str(d["stats"][-1]))
    made_shapes, made_generations = d["made_shapes"], d["made_generations"]
    assert tuple(made_shapes[0]) == (RES // 4, RES // 4), made_shapes
    first_of_second = int(np.argmax(made_generations == 2))
    assert made_generations[first_of_second] == 2, made_generations  # restarted
    assert tuple(made_shapes[first_of_second]) == (RES // 4, RES // 4), made_shapes
    assert bool(d["drawn_in_made"])
    assert tuple(shapes[-1]) == (RES, RES)
    assert generations[0] == 1 and generations[-1] == 2, generations  # restarted once
    assert int(d["redraws"]) > 0, "no redraw was asked for while passes ran"
    assert str(d["stats"][-1]).startswith(f"RSM sample {viewport.MAX_ACCUMULATED}/"), d["stats"]
    assert np.isfinite(d["final"]).all() and d["final"][..., :3].mean() > 0.01
