/* test_raster.c: rasterizer edge cases: watertight shared edges, near-plane clipping, triangles
 * behind the eye, degenerate triangles, thread-count independence and image orientation. */
#include "test_util.h"

#include "rsm_context.h"
#include "rsm_math.h"
#include "rsm_raster.h"

/* A context set up as rsm_render sets up its own. */
static void ctx_init(rsm_ctx *ctx, int threads, char *error)
{
    memset(ctx, 0, sizeof *ctx);
    ctx->threads = threads;
    atomic_init(&ctx->cancelled, 0);
    error[0] = '\0';
    ctx->error = error;
    ctx->last_progress_time = rsm_now();
}

/* The view space is the world space: eye at the origin looking down -Z. */
static rsm_view view_identity(int ortho, int w, int h, int spp, float half, float znear, float zfar)
{
    rsm_view v;
    memset(&v, 0, sizeof v);
    v.frame.x = v3_make(1, 0, 0);
    v.frame.y = v3_make(0, 1, 0);
    v.frame.z = v3_make(0, 0, 1);
    v.frame.origin = v3_make(0, 0, 0);
    v.ortho = ortho;
    v.l = -half; v.r = half; v.b = -half; v.t = half;
    v.znear = znear;
    v.zfar = zfar;
    v.width = w;
    v.height = h;
    v.spp = spp;
    v.seed = 7;
    return v;
}

static int64_t n_entries(const rsm_view *v) { return (int64_t)v->width * v->height * v->spp; }

/* Rasterizes the scene into a fresh visibility buffer (the caller frees it with vb_free, except
   on failure). */
static rsm_status raster(const rsm_scene *sc, const rsm_view *v, int threads, rsm_vbuffer *vb,
                         int64_t *drawn)
{
    rsm_ctx ctx;
    char error[RSM_ERROR_LEN];
    ctx_init(&ctx, threads, error);
    rsm_status st = rsm_vbuffer_alloc(&ctx, vb, n_entries(v), 1);
    if (st != RSM_OK) return st;
    int64_t d = 0;
    st = rsm_raster_view(&ctx, sc, v, vb, &d);
    if (drawn) *drawn = d;
    if (st != RSM_OK) {
        fprintf(stderr, "    rsm_raster_view: %s (%s)\n", tu_status_name(st), error);
        rsm_vbuffer_free(&ctx, vb);
    }
    return st;
}

static void vb_free(rsm_vbuffer *vb)
{
    rsm_ctx ctx;
    char error[RSM_ERROR_LEN];
    ctx_init(&ctx, 1, error);
    rsm_vbuffer_free(&ctx, vb);
}

static int64_t count_hits(const rsm_vbuffer *vb, int64_t n)
{
    int64_t c = 0;
    for (int64_t e = 0; e < n; e++) c += vb->tri[e] >= 0;
    return c;
}

/* The same scene with only triangle t (its index kept at 0). */
static rsm_scene only_triangle(const rsm_scene *sc, size_t t)
{
    rsm_scene one = *sc;
    one.triangles = sc->triangles + 3 * t;
    one.tri_material = sc->tri_material + t;
    one.n_triangles = 1;
    return one;
}

/* Renders every triangle alone and adds up, per sample, how many cover it. */
static void coverage_counts(const rsm_scene *sc, const rsm_view *v, int *count)
{
    const int64_t n = n_entries(v);
    memset(count, 0, sizeof(int) * (size_t)n);
    for (size_t t = 0; t < sc->n_triangles; t++) {
        rsm_scene one = only_triangle(sc, t);
        rsm_vbuffer vb;
        if (raster(&one, v, 1, &vb, NULL) != RSM_OK) {
            TU_FAIL_AT("rasterizing triangle %zu failed", t);
            return;
        }
        for (int64_t e = 0; e < n; e++) count[e] += vb.tri[e] >= 0;
        vb_free(&vb);
    }
}

/* Checks that every sample is covered exactly once; prints the first few that are not. */
static void check_exactly_once(const int *count, const rsm_view *v, const char *what)
{
    int64_t cracks = 0, doubles = 0;
    for (int64_t e = 0; e < n_entries(v); e++) {
        if (count[e] == 1) continue;
        if (count[e] == 0) cracks++; else doubles++;
        if (cracks + doubles <= 4) {
            int64_t px = e / v->spp;
            float ox, oy;
            rsm_view_sample_offset(v, (int)(px % v->width), (int)(px / v->width), (int)(e % v->spp),
                                   &ox, &oy);
            fprintf(stderr, "    %s: sample %d of pixel (%d, %d) at (%.9g, %.9g) covered %d times\n",
                    what, (int)(e % v->spp), (int)(px % v->width), (int)(px / v->width),
                    (double)(px % v->width) + ox, (double)(px / v->width) + oy, count[e]);
        }
    }
    CHECK_MSG(cracks == 0 && doubles == 0, "%s: %lld uncovered and %lld doubly covered samples",
              what, (long long)cracks, (long long)doubles);
}

/* Deterministic pseudo-random numbers for the tests (never rand()). */
static uint32_t rng_state = 12345u;
static float frand(float lo, float hi)
{
    rng_state = rng_state * 1664525u + 1013904223u;
    return lo + (hi - lo) * (float)(rng_state >> 8) * (1.0f / 16777216.0f);
}

/* The scene held in the caller's arrays (nv vertices, nt triangles), one grey material. */
static rsm_scene array_scene(const float *pos, const float *nrm, size_t nv, const uint32_t *tri,
                             const int32_t *mat, size_t nt)
{
    static const float albedo[3] = {0.5f, 0.5f, 0.5f}, emission[3] = {0, 0, 0};
    rsm_scene sc;
    memset(&sc, 0, sizeof sc);
    sc.positions = pos;
    sc.normals = nrm;
    sc.n_vertices = nv;
    sc.triangles = tri;
    sc.tri_material = mat;
    sc.n_triangles = nt;
    sc.mat_albedo = albedo;
    sc.mat_emission = emission;
    sc.n_materials = 1;
    return sc;
}

/* nt separate triangles (a vertex per corner, into pos and tri) of corners up to r (between
   r_min and r_max) from centres in [-xy, xy]^2 x [-8, 1.5]: in front of the near plane,
   across it and behind the eye. */
static void random_soup(int nt, float xy, float r_min, float r_max, float *pos, uint32_t *tri)
{
    for (int t = 0; t < nt; t++) {
        float cx = frand(-xy, xy), cy = frand(-xy, xy), cz = frand(-8, 1.5f), r = frand(r_min, r_max);
        for (int c = 0; c < 3; c++) {
            pos[9 * t + 3 * c] = cx + frand(-r, r);
            pos[9 * t + 3 * c + 1] = cy + frand(-r, r);
            pos[9 * t + 3 * c + 2] = cz + frand(-r, r);
            tri[3 * t + c] = (uint32_t)(3 * t + c);
        }
    }
}

/* ---- tests ------------------------------------------------------------------------------ */

/* A quad that is exactly the screen: its diagonal runs through every pixel centre on it, so
   the tie rule decides; every sample must belong to exactly one of the two triangles. */
static void test_fullscreen_quad_exactly_once(void)
{
    for (int spp = 1; spp <= 4; spp += 3) {
        tu_scene s;
        tu_scene_init(&s);
        int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
        const float corner[3] = {-1, -1, -1}, u[3] = {2, 0, 0}, v[3] = {0, 2, 0};
        tu_quad(&s, corner, u, v, m);
        rsm_scene sc = tu_scene_view(&s);
        rsm_view view = view_identity(1, 32, 32, spp, 1.0f, 0.0f, 10.0f);
        int count[32 * 32 * 4];
        coverage_counts(&sc, &view, count);
        check_exactly_once(count, &view, spp == 1 ? "full-screen quad, 1 spp" : "full-screen quad, 4 spp");

        /* Both together: every sample hit, at the quad's depth, where the sample is. */
        rsm_vbuffer vb;
        if (raster(&sc, &view, 1, &vb, NULL) != RSM_OK) { CHECK(0); continue; }
        int64_t bad_pos = 0;
        for (int y = 0; y < 32; y++)
            for (int x = 0; x < 32; x++)
                for (int k = 0; k < spp; k++) {
                    int64_t e = ((int64_t)y * 32 + x) * spp + k;
                    CHECK(vb.tri[e] == 0 || vb.tri[e] == 1);
                    if (vb.tri[e] < 0) continue;
                    CHECK_NEAR(vb.depth[e], 1.0, 1e-6);
                    float ox, oy;
                    rsm_view_sample_offset(&view, x, y, k, &ox, &oy);
                    rsm_surface su = rsm_surface_at(&sc, &view, vb.tri[e], vb.b1[e], vb.b2[e]);
                    float wx = ((float)x + ox) / 16.0f - 1.0f, wy = ((float)y + oy) / 16.0f - 1.0f;
                    if (!(fabsf(su.p.x - wx) < 1e-5f && fabsf(su.p.y - wy) < 1e-5f &&
                          fabsf(su.p.z + 1.0f) < 1e-5f))
                        bad_pos++;
                }
        CHECK_MSG(bad_pos == 0, "%lld samples whose barycentrics give the wrong point", (long long)bad_pos);
        vb_free(&vb);
    }
}

/* A mesh with shared edges at arbitrary angles and off-grid vertices, tilted in depth, under a
   perspective and an orthographic view with jittered samples: it covers the whole screen, so
   every sample must be covered by exactly one triangle. */
static void test_mesh_watertight(void)
{
    enum { N = 6, W = 40, H = 32, SPP = 4 };
    static int count[W * H * SPP];
    for (int trial = 0; trial < 12; trial++) {
        tu_scene s;
        tu_scene_init(&s);
        int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
        const int ortho = trial & 1;
        for (int j = 0; j <= N; j++)
            for (int i = 0; i <= N; i++) {
                float x = -1.5f + 3.0f * (float)i / N, y = -1.5f + 3.0f * (float)j / N;
                /* Moved by at most a fifth of the spacing: every cell stays convex, so either
                   diagonal splits it into two triangles that do not overlap. */
                if (i > 0 && i < N) x += frand(-0.1f, 0.1f);
                if (j > 0 && j < N) y += frand(-0.1f, 0.1f);
                float z = -2.0f - 0.3f * x + 0.2f * y + frand(-0.1f, 0.1f);
                if (!ortho) { x *= -z; y *= -z; } /* keep the mesh over the whole view */
                tu_vertex(&s, x, y, z);
            }
        for (int j = 0; j < N; j++)
            for (int i = 0; i < N; i++) {
                uint32_t a = (uint32_t)(j * (N + 1) + i), b = a + 1, c = a + N + 2, d = a + N + 1;
                /* Alternate the diagonal and the winding. */
                if ((i + j + trial) & 1) {
                    tu_tri(&s, a, b, c, m);
                    tu_tri(&s, a, c, d, m);
                } else {
                    tu_tri(&s, b, d, a, m);
                    tu_tri(&s, b, c, d, m);
                }
            }
        rsm_scene sc = tu_scene_view(&s);
        rsm_view view = view_identity(ortho, W, H, SPP, 1.0f, 0.5f, 100.0f);
        view.seed = (uint32_t)trial;
        coverage_counts(&sc, &view, count);
        char what[64];
        snprintf(what, sizeof what, "mesh trial %d (%s)", trial, ortho ? "ortho" : "perspective");
        check_exactly_once(count, &view, what);
    }
}

/* Two cases found by a stress run of random meshes (48 x 48, 8 spp): a sample within a few
   ulps of a shared edge that both triangles claim, and one that neither does (a crack). The
   edge function is computed in floats from a different corner in each triangle, so the two
   roundings disagree; an exact (fixed-point) or canonically ordered edge function does not. */
static void test_shared_edge_rounding(void)
{
    static const struct {
        float v[4][3];
        uint32_t t[2][3];
        uint32_t seed;
        int x, y, k;
    } cases[] = {
        {{{-0x1.6582aep-1f, -0x1.c4392ep+1f, -0x1.2d7b74p+1f},
          {0x1.acef08p-2f, -0x1.396bb8p+1f, -0x1.a1e4f4p+0f},
          {-0x1.2f1968p-1f, -0x1.fa6c3ap+0f, -0x1.16642p+1f},
          {0x1.283eecp-1f, -0x1.f7e2aep+0f, -0x1.16eed4p+1f}},
         {{1, 2, 0}, {1, 3, 2}}, 6530, 19, 0, 1}, /* crack */
        {{{-0x1.531b66p-1f, 0x1.b34c3ep+0f, -0x1.d46a84p+0f},
          {0x1.74d1fp-1f, 0x1.d8150ap+0f, -0x1.19566ep+1f},
          {0x1.7eea9ap+0f, 0x1.75f9c6p+0f, -0x1.838a9ep+0f},
          {0x1.0dd07p-1f, 0x1.86028cp+1f, -0x1.0401b2p+1f}},
         {{0, 1, 3}, {2, 3, 1}}, 529, 31, 44, 7}, /* double coverage */
    };
    enum { W = 48, H = 48, SPP = 8 };
    static int count[W * H * SPP];
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        tu_scene s;
        tu_scene_init(&s);
        int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
        for (int i = 0; i < 4; i++) tu_vertex(&s, cases[c].v[i][0], cases[c].v[i][1], cases[c].v[i][2]);
        for (int t = 0; t < 2; t++) tu_tri(&s, cases[c].t[t][0], cases[c].t[t][1], cases[c].t[t][2], m);
        rsm_scene sc = tu_scene_view(&s);
        rsm_view view = view_identity(0, W, H, SPP, 1.0f, 0.5f, 100.0f);
        view.seed = cases[c].seed;
        coverage_counts(&sc, &view, count);
        const int64_t e = ((int64_t)cases[c].y * W + cases[c].x) * SPP + cases[c].k;
        CHECK_MSG(count[e] == 1, "case %zu: sample %d of pixel (%d, %d), on the shared edge, is "
                  "covered %d times", c, cases[c].k, cases[c].x, cases[c].y, count[e]);
    }
}

/* Two triangles on a floor (y = -0.7) whose shared edge crosses the near plane: each triangle
   cuts the edge itself, from its own first corner, so the two cut points differ by rounding and
   a sliver between them is covered by neither (found by a stress run, 64 x 64, 8 spp). Cutting
   from the inside corner to the outside one, whichever way the edge runs, makes them equal. */
static void test_clipped_shared_edge(void)
{
    static const struct {
        float p[2], q[2], l[2], r[2]; /* (x, z) of the shared edge's ends and the far corners */
        uint32_t seed;
        int x, y, k;
    } cases[] = {
        {{0x1.a4af84p-1f, 0x1.8dee84p+1f}, {-0x1.6e00e4p+0f, -0x1.00042ap+2f},
         {-0x1.112c12p+5f, -0x1.9d9098p+0f}, {0x1.86dbbap+4f, -0x1.2f609ep+1f}, 1112, 17, 11, 0},
        {{-0x1.6528ap-2f, 0x1.11beecp+2f}, {-0x1.4edd54p+0f, -0x1.bbee1cp+3f},
         {-0x1.243cep+4f, -0x1.8b4aap+2f}, {0x1.53b91p+4f, -0x1.c1c734p+2f}, 3976, 17, 15, 0},
    };
    enum { W = 64, H = 64, SPP = 8 };
    static int count[W * H * SPP];
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        tu_scene s;
        tu_scene_init(&s);
        int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
        tu_vertex(&s, cases[c].p[0], -0.7f, cases[c].p[1]); /* behind the eye */
        tu_vertex(&s, cases[c].q[0], -0.7f, cases[c].q[1]); /* in front */
        tu_vertex(&s, cases[c].l[0], -0.7f, cases[c].l[1]);
        tu_vertex(&s, cases[c].r[0], -0.7f, cases[c].r[1]);
        tu_tri(&s, 0, 1, 2, m);
        tu_tri(&s, 1, 0, 3, m);
        rsm_scene sc = tu_scene_view(&s);
        rsm_view view = view_identity(0, W, H, SPP, 1.0f, 0.5f, 1000.0f);
        view.seed = cases[c].seed;
        coverage_counts(&sc, &view, count);
        const int64_t e = ((int64_t)cases[c].y * W + cases[c].x) * SPP + cases[c].k;
        CHECK_MSG(count[e] == 1, "case %zu: sample %d of pixel (%d, %d), on the clipped shared edge, "
                  "is covered %d times", c, cases[c].k, cases[c].x, cases[c].y, count[e]);
    }
}

/* A floor at y = -0.5 (view space) from behind the eye to far ahead. With the near plane at 1
   and the image plane [-1, 1]^2, the part at depth >= 1 projects to v in [-0.5, 0): rows 8 to 15
   of 32. A rasterizer that divides by a negative depth draws garbage in the other rows. */
static void test_near_plane_clip(void)
{
    tu_scene s;
    tu_scene_init(&s);
    int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    uint32_t a = tu_vertex(&s, -1000.0f, -0.5f, 50.0f);
    uint32_t b = tu_vertex(&s, 1000.0f, -0.5f, 50.0f);
    uint32_t c = tu_vertex(&s, 0.0f, -0.5f, -1000.0f);
    tu_tri(&s, a, b, c, m);
    rsm_scene sc = tu_scene_view(&s);
    rsm_view view = view_identity(0, 32, 32, 1, 1.0f, 1.0f, 10000.0f);
    rsm_vbuffer vb;
    int64_t drawn = 0;
    if (raster(&sc, &view, 2, &vb, &drawn) != RSM_OK) { CHECK(0); return; }
    CHECK_INT_EQ(drawn, 1);
    int64_t wrong = 0;
    for (int y = 0; y < 32; y++)
        for (int x = 0; x < 32; x++) {
            int64_t e = (int64_t)y * 32 + x;
            int want = y >= 8 && y < 16;
            if ((vb.tri[e] >= 0) != want) {
                if (wrong++ < 4)
                    fprintf(stderr, "    pixel (%d, %d): tri %d, expected %s\n", x, y, vb.tri[e],
                            want ? "covered" : "empty");
                continue;
            }
            if (!want) continue;
            /* Depth of the floor seen through the pixel centre: 0.5 / |v|. */
            float v = ((float)y + 0.5f) / 16.0f - 1.0f;
            CHECK_REL(vb.depth[e], 0.5 / fabs(v), 1e-4);
            CHECK(vb.depth[e] >= view.znear);
            rsm_surface su = rsm_surface_at(&sc, &view, vb.tri[e], vb.b1[e], vb.b2[e]);
            CHECK_NEAR(su.p.y, -0.5, 1e-4);
            CHECK(su.p.z <= -view.znear * 0.999f);
        }
    CHECK_MSG(wrong == 0, "%lld pixels wrong", (long long)wrong);
    vb_free(&vb);

    /* The same floor as a mesh of 8 triangles whose shared edges cross the near plane: the
       clipped shared edges must still meet without a crack or an overlap. */
    tu_scene_init(&s);
    m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    const float zs[3] = {3.7f, -0.9f, -60.0f}, xs[3] = {-70.0f, 0.31f, 70.0f};
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) tu_vertex(&s, xs[i] + 0.37f * zs[j], -0.5f, zs[j]);
    for (int j = 0; j < 2; j++)
        for (int i = 0; i < 2; i++) {
            uint32_t p = (uint32_t)(j * 3 + i);
            tu_tri(&s, p, p + 1, p + 4, m);
            tu_tri(&s, p, p + 4, p + 3, m);
        }
    sc = tu_scene_view(&s);
    view = view_identity(0, 32, 32, 4, 1.0f, 1.0f, 10000.0f);
    static int count[32 * 32 * 4];
    coverage_counts(&sc, &view, count);
    /* Covered where the floor is in front of the near plane and nearer than z = -60. */
    int64_t bad = 0;
    for (int y = 0; y < 32; y++)
        for (int x = 0; x < 32; x++)
            for (int k = 0; k < 4; k++) {
                int64_t e = ((int64_t)y * 32 + x) * 4 + k;
                float ox, oy;
                rsm_view_sample_offset(&view, x, y, k, &ox, &oy);
                float v = ((float)y + oy) / 16.0f - 1.0f;
                float d = v < 0.0f ? -0.5f / v : INFINITY;
                if (d < 1.001f || (d > 0.999f * 60.0f && d < 1.001f * 60.0f)) continue; /* at a boundary */
                int want = d >= 1.0f && d <= 60.0f;
                if (count[e] != want) {
                    if (bad++ < 4)
                        fprintf(stderr, "    sample %d of (%d, %d), depth %g: covered %d times, expected %d\n",
                                k, x, y, d, count[e], want);
                }
            }
    CHECK_MSG(bad == 0, "%lld samples of the clipped floor mesh wrong", (long long)bad);
}

/* Triangles wholly behind the eye, between the eye and the near plane, or beyond the far plane
   draw nothing, even those that a division by a negative depth would mirror into the view. */
static void test_behind_camera(void)
{
    const float tris[][9] = {
        {-1, -1, 2, 1, -1, 2, 0, 1, 2},             /* behind the eye, mirrored into view */
        {-5, -5, 0.5f, 5, -5, 0.5f, 0, 5, 0.5f},    /* behind, large */
        {-1, -1, -0.5f, 1, -1, -0.5f, 0, 1, -0.9f}, /* between the eye and the near plane */
        {-1, -1, 0.0f, 1, -1, 0.0f, 0, 1, 0.0f},    /* in the eye's plane */
        {-1, -1, 3.0f, 1, -1, -0.5f, 0, 1, 1.0f},   /* straddles the eye, never reaches near */
        {-900, -900, -1000.5f, 900, -900, -1000.5f, 0, 900, -1001}, /* beyond the far plane */
    };
    for (int ortho = 0; ortho < 2; ortho++)
        for (size_t t = 0; t < sizeof tris / sizeof tris[0]; t++) {
            tu_scene s;
            tu_scene_init(&s);
            int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
            uint32_t i0 = tu_vertex(&s, tris[t][0], tris[t][1], tris[t][2]);
            uint32_t i1 = tu_vertex(&s, tris[t][3], tris[t][4], tris[t][5]);
            uint32_t i2 = tu_vertex(&s, tris[t][6], tris[t][7], tris[t][8]);
            tu_tri(&s, i0, i1, i2, m);
            rsm_scene sc = tu_scene_view(&s);
            rsm_view view = view_identity(ortho, 16, 16, 2, 1.0f, 1.0f, 1000.0f);
            rsm_vbuffer vb;
            if (raster(&sc, &view, 1, &vb, NULL) != RSM_OK) { CHECK(0); continue; }
            int64_t hits = count_hits(&vb, n_entries(&view));
            CHECK_MSG(hits == 0, "triangle %zu (%s) covers %lld samples", t,
                      ortho ? "ortho" : "perspective", (long long)hits);
            vb_free(&vb);
        }
}

/* Zero-area, duplicate-vertex, sliver and extreme triangles: no crash, nothing or a few samples,
   and a good triangle in the same scene is unaffected. */
static void test_degenerate(void)
{
    const float tris[][9] = {
        {-0.5f, -0.5f, -2, 0.5f, 0.5f, -2, 0.1f, 0.1f, -2},       /* collinear */
        {-0.5f, -0.5f, -2, -0.5f, -0.5f, -2, 0.5f, 0.3f, -2},     /* duplicate vertex */
        {0.2f, 0.2f, -2, 0.2f, 0.2f, -2, 0.2f, 0.2f, -2},         /* one point */
        {-0.9f, 0.0f, -2, 0.9f, 0.0f, -2, 0.0f, 1e-7f, -2},        /* sliver along a row */
        {-0.9f, 0.03125f, -2, 0.9f, 0.03125f, -2, 0.0f, 0.0312501f, -2}, /* sliver on centres */
        {0.0f, -0.9f, -2, 1e-7f, 0.0f, -2, 0.0f, 0.9f, -2},        /* sliver along a column */
        {-0.5f, -0.5f, -1, -0.5f, -0.5f, -3, -0.5f, -0.5f, -5},    /* along the view ray */
        {-0.5f, 0.0f, -1, 0.5f, 0.0f, -3, 0.0f, 0.0f, -5},         /* edge-on */
        {-1e8f, -1e8f, -2, 1e8f, -1e8f, -2, 0.0f, 1e8f, -2},       /* huge, covers all */
        {1e-30f, 1e-30f, -2, 2e-30f, 1e-30f, -2, 1e-30f, 3e-30f, -2}, /* tiny */
        {-0.5f, -0.5f, -1e-30f, 0.5f, -0.5f, -1e8f, 0.0f, 0.5f, -3}, /* depth extremes */
    };
    const int64_t max_hits[] = {4, 4, 4, 64, 64, 64, 4, 64, -1, 4, -1}; /* -1: any */
    for (int ortho = 0; ortho < 2; ortho++)
        for (int spp = 1; spp <= 4; spp *= 4)
            for (size_t t = 0; t < sizeof tris / sizeof tris[0]; t++) {
                tu_scene s;
                tu_scene_init(&s);
                int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
                uint32_t i0 = tu_vertex(&s, tris[t][0], tris[t][1], tris[t][2]);
                uint32_t i1 = tu_vertex(&s, tris[t][3], tris[t][4], tris[t][5]);
                uint32_t i2 = tu_vertex(&s, tris[t][6], tris[t][7], tris[t][8]);
                tu_tri(&s, i0, i1, i2, m);
                /* A good triangle in the upper-right corner, behind the degenerate one. */
                uint32_t g0 = tu_vertex(&s, 0.5f, 0.5f, -10), g1 = tu_vertex(&s, 1.5f, 0.5f, -10),
                         g2 = tu_vertex(&s, 0.5f, 1.5f, -10);
                if (!ortho) {
                    for (uint32_t g = g0; g <= g2; g++) {
                        s.positions[3 * g] *= 10.0f;
                        s.positions[3 * g + 1] *= 10.0f;
                    }
                }
                tu_tri(&s, g0, g1, g2, m);
                rsm_scene sc = tu_scene_view(&s);
                rsm_view view = view_identity(ortho, 32, 32, spp, 1.0f, 0.5f, 1e9f);
                rsm_vbuffer vb;
                if (raster(&sc, &view, 1, &vb, NULL) != RSM_OK) { CHECK(0); continue; }
                int64_t hits = 0, good = 0, nonfinite = 0;
                for (int64_t e = 0; e < n_entries(&view); e++) {
                    if (vb.tri[e] < 0) continue;
                    if (vb.tri[e] == 0) hits++; else good++;
                    rsm_surface su = rsm_surface_at(&sc, &view, vb.tri[e], vb.b1[e], vb.b2[e]);
                    if (!(isfinite(su.p.x) && isfinite(su.p.y) && isfinite(su.p.z) && isfinite(su.n.x) &&
                          isfinite(su.n.y) && isfinite(su.n.z) && isfinite(vb.depth[e])))
                        nonfinite++;
                }
                CHECK_MSG(nonfinite == 0, "triangle %zu: %lld samples with a non-finite surface", t,
                          (long long)nonfinite);
                if (max_hits[t] >= 0)
                    CHECK_MSG(hits <= max_hits[t] * spp, "degenerate triangle %zu (%s, %d spp) covers %lld samples",
                              t, ortho ? "ortho" : "perspective", spp, (long long)hits);
                /* The good triangle covers the square [0.5, 1]^2 of the screen [-1, 1]^2: 1/16
                   of the samples, a few less where the degenerate one (in front) covers it. */
                const int64_t quarter = n_entries(&view) / 16;
                if (t != 8 && t != 10)
                    CHECK_MSG(good > quarter * 8 / 10 && good <= quarter * 12 / 10,
                              "triangle %zu: the good triangle covers %lld samples, expected ~%lld", t,
                              (long long)good, (long long)quarter);
                vb_free(&vb);
            }
}

/* The nearest surface wins; between coincident triangles the lower index wins. */
static void test_depth_order_and_ties(void)
{
    tu_scene s;
    tu_scene_init(&s);
    int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    const float zs[4] = {-3.0f, -2.0f, -2.0f, -4.0f}; /* triangles 1 and 2 coincide */
    for (int t = 0; t < 4; t++) {
        uint32_t a = tu_vertex(&s, -20, -20, zs[t]), b = tu_vertex(&s, 40, -20, zs[t]),
                 c = tu_vertex(&s, -20, 40, zs[t]);
        tu_tri(&s, a, b, c, m);
    }
    rsm_scene sc = tu_scene_view(&s);
    for (int ortho = 0; ortho < 2; ortho++) {
        rsm_view view = view_identity(ortho, 16, 16, 1, 1.0f, 0.5f, 100.0f);
        rsm_vbuffer vb;
        if (raster(&sc, &view, 2, &vb, NULL) != RSM_OK) { CHECK(0); continue; }
        int64_t wrong = 0;
        for (int64_t e = 0; e < n_entries(&view); e++) wrong += vb.tri[e] != 1;
        CHECK_MSG(wrong == 0, "%lld samples not owned by triangle 1", (long long)wrong);
        vb_free(&vb);
    }
}

/* Byte-identical visibility buffers for 1, 2 and 3 threads, with more triangles than one setup
   chunk and more rows than one band. */
static void test_threads_identical(void)
{
    enum { NT = 5000, W = 61, H = 53, SPP = 4 };
    float *pos = malloc(sizeof(float) * 9 * NT), *nrm = calloc(9 * NT, sizeof(float));
    uint32_t *tri = malloc(sizeof(uint32_t) * 3 * NT);
    int32_t *mat = calloc(NT, sizeof(int32_t));
    random_soup(NT, 3.0f, 0.01f, 1.5f, pos, tri);
    const rsm_scene sc = array_scene(pos, nrm, 3 * NT, tri, mat, NT);
    for (int ortho = 0; ortho < 2; ortho++) {
        rsm_view view = view_identity(ortho, W, H, SPP, ortho ? 3.0f : 0.8f, 0.2f, 100.0f);
        rsm_vbuffer ref, vb;
        int64_t drawn_ref = 0, drawn = 0;
        if (raster(&sc, &view, 1, &ref, &drawn_ref) != RSM_OK) { CHECK(0); continue; }
        CHECK(count_hits(&ref, n_entries(&view)) > n_entries(&view) / 2);
        CHECK(drawn_ref > 100);
        for (int threads = 2; threads <= 3; threads++) {
            if (raster(&sc, &view, threads, &vb, &drawn) != RSM_OK) { CHECK(0); continue; }
            const size_t n = (size_t)n_entries(&view);
            CHECK_INT_EQ(drawn, drawn_ref);
            CHECK(memcmp(ref.tri, vb.tri, n * sizeof(int32_t)) == 0);
            CHECK(memcmp(ref.b1, vb.b1, n * sizeof(float)) == 0);
            CHECK(memcmp(ref.b2, vb.b2, n * sizeof(float)) == 0);
            CHECK(memcmp(ref.depth, vb.depth, n * sizeof(float)) == 0);
            vb_free(&vb);
        }
        vb_free(&ref);
    }
    free(pos);
    free(nrm);
    free(tri);
    free(mat);
}

/* A mesh of triangles smaller than a pixel (a dense mesh seen from afar, or in a light map of
   one sample per texel): each triangle's pixel bounds are the pixels that may hold one of its
   samples, a pixel-centre test when there is one sample a pixel; none of its samples may be
   lost to them, and no sample may be covered twice. */
static void test_subpixel_mesh_watertight(void)
{
    enum { N = 48, W = 23, H = 19, NV = (N + 1) * (N + 1), NT = 2 * N * N };
    static int count[W * H * 4];
    float *pos = malloc(sizeof(float) * 3 * NV), *nrm = calloc(3 * NV, sizeof(float));
    uint32_t *tri = malloc(sizeof(uint32_t) * 3 * NT);
    int32_t *mat = calloc(NT, sizeof(int32_t));
    const rsm_scene sc = array_scene(pos, nrm, NV, tri, mat, NT);
    for (int trial = 0; trial < 4; trial++) {
        const int ortho = trial & 1, spp = trial & 2 ? 4 : 1;
        for (int j = 0; j <= N; j++)
            for (int i = 0; i <= N; i++) {
                float x = -1.2f + 2.4f * (float)i / N, y = -1.2f + 2.4f * (float)j / N;
                /* Moved by at most a fifth of the spacing: every cell stays convex. */
                if (i > 0 && i < N) x += frand(-0.01f, 0.01f);
                if (j > 0 && j < N) y += frand(-0.01f, 0.01f);
                const float z = -2.0f - 0.3f * x + 0.2f * y;
                if (!ortho) { x *= -z; y *= -z; } /* keep the mesh over the whole view */
                float *p = pos + 3 * (j * (N + 1) + i);
                p[0] = x; p[1] = y; p[2] = z;
            }
        for (int j = 0; j < N; j++)
            for (int i = 0; i < N; i++) {
                const uint32_t a = (uint32_t)(j * (N + 1) + i), b = a + 1, c = a + N + 2, d = a + N + 1;
                const uint32_t quad[6] = {a, b, c, a, c, d};
                memcpy(tri + 6 * (j * N + i), quad, sizeof quad);
            }
        rsm_view view = view_identity(ortho, W, H, spp, 1.0f, 0.5f, 100.0f);
        view.seed = (uint32_t)trial;
        coverage_counts(&sc, &view, count);
        char what[64];
        snprintf(what, sizeof what, "sub-pixel mesh, %s, %d spp", ortho ? "ortho" : "perspective",
                 spp);
        check_exactly_once(count, &view, what);
    }
    free(pos);
    free(nrm);
    free(tri);
    free(mat);
}

/* A view that keeps no barycentrics (a shadow map) gets the triangle and depth planes a view
   that keeps them gets, for one sample a pixel; more samples with none kept are refused. The
   mask of a light of one view lets every triangle through (its raster culls them), and the
   image through it is the unmasked one. */
static void test_depth_only_view(void)
{
    enum { NT = 3000, W = 47, H = 41 };
    float *pos = malloc(sizeof(float) * 9 * NT), *nrm = calloc(9 * NT, sizeof(float));
    uint32_t *tri = malloc(sizeof(uint32_t) * 3 * NT);
    int32_t *mat = calloc(NT, sizeof(int32_t));
    uint8_t *mask = malloc(NT);
    random_soup(NT, 4.0f, 0.005f, 1.0f, pos, tri);
    const rsm_scene sc = array_scene(pos, nrm, 3 * NT, tri, mat, NT);
    rsm_ctx ctx;
    char error[RSM_ERROR_LEN];
    for (int ortho = 0; ortho < 2; ortho++) {
        const rsm_view view = view_identity(ortho, W, H, 1, ortho ? 3.0f : 0.8f, 0.2f, 100.0f);
        const size_t n = (size_t)n_entries(&view);
        rsm_vbuffer ref;
        if (raster(&sc, &view, 2, &ref, NULL) != RSM_OK) { CHECK(0); continue; }
        CHECK(count_hits(&ref, (int64_t)n) > (int64_t)n / 2);
        ctx_init(&ctx, 2, error);
        CHECK_INT_EQ(rsm_raster_classify(&ctx, &sc, &view, 1, mask), RSM_OK);
        int all = 1;
        for (int t = 0; t < NT; t++) all &= mask[t] == 1;
        CHECK_MSG(all, "one view's mask does not let every triangle through");
        rsm_vbuffer vb = {malloc(n * sizeof(int32_t)), NULL, NULL, malloc(n * sizeof(float))};
        CHECK_INT_EQ(rsm_raster_view_masked(&ctx, &sc, &view, &vb, NULL, mask, 1), RSM_OK);
        CHECK(memcmp(ref.tri, vb.tri, n * sizeof(int32_t)) == 0);
        CHECK(memcmp(ref.depth, vb.depth, n * sizeof(float)) == 0);
        rsm_view aa = view;
        aa.spp = 4;
        ctx_init(&ctx, 1, error);
        CHECK_INT_EQ(rsm_raster_view(&ctx, &sc, &aa, &vb, NULL), RSM_ERR_INVALID);
        free(vb.tri);
        free(vb.depth);
        vb_free(&ref);
    }
    free(pos);
    free(nrm);
    free(tri);
    free(mat);
    free(mask);
}

/* A right triangle in the bottom-left corner, wide along x and short along y: row 0 is the
   bottom, column 0 the left, and neither a flip nor a transpose goes unnoticed. */
static void build_corner_scene(tu_scene *s)
{
    tu_scene_init(s);
    int m = tu_material(s, 0.0f, 0.0f, 0.0f, 1.0f, 0.5f, 0.25f);
    /* World x right, y up, seen from above (z = 5) looking down -Z; the image plane is
       [-1, 1] x [-0.75, 0.75]: the triangle spans x in [-1, 0.2], y in [-0.75, -0.25]. */
    uint32_t a = tu_vertex(s, -1.2f, -0.95f, 0.0f), b = tu_vertex(s, 0.2f, -0.95f, 0.0f),
             c = tu_vertex(s, -1.2f, -0.25f, 0.0f);
    tu_tri(s, a, b, c, m);
    s->background[0] = s->background[1] = s->background[2] = 0.0f;
}

static void check_corner(int covered_bl, int covered_tl, int covered_br, int covered_tr,
                         int wide, int tall, const char *what)
{
    CHECK_MSG(covered_bl, "%s: bottom-left corner is not covered", what);
    CHECK_MSG(!covered_tl, "%s: top-left corner is covered (vertical flip)", what);
    CHECK_MSG(!covered_br, "%s: bottom-right corner is covered (horizontal flip)", what);
    CHECK_MSG(!covered_tr, "%s: top-right corner is covered", what);
    CHECK_MSG(wide, "%s: the triangle does not reach along the bottom row (transposed?)", what);
    CHECK_MSG(!tall, "%s: the triangle reaches up the left column (transposed?)", what);
}

static void test_orientation_corner(void)
{
    enum { W = 40, H = 30 };
    tu_scene s;
    build_corner_scene(&s);
    for (int ortho = 0; ortho < 2; ortho++) {
        /* Perspective: eye at z = 5, plane at distance 1 scaled to see the same region. */
        const float k = ortho ? 1.0f : 0.2f;
        tu_camera_down(&s.camera, ortho, 0, 0, 5, 1.0f * k, 0.75f * k, 0.1f, 100.0f);
        rsm_scene sc = tu_scene_view(&s);

        /* Through the rasterizer, with the view rsm_render would build. */
        rsm_view view = view_identity(ortho, W, H, 1, 1.0f * k, 0.1f, 100.0f);
        view.b = -0.75f * k;
        view.t = 0.75f * k;
        view.frame.origin = v3_make(0, 0, 5);
        rsm_vbuffer vb;
        if (raster(&sc, &view, 1, &vb, NULL) != RSM_OK) { CHECK(0); continue; }
#define HIT(x, y) (vb.tri[(int64_t)(y) * W + (x)] >= 0)
        /* Pixel (10, 1) is at (-0.475, -0.675), inside; (1, 10) at (-0.925, -0.225), outside. */
        check_corner(HIT(1, 1), HIT(1, H - 2), HIT(W - 2, 1), HIT(W - 2, H - 2), HIT(10, 1),
                     HIT(1, 10), ortho ? "rasterizer, ortho" : "rasterizer, perspective");
#undef HIT
        vb_free(&vb);

        /* Through rsm_render: the emission lands in the same place of the combined plane. */
        rsm_settings set;
        tu_settings(&set, W, H);
        set.indirect = 0;
        tu_image im;
        tu_image_alloc(&im, W, H);
        char error[RSM_ERROR_LEN];
        rsm_status st = rsm_render(&sc, &set, &im.out, NULL, NULL, error);
        CHECK_STATUS(st, RSM_OK, error);
        if (st == RSM_OK) {
#define LIT(x, y) (tu_px(&im, 0, (x), (y), 0) > 0.5f)
            check_corner(LIT(1, 1), LIT(1, H - 2), LIT(W - 2, 1), LIT(W - 2, H - 2), LIT(10, 1),
                         LIT(1, 10), ortho ? "rsm_render, ortho" : "rsm_render, perspective");
#undef LIT
            /* Channels in order: emission (1, 0.5, 0.25), alpha 1. */
            CHECK_NEAR(tu_px(&im, 0, 1, 1, 0), 1.0, 1e-6);
            CHECK_NEAR(tu_px(&im, 0, 1, 1, 1), 0.5, 1e-6);
            CHECK_NEAR(tu_px(&im, 0, 1, 1, 2), 0.25, 1e-6);
            CHECK_NEAR(tu_px(&im, 0, 1, 1, 3), 1.0, 1e-6);
            CHECK_NEAR(tu_px(&im, 3, 1, 1, 0), 1.0, 1e-6);
            CHECK_NEAR(tu_px(&im, 3, 1, 1, 2), 0.25, 1e-6);
            /* The normal faces the camera (+Z); the depth is 5. */
            CHECK_NEAR(tu_px(&im, 5, 1, 1, 2), 1.0, 1e-5);
            CHECK_NEAR(tu_px(&im, 6, 1, 1, 0), 5.0, 1e-4);
            CHECK_NEAR(tu_px(&im, 6, W - 2, H - 2, 0), 1e10, 1e4);
        }
        tu_image_free(&im);
    }
}

int main(void)
{
    RUN(test_fullscreen_quad_exactly_once);
    RUN(test_mesh_watertight);
    RUN(test_shared_edge_rounding);
    RUN(test_clipped_shared_edge);
    RUN(test_near_plane_clip);
    RUN(test_behind_camera);
    RUN(test_degenerate);
    RUN(test_depth_order_and_ties);
    RUN(test_threads_identical);
    RUN(test_subpixel_mesh_watertight);
    RUN(test_depth_only_view);
    RUN(test_orientation_corner);
    TEST_FINISH();
}
