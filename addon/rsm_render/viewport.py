"""Rendered shading in the 3D Viewport: progressive RSM renders in a background thread.

engine.py's view_update/view_draw call view_update()/view_draw() here. view_update (the scene
changed) exports the scene on Blender's main thread, the only one that may read bpy data;
view_draw (every redraw) notices a changed view, draws the newest image and asks for another
redraw while passes are still coming. The passes run in one worker thread: the C core
releases the GIL while it renders, so the UI stays responsive, and a pass whose scene or view
is outdated is cancelled through the core's progress callback.

Refinement (refinement_schedule): a quarter-resolution image with one sample per pixel and
small maps first (a few milliseconds for a small scene), then half resolution, then the full
resolution with the scene's settings, i.e. the image F12 gives for that view; then more
full-resolution passes with other seeds are averaged in, up to MAX_ACCUMULATED images. Lower
resolution passes are drawn stretched over the region.

The functions up to ViewportSession need no bpy (tested from plain Python); the GPU is used
only in draw_pixels (the gpu module exists only with a window).
"""

import threading
import time
import traceback

import numpy as np

from . import core

# Largest finite value of a half float; RGBA16F textures turn anything above into infinity.
HALF_MAX = 65504.0
# Full-resolution images averaged at most (the first from the scene's seed, then new seeds).
MAX_ACCUMULATED = 8


# ---------------------------------------------------------------------------------------------
# Camera

def camera_from_view(view_matrix, window_matrix):
    """The core's camera dict for a 3D View (RegionView3D.view_matrix, .window_matrix).

    view_matrix is world -> view (the camera looks down -Z), window_matrix the OpenGL
    projection. A perspective projection maps x to (P00 x + P02 z) / -z, so the image plane
    at distance 1 spans (P02 -+ 1) / P00 (off-centre when the view is shifted, e.g. a camera
    view with lens shift); near and far are P23 / (P22 -+ 1). An orthographic projection spans
    (-+1 - P03) / P00 in metres, with near and far (P23 +- 1) / P22; its near plane can lie
    behind the eye (Blender's orthographic views clip from -clip_end/2), so the eye is moved
    back along the view axis until near is positive.
    """
    V = np.asarray(view_matrix, dtype=np.float64).reshape(4, 4)
    P = np.asarray(window_matrix, dtype=np.float64).reshape(4, 4)
    if not (np.isfinite(V).all() and np.isfinite(P).all()):
        raise ValueError("the 3D View's matrices are not finite")
    to_world = np.linalg.inv(V)
    # Rotation and position only (a view matrix is rigid; normalise against rounding).
    to_world[:3, :3] /= np.linalg.norm(to_world[:3, :3], axis=0)
    ortho = abs(P[3, 3]) > 0.5  # perspective: the last row is (0, 0, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):  # a degenerate P is refused below
        return _camera_from_projection(to_world, P, ortho)


def _camera_from_projection(to_world, P, ortho):
    if ortho:
        left, right = (-1.0 - P[0, 3]) / P[0, 0], (1.0 - P[0, 3]) / P[0, 0]
        bottom, top = (-1.0 - P[1, 3]) / P[1, 1], (1.0 - P[1, 3]) / P[1, 1]
        near, far = (P[2, 3] + 1.0) / P[2, 2], (P[2, 3] - 1.0) / P[2, 2]
        if near < 1e-3:
            back = 1e-3 - near
            to_world[:3, 3] += to_world[:3, 2] * back  # +Z of the view: away from the scene
            near, far = near + back, far + back
    else:
        left, right = (P[0, 2] - 1.0) / P[0, 0], (P[0, 2] + 1.0) / P[0, 0]
        bottom, top = (P[1, 2] - 1.0) / P[1, 1], (P[1, 2] + 1.0) / P[1, 1]
        near, far = P[2, 3] / (P[2, 2] - 1.0), P[2, 3] / (P[2, 2] + 1.0)
    plane = (float(left), float(right), float(bottom), float(top))
    if not (np.isfinite([left, right, bottom, top, near, far]).all()
            and right > left and top > bottom and far > near > 0.0):
        raise ValueError(f"the 3D View's projection is degenerate (plane {plane}, "
                         f"clip {near}..{far})")
    return {"to_world": to_world, "ortho": bool(ortho), "plane": plane,
            "clip": (float(near), float(far))}


# ---------------------------------------------------------------------------------------------
# Refinement

def refinement_schedule(settings, max_accumulated=MAX_ACCUMULATED):
    """The passes of a viewport render: a list of (scale, settings) from fast to final.

    settings: the core settings of the scene (props.settings_from_scene) at the region's
    size. Each pass renders at width*scale x height*scale; passes with scale 1 and a
    different seed are averaged. The first pass gathers few samples into small maps at a
    quarter of the resolution, the interpolation grid scaled with it so that it spans the
    same part of the image.
    """
    def lower(scale, aa, samples, map_size, shadow_map_size):
        s = dict(settings)
        s["aa_samples"] = min(settings["aa_samples"], aa)
        s["samples"] = max(1, min(settings["samples"], samples))
        s["map_size"] = min(settings["map_size"], map_size)
        s["shadow_map_size"] = min(settings["shadow_map_size"], shadow_map_size)
        s["interp_step"] = max(1, int(round(settings["interp_step"] * scale)))
        return scale, s

    passes = [lower(0.25, 1, settings["samples"] // 16 or 1, 64, 256),
              lower(0.5, 1, settings["samples"] // 4 or 1, 128, 512),
              (1.0, dict(settings))]
    for k in range(1, max_accumulated):
        s = dict(settings)
        s["seed"] = settings.get("seed", 0) + k
        passes.append((1.0, s))
    return passes


def pass_size(width, height, scale):
    """Pixels of a pass at ``scale`` of a width x height region (at least 1 x 1)."""
    return max(1, int(round(width * scale))), max(1, int(round(height * scale)))


def clamp_for_half_float(pixels):
    """RGBA float32 pixels made safe for an RGBA16F texture: values above 65504 (and +inf)
    become 65504, below -65504 become -65504, NaN becomes 0, so that no pixel is drawn as
    infinity or NaN. Returns a new C-contiguous float32 array."""
    return np.nan_to_num(np.clip(np.asarray(pixels, dtype=np.float32), -HALF_MAX, HALF_MAX),
                         nan=0.0, posinf=HALF_MAX, neginf=-HALF_MAX)


# ---------------------------------------------------------------------------------------------
# Passes in a worker thread

class Frame:
    """One image to draw: RGBA float32 (h, w, 4), rows bottom to top, and where it stands."""

    def __init__(self, pixels, index, n_passes, accumulated, seconds, generation):
        self.pixels = pixels
        self.index = index              # pass number, 0-based
        self.n_passes = n_passes
        self.accumulated = accumulated  # full-resolution images averaged into it (0: lower)
        self.seconds = seconds          # since the job started
        self.generation = generation

    @property
    def final(self):
        return self.index == self.n_passes - 1


class ViewportSession:
    """Runs the passes of the current (scene, camera, settings) in one background thread.

    start() returns at once; newest() gives the newest finished Frame. A new start() bumps the
    generation: the running pass is cancelled at its next progress call and the thread moves
    on to the new job. render_fn is core.render (replaceable in tests).
    """

    def __init__(self, render_fn=None, max_accumulated=MAX_ACCUMULATED):
        self._render = render_fn or core.render
        self._max_accumulated = max_accumulated
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._job = None           # (generation, scene dict, settings) waiting to run
        self._generation = 0
        self._frame = None
        self._error = None
        self._busy = False
        self._stopped = False
        self._thread = None

    # -- main thread

    def start(self, scene, settings):
        """Render this scene dict (camera included) with these settings, from the first pass."""
        with self._lock:
            self._generation += 1
            self._job = (self._generation, scene, dict(settings))
            self._error = None
            self._busy = True
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="RSM viewport",
                                                daemon=True)
                self._thread.start()
            self._wake.notify()

    def newest(self):
        """(newest Frame or None, error message or None, busy).

        The frame may be of an earlier job (its generation tells): the viewport keeps showing
        it until the new job's first pass replaces it, instead of flashing empty."""
        with self._lock:
            return self._frame, self._error, self._busy

    def stop(self, wait=False):
        with self._lock:
            self._stopped = True
            self._generation += 1
            self._job = None
            self._wake.notify()
            thread = self._thread
        if wait and thread is not None:
            thread.join()

    def wait(self, timeout=None):
        """Block until the current job has run all its passes (tests and scripts)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            with self._lock:
                if not self._busy:
                    return True
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.005)

    # -- worker thread

    def _run(self):
        while True:
            with self._lock:
                while self._job is None and not self._stopped:
                    self._wake.wait()
                if self._stopped:
                    self._busy = False
                    return
                generation, scene, settings = self._job
                self._job = None
            try:
                self._passes(generation, scene, settings)
            except core.Cancelled:
                pass
            except Exception as error:  # shown in the viewport; the UI goes on
                traceback.print_exc()
                with self._lock:
                    if generation == self._generation:
                        self._error = (str(error) if isinstance(error, (ValueError,
                                                                        MemoryError))
                                       else f"RSM internal error: {type(error).__name__}: "
                                            f"{error}")
            with self._lock:
                if generation == self._generation and self._job is None:
                    self._busy = False

    def _current(self, generation):
        return generation == self._generation and not self._stopped

    def _passes(self, generation, scene, settings):
        start = time.perf_counter()
        width, height = settings["width"], settings["height"]
        # The scene's settings are checked first (ranges, memory): a preview made of lowered
        # settings must not hide that the final ones are refused.
        core._core.check_size(width, height, dict(core.DEFAULT_SETTINGS, **settings))
        schedule = refinement_schedule(settings, self._max_accumulated)
        total, accumulated = None, 0

        def progress(_fraction):
            return not self._current(generation)  # True cancels the pass

        for index, (scale, pass_settings) in enumerate(schedule):
            if not self._current(generation):
                raise core.Cancelled("viewport job replaced")
            w, h = pass_size(width, height, scale)
            pass_settings = dict(pass_settings, width=w, height=h)
            result = self._render(scene, pass_settings, progress=progress,
                                  outputs=["combined"])
            image = result["combined"]
            if scale == 1.0:
                total = image.astype(np.float64) if total is None else total + image
                accumulated += 1
                image = (total / accumulated).astype(np.float32)
            frame = Frame(clamp_for_half_float(image), index, len(schedule),
                          accumulated if scale == 1.0 else 0, time.perf_counter() - start,
                          generation)
            with self._lock:
                if not self._current(generation):
                    raise core.Cancelled("viewport job replaced")
                self._frame = frame


# ---------------------------------------------------------------------------------------------
# Blender side (main thread)

def frame_settings(scene, width, height):
    """The core settings of the scene for a width x height viewport region."""
    from . import props
    settings = props.settings_from_scene(scene)
    settings["width"], settings["height"] = int(width), int(height)
    return settings


def export_view(depsgraph, camera, warn):
    """The scene dict of an evaluated depsgraph seen by a viewport camera dict.

    export.export_scene needs a camera object; the viewport has none, so it gets a stand-in
    that carries the view (matrix, frame, clipping) and the result's camera is the view's.
    """
    from . import export
    scene = export.export_scene(depsgraph, warn, camera=_ViewCamera(camera))
    scene["camera"] = camera
    return scene


class _ViewCamera:
    """Quacks like a camera object for export.export_camera: the 3D View's camera."""

    type = 'CAMERA'
    name = "3D View"

    def __init__(self, camera):
        self.matrix_world = camera["to_world"]
        self.data = _ViewCameraData(camera)

    def evaluated_get(self, _depsgraph):
        return self


class _ViewCameraData:
    def __init__(self, camera):
        self.type = 'ORTHO' if camera["ortho"] else 'PERSP'
        self.clip_start, self.clip_end = camera["clip"]
        left, right, bottom, top = camera["plane"]
        z = 0.0 if camera["ortho"] else -1.0
        self._frame = [(right, top, z), (right, bottom, z), (left, bottom, z), (left, top, z)]

    def view_frame(self, scene=None):
        return self._frame


def _view_key(context):
    region, rv3d = context.region, context.region_data
    return (region.width, region.height, tuple(map(tuple, rv3d.view_matrix)),
            tuple(map(tuple, rv3d.window_matrix)))


class _EngineViewport:
    """What one RenderEngine instance keeps for its viewport (as its attribute _rsm_viewport).

    Blender frees the engine when the viewport leaves Rendered shading; this object goes with
    it (the worker thread holds only the session), and stops the passes still to come.
    """

    def __init__(self):
        self.session = ViewportSession()
        self.depsgraph_scene = None   # the exported scene dict without a camera
        self.view_key = None
        self.warnings = []
        self.texture = None
        self.texture_frame = None

    def __del__(self):
        self.session.stop()

    def restart(self, context, depsgraph):
        camera = camera_from_view(context.region_data.view_matrix,
                                  context.region_data.window_matrix)
        scene = dict(self.depsgraph_scene, camera=camera)
        settings = frame_settings(depsgraph.scene_eval, context.region.width,
                                  context.region.height)
        self.session.start(scene, settings)
        self.view_key = _view_key(context)


def _state(engine):
    state = getattr(engine, "_rsm_viewport", None)
    if state is None:
        state = _EngineViewport()
        engine._rsm_viewport = state
    return state


def _show(engine, text):
    try:
        engine.update_stats("", text)
    except Exception:  # an engine being freed
        pass


def view_update(engine, context, depsgraph):
    """The scene changed (or the viewport started): export it and restart the passes."""
    state = _state(engine)
    warnings = {}
    try:
        camera = camera_from_view(context.region_data.view_matrix,
                                  context.region_data.window_matrix)
        state.depsgraph_scene = export_view(depsgraph, camera,
                                            lambda m: warnings.setdefault(str(m)))
        state.warnings = list(warnings)
        state.restart(context, depsgraph)
    except core.Cancelled:
        pass
    except Exception as error:  # never let the viewport take Blender down
        from . import export
        if not isinstance(error, (ValueError, MemoryError, export.ExportError)):
            traceback.print_exc()
        state.session.stop()
        state.session = ViewportSession()
        _show(engine, f"RSM: {error}")
        state.depsgraph_scene = None


def view_draw(engine, context, depsgraph):
    """Draw the newest pass; restart when the view changed; redraw while passes run."""
    state = _state(engine)
    try:
        if state.depsgraph_scene is not None and _view_key(context) != state.view_key:
            state.restart(context, depsgraph)
        frame, error, busy = state.session.newest()
        if error:
            _show(engine, f"RSM: {error}")
        elif frame is not None:
            what = (f"sample {frame.accumulated}/{MAX_ACCUMULATED}" if frame.accumulated
                    else f"preview {frame.index + 1}")
            warn = f" | {len(state.warnings)} warnings (see F12 render)" if state.warnings else ""
            _show(engine, f"RSM {what} | {frame.seconds:.2f} s{warn}")
        if frame is not None:
            draw_pixels(engine, state, frame, depsgraph.scene, context.region)
        if busy:
            engine.tag_redraw()  # come back for the next pass
    except Exception as error:
        traceback.print_exc()
        _show(engine, f"RSM: {type(error).__name__}: {error}")


def draw_pixels(engine, state, frame, scene, region):
    """Upload the frame as an RGBA16F texture (once per frame) and draw it over the region,
    through Blender's display transform (bind_display_space_shader), as the custom render
    engine template in Blender's Python API docs does."""
    import gpu
    from gpu_extras.presets import draw_texture_2d

    if state.texture_frame is not frame:
        h, w = frame.pixels.shape[:2]
        buffer = gpu.types.Buffer('FLOAT', w * h * 4, frame.pixels.reshape(-1))
        state.texture = gpu.types.GPUTexture((w, h), format='RGBA16F', data=buffer)
        state.texture_frame = frame
    gpu.state.blend_set('ALPHA_PREMULT')
    engine.bind_display_space_shader(scene)
    draw_texture_2d(state.texture, (0, 0), region.width, region.height)
    engine.unbind_display_space_shader()
    gpu.state.blend_set('NONE')
