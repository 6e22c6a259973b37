/* fuzz_render.c: a libFuzzer target. The input bytes become a small scene (up to 64 vertices,
 * 64 triangles, 4 materials, 4 lights, floats that include NaN, Inf, huge and tiny values,
 * indices in and out of range) and small settings; rsm_render must never crash, leak or hit
 * undefined behaviour, whatever it returns. When it returns RSM_OK, every output value must be
 * finite and in its range, and a render on 2 threads must equal the one on 1 thread.
 *
 * Build and run: tests/fuzz/run.sh [seconds]. Decoding (all reads past the end give 0):
 *   counts: n_vertices % 65, n_triangles % 65, n_materials % 5, n_lights % 5, a flag byte
 *   settings, camera, background, world, vertices, normals (if flagged), triangles, materials, lights,
 *   then force_all, prune_radiance (0 bytes: their defaults), the light columns the decoder
 *   does not name (spot_cos and any added later; 0 bytes: 0), and the surface data (UVs,
 *   vertex colours, textures, per-material texture and flags; 0 bytes: none)
 * Most readers turn one byte into a value in the field's valid range and keep a few byte values
 * for an arbitrary float, so that inputs reach the whole pipeline yet every check is tried.
 * With FUZZ_RENDER_VERBOSE set in the environment each input's status and error are printed. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "rsm.h"

typedef struct reader { const uint8_t *p; size_t n; } reader;

static uint8_t u8(reader *r)
{
    if (r->n == 0) return 0;
    r->n--;
    return *r->p++;
}

static uint32_t u32(reader *r)
{
    uint32_t v = 0;
    for (int i = 0; i < 4; i++) v |= (uint32_t)u8(r) << (8 * i);
    return v;
}

static const float SPECIAL[16] = {
    0.0f, -0.0f, 1.0f, -1.0f, 0.5f, NAN, INFINITY, -INFINITY,
    FLT_MAX, -FLT_MAX, FLT_MIN, 1e-45f /* denormal */, 1e8f, -1e8f, 1e20f, 1e-20f,
};

/* Any float: specials, small integers, sixteenths in [-4, 4), 1/256ths in [-128, 128), raw. */
static float any_float(reader *r)
{
    uint8_t sel = u8(r);
    if (sel < 16) return SPECIAL[sel];
    if (sel < 64) return (float)((int)sel - 40);
    if (sel < 192) return (float)((int)sel - 128) / 16.0f;
    if (sel < 255) {
        int16_t v = (int16_t)(u8(r) | (u8(r) << 8));
        return (float)v / 256.0f;
    }
    uint32_t bits = u32(r);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

/* Byte values 251..255 read an arbitrary float instead. */
#define OR_ANY(sel, r, expr) ((sel) < 251 ? (expr) : any_float(r))

static float unit_float(reader *r) /* [0, 1] */
{
    uint8_t sel = u8(r);
    return OR_ANY(sel, r, (float)sel / 250.0f);
}

static float power_float(reader *r) /* [0, ~977] */
{
    uint8_t sel = u8(r);
    return OR_ANY(sel, r, (float)sel * (float)sel / 64.0f);
}

static float angle_float(reader *r) /* (0, pi] */
{
    uint8_t sel = u8(r);
    return OR_ANY(sel, r, (float)(sel + 1) / 251.0f * 3.14159265f);
}

static float small_int_float(reader *r, int modulo) /* 0 .. modulo - 1 */
{
    uint8_t sel = u8(r);
    return OR_ANY(sel, r, (float)(sel % modulo));
}

enum { MAX_V = 64, MAX_T = 64, MAX_M = 4, MAX_L = 4, MAX_SIDE = 32, MAX_MAP = 64, MAX_TEXELS = 48 };

/* A map size column: 0 (the scene's setting) to 64, sometimes not whole or negative; a value
   that would be valid but large is brought down to 64, to keep each run short. */
static float map_size_float(reader *r)
{
    uint8_t sel = u8(r);
    float v;
    if (sel < 240) v = (float)(sel % (MAX_MAP + 1));
    else if (sel < 251) v = (float)(sel - 245) + 0.5f;
    else v = any_float(r);
    if (v > MAX_MAP && v <= 8192.0f) v = MAX_MAP;
    return v;
}

/* An allocator that counts live blocks and refuses allocation number `fail_at` (0: none). */
typedef struct counting_alloc { long count, live, fail_at, refused; } counting_alloc;

static void *ca_alloc(void *user, size_t size)
{
    counting_alloc *ca = (counting_alloc *)user;
    long n = __atomic_add_fetch(&ca->count, 1, __ATOMIC_SEQ_CST);
    if (ca->fail_at > 0 && n == ca->fail_at) {
        __atomic_add_fetch(&ca->refused, 1, __ATOMIC_SEQ_CST);
        return NULL;
    }
    void *p = malloc(size);
    if (p) __atomic_add_fetch(&ca->live, 1, __ATOMIC_SEQ_CST);
    return p;
}

static void ca_free(void *user, void *p)
{
    counting_alloc *ca = (counting_alloc *)user;
    if (p) __atomic_sub_fetch(&ca->live, 1, __ATOMIC_SEQ_CST);
    free(p);
}

static void die(const char *what, const char *detail)
{
    fprintf(stderr, "fuzz_render: %s %s\n", what, detail ? detail : "");
    abort();
}

enum { N_PLANES = 8 };
static const int CHANNELS[N_PLANES] = {4, 3, 3, 3, 3, 3, 1, 1};
static const char *const PLANE[N_PLANES] = {"combined", "direct", "indirect", "emission",
                                            "albedo",   "normal", "depth",    "shadow"};

typedef struct planes { float *p[N_PLANES]; rsm_output out; } planes;

static void planes_make(planes *pl, int w, int h, uint8_t which)
{
    memset(pl, 0, sizeof *pl);
    float **slot[N_PLANES] = {&pl->out.combined, &pl->out.direct, &pl->out.indirect,
                              &pl->out.emission, &pl->out.albedo, &pl->out.normal,
                              &pl->out.depth,    &pl->out.shadow};
    for (int i = 0; i < N_PLANES; i++) {
        if (which & (1u << i)) continue; /* a set bit leaves the plane out (NULL) */
        size_t n = (size_t)w * h * CHANNELS[i];
        pl->p[i] = malloc(n * sizeof(float));
        if (!pl->p[i]) die("out of memory", NULL);
        for (size_t k = 0; k < n; k++) pl->p[i][k] = -12345.0f; /* a value the core never writes */
        *slot[i] = pl->p[i];
    }
}

static void planes_free(planes *pl)
{
    for (int i = 0; i < N_PLANES; i++) free(pl->p[i]);
}

/* Every value finite and in its range: alpha, shadow and albedo in [0, 1], light >= 0. */
static void check_planes(const planes *pl, int w, int h)
{
    char where[128];
    for (int i = 0; i < N_PLANES; i++) {
        if (!pl->p[i]) continue;
        const size_t n = (size_t)w * h * CHANNELS[i];
        for (size_t k = 0; k < n; k++) {
            const float v = pl->p[i][k];
            const int c = (int)(k % (size_t)CHANNELS[i]);
            snprintf(where, sizeof where, "%s[%zu] = %g", PLANE[i], k, v);
            if (!isfinite(v)) die("non-finite output", where);
            if (v == -12345.0f) die("output not written", where);
            int ok = 1;
            switch (i) {
            case 0: ok = c == 3 ? (v >= 0.0f && v <= 1.0f) : v >= 0.0f; break;
            case 1: case 2: case 3: ok = v >= 0.0f; break;
            case 4: ok = v >= 0.0f && v <= 1.0f + 1e-6f; break;
            case 5: ok = v >= -1.0f - 1e-5f && v <= 1.0f + 1e-5f; break;
            case 6: ok = v >= 0.0f; break;
            case 7: ok = v >= 0.0f && v <= 1.0f + 1e-6f; break;
            }
            if (!ok) die("output out of range", where);
        }
    }
}

static void decode_camera(reader *r, rsm_camera *cam)
{
    memset(cam, 0, sizeof *cam);
    const uint8_t mode = u8(r);
    if (mode % 4 == 0) {
        /* Everything arbitrary. */
        for (int i = 0; i < 16; i++) cam->to_world[i] = any_float(r);
        cam->ortho = (int)(u8(r) % 3) - (mode == 4 ? 1 : 0);
        for (int i = 0; i < 4; i++) cam->plane[i] = any_float(r);
        cam->clip_start = any_float(r);
        cam->clip_end = any_float(r);
        return;
    }
    /* A camera at `eye` looking at `target`, as Blender would give. */
    float eye[3], target[3];
    for (int i = 0; i < 3; i++) eye[i] = any_float(r);
    for (int i = 0; i < 3; i++) target[i] = any_float(r);
    float z[3] = {eye[0] - target[0], eye[1] - target[1], eye[2] - target[2]};
    float zl = sqrtf(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
    for (int i = 0; i < 3; i++) z[i] /= zl;
    float up[3] = {0.0f, 0.0f, 1.0f};
    if (fabsf(z[2]) > 0.999f) { up[1] = 1.0f; up[2] = 0.0f; }
    float x[3] = {up[1] * z[2] - up[2] * z[1], up[2] * z[0] - up[0] * z[2], up[0] * z[1] - up[1] * z[0]};
    float xl = sqrtf(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    for (int i = 0; i < 3; i++) x[i] /= xl;
    float y[3] = {z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]};
    for (int i = 0; i < 3; i++) {
        cam->to_world[4 * i + 0] = x[i];
        cam->to_world[4 * i + 1] = y[i];
        cam->to_world[4 * i + 2] = z[i];
        cam->to_world[4 * i + 3] = eye[i];
    }
    cam->to_world[15] = 1.0f;
    cam->ortho = mode & 4 ? 1 : 0;
    const float half = (float)(u8(r) + 1) / (cam->ortho ? 16.0f : 128.0f);
    const float aspect = (float)(u8(r) + 1) / 128.0f;
    const float shift_x = (float)((int)u8(r) - 128) / 256.0f * half;
    cam->plane[0] = -half + shift_x;
    cam->plane[1] = half + shift_x;
    cam->plane[2] = -half * aspect;
    cam->plane[3] = half * aspect;
    cam->clip_start = cam->ortho && (mode & 8) ? 0.0f : (float)(u8(r) + 1) / 256.0f;
    cam->clip_end = mode & 16 ? any_float(r) : 1000.0f;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    reader r = {data, size};
    const size_t nv = u8(&r) % (MAX_V + 1), nt = u8(&r) % (MAX_T + 1);
    const size_t nm = u8(&r) % (MAX_M + 1), nl = u8(&r) % (MAX_L + 1);
    const uint8_t flags = u8(&r);

    rsm_settings set;
    rsm_settings_default(&set);
    set.width = 1 + u8(&r) % MAX_SIDE;
    set.height = 1 + u8(&r) % MAX_SIDE;
    set.aa_samples = 1 + u8(&r) % 4;
    set.threads = 1;
    set.indirect = u8(&r) % 2;
    set.samples = 1 + u8(&r) % 64;
    {
        uint8_t sel = u8(&r);
        set.radius = OR_ANY(sel, &r, (float)(sel + 1) / 64.0f);
    }
    set.map_size = 1 + u8(&r) % MAX_MAP;
    set.shadow_map_size = 1 + u8(&r) % MAX_MAP;
    set.interpolation = u8(&r) % 2;
    set.interp_step = 1 + u8(&r) % 8;
    set.weighting = u8(&r) % 2;
    set.brute_force = u8(&r) % 2;
    set.film_transparent = u8(&r) % 2;
    set.seed = (int)u32(&r);
    set.memory_limit = 256.0 * 1024.0 * 1024.0;
    if (set.brute_force && set.map_size > 16) set.map_size = 16; /* keeps a run short */
    const uint8_t no_planes = u8(&r);
    const uint8_t fail_at = u8(&r);

    rsm_scene sc;
    memset(&sc, 0, sizeof sc);
    decode_camera(&r, &sc.camera);
    for (int c = 0; c < 3; c++) sc.background[c] = unit_float(&r);
    for (int c = 0; c < 3; c++) sc.world[c] = unit_float(&r);

    float positions[MAX_V * 3], normals[MAX_V * 3];
    uint32_t triangles[MAX_T * 3];
    int32_t tri_material[MAX_T];
    float albedo[MAX_M * 3], emission[MAX_M * 3];
    float lights[MAX_L * RSM_LIGHT_STRIDE];
    memset(normals, 0, sizeof normals);
    for (size_t i = 0; i < nv * 3; i++) positions[i] = any_float(&r);
    if (flags & 1)
        for (size_t i = 0; i < nv * 3; i++) normals[i] = any_float(&r);
    for (size_t i = 0; i < nt * 3; i++) {
        uint8_t b = u8(&r);
        if (b < 250) triangles[i] = nv ? b % nv : 0;
        else if (b < 255) triangles[i] = (uint32_t)nv + (b - 250);
        else triangles[i] = u32(&r);
    }
    for (size_t t = 0; t < nt; t++) {
        uint8_t b = u8(&r);
        if (b < 250) tri_material[t] = nm ? (int32_t)(b % nm) : 0;
        else if (b == 250) tri_material[t] = -1;
        else if (b == 251) tri_material[t] = (int32_t)nm;
        else tri_material[t] = (int32_t)u32(&r);
    }
    for (size_t m = 0; m < nm; m++) {
        for (int c = 0; c < 3; c++) albedo[3 * m + c] = unit_float(&r);
        for (int c = 0; c < 3; c++) {
            uint8_t sel = u8(&r);
            emission[3 * m + c] = sel < 200 ? 0.0f : OR_ANY(sel, &r, (float)(sel - 200) / 4.0f);
        }
    }
    /* Columns this decoder does not know (added to rsm.h later) keep this mark and are read
       from the end of the input, so that the seeds still decode as they were written. */
    const uint32_t UNSET = 0x7fc0dead; /* a NaN no decoder produces */
    for (size_t i = 0; i < sizeof lights / sizeof lights[0]; i++) memcpy(&lights[i], &UNSET, sizeof UNSET);
    for (size_t l = 0; l < nl; l++) {
        float *row = lights + (size_t)RSM_LIGHT_STRIDE * l;
        row[RSM_L_type] = small_int_float(&r, 4);
        for (int c = 0; c < 3; c++) row[RSM_L_power_r + c] = power_float(&r);
        for (int c = 0; c < 3; c++) row[RSM_L_pos_x + c] = any_float(&r);
        for (int c = 0; c < 3; c++) row[RSM_L_dir_x + c] = any_float(&r);
        for (int c = 0; c < 3; c++) row[RSM_L_axis_x_x + c] = any_float(&r);
        for (int c = 0; c < 3; c++) row[RSM_L_axis_y_x + c] = any_float(&r);
        {
            uint8_t sel = u8(&r);
            row[RSM_L_radius] = sel < 128 ? 0.0f : OR_ANY(sel, &r, (float)(sel - 128) / 100.0f);
        }
        row[RSM_L_spot_size] = angle_float(&r);
        row[RSM_L_spot_blend] = unit_float(&r);
        row[RSM_L_size_x] = power_float(&r) / 64.0f;
        row[RSM_L_size_y] = power_float(&r) / 64.0f;
        row[RSM_L_shape] = small_int_float(&r, 2);
        row[RSM_L_use_shadow] = small_int_float(&r, 2);
        row[RSM_L_use_rsm] = small_int_float(&r, 2);
        row[RSM_L_map_size] = map_size_float(&r);
        if (set.brute_force && row[RSM_L_map_size] > 16.0f) row[RSM_L_map_size] = 16.0f;
    }

    /* Read last, so that inputs written before these settings existed decode as they did. */
    {
        const uint8_t sel = u8(&r);
        set.force_all = sel & 1;
        const uint8_t p = u8(&r);
        if (p >= 128) set.prune_radiance = OR_ANY(p, &r, p < 192 ? 0.0f : (float)(p - 191) * 1e-3f);
    }
    /* The light columns the decoder above does not know (spot_cos, ...): mostly 0 or 1. */
    for (size_t i = 0; i < nl * RSM_LIGHT_STRIDE; i++) {
        uint32_t bits;
        memcpy(&bits, &lights[i], sizeof bits);
        if (bits != UNSET) continue;
        const uint8_t sel = u8(&r);
        lights[i] = OR_ANY(sel, &r, sel < 192 ? 0.0f : 1.0f);
    }

    /* Surface data, read last (0 bytes: none): a mode byte (bit 0 uvs, 1 colors, 2 mat_texture,
       3 mat_flags, bits 4-5 the number of textures, bit 6 drops tex_pixels), the texel count,
       texels, texture rows, then the arrays the mode asks for. */
    float uvs[MAX_V * 2], colors[MAX_V * 3], tex_pixels[MAX_TEXELS * 3];
    int32_t mat_texture[MAX_M], mat_flags[MAX_M], textures[3 * RSM_TEXTURE_STRIDE];
    const uint8_t smode = u8(&r);
    const size_t n_tex = (smode >> 4) & 3, n_texels = u8(&r) % (MAX_TEXELS + 1);
    for (size_t i = 0; i < n_texels * 3; i++) tex_pixels[i] = unit_float(&r);
    for (size_t t = 0; t < n_tex; t++) {
        int32_t *row = textures + (size_t)RSM_TEXTURE_STRIDE * t;
        for (int c = 0; c < RSM_TEXTURE_STRIDE; c++) {
            const uint8_t b = u8(&r);
            if (b == 255) {
                row[c] = (int32_t)u32(&r);
                continue;
            }
            switch (c) {
            case RSM_T_offset: row[c] = b % (MAX_TEXELS + 2); break;
            case RSM_T_width: case RSM_T_height: row[c] = b % 9; break;
            case RSM_T_extension: row[c] = b % 4; break;
            default: row[c] = b % 3; break; /* interpolation, srgb: 2 is invalid */
            }
        }
    }
    for (size_t i = 0; i < nv * 2; i++) uvs[i] = any_float(&r);
    for (size_t i = 0; i < nv * 3; i++) colors[i] = unit_float(&r);
    for (size_t m = 0; m < nm; m++) {
        const uint8_t b = u8(&r);
        mat_texture[m] = b < 250 ? (int32_t)(b % (n_tex + 2)) - 1 : (int32_t)u32(&r);
        const uint8_t f = u8(&r);
        mat_flags[m] = f < 250 ? (int32_t)(f % 8) : (f == 250 ? 8 : (int32_t)u32(&r));
    }
    if (smode & 1) sc.uvs = uvs;
    if (smode & 2) sc.colors = colors;
    if (smode & 4) sc.mat_texture = mat_texture;
    if (smode & 8) sc.mat_flags = mat_flags;
    sc.textures = n_tex ? textures : NULL;
    sc.n_textures = n_tex;
    sc.tex_pixels = (smode & 64) || !n_texels ? NULL : tex_pixels;
    sc.n_texels = n_texels;

    sc.positions = positions;
    sc.normals = normals;
    sc.n_vertices = nv;
    sc.triangles = triangles;
    sc.tri_material = tri_material;
    sc.n_triangles = nt;
    sc.mat_albedo = albedo;
    sc.mat_emission = emission;
    sc.n_materials = nm;
    sc.lights = lights;
    sc.n_lights = nl;
    /* Flag bits 1-3 drop arrays whose count is nonzero (a NULL array must be refused). */
    if ((flags & 2) && nv) sc.normals = NULL;
    if ((flags & 4) && nt) sc.tri_material = NULL;
    if ((flags & 8) && nl) sc.lights = NULL;

    /* Bytes 200..255 fail one allocation, number 1 to 379 (renders here take ~50 to ~400). */
    counting_alloc ca = {0, 0, fail_at >= 200 ? 1 + (long)(fail_at - 200) * (fail_at - 200) / 8 : 0, 0};
    rsm_callbacks cb;
    memset(&cb, 0, sizeof cb);
    cb.alloc = ca_alloc;
    cb.free = ca_free;
    cb.alloc_user = &ca;

    planes pl;
    planes_make(&pl, set.width, set.height, no_planes);
    rsm_stats stats;
    char error[RSM_ERROR_LEN];
    memset(error, 'x', sizeof error);
    rsm_status st = rsm_render(&sc, &set, &pl.out, &stats, &cb, error);

    static int verbose = -1;
    if (verbose < 0) verbose = getenv("FUZZ_RENDER_VERBOSE") != NULL;
    if (verbose)
        fprintf(stderr, "fuzz_render: %zu vertices, %zu triangles, %zu materials, %zu lights, %d x %d: "
                "status %d%s%s (%lld triangles drawn, %lld texels gathered)\n", nv, nt, nm, nl,
                set.width, set.height, (int)st, st == RSM_OK ? "" : ", ", st == RSM_OK ? "" : error,
                st == RSM_OK ? (long long)stats.triangles_drawn : 0LL,
                st == RSM_OK ? (long long)stats.gather_samples : 0LL);

    if (ca.live != 0) die("allocations left after the render", NULL);
    if (!memchr(error, '\0', sizeof error)) die("the error sentence is not terminated", NULL);
    if (st != RSM_OK && st != RSM_ERR_INVALID && st != RSM_ERR_NOMEM) die("unexpected status", error);
    if (st != RSM_OK && error[0] == '\0') die("a failure without an error sentence", NULL);
    if (ca.refused && st != RSM_ERR_NOMEM) die("an allocation failed but the status is not NOMEM", error);
    if (st == RSM_OK) {
        check_planes(&pl, set.width, set.height);
        if (!(stats.interpolated_share >= 0.0 && stats.interpolated_share <= 1.0))
            die("interpolated_share out of [0, 1]", NULL);
        /* The same image on 2 threads (flag bit 4, to keep most runs at one render). */
        if (flags & 16) {
            planes pl2;
            planes_make(&pl2, set.width, set.height, no_planes);
            rsm_settings set2 = set;
            set2.threads = 2;
            counting_alloc ca2 = {0, 0, 0, 0};
            cb.alloc_user = &ca2;
            rsm_status st2 = rsm_render(&sc, &set2, &pl2.out, NULL, &cb, error);
            if (st2 != RSM_OK) die("the render failed on 2 threads", error);
            if (ca2.live != 0) die("allocations left after the render on 2 threads", NULL);
            for (int i = 0; i < N_PLANES; i++)
                if (pl.p[i] &&
                    memcmp(pl.p[i], pl2.p[i], (size_t)set.width * set.height * CHANNELS[i] * sizeof(float)))
                    die("the image differs between 1 and 2 threads in plane", PLANE[i]);
            planes_free(&pl2);
        }
    }
    planes_free(&pl);
    return 0;
}
