/* test_render.c: analytic scenes (a plane under a point light and under a sun), a sun's shadow
 * where it must fall, thread-count independence, finite and non-negative indirect light, the
 * gather against the brute-force sum, a spot's RSM flux, cancelling, and NULL planes. */
#include "test_util.h"

#include <float.h>

#include "rsm_gather.h"
#include "rsm_reflective.h"

static const double PI = 3.14159265358979323846;
/* The gather's two paths: the share of the sum and of one value they may differ by
   (test_gather_paths_agree). */
static const double GATHER_PATHS_SUM = 5e-5, GATHER_PATHS_PIXEL = 2e-4;

/* A 200 m square floor at z = 0 (normal +Z), albedo 0.8. */
static void floor_scene(tu_scene *s)
{
    tu_scene_init(s);
    int m = tu_material(s, 0.8f, 0.8f, 0.8f, 0, 0, 0);
    const float c[3] = {-100, -100, 0}, u[3] = {200, 0, 0}, v[3] = {0, 200, 0};
    tu_quad(s, c, u, v, m);
    for (size_t i = 0; i < s->nv; i++) s->normals[3 * i + 2] = 1.0f;
}

/* An orthographic camera 10 m up looking straight down at [-half, half]^2 of the floor. */
static void camera_down(tu_scene *s, float half)
{
    tu_camera_down(&s->camera, 1, 0, 0, 10, half, half, 0.1f, 100.0f);
}

static rsm_status render(const tu_scene *s, const rsm_settings *set, tu_image *im, rsm_stats *stats)
{
    rsm_scene sc = tu_scene_view(s);
    tu_image_alloc(im, set->width, set->height);
    char error[RSM_ERROR_LEN];
    rsm_status st = rsm_render(&sc, set, &im->out, stats, NULL, error);
    CHECK_STATUS(st, RSM_OK, error);
    if (st == RSM_OK) CHECK_INT_EQ(tu_count_nonfinite(im), 0);
    return st;
}

/* Floor under a point light of 1000 W at h = 2 m: E(r) = P/(4 pi) h / (h^2 + r^2)^(3/2) and the
   outgoing radiance rho/pi E; at the foot 0.8/pi * 1000/(16 pi) = 5.066. */
static void test_point_light_on_plane(void)
{
    enum { N = 33 };
    const double P = 1000.0, h = 2.0, rho = 0.8;
    for (int shadows = 0; shadows < 2; shadows++) {
        tu_scene s;
        floor_scene(&s);
        camera_down(&s, 1.0f);
        float *l = tu_light(&s, RSM_LIGHT_POINT, (float)P);
        tu_light_pos(l, 0, 0, (float)h);
        l[RSM_L_use_shadow] = (float)shadows;
        rsm_settings set;
        tu_settings(&set, N, N);
        set.threads = 2;
        tu_image im;
        if (render(&s, &set, &im, NULL) == RSM_OK) {
            const double foot = rho / PI * P / (4.0 * PI * h * h);
            CHECK_REL(tu_px(&im, 1, N / 2, N / 2, 0), foot, 0.005);
            CHECK_REL(tu_px(&im, 0, N / 2, N / 2, 1), foot, 0.005);
            CHECK_NEAR(tu_px(&im, 2, N / 2, N / 2, 2), 0.0, 1e-6); /* a plane lights nothing of itself */
            int64_t bad = 0;
            for (int y = 0; y < N; y++)
                for (int x = 0; x < N; x++) {
                    double px = (x + 0.5) / N * 2.0 - 1.0, py = (y + 0.5) / N * 2.0 - 1.0;
                    double r2 = px * px + py * py;
                    double want = rho / PI * P / (4.0 * PI) * h / pow(h * h + r2, 1.5);
                    double got = tu_px(&im, 1, x, y, 0);
                    if (!(fabs(got - want) <= 0.005 * want)) {
                        if (bad++ < 3)
                            fprintf(stderr, "    pixel (%d, %d): %g, expected %g\n", x, y, got, want);
                    }
                    if (!(tu_px(&im, 7, x, y, 0) > 0.99f)) bad++; /* unshadowed */
                }
            CHECK_MSG(bad == 0, "shadows %d: %lld pixels off the analytic irradiance", shadows, (long long)bad);
        }
        tu_image_free(&im);
    }
}

/* A sun of 3 W/m^2 straight down: rho/pi * 3 = 0.764 everywhere, shadows on or off. */
static void test_sun_on_plane(void)
{
    enum { N = 24 };
    for (int shadows = 0; shadows < 2; shadows++)
        for (int aa = 1; aa <= 4; aa *= 4) {
            tu_scene s;
            floor_scene(&s);
            camera_down(&s, 3.0f);
            float *l = tu_light(&s, RSM_LIGHT_SUN, 3.0f);
            l[RSM_L_use_shadow] = (float)shadows;
            l[RSM_L_radius] = 0.01f; /* soft shadows on: the filter must not darken an open plane */
            rsm_settings set;
            tu_settings(&set, N, N);
            set.aa_samples = aa;
            tu_image im;
            if (render(&s, &set, &im, NULL) == RSM_OK) {
                const double want = 0.8 / PI * 3.0;
                int64_t bad = 0;
                for (int y = 0; y < N; y++)
                    for (int x = 0; x < N; x++)
                        for (int c = 0; c < 3; c++) {
                            double got = tu_px(&im, 0, x, y, c);
                            if (!(fabs(got - want) <= 0.005 * want)) {
                                if (bad++ < 3)
                                    fprintf(stderr, "    pixel (%d, %d): %g, expected %g\n", x, y, got, want);
                            }
                        }
                CHECK_MSG(bad == 0, "shadows %d, aa %d: %lld values off %g", shadows, aa, (long long)bad, want);
                CHECK_REL(tu_px(&im, 1, 3, 17, 2), want, 0.005);
            }
            tu_image_free(&im);
        }
}

/* A strip at z = 1 over x in [-0.25, 0.25] under a sun shining toward +X at 45 degrees: its
   shadow falls on the floor at x in [0.75, 1.25], not at -1 (a mirrored map) nor under it. */
static void test_sun_shadow_lands_right(void)
{
    enum { N = 64 };
    tu_scene s;
    floor_scene(&s);
    int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    const float c[3] = {-0.25f, -20, 1}, u[3] = {0.5f, 0, 0}, v[3] = {0, 40, 0};
    tu_quad(&s, c, u, v, m);
    camera_down(&s, 2.0f);
    float *l = tu_light(&s, RSM_LIGHT_SUN, 3.0f);
    tu_light_dir(l, 1.0f, 0.0f, -1.0f);
    rsm_settings set;
    tu_settings(&set, N, N);
    set.shadow_map_size = 512;
    tu_image im;
    if (render(&s, &set, &im, NULL) == RSM_OK) {
        const double lit = 0.8 / PI * 3.0 / sqrt(2.0);
        for (int y = 4; y < N; y += 16) {
            /* Column x covers [x/16 - 2, (x+1)/16 - 2]. */
            for (int x = 0; x < N; x++) {
                double wx = (x + 0.5) / 16.0 - 2.0;
                float d = tu_px(&im, 1, x, y, 0), sh = tu_px(&im, 7, x, y, 0);
                if (wx > 0.85 && wx < 1.15) {
                    CHECK_MSG(d < 0.05 * lit && sh < 0.05f, "pixel (%d, %d) at x = %.3f should be in shadow: "
                              "direct %g, shadow %g", x, y, wx, d, sh);
                } else if ((wx > -1.9 && wx < -0.35) || (wx > 1.4 && wx < 1.9)) {
                    CHECK_MSG(fabs(d - lit) < 0.01 * lit && sh > 0.99f, "pixel (%d, %d) at x = %.3f should be "
                              "lit: direct %g (expected %g), shadow %g", x, y, wx, d, lit, sh);
                }
            }
        }
    }
    tu_image_free(&im);
}

/* A point or spot light closer to the floor than a float can square (1e-20 m): the sample at its
   foot must still get a finite value (Cycles bounds it with the light's radius). */
static void test_light_touching_surface(void)
{
    enum { N = 17 }; /* odd: the centre sample is exactly at the light's foot */
    for (int type = 0; type < 2; type++) {
        tu_scene s;
        floor_scene(&s);
        camera_down(&s, 1.0f);
        float *l = tu_light(&s, type == 0 ? RSM_LIGHT_POINT : RSM_LIGHT_SPOT, 1000.0f);
        tu_light_pos(l, 0, 0, 1e-20f);
        l[RSM_L_use_shadow] = 0.0f;
        l[RSM_L_radius] = 0.1f;
        rsm_settings set;
        tu_settings(&set, N, N);
        set.indirect = 0;
        rsm_scene sc = tu_scene_view(&s);
        tu_image im;
        tu_image_alloc(&im, N, N);
        char error[RSM_ERROR_LEN];
        rsm_status st = rsm_render(&sc, &set, &im.out, NULL, NULL, error);
        CHECK_STATUS(st, RSM_OK, error);
        if (st == RSM_OK)
            CHECK_MSG(tu_count_nonfinite(&im) == 0, "%s light 1e-20 m over the floor: centre pixel %g",
                      type == 0 ? "point" : "spot", tu_px(&im, 0, N / 2, N / 2, 0));
        tu_image_free(&im);
    }
}

/* A direction given with a huge length is either refused or means what it says: a spot along
   (1e30, 0, 0) lights the floor as one along (1, 0, 0) does (here: not below it). */
static void test_huge_direction(void)
{
    enum { N = 16 };
    tu_image ref, im;
    for (int k = 0; k < 2; k++) {
        tu_scene s;
        floor_scene(&s);
        camera_down(&s, 3.0f);
        float *l = tu_light(&s, RSM_LIGHT_SPOT, 1000.0f);
        tu_light_pos(l, 0, 0, 1);
        tu_light_dir(l, k ? 1e30f : 1.0f, 0, k ? -1e29f : -0.1f);
        rsm_settings set;
        tu_settings(&set, N, N);
        set.indirect = 0;
        rsm_scene sc = tu_scene_view(&s);
        tu_image *out = k ? &im : &ref;
        tu_image_alloc(out, N, N);
        char error[RSM_ERROR_LEN];
        rsm_status st = rsm_render(&sc, &set, &out->out, NULL, NULL, error);
        if (k == 0) {
            CHECK_STATUS(st, RSM_OK, error);
        } else if (st == RSM_ERR_INVALID) {
            CHECK_HAS(error, "dir");
        } else {
            CHECK_STATUS(st, RSM_OK, error);
            double sum_ref = 0, sum = 0;
            for (size_t i = 0; i < tu_plane_len(&im, 1); i++) {
                sum_ref += ref.plane[1][i];
                sum += im.plane[1][i];
            }
            CHECK_MSG(fabs(sum - sum_ref) <= 1e-3 * sum_ref,
                      "spot along (1e30, 0, -1e29): total direct %g, along (1, 0, -0.1): %g", sum, sum_ref);
        }
    }
    tu_image_free(&ref);
    tu_image_free(&im);
}

/* A Cornell-like box: floor, back wall, red left wall, green right wall, a block; one light of
   each type; seen from the open front. */
static void cornell(tu_scene *s)
{
    tu_scene_init(s);
    int white = tu_material(s, 0.8f, 0.8f, 0.8f, 0, 0, 0);
    int red = tu_material(s, 0.8f, 0.1f, 0.1f, 0, 0, 0);
    int green = tu_material(s, 0.1f, 0.8f, 0.1f, 0, 0, 0);
    int lamp = tu_material(s, 0.0f, 0.0f, 0.0f, 5.0f, 5.0f, 4.0f);
    const float fc[3] = {-1, -1, 0}, fu[3] = {2, 0, 0}, fv[3] = {0, 2, 0};
    tu_quad(s, fc, fu, fv, white); /* floor, +Z */
    const float bc[3] = {-1, 1, 0}, bu[3] = {2, 0, 0}, bv[3] = {0, 0, 2};
    tu_quad(s, bc, bu, bv, white); /* back wall */
    const float lc[3] = {-1, -1, 0}, lu[3] = {0, 0, 2}, lv[3] = {0, 2, 0};
    tu_quad(s, lc, lu, lv, red);
    const float rc[3] = {1, -1, 0}, ru[3] = {0, 2, 0}, rv[3] = {0, 0, 2};
    tu_quad(s, rc, ru, rv, green);
    const float kc[3] = {-0.2f, 0.1f, 0.6f}, ku[3] = {0.5f, 0.1f, 0}, kv[3] = {-0.1f, 0.5f, 0};
    tu_quad(s, kc, ku, kv, white); /* a floating block's top */
    const float ec[3] = {-0.2f, -0.2f, 1.99f}, eu[3] = {0, 0.4f, 0}, ev[3] = {0.4f, 0, 0};
    tu_quad(s, ec, eu, ev, lamp); /* an emitter, facing down */
    float *l = tu_light(s, RSM_LIGHT_SPOT, 300.0f);
    tu_light_pos(l, 0.3f, -0.2f, 1.9f);
    tu_light_dir(l, -0.2f, 0.3f, -1.0f);
    l[RSM_L_spot_size] = 1.2f;
    l[RSM_L_spot_blend] = 0.2f;
    l[RSM_L_radius] = 0.05f;
    l = tu_light(s, RSM_LIGHT_POINT, 80.0f);
    tu_light_pos(l, -0.5f, 0.5f, 1.5f);
    l[RSM_L_power_b] = 40.0f;
    l = tu_light(s, RSM_LIGHT_SUN, 1.5f);
    tu_light_dir(l, 0.4f, 0.6f, -1.0f);
    l[RSM_L_radius] = 0.02f;
    l = tu_light(s, RSM_LIGHT_AREA, 60.0f);
    tu_light_pos(l, 0.0f, 0.0f, 1.98f);
    l[RSM_L_size_x] = 0.5f;
    l[RSM_L_size_y] = 0.3f;
    l[RSM_L_shape] = 1.0f;
    l[RSM_L_map_size] = 24.0f;
    const float eye[3] = {0.1f, -3.5f, 1.1f}, target[3] = {0, 0, 0.9f}, up[3] = {0, 0, 1};
    tu_camera_look_at(&s->camera, 0, eye, target, up);
    s->camera.plane[0] = -0.36f;
    s->camera.plane[1] = 0.36f;
    s->camera.plane[2] = -0.3f;
    s->camera.plane[3] = 0.3f;
    s->camera.clip_start = 0.1f;
    s->camera.clip_end = 50.0f;
    s->background[0] = 0.02f;
    s->background[1] = 0.03f;
    s->background[2] = 0.05f;
}

static void cornell_settings(rsm_settings *set)
{
    tu_settings(set, 40, 33);
    set->aa_samples = 4;
    set->samples = 48;
    set->map_size = 32;
    set->shadow_map_size = 128;
    set->interp_step = 3;
}

/* Byte-identical planes for 1, 2, 3 and all threads, with every feature on, by each of the
   gather's paths (test_gather_paths_agree compares the paths). */
static void test_threads_identical(void)
{
    tu_scene s;
    cornell(&s);
    for (int v = 0; v < 4; v++) {
        const int variant = v & 1;
        rsm_gather_set_path(v < 2 ? RSM_GATHER_PATH_AUTO : RSM_GATHER_PATH_PORTABLE);
        rsm_settings set;
        cornell_settings(&set);
        if (variant) {
            set.interpolation = 0;
            set.weighting = 1;
            set.film_transparent = 1;
            set.seed = 12345;
        }
        tu_image ref;
        rsm_stats st_ref;
        if (render(&s, &set, &ref, &st_ref) != RSM_OK) { tu_image_free(&ref); continue; }
        const int counts[3] = {2, 3, 0};
        for (int t = 0; t < 3; t++) {
            set.threads = counts[t];
            tu_image im;
            rsm_stats st;
            if (render(&s, &set, &im, &st) == RSM_OK) {
                for (int p = 0; p < TU_N_PLANES; p++)
                    CHECK_MSG(memcmp(ref.plane[p], im.plane[p], tu_plane_len(&im, p) * sizeof(float)) == 0,
                              "variant %d, gather path %d: plane %s differs between 1 and %d threads",
                              variant, rsm_gather_path(), TU_PLANE_NAMES[p], counts[t]);
                CHECK_INT_EQ(st.gather_samples, st_ref.gather_samples);
                CHECK(st.interpolated_share == st_ref.interpolated_share);
            }
            tu_image_free(&im);
        }
        tu_image_free(&ref);
    }
    rsm_gather_set_path(RSM_GATHER_PATH_AUTO);
}

/* Past 16 lights (csrc/rsm_many_lights.h): 30 equal point lights, none lighting 5 % of the
   view alone, are all by ray; every light's plan goes to the output's room for it (past the
   stats' 64), whatever the stats held before the call; the same pixels for 1 and 3 threads. */
static void test_many_lights(void)
{
    tu_scene s;
    cornell(&s);
    s.nl = 0;
    for (int i = 0; i < 30; i++) {
        float *l = tu_light(&s, RSM_LIGHT_POINT, 2.0f);
        tu_light_pos(l, -0.8f + 0.05f * (float)i, -0.5f + 0.05f * (float)(i % 7), 1.3f + 0.02f * (float)i);
    }
    rsm_settings set;
    cornell_settings(&set);
    tu_image a, b;
    rsm_light_plan plans[30];
    rsm_stats st;
    memset(&st, 0xab, sizeof st); /* an output: what it held is not read */
    rsm_scene sc = tu_scene_view(&s);
    char error[RSM_ERROR_LEN];
    for (int t = 0; t < 2; t++) {
        tu_image *im = t ? &b : &a;
        tu_image_alloc(im, set.width, set.height);
        im->out.light_plan = plans;
        im->out.light_plan_capacity = 30;
        set.threads = t ? 3 : 1;
        CHECK_STATUS(rsm_render(&sc, &set, &im->out, &st, NULL, error), RSM_OK, error);
        CHECK_INT_EQ(tu_count_nonfinite(im), 0);
    }
    CHECK_INT_EQ(st.n_plan, 30);
    CHECK_INT_EQ(st.lights_by_ray, 30);
    CHECK_INT_EQ(st.faces_rendered, 0);
    CHECK(st.many_rays > 0);
    CHECK_HAS(st.lights_summary, "30 point lights: 0 mapped, 30 by ray");
    for (int l = 0; l < 30; l++) CHECK(plans[l].by_ray && plans[l].direct && plans[l].shadow_views == 0);
    for (int p = 0; p < TU_N_PLANES; p++)
        CHECK_MSG(memcmp(a.plane[p], b.plane[p], tu_plane_len(&a, p) * sizeof(float)) == 0,
                  "plane %s differs between 1 and 3 threads", TU_PLANE_NAMES[p]);
    tu_image_free(&a);
    tu_image_free(&b);
}

/* The Cornell box scaled by s (positions, camera, light positions, sizes and radii; point, spot
   and area powers by s^2, which keeps the irradiance) renders the same image: the core's lengths
   are relative to the scene (rsm_light.c). Not to the bit: rounding moves a few edge samples. */
static void scale_scene(tu_scene *s, float k)
{
    for (size_t i = 0; i < 3 * s->nv; i++) s->positions[i] *= k;
    for (int r = 0; r < 3; r++) s->camera.to_world[4 * r + 3] *= k;
    if (s->camera.ortho)
        for (int i = 0; i < 4; i++) s->camera.plane[i] *= k;
    s->camera.clip_start *= k;
    s->camera.clip_end *= k;
    for (size_t l = 0; l < s->nl; l++) {
        float *row = s->lights + (size_t)RSM_LIGHT_STRIDE * l;
        for (int c = 0; c < 3; c++) row[RSM_L_pos_x + c] *= k;
        if (row[RSM_L_type] != RSM_LIGHT_SUN) {
            for (int c = 0; c < 3; c++) row[RSM_L_power_r + c] *= k * k;
            row[RSM_L_radius] *= k;
        }
        row[RSM_L_size_x] *= k;
        row[RSM_L_size_y] *= k;
    }
}

static void test_scale_invariance(void)
{
    tu_scene s;
    cornell(&s);
    rsm_settings set;
    cornell_settings(&set);
    set.threads = 2;
    tu_image ref;
    if (render(&s, &set, &ref, NULL) != RSM_OK) { tu_image_free(&ref); return; }
    const float scales[2] = {1e-3f, 1e3f};
    for (int i = 0; i < 2; i++) {
        tu_scene t = s;
        scale_scene(&t, scales[i]);
        tu_image im;
        if (render(&t, &set, &im, NULL) == RSM_OK) {
            for (int p = 0; p < 3; p++) { /* combined, direct, indirect */
                double sum_ref = 0, sum = 0;
                int64_t far = 0, n = 0;
                for (int y = 0; y < set.height; y++)
                    for (int x = 0; x < set.width; x++)
                        for (int c = 0; c < 3; c++) {
                            double a = tu_px(&ref, p, x, y, c), b = tu_px(&im, p, x, y, c);
                            sum_ref += a;
                            sum += b;
                            far += fabs(a - b) > 0.02 * fabs(a) + 1e-4;
                            n++;
                        }
                CHECK_MSG(fabs(sum - sum_ref) <= 0.01 * sum_ref, "scale %g, plane %s: mean %g, unscaled %g",
                          scales[i], TU_PLANE_NAMES[p], sum / (double)n, sum_ref / (double)n);
                CHECK_MSG(far <= n / 20, "scale %g, plane %s: %lld of %lld values differ by more than 2 %%",
                          scales[i], TU_PLANE_NAMES[p], (long long)far, (long long)n);
            }
        }
        tu_image_free(&im);
    }
    tu_image_free(&ref);
}

/* The sampled gather's AVX-512 path against the portable one, on the Cornell box with its four
   lights (a spot, a point light's six perspective faces, a sun's orthographic map, an area
   light), with each weighting. Both read the same compact texels (the same half-precision
   flux), so they differ only by the AVX-512 path's reciprocal estimates (under 2^-14 each, two
   a sample: at most 1.2e-4 of it), its fused products and its summation order (float
   roundings); measured: 2.7e-5 of a value at most, 1.4e-5 of the sum. */
static void test_gather_paths_agree(void)
{
    rsm_gather_set_path(RSM_GATHER_PATH_AVX512);
    const int have = rsm_gather_path() == RSM_GATHER_PATH_AVX512;
    rsm_gather_set_path(RSM_GATHER_PATH_AUTO);
    if (!have) {
        printf("     (this CPU has no AVX-512: only the portable path runs)\n");
        return;
    }
    tu_scene s;
    cornell(&s);
    for (int weighting = 0; weighting < 3; weighting++) {
        rsm_settings set;
        cornell_settings(&set);
        set.aa_samples = 1;
        set.interpolation = 0;
        set.visibility = 0;
        set.samples = 256;
        set.weighting = weighting;
        set.threads = 2;
        tu_image im[2];
        rsm_status st[2];
        const int paths[2] = {RSM_GATHER_PATH_PORTABLE, RSM_GATHER_PATH_AVX512};
        for (int k = 0; k < 2; k++) {
            rsm_gather_set_path(paths[k]);
            st[k] = render(&s, &set, &im[k], NULL);
        }
        rsm_gather_set_path(RSM_GATHER_PATH_AUTO);
        if (st[0] == RSM_OK && st[1] == RSM_OK) {
            double sum[2] = {0, 0}, worst = 0;
            int64_t far = 0, n = 0;
            for (int y = 0; y < set.height; y++)
                for (int x = 0; x < set.width; x++)
                    for (int c = 0; c < 3; c++) {
                        const double a = tu_px(&im[0], 2, x, y, c), b = tu_px(&im[1], 2, x, y, c);
                        sum[0] += a;
                        sum[1] += b;
                        const double rel = fabs(a - b) / fmax(fabs(a), 1e-6);
                        worst = fmax(worst, rel);
                        far += rel > GATHER_PATHS_PIXEL;
                        n++;
                    }
            printf("     weighting %d: indirect sums %.7g, %.7g; largest relative difference %.2e\n",
                   weighting, sum[0], sum[1], worst);
            CHECK_MSG(fabs(sum[1] - sum[0]) <= GATHER_PATHS_SUM * sum[0],
                      "weighting %d: the paths' indirect sums %g and %g", weighting, sum[0], sum[1]);
            CHECK_MSG(far == 0, "weighting %d: %lld of %lld values differ by more than %g",
                      weighting, (long long)far, (long long)n, GATHER_PATHS_PIXEL);
        }
        tu_image_free(&im[0]);
        tu_image_free(&im[1]);
    }
}

/* Light powers from 1e-15 to 1e20 W (the largest the core takes) give the same image scaled:
   each map's flux is scaled by its largest into half's range before it is rounded (65504 is
   half's largest), so no texel overflows or flushes to zero, and a light k times as bright
   stores the same halves but where a float rounding moves one across a half's rounding
   boundary (by 2^-11 of that texel). Bound: 1e-4 of a value (as tests/test_core_stability.py
   asks of the whole image); measured 5e-7. */
static void test_extreme_flux(void)
{
    tu_scene s;
    cornell(&s);
    rsm_settings set;
    cornell_settings(&set);
    set.interpolation = 0;
    set.threads = 2;
    set.prune_radiance = 0.0f; /* the plan's absolute threshold would drop the dim scene's bounce */
    /* Without visibility: its draws are made in proportion to the samples' light, and a
       rounding can move one to a neighbouring sample (noise, not the gather's precision). */
    set.visibility = 0;
    tu_image ref;
    if (render(&s, &set, &ref, NULL) != RSM_OK) {
        tu_image_free(&ref);
        return;
    }
    /* 1e20 over the largest power of the scene (300 W), and a tiny factor. */
    const double factors[2] = {1e20 / 300.0, 1e-15};
    for (int f = 0; f < 2; f++) {
        tu_scene t = s;
        /* Every source of light: the lights, the emitter, the background and world. */
        for (size_t l = 0; l < t.nl; l++)
            for (int c = 0; c < 3; c++) t.lights[(size_t)RSM_LIGHT_STRIDE * l + RSM_L_power_r + c] *= (float)factors[f];
        for (size_t i = 0; i < 3 * t.nm; i++) t.emission[i] *= (float)factors[f];
        for (int c = 0; c < 3; c++) {
            t.background[c] *= (float)factors[f];
            t.world[c] *= (float)factors[f];
        }
        tu_image im;
        if (render(&t, &set, &im, NULL) == RSM_OK) {
            double sum_ref = 0, sum = 0, worst = 0;
            int64_t far = 0, n = 0;
            for (int y = 0; y < set.height; y++)
                for (int x = 0; x < set.width; x++)
                    for (int c = 0; c < 3; c++) {
                        const double a = tu_px(&ref, 2, x, y, c), b = tu_px(&im, 2, x, y, c) / factors[f];
                        CHECK(isfinite(b));
                        sum_ref += a;
                        sum += b;
                        far += fabs(a - b) > 1e-4 * fabs(a) + 1e-7;
                        worst = fmax(worst, fabs(a - b) / fmax(fabs(a), 1e-7));
                        n++;
                    }
            printf("     power x %g: largest relative difference %.2e\n", factors[f], worst);
            CHECK_MSG(sum_ref > 0 && fabs(sum - sum_ref) <= 1e-4 * sum_ref,
                      "power x %g: indirect sum / factor %g, unscaled %g", factors[f], sum, sum_ref);
            CHECK_MSG(far == 0, "power x %g: %lld of %lld indirect values off by more than 1e-4",
                      factors[f], (long long)far, (long long)n);
        }
        tu_image_free(&im);
    }
    tu_image_free(&ref);
}

/* rsm_half_from_float rounds to nearest even, as F16C's conversion does, over every half
   (each one back from its float exactly, and each midpoint between neighbours), and clamps:
   above 65504 to 65504, negative and NaN to 0. */
static void test_half_conversion(void)
{
    int bad = 0;
    for (uint32_t h = 0; h < 0x7c00u; h++) {
        const float f = rsm_half_to_float(h);
        bad += rsm_half_from_float(f) != (h ? h : 0);
        if (h + 1 < 0x7c00u) {
            /* The midpoint rounds to the even one of the two. */
            const float mid = (float)(0.5 * ((double)f + (double)rsm_half_to_float(h + 1)));
            const uint32_t want = (h & 1u) ? h + 1 : h;
            bad += rsm_half_from_float(mid) != want;
            /* Just above the midpoint: up; just below: down. */
            bad += rsm_half_from_float(nextafterf(mid, INFINITY)) != h + 1;
            bad += rsm_half_from_float(nextafterf(mid, 0.0f)) != h;
        }
    }
    CHECK_MSG(bad == 0, "%d halves convert wrongly", bad);
    CHECK_INT_EQ(rsm_half_from_float(1e30f), 0x7bff);
    CHECK_INT_EQ(rsm_half_from_float(65520.0f), 0x7bff);
    CHECK_INT_EQ(rsm_half_from_float(-1.0f), 0);
    CHECK_INT_EQ(rsm_half_from_float(NAN), 0);
    CHECK_INT_EQ(rsm_half_from_float(1e-30f), 0);
    CHECK(rsm_half_to_float(0x7bffu) == 65504.0f);
    CHECK(rsm_half_to_float(1u) == 5.9604644775390625e-8f);
}

/* Every plane finite, indirect >= 0 everywhere and > 0 on the walls; the statistics agree. */
static void test_cornell_indirect(void)
{
    tu_scene s;
    cornell(&s);
    for (int interp = 0; interp < 2; interp++) {
        rsm_settings set;
        cornell_settings(&set);
        set.interpolation = interp;
        set.threads = 2;
        tu_image im;
        rsm_stats st;
        if (render(&s, &set, &im, &st) != RSM_OK) { tu_image_free(&im); continue; }
        int64_t negative = 0, positive = 0;
        for (size_t i = 0; i < tu_plane_len(&im, 2); i++) {
            negative += im.plane[2][i] < 0.0f;
            positive += im.plane[2][i] > 1e-6f;
        }
        CHECK_MSG(negative == 0, "%lld negative indirect values", (long long)negative);
        CHECK_MSG(positive > (int64_t)tu_plane_len(&im, 2) / 2, "only %lld of %zu indirect values > 0",
                  (long long)positive, tu_plane_len(&im, 2));
        for (size_t i = 0; i < tu_plane_len(&im, 1); i++) CHECK(im.plane[1][i] >= 0.0f);
        for (size_t i = 0; i < tu_plane_len(&im, 7); i++)
            CHECK(im.plane[7][i] >= 0.0f && im.plane[7][i] <= 1.0f);
        /* Colour bleeding: on the white floor next to the red wall (lower left of the image)
           the bounce is redder than green, next to the green wall (lower right) greener. */
        double left[3] = {0, 0, 0}, right[3] = {0, 0, 0};
        int64_t not_floor = 0;
        for (int y = 1; y < 5; y++)
            for (int x = 0; x < 4; x++) {
                for (int c = 0; c < 3; c++) {
                    left[c] += tu_px(&im, 2, 7 + x, y, c);
                    right[c] += tu_px(&im, 2, 29 + x, y, c);
                }
                not_floor += tu_px(&im, 4, 7 + x, y, 1) != 0.8f || tu_px(&im, 4, 29 + x, y, 1) != 0.8f;
            }
        CHECK_MSG(not_floor == 0, "%lld of the pixels meant to be white floor are not", (long long)not_floor);
        CHECK_MSG(left[0] > 1.2 * left[1], "indirect on the floor by the red wall: red %g, green %g", left[0], left[1]);
        CHECK_MSG(right[1] > 1.2 * right[0], "indirect on the floor by the green wall: red %g, green %g",
                  right[0], right[1]);
        CHECK_INT_EQ(st.n_plan, 4);
        for (int l = 0; l < 4; l++) {
            CHECK_MSG(st.plan[l].direct && st.plan[l].shadow_views > 0 && st.plan[l].rsm_views > 0,
                      "light %d: direct %d, shadow views %d, rsm views %d (%s)", l, st.plan[l].direct,
                      st.plan[l].shadow_views, st.plan[l].rsm_views, st.plan[l].reason);
            for (int c = 0; c < 3; c++) CHECK(st.plan[l].rsm_flux[c] > 0.0 && isfinite(st.plan[l].rsm_flux[c]));
        }
        CHECK_INT_EQ(st.plan[3].map_size, 24);
        CHECK(st.gather_samples > 0);
        if (interp) CHECK(st.interpolated_share > 0.2 && st.interpolated_share <= 1.0);
        else CHECK(st.interpolated_share == 0.0);
        CHECK(st.triangles_drawn >= 8);
        tu_image_free(&im);
    }
}

/* With the gather radius over the whole map and many samples, the importance-sampled gather
   converges to the sum over every texel (rsm.md): the image means agree within 2 %. */
static void test_gather_converges_to_brute_force(void)
{
    tu_scene s;
    cornell(&s);
    s.nl = 0;
    float *l = tu_light(&s, RSM_LIGHT_SPOT, 300.0f);
    tu_light_pos(l, 0.3f, -0.2f, 1.9f);
    tu_light_dir(l, -0.2f, 0.3f, -1.0f);
    l[RSM_L_spot_size] = 1.6f;
    l[RSM_L_use_shadow] = 0.0f;
    double mean[2] = {0, 0};
    for (int brute = 0; brute < 2; brute++) {
        rsm_settings set;
        tu_settings(&set, 24, 20);
        set.threads = 2;
        set.interpolation = 0;
        set.map_size = 16;
        set.radius = 1.5f;
        set.samples = 16384;
        set.brute_force = brute;
        tu_image im;
        if (render(&s, &set, &im, NULL) == RSM_OK)
            for (size_t i = 0; i < tu_plane_len(&im, 2); i++) mean[brute] += im.plane[2][i];
        tu_image_free(&im);
    }
    CHECK(mean[1] > 0.0);
    CHECK_REL(mean[0], mean[1], 0.02);
}

/* A spot (90 degree cone, no blend) 1 m over the floor sees only the floor: the RSM's flux is
   rho times the flux into the cone, rho P/(4 pi) 2 pi (1 - cos 45 deg). */
static void test_spot_rsm_flux(void)
{
    tu_scene s;
    floor_scene(&s);
    camera_down(&s, 1.0f);
    float *l = tu_light(&s, RSM_LIGHT_SPOT, 500.0f);
    tu_light_pos(l, 0.2f, -0.1f, 1.0f);
    l[RSM_L_spot_size] = (float)(PI / 2.0);
    l[RSM_L_spot_blend] = 0.0f;
    l[RSM_L_power_g] = 250.0f;
    rsm_settings set;
    tu_settings(&set, 8, 8);
    set.map_size = 256;
    tu_image im;
    rsm_stats st;
    if (render(&s, &set, &im, &st) == RSM_OK) {
        const double cone = 2.0 * PI * (1.0 - cos(PI / 4.0));
        CHECK_REL(st.plan[0].rsm_flux[0], 0.8 * 500.0 / (4.0 * PI) * cone, 0.01);
        CHECK_REL(st.plan[0].rsm_flux[1], 0.8 * 250.0 / (4.0 * PI) * cone, 0.01);
        CHECK_INT_EQ(st.plan[0].rsm_views, 1);
    }
    tu_image_free(&im);
}

/* Any plane may be NULL; those given hold what a render of every plane holds. */
static void test_null_planes(void)
{
    tu_scene s;
    cornell(&s);
    rsm_settings set;
    cornell_settings(&set);
    set.aa_samples = 2;
    tu_image ref;
    if (render(&s, &set, &ref, NULL) != RSM_OK) { tu_image_free(&ref); return; }
    rsm_scene sc = tu_scene_view(&s);
    char error[RSM_ERROR_LEN];
    for (int p = 0; p <= TU_N_PLANES; p++) {
        /* p < 8: only plane p; p == 8: none at all. */
        tu_image im;
        tu_image_alloc(&im, set.width, set.height);
        rsm_output one;
        memset(&one, 0, sizeof one);
        float **slots[TU_N_PLANES] = {&one.combined, &one.direct, &one.indirect, &one.emission,
                                      &one.albedo, &one.normal, &one.depth, &one.shadow};
        if (p < TU_N_PLANES) *slots[p] = im.plane[p];
        rsm_status st = rsm_render(&sc, &set, &one, NULL, NULL, error);
        CHECK_STATUS(st, RSM_OK, error);
        if (st == RSM_OK && p < TU_N_PLANES)
            CHECK_MSG(memcmp(ref.plane[p], im.plane[p], tu_plane_len(&im, p) * sizeof(float)) == 0,
                      "plane %s alone differs from the full render", TU_PLANE_NAMES[p]);
        tu_image_free(&im);
    }
    tu_image_free(&ref);
}

/* Every lobe of mat_bsdf in the Cornell box (its four materials: 4.x's Principled metal and
   dielectric with Multiscatter GGX, 3.x's Principled over Burley's diffuse, the Glossy BSDF, the
   lamp diffuse), four bounces: every plane finite and non-negative (the glossy ones too), some
   specular light, and a NaN roughness refused by name. */
static void test_specular_lobes(void)
{
    tu_scene s;
    cornell(&s);
    rsm_settings set;
    cornell_settings(&set);
    set.bounces = 4;
    float rows[4][RSM_BSDF_STRIDE];
    memset(rows, 0, sizeof rows);
    for (int m = 0; m < 4; m++) {
        rows[m][RSM_B_spec_weight] = 1.0f;
        rows[m][RSM_B_specular] = 0.5f;
        rows[m][RSM_B_ior] = 1.5f;
        rows[m][RSM_B_tint_r] = rows[m][RSM_B_tint_g] = rows[m][RSM_B_tint_b] = 1.0f;
    }
    rows[0][RSM_B_spec_model] = RSM_SPEC_PRINCIPLED_4;
    rows[0][RSM_B_roughness] = 0.3f;
    rows[0][RSM_B_metallic] = 0.5f;
    rows[0][RSM_B_multiscatter] = 1.0f;
    rows[1][RSM_B_model] = RSM_DIFFUSE_BURLEY;
    rows[1][RSM_B_spec_model] = RSM_SPEC_PRINCIPLED_3;
    rows[1][RSM_B_roughness] = 0.6f;
    rows[2][RSM_B_spec_model] = RSM_SPEC_GLOSSY_4;
    rows[2][RSM_B_roughness] = 0.1f;
    rsm_scene sc = tu_scene_view(&s);
    CHECK_INT_EQ((int)sc.n_materials, 4);
    sc.mat_bsdf = &rows[0][0];
    tu_image im;
    tu_image_alloc(&im, set.width, set.height);
    const size_t n = (size_t)set.width * set.height * 3;
    float *gd = malloc(n * sizeof(float)), *gc = malloc(n * sizeof(float));
    if (!gd || !gc) tu_abort("out of memory for the glossy planes");
    im.out.glossy_direct = gd;
    im.out.glossy_color = gc;
    char error[RSM_ERROR_LEN];
    rsm_stats stats;
    rsm_status st = rsm_render(&sc, &set, &im.out, &stats, NULL, error);
    CHECK_STATUS(st, RSM_OK, error);
    if (st == RSM_OK) {
        double glossy = 0.0;
        int bad = 0;
        for (size_t i = 0; i < n; i++) {
            bad += !(gd[i] >= 0.0f && gd[i] < 1e30f) || !(gc[i] >= 0.0f && gc[i] <= 1.0f + 1e-6f);
            glossy += gd[i];
        }
        for (int p = 0; p < TU_N_PLANES; p++)
            for (size_t i = 0; i < tu_plane_len(&im, p); i++) bad += !isfinite(im.plane[p][i]);
        CHECK_INT_EQ(bad, 0);
        CHECK_MSG(glossy > 0.0, "no specular light");
        CHECK_INT_EQ(stats.plan_specular, 3);
    }
    rows[2][RSM_B_roughness] = NAN;
    st = rsm_render(&sc, &set, &im.out, NULL, NULL, error);
    CHECK_STATUS(st, RSM_ERR_INVALID, error);
    if (st == RSM_ERR_INVALID) CHECK_HAS(error, "mat_bsdf[2].roughness");
    free(gd);
    free(gc);
    tu_image_free(&im);
}

/* Cancelling from the progress callback: RSM_ERR_CANCELLED soon after, the callback on the
   calling thread with fractions in [0, 1] that never go back. */
typedef struct progress_log {
    int calls, cancel_at, backwards;
    float last, first_back_from, first_back_to;
    double t_cancel;
    int out_of_range;
} progress_log;

static int on_progress(void *user, float f)
{
    progress_log *p = (progress_log *)user;
    p->calls++;
    if (!(f >= 0.0f && f <= 1.0f)) p->out_of_range++;
    if (f < p->last) {
        if (!p->backwards) { p->first_back_from = p->last; p->first_back_to = f; }
        p->backwards++;
    }
    p->last = f;
    if (p->cancel_at > 0 && p->calls >= p->cancel_at) {
        if (p->t_cancel == 0.0) p->t_cancel = tu_now();
        return 1;
    }
    return 0;
}

static void test_cancel(void)
{
    tu_scene s;
    cornell(&s);
    rsm_scene sc = tu_scene_view(&s);
    /* Cancel at the first call, and at a later one (in another stage). */
    for (int at = 1; at <= 4; at += 3) {
        rsm_settings set;
        tu_settings(&set, 256, 192);
        set.threads = 2;
        set.aa_samples = 8;
        set.samples = 400;
        set.map_size = 128;
        set.shadow_map_size = 1024;
        set.interpolation = 0;
        tu_image im;
        tu_image_alloc(&im, set.width, set.height);
        progress_log log;
        memset(&log, 0, sizeof log);
        log.cancel_at = at;
        rsm_callbacks cb;
        memset(&cb, 0, sizeof cb);
        cb.progress = on_progress;
        cb.progress_user = &log;
        char error[RSM_ERROR_LEN];
        rsm_status st = rsm_render(&sc, &set, &im.out, NULL, &cb, error);
        double after = log.t_cancel > 0.0 ? tu_now() - log.t_cancel : -1.0;
        CHECK_STATUS(st, RSM_ERR_CANCELLED, error);
        if (st == RSM_ERR_CANCELLED) CHECK_HAS(error, "cancel");
        CHECK_MSG(log.calls == at, "cancel at call %d: the callback was called %d times", at, log.calls);
        CHECK_MSG(after >= 0.0 && after < 0.5, "cancel at call %d: rsm_render returned %.3f s after", at, after);
        CHECK_INT_EQ(log.out_of_range, 0);
        tu_image_free(&im);
    }
}

static void test_progress_monotonic(void)
{
    tu_scene s;
    cornell(&s);
    rsm_scene sc = tu_scene_view(&s);
    rsm_settings set;
    /* Big light maps, so that the light stage spans many 50 ms progress intervals. */
    tu_settings(&set, 48, 36);
    set.threads = 2;
    set.aa_samples = 2;
    set.samples = 32;
    set.map_size = 256;
    set.shadow_map_size = 1536;
    tu_image im;
    tu_image_alloc(&im, set.width, set.height);
    progress_log log;
    memset(&log, 0, sizeof log);
    rsm_callbacks cb;
    memset(&cb, 0, sizeof cb);
    cb.progress = on_progress;
    cb.progress_user = &log;
    char error[RSM_ERROR_LEN];
    rsm_status st = rsm_render(&sc, &set, &im.out, NULL, &cb, error);
    CHECK_STATUS(st, RSM_OK, error);
    CHECK(log.calls >= 2);
    CHECK_INT_EQ(log.out_of_range, 0);
    CHECK_MSG(log.backwards == 0, "progress went back %d times in %d calls (first from %g to %g)",
              log.backwards, log.calls, log.first_back_from, log.first_back_to);
    CHECK(log.last == 1.0f);
    tu_image_free(&im);
}

/* A closed room with a spot inside, and the same with a second spot above its ceiling: the
   plan proves the second hidden (rsm_occluders.h), renders none of its maps, and every plane is
   byte-identical with the room without it. */
static void closed_room(tu_scene *s, int lamp_above)
{
    tu_scene_init(s);
    int white = tu_material(s, 0.8f, 0.8f, 0.8f, 0, 0, 0);
    const float c0[3] = {-1, -1, 0}, c1[3] = {-1, -1, 2};
    const float x[3] = {2, 0, 0}, y[3] = {0, 2, 0}, z[3] = {0, 0, 2};
    const float front[3] = {-1, -1, 0}, back[3] = {-1, 1, 0}, right[3] = {1, -1, 0};
    tu_quad(s, c0, x, y, white);    /* floor */
    tu_quad(s, c1, y, x, white);    /* ceiling */
    tu_quad(s, back, x, z, white);
    tu_quad(s, front, z, x, white);
    tu_quad(s, c0, z, y, white);    /* left */
    tu_quad(s, right, y, z, white);
    float *l = tu_light(s, RSM_LIGHT_SPOT, 200.0f);
    tu_light_pos(l, 0.0f, 0.0f, 1.9f);
    tu_light_dir(l, 0.0f, 0.0f, -1.0f);
    l[RSM_L_spot_size] = 1.8f;
    if (lamp_above) {
        l = tu_light(s, RSM_LIGHT_SPOT, 500.0f);
        tu_light_pos(l, 0.2f, 0.1f, 2.6f);
        tu_light_dir(l, 0.0f, 0.0f, -1.0f);
        l[RSM_L_spot_size] = 1.8f;
    }
    const float eye[3] = {0.0f, -0.9f, 1.0f}, target[3] = {0.0f, 1.0f, 1.0f}, up[3] = {0, 0, 1};
    tu_camera_look_at(&s->camera, 0, eye, target, up);
    s->camera.plane[0] = s->camera.plane[2] = -0.8f;
    s->camera.plane[1] = s->camera.plane[3] = 0.8f;
    s->camera.clip_start = 0.01f;
    s->camera.clip_end = 20.0f;
}

static void test_hidden_light_changes_nothing(void)
{
    for (int bounces = 1; bounces <= 3; bounces += 2) {
        static tu_scene a, b;
        closed_room(&a, 0);
        closed_room(&b, 1);
        rsm_settings set;
        cornell_settings(&set);
        set.bounces = bounces;
        set.bounce_points = 128;
        tu_image ia, ib;
        rsm_stats sa, sb;
        if (render(&a, &set, &ia, &sa) == RSM_OK && render(&b, &set, &ib, &sb) == RSM_OK) {
            CHECK(!sb.plan[1].direct && sb.plan[1].shadow_views == 0 && sb.plan[1].rsm_views == 0);
            CHECK_MSG(strstr(sb.plan[1].reason, "hidden by closed surfaces") != NULL, "reason: %s",
                      sb.plan[1].reason);
            CHECK_INT_EQ(sb.faces_rendered, sa.faces_rendered);
            for (int p = 0; p < TU_N_PLANES; p++)
                CHECK_MSG(memcmp(ia.plane[p], ib.plane[p], tu_plane_len(&ia, p) * sizeof(float)) == 0,
                          "bounces %d: plane %s differs with the hidden light", bounces,
                          TU_PLANE_NAMES[p]);
        }
        tu_image_free(&ia);
        tu_image_free(&ib);
    }
}

int main(void)
{
    RUN(test_point_light_on_plane);
    RUN(test_sun_on_plane);
    RUN(test_sun_shadow_lands_right);
    RUN(test_light_touching_surface);
    RUN(test_huge_direction);
    RUN(test_threads_identical);
    RUN(test_gather_paths_agree);
    RUN(test_extreme_flux);
    RUN(test_half_conversion);
    RUN(test_many_lights);
    RUN(test_cornell_indirect);
    RUN(test_scale_invariance);
    RUN(test_gather_converges_to_brute_force);
    RUN(test_spot_rsm_flux);
    RUN(test_null_planes);
    RUN(test_specular_lobes);
    RUN(test_cancel);
    RUN(test_progress_monotonic);
    RUN(test_hidden_light_changes_nothing);
    TEST_FINISH();
}
