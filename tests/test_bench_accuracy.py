"""bench/accuracy_vs_time.py: its pieces on synthetic data, and a smoke run in both Blenders.

The smoke run renders one case of each axis at 32 x 32, one run each: the Cornell box with a
spot at one bounce (a 2 x 16 spp reference, two RSM settings, Cycles at 1 and 4 spp, Cycles +
OIDN Fast and High at 1 spp where the Blender has OpenImageDenoise), the same at two bounces
(RSM's default, Cycles at 1 spp) and the Cornell box lit by its emissive quad at 0 bounces
(likewise), and checks what comes out: the CSV, the plot, the tables, the presets and the
printed comparison, and that the settings reached the renders (two bounces brighter than one,
the denoised render closer to the reference than the raw one of its samples). No time is
checked; the stage times of the engine's stats line are checked to be there (the benchmark
reads them from Blender's render_stats handler).
"""

import csv
import hashlib
import importlib.util
import json
import math
import os
import subprocess

import numpy as np
import pytest

import blender_harness as bh

BENCH = os.path.join(bh.REPO, "bench", "accuracy_vs_time.py")
_spec = importlib.util.spec_from_file_location("accuracy_vs_time", BENCH)
av = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(av)

from rsm_render import core  # noqa: E402  (no bpy needed)

PRESETS_JSON = os.path.join(bh.REPO, "addon", "rsm_render", "presets.json")


def _load_presets_module():
    spec = importlib.util.spec_from_file_location(
        "rsm_presets", os.path.join(bh.REPO, "addon", "rsm_render", "presets.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------------------- pure pieces

def test_pareto_front():
    points = [(1.0, 0.5), (2.0, 0.3), (1.5, 0.6), (3.0, 0.3), (0.5, 0.9), (4.0, 0.1),
              (2.5, 0.35), (0.5, 1.0)]
    front = av.pareto_front(points)
    assert front == [4, 0, 1, 5]  # by time; (3.0, 0.3) ties (2.0, 0.3) and is slower
    for i, (t, e) in enumerate(points):
        dominated = any(t2 <= t and e2 <= e and (t2, e2) != (t, e) for t2, e2 in points)
        assert (i in front) == (not dominated), (i, points[i])


def _synthetic_sweep(seed=1, n=200):
    rng = np.random.default_rng(seed)
    t = np.exp(rng.uniform(np.log(0.05), np.log(5.0), n))
    e = 0.07 + 0.05 / np.sqrt(t) * rng.uniform(1.0, 3.0, n)  # a floor, and noise that falls
    return [(float(a), float(b)) for a, b in zip(t, e)]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_presets_are_picked_on_the_front(seed):
    points = _synthetic_sweep(seed)
    default = sorted(range(len(points)), key=lambda i: points[i][0])[len(points) // 2]
    d_err = points[default][1]
    picks = av.pick_presets(points, d_err)
    front = av.pareto_front(points)
    assert set(picks) <= {"DRAFT", "MEDIUM", "HIGH"} and "MEDIUM" in picks
    assert all(i in front for i in picks.values()), "a preset off the Pareto front"
    chosen = [picks[k] for k in ("DRAFT", "MEDIUM", "HIGH") if k in picks]
    times = [points[i][0] for i in chosen]
    errors = [points[i][1] for i in chosen]
    assert times == sorted(times) and errors == sorted(errors, reverse=True)
    # Medium: the fastest setting at least as accurate as the default settings.
    assert points[picks["MEDIUM"]][1] <= d_err
    assert all(not (p[1] <= d_err and p[0] < points[picks["MEDIUM"]][0]) for p in points)
    # Draft: the fastest within 1.5x the default's error.
    assert points[picks["DRAFT"]][1] <= 1.5 * d_err
    assert all(not (p[1] <= 1.5 * d_err and p[0] < points[picks["DRAFT"]][0])
               for p in points)
    lowest = min(e for _, e in points)
    target = d_err - av.HIGH_GAP_CLOSED * (d_err - lowest)
    assert points[picks["HIGH"]][1] <= target + 1e-12


def test_presets_skip_a_repeated_point():
    points = [(1.0, 0.10), (2.0, 0.09)]  # the default is already the best there is
    picks = av.pick_presets(points, 0.09)
    assert picks == {"DRAFT": 0, "MEDIUM": 1}


def test_cycles_curve_interpolation():
    spp = [1, 2, 4, 8, 16, 32]
    times = [0.02 * s for s in spp]
    errors = [0.8 / math.sqrt(s) for s in spp]  # error ~ time^-1/2: a line in log-log
    t, how = av.time_at_error(times, errors, 0.8 / math.sqrt(5.0))
    assert how == "interpolated" and t == pytest.approx(0.1, rel=1e-9)
    e, how = av.error_at_time(times, errors, 0.1)
    assert how == "interpolated" and e == pytest.approx(0.8 / math.sqrt(5.0), rel=1e-9)
    t, how = av.time_at_error(times, errors, 0.8 / math.sqrt(128.0))
    assert how == "extrapolated" and t == pytest.approx(0.02 * 128, rel=1e-9)
    t, how = av.time_at_error(times, errors, 2.0)
    assert how == "at most" and t == times[0]
    e, how = av.error_at_time(times, errors, 0.001)
    assert how == "not reached" and e == errors[0]
    # A noisy point above an earlier one does not make more samples look worse.
    noisy = errors[:3] + [errors[2] * 1.1] + errors[4:]
    e, _ = av.error_at_time(times, noisy, times[3])
    assert e <= errors[2]


def test_metrics():
    rng = np.random.default_rng(0)
    ref = rng.uniform(0.1, 0.5, (16, 16, 4))
    assert av.rel_rmse(ref, ref) == 0.0
    assert av.mean_bias(ref * 1.1, ref) == pytest.approx(0.1)
    assert av.rel_rmse(ref * 1.1, ref) == pytest.approx(
        np.sqrt(np.mean((0.1 * ref[..., :3]) ** 2)) / ref[..., :3].mean())
    assert av.corrected(0.05, 0.03) == pytest.approx(0.04)
    assert av.corrected(0.02, 0.03) == 0.0
    assert av.flip_error(ref, ref) == pytest.approx(0.0, abs=1e-6)
    assert 0.0 < av.flip_error(ref * 2.0, ref) < 1.0
    assert av.srgb(np.array([0.0, 1.0, 2.0])).tolist() == pytest.approx([0.0, 1.0, 1.0])


def test_plan_cases():
    cases = av.plan_cases(core.DEFAULT_SETTINGS, 256)
    ids = [c["id"] for c in cases]
    assert ids == ["cornell_box", "sun_room", "cornell_spot_b1", "cornell_spot_b2",
                   "cornell_spot_b4", "sun_room_b2", "sun_room_b4", "world_hdri_b0",
                   "cornell_emitter_b0", "cornell_many_400_b1"], \
        "the sun room at 1 bounce is the sweep's"
    default = av.rsm_default(core.DEFAULT_SETTINGS)
    by_id = {c["id"]: c for c in cases}
    for c in cases:
        assert all(c["rsm"][0][k] == default[k] for k in av.RSM_KEYS), c["id"]
        assert c["res"] == [256, 256]
    for cid in ("cornell_box", "sun_room"):
        assert by_id[cid]["bounces"] == 1 and by_id[cid]["denoise_spp"] == list(av.DENOISE_SPP)
        assert by_id[cid]["eevee"] == av.EEVEE_SAMPLES
        assert by_id[cid]["rsm"] == av.rsm_sweep(core.DEFAULT_SETTINGS)
    for cid in ("cornell_spot_b2", "sun_room_b4"):
        c = by_id[cid]
        assert c["axis"] == "bounces" and c["rsm"] == [default] and not c["denoise_spp"]
        assert c["ref_samples"] == av.AXIS_REF_SAMPLES and c["cycles_spp"] == list(av.BOUNCE_SPP)
    assert by_id["cornell_spot_b4"]["bounces"] == 4
    # The many-lights case: one bounce whatever the light cases' count, denoised Cycles, no
    # EEVEE, the camera samples varied from the defaults.
    many = by_id["cornell_many_400_b1"]
    assert many["axis"] == "light" and many["bounces"] == 1 and many["eevee"] == 0
    assert many["denoise_spp"] == list(av.DENOISE_SPP) and many["rsm"][0] == default
    assert {p["aa_samples"] for p in many["rsm"][1:]} == {4, 8, 32, 64}
    light = av.plan_cases(core.DEFAULT_SETTINGS, 64, axes=("light",), light_bounces=1,
                          many_scenes=())
    assert [(c["id"], c["bounces"]) for c in light] == [("world_hdri_b1", 1),
                                                        ("cornell_emitter_b1", 1)]
    assert all(c["denoise_spp"] and c["eevee"] for c in light)


def test_a_peers_run_at_1920_by_1080():
    assert av.parse_res("256") == (256, 256) and av.parse_res("1920x1080") == (1920, 1080)
    for bad in ("", "x", "1920x", "4", "1920x1080x2", "99999"):
        with pytest.raises(ValueError):
            av.parse_res(bad)
    cases = av.plan_cases(core.DEFAULT_SETTINGS, (1920, 1080), axes=("sweep",), sweep="peers")
    assert [c["id"] for c in cases] == ["cornell_box_1920x1080", "sun_room_1920x1080"]
    default = av.rsm_default(core.DEFAULT_SETTINGS)
    for c in cases:
        assert c["res"] == [1920, 1080] and c["rsm"][0] == default
        assert c["rsm"] == av.peers_sweep(core.DEFAULT_SETTINGS)
    # One value for every resolution, or one each; the sample counts capped per resolution.
    a = av.parse_args(["--res", "256", "1920x1080", "--sweep", "peers", "--ref-samples", "1024",
                       "256", "--max-spp", "128", "16"])
    assert a.res == [(256, 256), (1920, 1080)] and a.ref_samples == [1024, 256]
    assert max(a.cycles_spp_at[1]) == 16 and max(a.denoise_spp_at[1]) == 16
    assert max(a.cycles_spp_at[0]) == 128 and a.eevee_samples_at == [av.EEVEE_SAMPLES] * 2
    assert av.res_of(256) == (256, 256), "a renders.json of before [w, h]"


def test_light_sweep_varies_the_scene_s_own_light():
    d = core.DEFAULT_SETTINGS
    emitter = av.light_sweep(d, "cornell_emitter")
    world = av.light_sweep(d, "world_hdri")
    assert all("emitter_samples" in p and "world_samples" not in p for p in emitter)
    assert all("world_samples" in p and "emitter_samples" not in p for p in world)
    assert {p["emitter_samples"] for p in emitter} == {d["emitter_samples"] // 4,
                                                       d["emitter_samples"],
                                                       4 * d["emitter_samples"]}
    assert emitter[0]["emitter_samples"] == d["emitter_samples"]
    keys = [tuple(sorted(p.items())) for p in world]
    assert len(keys) == len(set(keys))
    assert "128 world rays" in av.describe(world[0])


def test_display_errors_and_the_fastest_at_equal_error():
    ref = np.full((4, 4, 4), 0.25)
    img = ref.copy()
    img[0, 0, :3] = 1.0  # one pixel of 16 in all three channels
    d = av.srgb(np.array([1.0]))[0] - av.srgb(np.array([0.25]))[0]
    assert av.srgb_rmse(img, ref) == pytest.approx(d / 4.0)
    assert av.display_share(img, ref) == pytest.approx(1 / 16)
    rows = [{"time_s": 1.0, "e": 0.3}, {"time_s": 0.5, "e": 0.2}, {"time_s": 2.0, "e": 0.1}]
    assert av.fastest_at(rows, "e", 0.2) is rows[1]
    assert av.fastest_at(rows, "e", 0.15) is rows[2]
    assert av.fastest_at(rows, "e", 0.05) is None


def test_a_zero_error_keeps_the_curve_finite():
    # Below the reference's noise the corrected error is 0: the curve must still interpolate.
    t, how = av.time_at_error([0.1, 0.2, 0.4], [0.2, 0.1, 0.0], 0.05)
    assert how == "interpolated" and 0.2 < t < 0.4


def test_stats_line_is_parsed():
    line = ("Fra:1 Mem:11M | Time:00:00.36 | Export 0.01s | Raster 0.02s | Shadow 0.04s | "
            "RSM 0.01s | Rays 0.00s | Bounces 0.03s (4 ran) | Gather 0.01s | "
            "Interpolation 0.23s (79% interpolated, grid 8 px) | "
            "World 0.00s | Emitters 0.00s | Shade 0.04s | "
            "Hand-back 0.00s | Lights: 1 direct, 1 shadowed, 1 bounce")
    stages = av.parse_stats(line)
    assert list(stages) == list(av.STAGES)
    assert stages["Interpolation"] == 0.23 and stages["Hand-back"] == 0.0
    assert stages["Bounces"] == 0.03


def test_the_sweep_covers_the_default_and_the_presets():
    sweep = av.rsm_sweep(core.DEFAULT_SETTINGS)
    keys = [tuple(p[k] for k in av.RSM_KEYS) for p in sweep]
    assert len(keys) == len(set(keys))
    assert sweep[0] == av.rsm_default(core.DEFAULT_SETTINGS)
    presets = _load_presets_module()
    assert tuple(presets.KEYS) == av.PRESET_KEYS, "the presets set what the benchmark sweeps"
    default = av.rsm_default(core.DEFAULT_SETTINGS)
    at_default_visibility = {tuple(p[k] for k in av.PRESET_KEYS) for p in sweep
                             if all(p[k] == default[k] for k in av.RSM_KEYS
                                    if k not in av.PRESET_KEYS)}
    with open(PRESETS_JSON) as f:
        doc = json.load(f)
    assert doc["written_by"].startswith("bench/accuracy_vs_time.py")
    picked = [p for p in doc["presets"]]
    assert picked and {p["id"] for p in picked} <= {"DRAFT", "MEDIUM", "HIGH"}
    for p in picked:
        assert tuple(p["settings"][k] for k in av.PRESET_KEYS) in at_default_visibility, (
            f"preset {p['id']} is not a setting the benchmark measures")
    # Points of one Pareto front: slower ones are more accurate.
    times = [p["time_s"] for p in picked]
    errors = [p["rel_rmse"] for p in picked]
    assert times == sorted(times) and errors == sorted(errors, reverse=True)


def test_preset_matching_and_apply_without_blender():
    presets = _load_presets_module()

    class Settings:
        pass

    s = Settings()
    for k, v in av.rsm_default(core.DEFAULT_SETTINGS).items():
        setattr(s, k, v)
    for p in presets.PRESETS:
        presets.apply(s, p["id"])
        assert presets.matching(s) == p["id"]
        assert {k: getattr(s, k) for k in p["settings"]} == pytest.approx(p["settings"])
    s.samples += 1
    assert presets.matching(s) == presets.CUSTOM
    items = presets.enum_items()
    assert items[-1][0] == presets.CUSTOM
    assert all(" s, " in desc and "% from Cycles" in desc for _, _, desc, _ in items[:-1])


# ----------------------------------------------------------------------------- smoke run

def _digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


PUBLISHED = (PRESETS_JSON, av.README, av.README_FIGURE)


@pytest.fixture(scope="session")
def smoke_runs(request, tmp_path_factory):
    """smoke_runs(blender) -> (returncode, stdout, stderr, out dir, digests before) of the
    smoke run in that Blender.

    The first test that asks starts the smoke run of every Blender whose test_smoke_run is
    selected, all at once (each is mostly one thread of Python: imports, scene set-up,
    matplotlib), and each test waits for its own: on this 2-core machine the two runs then take
    about as long as one. Output goes to files, so that a run never waits on a full pipe."""
    blenders = []
    for item in request.session.items:
        callspec = getattr(item, "callspec", None)
        if getattr(item, "originalname", "") == "test_smoke_run" and callspec is not None:
            name = callspec.params.get("blender")
            if name in bh.BLENDERS and name not in blenders:
                blenders.append(name)
    before = {p: _digest(p) for p in PUBLISHED if os.path.exists(p)}
    runs = {}
    for name in blenders:
        base = tmp_path_factory.mktemp(f"smoke-{name}")
        cmd = bh.script_command(name, BENCH, "--smoke", "--out", str(base / "bench"))
        logs = [open(base / "stdout.txt", "w+"), open(base / "stderr.txt", "w+")]
        runs[name] = (subprocess.Popen(cmd, stdout=logs[0], stderr=logs[1], text=True,
                                       cwd=bh.REPO), logs, base / "bench")
    results = {}

    def get(name):
        if name not in results:
            proc, logs, out = runs[name]
            proc.wait(timeout=600)
            texts = []
            for log in logs:
                log.seek(0)
                texts.append(log.read())
                log.close()
            results[name] = (proc.returncode, texts[0], texts[1], out, before)
        return results[name]
    yield get
    for proc, logs, _ in runs.values():
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for log in logs:
            log.close()


@pytest.mark.blender
def test_smoke_run(blender, smoke_runs):
    returncode, stdout, stderr, out, before = smoke_runs(blender)
    assert returncode == 0, (stdout + stderr)[-4000:]
    assert {p: _digest(p) for p in before} == before, "a smoke run changed a committed file"

    with open(out / "accuracy.csv") as f:
        rows = list(csv.DictReader(f))
    by_case = {}
    for r in rows:
        by_case.setdefault(r["case"], []).append(r)
    assert list(by_case) == ["cornell_spot", "cornell_spot_b2", "cornell_emitter_b0"]
    sweep = by_case["cornell_spot"]
    cycles = [r for r in sweep if r["method"] == "cycles"]
    rsm = [r for r in sweep if r["method"] == "rsm"]
    assert [int(r["cycles_spp"]) for r in cycles] == [1, 4]
    assert len(rsm) == 2
    for r in rows:
        for column in ("time_s", "rel_rmse", "rel_rmse_measured", "ref_noise", "bias", "flip",
                       "srgb_rmse", "fail_share", "ref_srgb_rmse"):
            assert math.isfinite(float(r[column])), (column, r)
        assert float(r["rel_rmse"]) <= float(r["rel_rmse_measured"])
        assert 0.0 <= float(r["fail_share"]) <= 1.0
    stage_columns = [c for c in av.CSV_COLUMNS if c.startswith("stage_")]
    assert len(stage_columns) == 12  # export, raster, shadow, RSM, rays, bounces, gather,
    # interpolation, world, emitters, shade, hand-back: from the stats line
    for r in (r for r in rows if r["method"] == "rsm"):
        for column in stage_columns:
            assert r[column] != "" and math.isfinite(float(r[column])), (
                f"{column} missing: the stats line lacks a stage")
    assert sum(int(r["pareto"] or 0) for r in rsm) >= 1
    assert sum(int(r["default"] or 0) for r in rsm) == 1

    # The denoised peer (Blender 4.5's Cycles has OpenImageDenoise, Debian's 3.4 has not).
    oidn = {r["denoiser"]: r for r in sweep if r["method"].startswith("cycles_oidn_")}
    if blender == "bpy":
        assert set(oidn) == {"fast", "high"} and all(r["cycles_spp"] == "1"
                                                     for r in oidn.values())
        raw1 = float(cycles[0]["rel_rmse_measured"])
        for r in oidn.values():
            assert float(r["rel_rmse_measured"]) < 0.8 * raw1, (
                "a denoised render as far from the reference as the raw one: not denoised?")
        for phrase in ("fastest Cycles + OIDN at RSM's rel RMSE: ",
                       "fastest Cycles + OIDN at RSM's FLIP: "):
            assert phrase in stdout, f"summary lacks {phrase!r}:\n{stdout[-3000:]}"
    else:
        assert not oidn and "without OpenImageDenoise" in stdout
    with np.load(out / "renders.npz") as images:
        if blender == "bpy":
            fast, high = images["cornell_spot/oidn_fast/1"], images["cornell_spot/oidn_high/1"]
            assert not np.array_equal(fast, high), "Fast and High denoised alike"
        # The bounce count reached both renderers: two bounces are brighter than one.
        for one, two in (("cornell_spot/rsm/0", "cornell_spot_b2/rsm/0"),
                         ("cornell_spot/ref0", "cornell_spot_b2/ref0")):
            assert images[two][..., :3].mean() > 1.03 * images[one][..., :3].mean(), (one, two)

    bounce = by_case["cornell_spot_b2"]
    assert {r["bounces"] for r in bounce} == {"2"}
    assert [r["method"] for r in bounce] == ["rsm", "cycles"] and bounce[0]["default"] == "1"
    light = by_case["cornell_emitter_b0"]
    assert {r["bounces"] for r in light} == {"0"} and light[0]["emitter_samples"] == str(
        core.DEFAULT_SETTINGS["emitter_samples"])

    png = out / "accuracy_cornell_spot.png"
    with open(png, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert (out / "accuracy_cornell.png").exists()
    table = (out / "accuracy_cornell_spot.md").read_text()
    assert av.TABLE_HEADER in table
    assert "Cycles | 4 spp" in table
    summary = (out / "accuracy_summary.md").read_text()
    assert "| cornell_spot | 1 |" in summary and "| cornell_spot | 2 |" in summary
    assert ("fastest Cycles + OIDN at RSM's rel RMSE" in summary) == (blender == "bpy")

    with open(out / "presets.json") as f:
        doc = json.load(f)
    front = [r for r in rsm if r["pareto"] == "1"]
    for p in doc["presets"]:
        match = [r for r in front
                 if all(float(r[k]) == pytest.approx(float(v)) for k, v in p["settings"].items())]
        assert match, f"preset {p['id']} is not a point of the measured front"
        assert match[0]["preset"] == p["id"]

    for phrase in ("RSM default (", "Cycles at RSM's error (", "Cycles / RSM time = ",
                   "Cycles at RSM's time (", "Cycles / RSM error = ",
                   "bounce axis (RSM default against Cycles with as many diffuse bounces):"):
        assert phrase in stdout, f"summary lacks {phrase!r}:\n{stdout[-3000:]}"
