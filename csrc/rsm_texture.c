/* rsm_texture.c: image textures and vertex colours where the albedo is read. Sampling follows
 * Cycles' image textures: Closest takes the texel the point falls in, Linear blends the four
 * nearest texel centres; REPEAT wraps, EXTEND repeats the edge texels, CLIP is black outside
 * [0, 1] and blends with black beyond the edge texels. An 8-bit sRGB image is blended in sRGB
 * and decoded after, as Cycles does (measured: a Linear 3 x 2 checker stretched over a wall
 * came out 26 % brighter in Cycles' transitions when blended in linear). */
#include "rsm_texture.h"

#include <math.h>
#include <pthread.h>

#include "rsm_program.h"

/* Texel column (or row) i of a texture n texels wide along that axis, with its extension;
   -1 where a CLIP texture is read outside (black). Each axis is wrapped once per lookup, not
   once per tap. */
static inline int texel_axis(int i, int n, int extension)
{
    switch (extension) {
    case RSM_TEX_REPEAT: /* callers stay within one period: i in [-1, n] */
        return i < 0 ? i + n : (i >= n ? i - n : i);
    case RSM_TEX_EXTEND:
        return clampi(i, 0, n - 1);
    default: /* RSM_TEX_CLIP */
        return i < 0 || i >= n ? -1 : i;
    }
}

/* Index of texel (i, j) among the texture's texels (j * width + i), or -1 where either axis
   reads outside a CLIP texture. */
static inline int64_t texel_at(int i, int j, int w)
{
    return i < 0 || j < 0 ? -1 : (int64_t)j * w + i;
}

/* floor() of a texture coordinate as an int, kept in a range where int arithmetic is safe
   (a REPEAT coordinate was already brought into [0, size)). */
static int floor_to_int(double x)
{
    double f = floor(x);
    if (f > 1e9) f = 1e9;
    if (f < -1e9) f = -1e9;
    return (int)f;
}

static float srgb_to_linear_exact(float c)
{
    return c <= 0.04045f ? c * (1.0f / 12.92f) : powf((c + 0.055f) * (1.0f / 1.055f), 2.4f);
}

/* The sRGB decode above its linear toe, from a table of SRGB_STEPS + 1 values over [0, 1]
   (computed in double once, on first use), interpolated linearly: a powf per channel was 8 %
   of bench/material_cost.py's node room (callgrind). The interpolation's error is at most
   h^2 / 8 x f'' = 2.3e-8 (h = 1 / 4096, f'' <= 3.02 on [0, 1]), and in the one interval
   holding the toe's end (0.04045, where the slope steps from 0.0774 to 0.0787) h x 0.0013 / 4
   = 8.2e-8, against values >= 0.0031 there: a relative error under 3e-5 and an absolute one
   under 1e-7, the size of a float's own rounding at 1 (6e-8), far below an 8-bit display step
   (1/255 of sRGB). Values a float texture can hold outside [0, 1] (NaN included) take the
   formula. */
enum { SRGB_STEPS = 4096 };
static float srgb_table[SRGB_STEPS + 1];
static pthread_once_t srgb_once = PTHREAD_ONCE_INIT;

static void srgb_table_fill(void)
{
    for (int i = 0; i <= SRGB_STEPS; i++) {
        const double c = (double)i / SRGB_STEPS;
        srgb_table[i] = (float)(c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4));
    }
}

static inline float srgb_to_linear(float c)
{
    if (c <= 0.04045f || !(c <= 1.0f)) return srgb_to_linear_exact(c);
    const float t = c * (float)SRGB_STEPS;
    int i = (int)t;
    if (i >= SRGB_STEPS) i = SRGB_STEPS - 1;
    const float f = t - (float)i;
    return srgb_table[i] + f * (srgb_table[i + 1] - srgb_table[i]);
}

static v3 sample_encoded(const rsm_scene *sc, int t, float u, float v);

v3 rsm_texture_sample(const rsm_scene *sc, int t, float u, float v)
{
    const v3 c = sample_encoded(sc, t, u, v);
    if (!sc->textures[(size_t)RSM_TEXTURE_STRIDE * (size_t)t + RSM_T_srgb]) return c;
    pthread_once(&srgb_once, srgb_table_fill);
    return v3_make(srgb_to_linear(c.x), srgb_to_linear(c.y), srgb_to_linear(c.z));
}

int rsm_texture_taps_at(const int32_t *tex, float u, float v, rsm_texture_taps *taps)
{
    const int w = tex[RSM_T_width], h = tex[RSM_T_height];
    const int ext = tex[RSM_T_extension];
    if (!isfinite(u) || !isfinite(v)) return 0;
    if (ext == RSM_TEX_CLIP && (u < 0.0f || v < 0.0f || u > 1.0f || v > 1.0f)) return 0;
    const int repeat = ext == RSM_TEX_REPEAT;
    /* Coordinates in texels; for REPEAT the whole periods are taken off first so that the
       fraction keeps its precision far from the origin. */
    double x = (double)u * w, y = (double)v * h;
    if (repeat) {
        x -= floor(x / w) * w;
        y -= floor(y / h) * h;
        /* Rounding can leave x = w exactly (texel 0 of the next period), and far from the
           origin, where a double cannot hold the fraction, anything: take the period's start. */
        if (!(x >= 0.0 && x < w)) x = 0.0;
        if (!(y >= 0.0 && y < h)) y = 0.0;
    }
    taps->closest = tex[RSM_T_interpolation] == RSM_TEX_CLOSEST;
    if (taps->closest) {
        int i = floor_to_int(x), j = floor_to_int(y);
        /* u = 1 exactly is the last texel, not the one past it. */
        if (!repeat) {
            if (i == w) i = w - 1;
            if (j == h) j = h - 1;
        }
        taps->index[0] = texel_at(texel_axis(i, w, ext), texel_axis(j, h, ext), w);
        return 1;
    }
    const double xs = x - 0.5, ys = y - 0.5;
    const double fx0 = floor(xs), fy0 = floor(ys);
    taps->fx = (float)(xs - fx0);
    taps->fy = (float)(ys - fy0);
    const int i0 = floor_to_int(fx0), j0 = floor_to_int(fy0);
    const int ia = texel_axis(i0, w, ext), ib = texel_axis(i0 + 1, w, ext);
    const int ja = texel_axis(j0, h, ext), jb = texel_axis(j0 + 1, h, ext);
    taps->index[0] = texel_at(ia, ja, w);
    taps->index[1] = texel_at(ib, ja, w);
    taps->index[2] = texel_at(ia, jb, w);
    taps->index[3] = texel_at(ib, jb, w);
    return 1;
}

/* Tap k's texel of a lookup into the texels at `px` (black for -1). */
static inline v3 tap_rgb(const float *px, const rsm_texture_taps *t, int k)
{
    return t->index[k] < 0 ? v3_make(0, 0, 0) : v3_load(px + 3 * (size_t)t->index[k]);
}

/* The texture's stored values at (u, v), interpolated as they are stored. */
static v3 sample_encoded(const rsm_scene *sc, int t, float u, float v)
{
    const int32_t *tex = sc->textures + (size_t)RSM_TEXTURE_STRIDE * (size_t)t;
    rsm_texture_taps taps;
    if (!rsm_texture_taps_at(tex, u, v, &taps)) return v3_make(0, 0, 0);
    const float *px = sc->tex_pixels + 3 * (size_t)tex[RSM_T_offset];
    if (taps.closest) return tap_rgb(px, &taps, 0);
    const float fx = taps.fx, fy = taps.fy;
    const v3 a = tap_rgb(px, &taps, 0), b = tap_rgb(px, &taps, 1);
    const v3 c = tap_rgb(px, &taps, 2), d = tap_rgb(px, &taps, 3);
    const v3 bottom = v3_add(v3_mul(a, 1.0f - fx), v3_mul(b, fx));
    const v3 top = v3_add(v3_mul(c, 1.0f - fx), v3_mul(d, fx));
    return v3_add(v3_mul(bottom, 1.0f - fy), v3_mul(top, fy));
}

int rsm_scene_has_varying_albedo(const rsm_scene *sc)
{
    for (size_t m = 0; m < sc->n_materials; m++)
        if (rsm_material_has_varying_albedo(sc, m)) return 1;
    return 0;
}

float rsm_material_albedo_max(const rsm_scene *sc, size_t m)
{
    return v3_max3(v3_load(sc->mat_albedo + 3 * m));
}

/* The albedo of a material with a program: its albedo x the program's colour (in [0, 1]).
   Kept out of line, so that rsm_albedo_at's other paths stay as they were. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static v3 program_albedo(const rsm_scene *sc, size_t m, v3 rho, int32_t tri, float b1, float b2)
{
    const rsm_point_inputs in = {tri, b1, b2};
    rsm_program_out out;
    rsm_program_eval(sc, m, &in, &out);
    return v3_hadamard(rho, out.color);
}

v3 rsm_albedo_at(const rsm_scene *sc, int32_t tri, float b1, float b2)
{
    const size_t m = (size_t)sc->tri_material[tri];
    v3 rho = v3_load(sc->mat_albedo + 3 * m);
    const int t = sc->mat_texture ? sc->mat_texture[m] : -1;
    const int vcol = sc->mat_flags && (sc->mat_flags[m] & RSM_MAT_VERTEX_COLOR);
    if (t < 0 && !vcol) {
        /* A program only where the material has neither a texture nor the vertex colours (the
           add-on never gives it both), so that those paths cost what they did. */
        /* (A program may compute only a material's alpha or normal: no colour then.) */
        if (rsm_material_has_program_color(sc, m)) return program_albedo(sc, m, rho, tri, b1, b2);
        return rho;
    }
    const uint32_t *vi = sc->triangles + 3 * (size_t)tri;
    const float b0 = 1.0f - b1 - b2;
    if (t >= 0) {
        const float *uv0 = sc->uvs + 2 * (size_t)vi[0], *uv1 = sc->uvs + 2 * (size_t)vi[1];
        const float *uv2 = sc->uvs + 2 * (size_t)vi[2];
        const float u = uv0[0] * b0 + uv1[0] * b1 + uv2[0] * b2;
        const float v = uv0[1] * b0 + uv1[1] * b1 + uv2[1] * b2;
        rho = v3_hadamard(rho, rsm_texture_sample(sc, t, u, v));
    }
    if (vcol) {
        const v3 c0 = v3_load(sc->colors + 3 * (size_t)vi[0]);
        const v3 c1 = v3_load(sc->colors + 3 * (size_t)vi[1]);
        const v3 c2 = v3_load(sc->colors + 3 * (size_t)vi[2]);
        const v3 c = v3_add(v3_mul(c0, b0), v3_add(v3_mul(c1, b1), v3_mul(c2, b2)));
        /* Barycentric weights a hair outside [0, 1] must not push a colour out of range. */
        rho = v3_hadamard(rho, v3_make(clampf(c.x, 0, 1), clampf(c.y, 0, 1), clampf(c.z, 0, 1)));
    }
    return rho;
}
