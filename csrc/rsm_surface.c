/* rsm_surface.c: shading normals (Normal Map, Bump) and alpha at a surface point.
 *
 * Normal Map, as Cycles' svm_node_normal_map: the colour c in [0, 1] becomes 2c - 1; in
 * tangent space the normal is c.x T + c.y B + c.z N with B = sign (N x T), T and sign the
 * vertex tangents interpolated (Blender's MikkTSpace tangents of the UV map); in object space
 * the object's normal transform of c, in world space c itself. Strength blends the result with
 * N (Blender 3.x, and object and world space in 4.x) or, in 4.x's tangent space, scales c.x
 * and c.y and brings c.z toward 1 (strength_mix 1).
 *
 * Bump, as Cycles' svm_node_set_bump, which differentiates the height h in screen space
 * (h at the point and a step right and up: a whole pixel in Blender 3.x, the Filter Width, a
 * tenth of one by default, in 4.x) and turns the normal against the height's surface gradient:
 * N' = normalize(N - distance grad h), then blended with N by Strength. The same here, with the
 * view's pixel (rsm_surface_detailed: where the rays through the next pixel meet the triangle's
 * plane) and the UVs there by the gradients of u and v over the triangle; where the view is not
 * known, from the height texture's own central differences one texel apart. A height the
 * material program computes (mat_detail's RSM_DETAIL_PROGRAM) is differenced alike: the program
 * run at the point and at the two offsets (over a thousandth of the triangle's edges where the
 * view is not known).
 *
 * Near the shadow terminator, Cycles treats a perturbed normal as each version does
 * (rsm_bump_shadowing, rsm_valid_reflection).
 *
 * Alpha: the material's constant times the alpha plane of its alpha texture (sampled with the
 * texture's extension and interpolation, never sRGB-decoded), or times its program's alpha.
 * A Normal Map's colour likewise: the texture's, the constant, or the program's. */
#include "rsm_surface.h"

#include "rsm_program.h"
#include "rsm_texture.h"

#include <math.h>

int rsm_scene_has_alpha(const rsm_scene *sc)
{
    if (!sc->mat_detail) return 0;
    for (size_t m = 0; m < sc->n_materials; m++)
        if (rsm_material_alpha_tested(sc, m)) return 1;
    return 0;
}

/* The point's UV, interpolated over the triangle's vertices. */
static void uv_at(const rsm_scene *sc, const uint32_t *vi, float b1, float b2, float *u, float *v)
{
    const float b0 = 1.0f - b1 - b2;
    const float *uv0 = sc->uvs + 2 * (size_t)vi[0], *uv1 = sc->uvs + 2 * (size_t)vi[1];
    const float *uv2 = sc->uvs + 2 * (size_t)vi[2];
    *u = uv0[0] * b0 + uv1[0] * b1 + uv2[0] * b2;
    *v = uv0[1] * b0 + uv1[1] * b1 + uv2[1] * b2;
}

static v3 unit_or(v3 a, v3 fallback)
{
    const float l2 = v3_len2(a);
    if (!(l2 > 1e-30f) || !isfinite(l2)) return fallback;
    return v3_mul(a, 1.0f / sqrtf(l2));
}

/* Rec. 709 luminance: Blender's colour-to-float conversion of a linked socket. */
static float luma(v3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

/* The material program's outputs at (b1, b2) of triangle tri (rsm_program_eval); kept out of
   line, so that the texture and constant paths stay as they were. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static rsm_program_out program_at(const rsm_scene *sc, int32_t tri, float b1, float b2)
{
    const rsm_point_inputs in = {tri, b1, b2};
    rsm_program_out out;
    rsm_program_eval(sc, (size_t)sc->tri_material[tri], &in, &out);
    return out;
}

/* The normal a Normal Map node gives (unit, or n where it cannot). */
static v3 normal_map(const rsm_scene *sc, const float *d, int32_t tri, const uint32_t *vi,
                     float b1, float b2, v3 n)
{
    v3 c = v3_make(d[RSM_D_normal_r], d[RSM_D_normal_g], d[RSM_D_normal_b]);
    const int t = (int)d[RSM_D_normal_texture];
    if (t >= 0) {
        float u, v;
        uv_at(sc, vi, b1, b2, &u, &v);
        c = rsm_texture_sample(sc, t, u, v);
    } else if (t == RSM_DETAIL_PROGRAM) {
        c = program_at(sc, tri, b1, b2).normal_color;
    }
    c = v3_make(2.0f * c.x - 1.0f, 2.0f * c.y - 1.0f, 2.0f * c.z - 1.0f);
    const int space = (int)d[RSM_D_normal_space];
    const float strength = fmaxf(d[RSM_D_normal_strength], 0.0f);
    const int scale_xy = d[RSM_D_strength_mix] != 0.0f && space == RSM_NORMAL_TANGENT;
    v3 N;
    if (space == RSM_NORMAL_TANGENT) {
        const float b0 = 1.0f - b1 - b2;
        const float *t0 = sc->tangents + 4 * (size_t)vi[0], *t1 = sc->tangents + 4 * (size_t)vi[1];
        const float *t2 = sc->tangents + 4 * (size_t)vi[2];
        const v3 T = v3_make(t0[0] * b0 + t1[0] * b1 + t2[0] * b2, t0[1] * b0 + t1[1] * b1 + t2[1] * b2,
                             t0[2] * b0 + t1[2] * b1 + t2[2] * b2);
        const float sign = t0[3] * b0 + t1[3] * b1 + t2[3] * b2;
        if (!(v3_len2(T) > 1e-30f)) return n; /* no tangent here (Cycles: the tangent is 0) */
        const v3 B = v3_mul(v3_cross(n, T), sign);
        if (scale_xy) {
            c.x *= strength;
            c.y *= strength;
            c.z = 1.0f + (c.z - 1.0f) * fminf(strength, 1.0f);
        }
        N = v3_add(v3_add(v3_mul(T, c.x), v3_mul(B, c.y)), v3_mul(n, c.z));
    } else if (space == RSM_NORMAL_OBJECT) {
        const float *o = d + RSM_D_obj_00;
        N = v3_make(o[0] * c.x + o[1] * c.y + o[2] * c.z, o[3] * c.x + o[4] * c.y + o[5] * c.z,
                    o[6] * c.x + o[7] * c.y + o[8] * c.z);
    } else {
        N = c;
    }
    N = unit_or(N, n);
    if (!scale_xy && strength != 1.0f) N = unit_or(v3_add(n, v3_mul(v3_sub(N, n), strength)), n);
    return N;
}

/* The height texture's luminance at (u, v). */
static float height_at(const rsm_scene *sc, int t, float u, float v)
{
    return luma(rsm_texture_sample(sc, t, u, v));
}

/* Cycles' Bump of the heights h_c at the point and h_x, h_y at its offsets dx, dy:
   N' = normalize(|det| N - distance sign(det) surfgrad) with Rx = dy x N, Ry = N x dx,
   det = dx . Rx, surfgrad = (h_x - h_c) Rx + (h_y - h_c) Ry. */
static inline v3 bump_of_heights(v3 dx, v3 dy, float hc, float hx, float hy, float distance, v3 n)
{
    const v3 rx = v3_cross(dy, n), ry = v3_cross(n, dx);
    const float det = v3_dot(dx, rx);
    const v3 surfgrad = v3_add(v3_mul(rx, hx - hc), v3_mul(ry, hy - hc));
    const float sign = det < 0.0f ? -1.0f : (det > 0.0f ? 1.0f : 0.0f);
    return unit_or(v3_sub(v3_mul(n, fabsf(det)), v3_mul(surfgrad, distance * sign)), n);
}

/* Cycles' Bump over one pixel of the view (dp[0], dp[1]: the surface's offsets along its x
   and y) times `step`: the height texture at the point and at the two offsets (their UVs by
   the gradients of u and v). */
static v3 bump_in_pixels(const rsm_scene *sc, int t, float u, float v, v3 grad_u, v3 grad_v,
                         const v3 *dp, float step, float distance, v3 n)
{
    const v3 dx = v3_mul(dp[0], step), dy = v3_mul(dp[1], step);
    const float hc = height_at(sc, t, u, v);
    const float hx = height_at(sc, t, u + v3_dot(grad_u, dx), v + v3_dot(grad_v, dx));
    const float hy = height_at(sc, t, u + v3_dot(grad_u, dy), v + v3_dot(grad_v, dy));
    return bump_of_heights(dx, dy, hc, hx, hy, distance, n);
}

/* The triangle's edges e1, e2 from its first vertex and the gradients r1, r2 of the
   barycentric weights b1, b2 over its plane (a value's gradient g in the plane with
   g . e1 = d1, g . e2 = d2 is d1 r1 + d2 r2: r1 = (e2 x nc) / |nc|^2, r2 = (nc x e1) / |nc|^2,
   nc = e1 x e2). 0 for a degenerate triangle. */
static inline int triangle_frame(const rsm_scene *sc, const uint32_t *vi, v3 *e1, v3 *e2, v3 *r1,
                                 v3 *r2)
{
    const v3 p0 = v3_load(sc->positions + 3 * (size_t)vi[0]);
    *e1 = v3_sub(v3_load(sc->positions + 3 * (size_t)vi[1]), p0);
    *e2 = v3_sub(v3_load(sc->positions + 3 * (size_t)vi[2]), p0);
    const v3 nc = v3_cross(*e1, *e2);
    const float a2 = v3_len2(nc);
    if (!(a2 > 1e-30f) || !isfinite(a2)) return 0;
    *r1 = v3_mul(v3_cross(*e2, nc), 1.0f / a2);
    *r2 = v3_mul(v3_cross(nc, *e1), 1.0f / a2);
    return 1;
}

/* The Bump's Strength: its normal N blended with the surface's n. */
static inline v3 bump_strength(const float *d, v3 N, v3 n)
{
    const float strength = fmaxf(d[RSM_D_normal_strength], 0.0f);
    if (strength != 1.0f) N = unit_or(v3_add(v3_mul(N, strength), v3_mul(n, 1.0f - strength)), n);
    return N;
}

/* The normal a Bump node of a height texture gives (unit, or n where it cannot). */
static v3 bump(const rsm_scene *sc, const float *d, const uint32_t *vi, float b1, float b2, v3 n,
               const v3 *dp)
{
    const int t = (int)d[RSM_D_normal_texture];
    if (t < 0) return n;
    const int32_t *tex = sc->textures + (size_t)RSM_TEXTURE_STRIDE * (size_t)t;
    v3 e1, e2, r1, r2;
    if (!triangle_frame(sc, vi, &e1, &e2, &r1, &r2)) return n;
    const float *uv0 = sc->uvs + 2 * (size_t)vi[0], *uv1 = sc->uvs + 2 * (size_t)vi[1];
    const float *uv2 = sc->uvs + 2 * (size_t)vi[2];
    const v3 grad_u = v3_add(v3_mul(r1, uv1[0] - uv0[0]), v3_mul(r2, uv2[0] - uv0[0]));
    const v3 grad_v = v3_add(v3_mul(r1, uv1[1] - uv0[1]), v3_mul(r2, uv2[1] - uv0[1]));
    float u, v;
    uv_at(sc, vi, b1, b2, &u, &v);
    v3 N;
    if (dp && d[RSM_D_bump_step] > 0.0f) {
        N = bump_in_pixels(sc, t, u, v, grad_u, grad_v, dp, d[RSM_D_bump_step],
                           d[RSM_D_bump_distance], n);
    } else {
        const float du = 1.0f / (float)tex[RSM_T_width], dv = 1.0f / (float)tex[RSM_T_height];
        const float dh_du = (height_at(sc, t, u + du, v) - height_at(sc, t, u - du, v)) / (2.0f * du);
        const float dh_dv = (height_at(sc, t, u, v + dv) - height_at(sc, t, u, v - dv)) / (2.0f * dv);
        v3 grad = v3_add(v3_mul(grad_u, dh_du), v3_mul(grad_v, dh_dv));
        /* The gradient along the shading normal's own tangent plane (a smooth mesh's normal is
           not the face's). */
        grad = v3_sub(grad, v3_mul(n, v3_dot(grad, n)));
        N = unit_or(v3_sub(n, v3_mul(grad, d[RSM_D_bump_distance])), n);
    }
    return bump_strength(d, N, n);
}

/* Offsets along the triangle's edges, a thousandth of each, that a program's Bump takes its
   differences over where the view's pixel is not known. */
#define RSM_PROGRAM_BUMP_EDGE 1e-3f

/* The normal a Bump node of the material program's height (its normal output's first
   component) gives: the program run at the point and at its offsets over the view's pixel
   (their barycentric weights by the weights' gradients; outside the triangle they extrapolate
   its per-vertex inputs linearly, as Cycles' differentials do). Out of line, as program_at. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static v3 bump_of_program(const rsm_scene *sc, const float *d, int32_t tri, const uint32_t *vi,
                          float b1, float b2, v3 n, const v3 *dp)
{
    v3 e1, e2, r1, r2;
    if (!triangle_frame(sc, vi, &e1, &e2, &r1, &r2)) return n;
    const int pixels = dp && d[RSM_D_bump_step] > 0.0f;
    const v3 dx = pixels ? v3_mul(dp[0], d[RSM_D_bump_step]) : v3_mul(e1, RSM_PROGRAM_BUMP_EDGE);
    const v3 dy = pixels ? v3_mul(dp[1], d[RSM_D_bump_step]) : v3_mul(e2, RSM_PROGRAM_BUMP_EDGE);
    const float hc = program_at(sc, tri, b1, b2).normal_color.x;
    const float hx = program_at(sc, tri, b1 + v3_dot(r1, dx), b2 + v3_dot(r2, dx)).normal_color.x;
    const float hy = program_at(sc, tri, b1 + v3_dot(r1, dy), b2 + v3_dot(r2, dy)).normal_color.x;
    return bump_strength(d, bump_of_heights(dx, dy, hc, hx, hy, d[RSM_D_bump_distance], n), n);
}

v3 rsm_shading_normal_at(const rsm_scene *sc, int32_t tri, float b1, float b2, v3 n,
                         const v3 *dp)
{
    const float *d = rsm_detail_row(sc, (size_t)sc->tri_material[tri]);
    if (!d) return n;
    const int space = (int)d[RSM_D_normal_space];
    if (space == RSM_NORMAL_NONE) return n;
    const uint32_t *vi = sc->triangles + 3 * (size_t)tri;
    if (space != RSM_NORMAL_BUMP) return normal_map(sc, d, tri, vi, b1, b2, n);
    const int program = d[RSM_D_normal_texture] == (float)RSM_DETAIL_PROGRAM;
    return program ? bump_of_program(sc, d, tri, vi, b1, b2, n, dp)
                   : bump(sc, d, vi, b1, b2, n, dp);
}

v3 rsm_valid_reflection(v3 ng, v3 I, v3 n)
{
    const float iz = v3_dot(I, ng);
    const float threshold = fminf(0.9f * iz, 0.01f);
    const v3 r = v3_sub(v3_mul(n, 2.0f * v3_dot(n, I)), I);
    if (v3_dot(ng, r) >= threshold || !(iz > 0.0f)) return n;
    /* In the frame of ng (z) and n's part across it (x), the new normal (nx, nz) solves
       2 (nx ix + nz iz) nz - iz = t: nz^2 = (c +- b) / (2 a) with a = ix^2 + iz^2,
       b = sqrt(ix^2 (a - t^2)), c = iz t + a. Blender 3.x's choice: a root in (0, 1]; of two,
       the one with the shallower reflection when both mirror the view above the surface, else
       the one that mirrors it higher; none: ng itself. */
    const v3 x = unit_or(v3_sub(n, v3_mul(ng, v3_dot(n, ng))), n);
    const float ix = v3_dot(I, x);
    const float a = ix * ix + iz * iz;
    const float b = sqrtf(fmaxf(ix * ix * (a - threshold * threshold), 0.0f));
    const float c = iz * threshold + a;
    const float z2[2] = {0.5f * (c + b) / a, 0.5f * (c - b) / a};
    int ok[2];
    float rz[2], nx[2], nz[2];
    for (int k = 0; k < 2; k++) {
        ok[k] = z2[k] > 1e-5f && z2[k] <= 1.0f + 1e-5f;
        nz[k] = sqrtf(clampf(z2[k], 0.0f, 1.0f));
        nx[k] = sqrtf(clampf(1.0f - z2[k], 0.0f, 1.0f));
        rz[k] = 2.0f * (nx[k] * ix + nz[k] * iz) * nz[k] - iz;
    }
    int pick;
    if (ok[0] && ok[1]) {
        const int both_up = rz[0] >= 1e-5f && rz[1] >= 1e-5f;
        pick = both_up ? (rz[0] < rz[1] ? 0 : 1) : (rz[0] > rz[1] ? 0 : 1);
    } else if (ok[0] || ok[1]) {
        pick = ok[0] ? 0 : 1;
    } else {
        return ng;
    }
    return unit_or(v3_add(v3_mul(x, nx[pick]), v3_mul(ng, nz[pick])), ng);
}

float rsm_bump_shadowing(const rsm_scene *sc, int32_t tri, float b1, float b2, v3 ng, v3 n, v3 wi)
{
    const float *d = rsm_detail_row(sc, (size_t)sc->tri_material[tri]);
    if (!d || d[RSM_D_normal_space] == (float)RSM_NORMAL_NONE) return 1.0f;
    const int model = (int)d[RSM_D_terminator];
    if (model == RSM_TERMINATOR_3X) {
        const float cos_ni = v3_dot(n, wi), cos_gn = v3_dot(ng, n);
        const float den = cos_ni * cos_gn;
        const float g = den != 0.0f ? v3_dot(ng, wi) / den : 0.0f;
        if (g >= 1.0f) return 1.0f;
        if (!(g >= 0.0f)) return 0.0f;
        return g * (1.0f + g - g * g);
    }
    if (model != RSM_TERMINATOR_4X) return 1.0f;
    /* The interpolated normal on the side of ng (a zero one: ng). */
    const uint32_t *vi = sc->triangles + 3 * (size_t)tri;
    const float b0 = 1.0f - b1 - b2;
    const v3 s = v3_add(v3_mul(v3_load(sc->normals + 3 * (size_t)vi[0]), b0),
                        v3_add(v3_mul(v3_load(sc->normals + 3 * (size_t)vi[1]), b1),
                               v3_mul(v3_load(sc->normals + 3 * (size_t)vi[2]), b2)));
    v3 ns = unit_or(s, ng);
    if (v3_dot(ns, ng) < 0.0f) ns = v3_neg(ns);
    const float cos_i = fabsf(v3_dot(ns, wi)), cos_d = fabsf(v3_dot(ns, n));
    if (cos_d >= 1.0f || cos_i >= 1.0f) return 1.0f;
    if (cos_i < 1e-6f) return 0.0f;
    const float alpha2 = clampf(0.125f * (1.0f / (cos_d * cos_d) - 1.0f), 0.0f, 1.0f);
    /* Smith's G1 for GGX: 2 / (1 + sqrt(1 + alpha^2 tan^2 theta_i)). */
    const float tan2 = (1.0f - cos_i * cos_i) / (cos_i * cos_i);
    return 2.0f / (1.0f + sqrtf(1.0f + alpha2 * tan2));
}

v3 rsm_surface_detail(const rsm_scene *sc, int32_t tri, float b1, float b2, v3 toward,
                      int behind, v3 n, v3 ng, const v3 *dp)
{
    const size_t m = (size_t)sc->tri_material[tri];
    if (!rsm_material_has_normal_detail(sc, m)) return n;
    /* Perturbed in the mesh's orientation, then turned to the side the view sees. */
    v3 p = rsm_shading_normal_at(sc, tri, b1, b2, behind ? v3_neg(n) : n, dp);
    if (behind) p = v3_neg(p);
    if (rsm_material_raises_normal(sc, m)) p = rsm_valid_reflection(ng, unit_or(toward, ng), p);
    return p;
}

/* The alpha constant times the program's alpha, in [0, 1]; out of line (a tail call), so that
   the texture path of rsm_alpha_at stays as it was. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static float program_alpha(const rsm_scene *sc, int32_t tri, float b1, float b2, float alpha)
{
    return clampf(alpha * program_at(sc, tri, b1, b2).alpha, 0.0f, 1.0f);
}

float rsm_alpha_at(const rsm_scene *sc, int32_t tri, float b1, float b2)
{
    const float *d = rsm_detail_row(sc, (size_t)sc->tri_material[tri]);
    if (!d) return 1.0f;
    float alpha = d[RSM_D_alpha];
    const int t = (int)d[RSM_D_alpha_texture];
    if (t != -1 && alpha > 0.0f) { /* a texture's, or the program's (RSM_DETAIL_PROGRAM) */
        if (t < 0) return program_alpha(sc, tri, b1, b2, alpha);
        float u, v;
        uv_at(sc, sc->triangles + 3 * (size_t)tri, b1, b2, &u, &v);
        alpha *= rsm_texture_alpha(sc, t, u, v);
    }
    return clampf(alpha, 0.0f, 1.0f);
}
