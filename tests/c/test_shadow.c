/* test_shadow.c: a fragment's soft shadow (rsm_shadow_visibility_n) against each of its points
 * tested alone (rsm_shadow_visibility): the tiles that find a fragment wholly lit or wholly
 * dark must give the value every point's own test gives, for a spot, a point light (a cube
 * map) and a sun with a radius, over lit floor, penumbrae, umbrae and the blockers' own
 * faces, on one and two threads; and a hard sun's fragments, darkened at once where one
 * triangle covers them, against an exact ray test of each point. */
#include "test_util.h"

#include "rsm_shadow.h"

/* A 4 x 4 m floor at z = 0 (6 x 6 quads, so that tiles hold one triangle or several), a level
   card at z = 0.6, a tilted one, and a wall standing on the floor. */
static void blockers_scene(tu_scene *s)
{
    tu_scene_init(s);
    const int m = tu_material(s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    const float q = 4.0f / 6.0f;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            tu_quad(s, (float[]){-2.0f + q * (float)i, -2.0f + q * (float)j, 0},
                    (float[]){q, 0, 0}, (float[]){0, q, 0}, m);
    tu_quad(s, (float[]){-0.9f, -0.5f, 0.6f}, (float[]){0.7f, 0, 0}, (float[]){0, 0.6f, 0}, m);
    tu_quad(s, (float[]){0.3f, 0.2f, 0.3f}, (float[]){0.6f, 0, 0.3f}, (float[]){0, 0.5f, 0}, m);
    tu_quad(s, (float[]){-0.3f, 0.8f, 0}, (float[]){0.9f, 0, 0}, (float[]){0, 0, 0.8f}, m);
}

static uint32_t next(uint32_t *state)
{
    *state = *state * 1664525u + 1013904223u;
    return *state;
}

static float u01(uint32_t *state) { return (float)(next(state) >> 8) * (1.0f / 16777216.0f); }

typedef struct counts { int lit, dark, partial; double worst; } counts;

/* Fragments of 16 points on the floor and on the level card's top, spread over `spread` m
   (a pixel's footprint), each point against its own test. */
static counts compare(const rsm_shadow_map *sm, const rsm_light *L, const rsm_scene *sc,
                      float spread, uint32_t seed)
{
    counts c = {0, 0, 0, 0.0};
    uint32_t state = seed;
    enum { N = 16 };
    for (int f = 0; f < 3000; f++) {
        const int on_card = f % 5 == 0;
        const v3 centre = on_card ? v3_make(-0.9f + 0.7f * u01(&state), -0.5f + 0.6f * u01(&state), 0.6f)
                                  : v3_make(-1.9f + 3.8f * u01(&state), -1.9f + 3.8f * u01(&state), 0.0f);
        const v3 ng = v3_make(0, 0, 1);
        v3 x[N];
        uint32_t rnd[N];
        for (int k = 0; k < N; k++) {
            x[k] = v3_add(centre, v3_make(spread * (u01(&state) - 0.5f), spread * (u01(&state) - 0.5f), 0));
            rnd[k] = next(&state);
        }
        const int32_t own = on_card ? (int32_t)sc->n_triangles - 6 : 0;
        float vis[N];
        rsm_shadow_visibility_n(sm, L, N, x, ng, own, rnd, vis);
        int ones = 0, zeros = 0;
        for (int k = 0; k < N; k++) {
            v3 wi = ng;
            float dist = 0.0f;
            rsm_light_direction(L, x[k], &wi, &dist);
            const float alone = rsm_shadow_visibility(sm, L, x[k], ng, own, wi, dist, rnd[k]);
            const double diff = fabs((double)vis[k] - (double)alone);
            if (diff > c.worst) c.worst = diff;
            CHECK_MSG(isfinite(vis[k]) && vis[k] >= 0.0f && vis[k] <= 1.0f, "vis %g", vis[k]);
            ones += alone == 1.0f;
            zeros += alone == 0.0f;
        }
        if (ones == N) c.lit++;
        else if (zeros == N) c.dark++;
        else c.partial++;
    }
    return c;
}

static void test_fragments_match_their_points(void)
{
    tu_scene s;
    blockers_scene(&s);
    float *spot = tu_light(&s, RSM_LIGHT_SPOT, 500.0f);
    tu_light_pos(spot, 0.1f, -0.2f, 3.0f);
    spot[RSM_L_radius] = 0.15f;
    spot[RSM_L_spot_size] = 1.6f;
    float *point = tu_light(&s, RSM_LIGHT_POINT, 500.0f);
    tu_light_pos(point, 0.4f, 0.3f, 2.2f);
    point[RSM_L_radius] = 0.3f;
    float *sun = tu_light(&s, RSM_LIGHT_SUN, 3.0f);
    tu_light_dir(sun, 0.3f, 0.2f, -1.0f);
    sun[RSM_L_radius] = 0.09f;
    const rsm_scene sc = tu_scene_view(&s);
    float *planes = malloc(sizeof(float) * 4 * sc.n_triangles);
    if (!planes) tu_abort("out of memory");
    rsm_triangle_planes(&sc, planes);
    rsm_bounds world = {v3_make(-2, -2, 0), v3_make(2, 2, 0.8f), 0};
    for (int l = 0; l < 3; l++)
        for (int threads = 1; threads <= 2; threads++) {
            rsm_light L;
            rsm_light_load(s.lights + (size_t)RSM_LIGHT_STRIDE * l, &L);
            rsm_ctx ctx;
            memset(&ctx, 0, sizeof ctx);
            ctx.threads = threads;
            atomic_init(&ctx.cancelled, 0);
            rsm_shadow_map sm;
            CHECK_INT_EQ(rsm_shadow_build(&ctx, &sc, &L, 256, world, world, 0, planes, &sm), RSM_OK);
            for (int v = 0; v < sm.views.n; v++) CHECK(sm.tile_depth[v] != NULL);
            /* Footprints of a pixel at 1920 x 1080 and at 256 x 256 here. */
            for (int spread = 0; spread < 2; spread++) {
                const counts c = compare(&sm, &L, &sc, spread ? 0.03f : 0.004f, 17u + 7u * (uint32_t)l);
                CHECK_MSG(c.worst <= 1e-6, "light %d: a fragment differs from its points by %g",
                          l, c.worst);
                /* The scene has all three kinds of fragment, so both shortcuts are tried. */
                CHECK_MSG(c.lit > 100 && c.dark > 50 && c.partial > 20,
                          "light %d: %d lit, %d dark, %d partial fragments", l, c.lit, c.dark,
                          c.partial);
            }
            rsm_shadow_free(&ctx, &sm);
        }
    free(planes);
}

/* Whether the ray from x along unit d (to a sun) crosses a triangle of the scene beyond
   0.1 mm (so not the floor it starts on), in double precision (Moller-Trumbore). */
static int blocked_exactly(const rsm_scene *sc, v3 x, v3 d)
{
    for (size_t t = 0; t < sc->n_triangles; t++) {
        const uint32_t *vi = sc->triangles + 3 * t;
        double p[3][3];
        for (int i = 0; i < 3; i++)
            for (int a = 0; a < 3; a++) p[i][a] = sc->positions[3 * vi[i] + a];
        double e1[3], e2[3], s[3], pv[3], q[3];
        for (int a = 0; a < 3; a++) {
            e1[a] = p[1][a] - p[0][a];
            e2[a] = p[2][a] - p[0][a];
        }
        const double dd[3] = {d.x, d.y, d.z}, xx[3] = {x.x, x.y, x.z};
        pv[0] = dd[1] * e2[2] - dd[2] * e2[1];
        pv[1] = dd[2] * e2[0] - dd[0] * e2[2];
        pv[2] = dd[0] * e2[1] - dd[1] * e2[0];
        const double det = e1[0] * pv[0] + e1[1] * pv[1] + e1[2] * pv[2];
        if (fabs(det) < 1e-15) continue;
        for (int a = 0; a < 3; a++) s[a] = xx[a] - p[0][a];
        const double u = (s[0] * pv[0] + s[1] * pv[1] + s[2] * pv[2]) / det;
        q[0] = s[1] * e1[2] - s[2] * e1[1];
        q[1] = s[2] * e1[0] - s[0] * e1[2];
        q[2] = s[0] * e1[1] - s[1] * e1[0];
        const double v = (dd[0] * q[0] + dd[1] * q[1] + dd[2] * q[2]) / det;
        const double h = (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) / det;
        if (u >= 0 && v >= 0 && u + v <= 1 && h > 1e-4) return 1;
    }
    return 0;
}

/* A sun without radius: a fragment's hard shadow (whole fragments darkened at once where one
   triangle covers every sample's ray) against each sample's segment tested exactly. */
static void test_hard_sun_fragments_are_exact(void)
{
    tu_scene s;
    blockers_scene(&s);
    float *sun = tu_light(&s, RSM_LIGHT_SUN, 3.0f);
    tu_light_dir(sun, 0.3f, 0.2f, -1.0f);
    const rsm_scene sc = tu_scene_view(&s);
    float *planes = malloc(sizeof(float) * 4 * sc.n_triangles);
    if (!planes) tu_abort("out of memory");
    rsm_triangle_planes(&sc, planes);
    rsm_light L;
    rsm_light_load(s.lights, &L);
    rsm_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.threads = 1;
    atomic_init(&ctx.cancelled, 0);
    rsm_bounds world = {v3_make(-2, -2, 0), v3_make(2, 2, 0.8f), 0};
    rsm_shadow_map sm;
    CHECK_INT_EQ(rsm_shadow_build(&ctx, &sc, &L, 512, world, world, 0, planes, &sm), RSM_OK);
    uint32_t state = 5;
    int samples = 0, wrong = 0, dark = 0;
    enum { N = 16 };
    for (int f = 0; f < 4000; f++) {
        const v3 centre = v3_make(-1.9f + 3.8f * u01(&state), -1.9f + 3.8f * u01(&state), 0.0f);
        const float spread = f % 2 ? 0.004f : 0.012f;
        v3 x[N];
        for (int k = 0; k < N; k++)
            x[k] = v3_add(centre, v3_make(spread * (u01(&state) - 0.5f), spread * (u01(&state) - 0.5f), 0));
        /* The floor's quad under the centre: its first triangle (the other is no blocker either). */
        const int i = (int)((centre.x + 2.0f) * 1.5f), j = (int)((centre.y + 2.0f) * 1.5f);
        const int32_t own = (int32_t)(2 * (6 * i + j));
        float vis[N];
        rsm_shadow_visibility_n(&sm, &L, N, x, v3_make(0, 0, 1), own, NULL, vis);
        int zeros = 0;
        for (int k = 0; k < N; k++) {
            v3 wi = v3_make(0, 0, 1);
            float dist = 0.0f;
            rsm_light_direction(&L, x[k], &wi, &dist);
            const int hit = blocked_exactly(&sc, x[k], wi);
            samples++;
            wrong += (vis[k] == 0.0f) != hit;
            zeros += vis[k] == 0.0f;
        }
        dark += zeros == N;
    }
    /* Only samples within float rounding of a shadow's edge may differ. */
    CHECK_MSG(wrong <= samples / 2000, "%d of %d samples differ from the exact test", wrong, samples);
    CHECK_MSG(dark > 200, "only %d wholly dark fragments", dark);
    rsm_shadow_free(&ctx, &sm);
    free(planes);
}

/* rsm_fminf and rsm_fmaxf (what the shadow, ray and gather code call) give libm's bits for every pair
   of special and ordinary values, one NaN and signed zeros included. Of two NaNs both give a
   NaN: which one's sign the sum keeps is the compiler's order of its operands (clang, the
   ThreadSanitizer build, swaps them). */
static void test_inline_min_max_match_libm(void)
{
    const float v[] = {0.0f, -0.0f, 1.0f, -1.0f, 1e-38f, -1e-45f, 3.5f, FLT_MAX, -FLT_MAX,
                       INFINITY, -INFINITY, NAN, -NAN};
    const int n = (int)(sizeof v / sizeof v[0]);
    /* Through volatile: libm's functions are called, not folded by the compiler. */
    float (*volatile lib_min)(float, float) = fminf, (*volatile lib_max)(float, float) = fmaxf;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            const float a = v[i], b = v[j];
            const float m0 = lib_min(a, b), m1 = rsm_fminf(a, b);
            const float x0 = lib_max(a, b), x1 = rsm_fmaxf(a, b);
            if (isnan(a) && isnan(b)) {
                CHECK_MSG(isnan(m0) && isnan(m1), "fminf(%g, %g): %g, %g", a, b, m0, m1);
                CHECK_MSG(isnan(x0) && isnan(x1), "fmaxf(%g, %g): %g, %g", a, b, x0, x1);
                continue;
            }
            CHECK_MSG(memcmp(&m0, &m1, sizeof m0) == 0, "fminf(%g, %g): %g, %g", a, b, m0, m1);
            CHECK_MSG(memcmp(&x0, &x1, sizeof x0) == 0, "fmaxf(%g, %g): %g, %g", a, b, x0, x1);
        }
}

int main(void)
{
    RUN(test_inline_min_max_match_libm);
    RUN(test_fragments_match_their_points);
    RUN(test_hard_sun_fragments_are_exact);
    TEST_FINISH();
}
