/* test_util.h: tiny assert macros and scene builders for the C tests (header only, C11).
 *
 * A CHECK that fails prints file:line and the values and marks the running test failed; RUN()
 * counts tests; TEST_FINISH() prints "N passed, M failed" and makes main return 1 on any
 * failure (ctest reads the exit code). */
#ifndef RSM_TEST_UTIL_H
#define RSM_TEST_UTIL_H

#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rsm.h"

static int tu_checks_failed; /* in the whole run */
static int tu_tests_passed, tu_tests_failed;

#define TU_FAIL_AT(...)                                                                      \
    do {                                                                                     \
        fprintf(stderr, "%s:%d: ", __FILE__, __LINE__);                                      \
        fprintf(stderr, __VA_ARGS__);                                                        \
        fputc('\n', stderr);                                                                 \
        tu_checks_failed++;                                                                  \
    } while (0)

#define CHECK(cond)                                                                          \
    do {                                                                                     \
        if (!(cond)) TU_FAIL_AT("CHECK(%s) failed", #cond);                                  \
    } while (0)

/* CHECK with a printf-style explanation of the values involved. */
#define CHECK_MSG(cond, ...)                                                                 \
    do {                                                                                     \
        if (!(cond)) {                                                                       \
            TU_FAIL_AT("CHECK(%s) failed", #cond);                                           \
            fprintf(stderr, "    ");                                                         \
            fprintf(stderr, __VA_ARGS__);                                                    \
            fputc('\n', stderr);                                                             \
        }                                                                                    \
    } while (0)

#define CHECK_INT_EQ(a, b)                                                                   \
    do {                                                                                     \
        long long tu_a = (long long)(a), tu_b = (long long)(b);                              \
        if (tu_a != tu_b) TU_FAIL_AT("%s == %s failed: %lld != %lld", #a, #b, tu_a, tu_b);   \
    } while (0)

/* |a - b| <= tol (fails on NaN). */
#define CHECK_NEAR(a, b, tol)                                                                \
    do {                                                                                     \
        double tu_a = (double)(a), tu_b = (double)(b), tu_t = (double)(tol);                 \
        if (!(fabs(tu_a - tu_b) <= tu_t))                                                    \
            TU_FAIL_AT("%s ~ %s failed: %.9g vs %.9g (tolerance %g)", #a, #b, tu_a, tu_b, tu_t); \
    } while (0)

/* |a - b| <= rel |b| (fails on NaN). */
#define CHECK_REL(a, b, rel)                                                                 \
    do {                                                                                     \
        double tu_a = (double)(a), tu_b = (double)(b), tu_r = (double)(rel);                 \
        if (!(fabs(tu_a - tu_b) <= tu_r * fabs(tu_b)))                                       \
            TU_FAIL_AT("%s ~ %s failed: %.9g vs %.9g (relative error %.3g > %g)", #a, #b, tu_a, \
                       tu_b, tu_b != 0.0 ? fabs(tu_a - tu_b) / fabs(tu_b) : INFINITY, tu_r); \
    } while (0)

static inline const char *tu_status_name(rsm_status st)
{
    switch (st) {
    case RSM_OK: return "RSM_OK";
    case RSM_ERR_INVALID: return "RSM_ERR_INVALID";
    case RSM_ERR_NOMEM: return "RSM_ERR_NOMEM";
    case RSM_ERR_CANCELLED: return "RSM_ERR_CANCELLED";
    }
    return "(unknown status)";
}

static inline const char *tu_str(const char *s) { return s ? s : ""; }

/* A status, with the core's error sentence printed when it is not the one expected. */
#define CHECK_STATUS(st, want, error)                                                        \
    do {                                                                                     \
        rsm_status tu_s = (st), tu_w = (want);                                               \
        if (tu_s != tu_w)                                                                    \
            TU_FAIL_AT("status %s, expected %s (error: \"%s\")", tu_status_name(tu_s),       \
                       tu_status_name(tu_w), tu_str(error));                                 \
    } while (0)

#define CHECK_HAS(haystack, needle)                                                          \
    do {                                                                                     \
        const char *tu_h = (haystack), *tu_n = (needle);                                     \
        if (!tu_h || !strstr(tu_h, tu_n))                                                    \
            TU_FAIL_AT("\"%s\" does not contain \"%s\"", tu_h ? tu_h : "(null)", tu_n);      \
    } while (0)

#define RUN(test)                                                                            \
    do {                                                                                     \
        int tu_before = tu_checks_failed;                                                    \
        double tu_t0 = tu_now();                                                             \
        test();                                                                              \
        double tu_dt = tu_now() - tu_t0;                                                     \
        if (tu_checks_failed == tu_before) {                                                 \
            tu_tests_passed++;                                                               \
            printf("ok   %-44s %8.3f s\n", #test, tu_dt);                                    \
        } else {                                                                             \
            tu_tests_failed++;                                                               \
            printf("FAIL %-44s %8.3f s\n", #test, tu_dt);                                    \
        }                                                                                    \
        fflush(stdout);                                                                      \
    } while (0)

#define TEST_FINISH()                                                                        \
    do {                                                                                     \
        printf("%d passed, %d failed\n", tu_tests_passed, tu_tests_failed);                  \
        return tu_tests_failed ? 1 : 0;                                                      \
    } while (0)

static inline double tu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- scene building ------------------------------------------------------------------- */

enum { TU_MAX_VERTS = 256, TU_MAX_TRIS = 256, TU_MAX_MATS = 8, TU_MAX_LIGHTS = 32 };

/* A scene held in fixed arrays; tu_scene_view() points an rsm_scene at them. */
typedef struct tu_scene {
    float positions[TU_MAX_VERTS * 3], normals[TU_MAX_VERTS * 3];
    uint32_t triangles[TU_MAX_TRIS * 3];
    int32_t tri_material[TU_MAX_TRIS];
    float albedo[TU_MAX_MATS * 3], emission[TU_MAX_MATS * 3];
    float lights[TU_MAX_LIGHTS * RSM_LIGHT_STRIDE];
    size_t nv, nt, nm, nl;
    rsm_camera camera;
    float background[3];
    float world[3];
} tu_scene;

static inline void tu_abort(const char *what)
{
    fprintf(stderr, "test scene: %s\n", what);
    abort();
}

static inline void tu_scene_init(tu_scene *s)
{
    memset(s, 0, sizeof *s);
}

static inline int tu_material(tu_scene *s, float r, float g, float b, float er, float eg, float eb)
{
    if (s->nm >= TU_MAX_MATS) tu_abort("too many materials");
    float *a = s->albedo + 3 * s->nm, *e = s->emission + 3 * s->nm;
    a[0] = r; a[1] = g; a[2] = b;
    e[0] = er; e[1] = eg; e[2] = eb;
    return (int)s->nm++;
}

/* A vertex with normal (0, 0, 0): the face's normal is used. */
static inline uint32_t tu_vertex(tu_scene *s, float x, float y, float z)
{
    if (s->nv >= TU_MAX_VERTS) tu_abort("too many vertices");
    float *p = s->positions + 3 * s->nv;
    p[0] = x; p[1] = y; p[2] = z;
    return (uint32_t)s->nv++;
}

static inline int tu_tri(tu_scene *s, uint32_t a, uint32_t b, uint32_t c, int material)
{
    if (s->nt >= TU_MAX_TRIS) tu_abort("too many triangles");
    uint32_t *t = s->triangles + 3 * s->nt;
    t[0] = a; t[1] = b; t[2] = c;
    s->tri_material[s->nt] = material;
    return (int)s->nt++;
}

/* The parallelogram corner + [0,1] u + [0,1] v as two triangles sharing the diagonal. */
static inline void tu_quad(tu_scene *s, const float corner[3], const float u[3], const float v[3],
                           int material)
{
    uint32_t i0 = tu_vertex(s, corner[0], corner[1], corner[2]);
    uint32_t i1 = tu_vertex(s, corner[0] + u[0], corner[1] + u[1], corner[2] + u[2]);
    uint32_t i2 = tu_vertex(s, corner[0] + u[0] + v[0], corner[1] + u[1] + v[1],
                            corner[2] + u[2] + v[2]);
    uint32_t i3 = tu_vertex(s, corner[0] + v[0], corner[1] + v[1], corner[2] + v[2]);
    tu_tri(s, i0, i1, i2, material);
    tu_tri(s, i0, i2, i3, material);
}

/* A light row with every column at a harmless default (points down -Z, shadows and RSM on). */
static inline float *tu_light(tu_scene *s, int type, float power)
{
    if (s->nl >= TU_MAX_LIGHTS) tu_abort("too many lights");
    float *row = s->lights + (size_t)RSM_LIGHT_STRIDE * s->nl++;
    memset(row, 0, sizeof(float) * RSM_LIGHT_STRIDE);
    row[RSM_L_type] = (float)type;
    row[RSM_L_power_r] = row[RSM_L_power_g] = row[RSM_L_power_b] = power;
    row[RSM_L_dir_z] = -1.0f;
    row[RSM_L_axis_x_x] = 1.0f;
    row[RSM_L_axis_y_y] = 1.0f;
    row[RSM_L_spot_size] = 0.785398f;
    row[RSM_L_size_x] = row[RSM_L_size_y] = 1.0f;
    row[RSM_L_use_shadow] = 1.0f;
    row[RSM_L_use_rsm] = 1.0f;
    return row;
}

static inline void tu_light_pos(float *row, float x, float y, float z)
{
    row[RSM_L_pos_x] = x; row[RSM_L_pos_y] = y; row[RSM_L_pos_z] = z;
}

static inline void tu_light_dir(float *row, float x, float y, float z)
{
    row[RSM_L_dir_x] = x; row[RSM_L_dir_y] = y; row[RSM_L_dir_z] = z;
}

/* A camera at `eye` looking at `target` (camera -Z toward the target, +Y toward `up`). */
static inline void tu_camera_look_at(rsm_camera *c, int ortho, const float eye[3],
                                     const float target[3], const float up[3])
{
    double z[3] = {eye[0] - target[0], eye[1] - target[1], eye[2] - target[2]};
    double zl = sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
    for (int i = 0; i < 3; i++) z[i] /= zl;
    double x[3] = {up[1] * z[2] - up[2] * z[1], up[2] * z[0] - up[0] * z[2],
                   up[0] * z[1] - up[1] * z[0]};
    double xl = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    for (int i = 0; i < 3; i++) x[i] /= xl;
    double y[3] = {z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]};
    memset(c, 0, sizeof *c);
    for (int r = 0; r < 3; r++) {
        c->to_world[4 * r + 0] = (float)x[r];
        c->to_world[4 * r + 1] = (float)y[r];
        c->to_world[4 * r + 2] = (float)z[r];
        c->to_world[4 * r + 3] = eye[r];
    }
    c->to_world[15] = 1.0f;
    c->ortho = ortho;
}

/* Identity rotation (looking down world -Z, +X right, +Y up) at `eye`. */
static inline void tu_camera_down(rsm_camera *c, int ortho, float ex, float ey, float ez,
                                  float half_w, float half_h, float clip_start, float clip_end)
{
    memset(c, 0, sizeof *c);
    c->to_world[0] = c->to_world[5] = c->to_world[10] = c->to_world[15] = 1.0f;
    c->to_world[3] = ex;
    c->to_world[7] = ey;
    c->to_world[11] = ez;
    c->ortho = ortho;
    c->plane[0] = -half_w;
    c->plane[1] = half_w;
    c->plane[2] = -half_h;
    c->plane[3] = half_h;
    c->clip_start = clip_start;
    c->clip_end = clip_end;
}

static inline rsm_scene tu_scene_view(const tu_scene *s)
{
    rsm_scene sc;
    memset(&sc, 0, sizeof sc);
    sc.positions = s->positions;
    sc.normals = s->normals;
    sc.n_vertices = s->nv;
    sc.triangles = s->triangles;
    sc.tri_material = s->tri_material;
    sc.n_triangles = s->nt;
    sc.mat_albedo = s->albedo;
    sc.mat_emission = s->emission;
    sc.n_materials = s->nm;
    sc.lights = s->lights;
    sc.n_lights = s->nl;
    sc.camera = s->camera;
    memcpy(sc.background, s->background, sizeof sc.background);
    memcpy(sc.world, s->world, sizeof sc.world);
    return sc;
}

/* ---- output planes -------------------------------------------------------------------- */

enum { TU_N_PLANES = 8 };
static const int TU_PLANE_CHANNELS[TU_N_PLANES] = {4, 3, 3, 3, 3, 3, 1, 1};
static const char *const TU_PLANE_NAMES[TU_N_PLANES] = {
    "combined", "direct", "indirect", "emission", "albedo", "normal", "depth", "shadow"};

typedef struct tu_image {
    int w, h;
    float *plane[TU_N_PLANES];
    rsm_output out;
} tu_image;

/* Allocates every plane, filled with a NaN so that an unwritten value is caught. */
static inline void tu_image_alloc(tu_image *im, int w, int h)
{
    memset(im, 0, sizeof *im);
    im->w = w;
    im->h = h;
    for (int p = 0; p < TU_N_PLANES; p++) {
        size_t n = (size_t)w * h * TU_PLANE_CHANNELS[p];
        im->plane[p] = malloc(n * sizeof(float));
        if (!im->plane[p]) tu_abort("out of memory for the output planes");
        for (size_t i = 0; i < n; i++) im->plane[p][i] = NAN;
    }
    im->out.combined = im->plane[0];
    im->out.direct = im->plane[1];
    im->out.indirect = im->plane[2];
    im->out.emission = im->plane[3];
    im->out.albedo = im->plane[4];
    im->out.normal = im->plane[5];
    im->out.depth = im->plane[6];
    im->out.shadow = im->plane[7];
}

static inline void tu_image_free(tu_image *im)
{
    for (int p = 0; p < TU_N_PLANES; p++) free(im->plane[p]);
    memset(im, 0, sizeof *im);
}

static inline size_t tu_plane_len(const tu_image *im, int p)
{
    return (size_t)im->w * im->h * TU_PLANE_CHANNELS[p];
}

/* Value of channel c of pixel (x, y) (row 0 at the bottom) in plane p. */
static inline float tu_px(const tu_image *im, int p, int x, int y, int c)
{
    return im->plane[p][((size_t)y * im->w + x) * TU_PLANE_CHANNELS[p] + c];
}

/* How many values of the image are NaN or infinite (the first is printed). */
static inline size_t tu_count_nonfinite(const tu_image *im)
{
    size_t bad = 0;
    for (int p = 0; p < TU_N_PLANES; p++)
        for (size_t i = 0; i < tu_plane_len(im, p); i++)
            if (!isfinite(im->plane[p][i])) {
                if (bad == 0)
                    fprintf(stderr, "    plane %s value %zu is %g\n", TU_PLANE_NAMES[p], i,
                            im->plane[p][i]);
                bad++;
            }
    return bad;
}

/* Settings for a quick test render: small, few samples, fixed thread count. */
static inline void tu_settings(rsm_settings *s, int w, int h)
{
    rsm_settings_default(s);
    s->width = w;
    s->height = h;
    s->aa_samples = 1;
    s->threads = 1;
    s->samples = 64;
    s->map_size = 64;
    s->shadow_map_size = 256;
    s->memory_limit = 1024.0 * 1024.0 * 1024.0;
}

#endif
