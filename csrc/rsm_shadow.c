/* rsm_shadow.c: rendering depth maps from the light, and the shadow test: normal offset plus
 * slope-scaled bias against acne, bilinear PCF against jaggies, PCSS for soft shadows. */
#include "rsm_shadow.h"

#include <float.h>
#include <string.h>

rsm_status rsm_shadow_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_light *light,
                            int size, rsm_bounds scene_bounds, rsm_bounds visible, int cull,
                            rsm_shadow_map *sm)
{
    memset(sm, 0, sizeof *sm);
    /* A sun's shadow map covers exactly what the camera sees (plus the filter margin). */
    rsm_light_make_views(light, size, RSM_SHADOW_MARGIN, scene_bounds, visible, 0.0f,
                         cull ? &visible : NULL, &sm->views);
    const int64_t n = (int64_t)size * size;
    for (int v = 0; v < sm->views.n; v++) {
        rsm_vbuffer vb;
        rsm_status st = rsm_vbuffer_alloc(ctx, &vb, n);
        if (st != RSM_OK) return st;
        st = rsm_raster_view(ctx, scene, &sm->views.view[v], &vb, NULL);
        if (st == RSM_OK) {
            /* Keep the depth plane, drop the rest. */
            sm->depth[v] = vb.depth;
            vb.depth = NULL;
        }
        rsm_vbuffer_free(ctx, &vb);
        if (st != RSM_OK) return st;
    }
    return RSM_OK;
}

void rsm_shadow_free(rsm_ctx *ctx, rsm_shadow_map *sm)
{
    for (int v = 0; v < RSM_MAX_VIEWS; v++) rsm_free(ctx, sm->depth[v]);
    memset(sm, 0, sizeof *sm);
}

/* The receiver's plane seen from the light: its depth is d + gx dx + gy dy at dx, dy texels
   from where the receiver projects (receiver-plane depth bias, so that filter taps away from
   the receiver compare against the plane there, not against the receiver's own depth). */
typedef struct receiver_plane { float px, py, d, gx, gy; } receiver_plane;

/* 1 where the receiver's plane is in front of the stored depths, bilinearly weighted over the
   2x2 texels around (px, py): continuous as the receiver or the light moves. */
static float pcf_bilinear(const float *depth, int size, const receiver_plane *rp, float px, float py)
{
    float fx = px - 0.5f, fy = py - 0.5f;
    float ix = floorf(fx), iy = floorf(fy);
    float ax = fx - ix, ay = fy - iy;
    int x0 = clampi((int)ix, 0, size - 1), x1 = clampi((int)ix + 1, 0, size - 1);
    int y0 = clampi((int)iy, 0, size - 1), y1 = clampi((int)iy + 1, 0, size - 1);
    /* The plane's depth at the centres of the four texels. */
    float dx0 = ix + 1.0f - rp->px, dy0 = iy + 1.0f - rp->py;
    float d00 = rp->d + rp->gx * (dx0 - 0.5f) + rp->gy * (dy0 - 0.5f);
    float s00 = d00 <= depth[(size_t)y0 * size + x0] ? 1.0f : 0.0f;
    float s10 = d00 + rp->gx <= depth[(size_t)y0 * size + x1] ? 1.0f : 0.0f;
    float s01 = d00 + rp->gy <= depth[(size_t)y1 * size + x0] ? 1.0f : 0.0f;
    float s11 = d00 + rp->gx + rp->gy <= depth[(size_t)y1 * size + x1] ? 1.0f : 0.0f;
    return (s00 * (1 - ax) + s10 * ax) * (1 - ay) + (s01 * (1 - ax) + s11 * ax) * ay;
}

static float texel_depth(const float *depth, int size, float px, float py)
{
    int x = clampi((int)floorf(px), 0, size - 1), y = clampi((int)floorf(py), 0, size - 1);
    return depth[(size_t)y * size + x];
}

/* A 16-tap Poisson disk in the unit circle. */
static const float POISSON[16][2] = {
    {-0.94201624f, -0.39906216f}, {0.94558609f, -0.76890725f}, {-0.09418410f, -0.92938870f},
    {0.34495938f, 0.29387760f},   {-0.91588581f, 0.45771432f}, {-0.81544232f, -0.87912464f},
    {-0.38277543f, 0.27676845f},  {0.97484398f, 0.75648379f},  {0.44323325f, -0.97511554f},
    {0.53742981f, -0.47373420f},  {-0.26496911f, -0.41893023f}, {0.79197514f, 0.19090188f},
    {-0.24188840f, 0.99706507f},  {-0.81409955f, 0.91437590f}, {0.19984126f, 0.78641367f},
    {0.14383161f, -0.14100790f},
};
enum { N_TAPS = 16 };

float rsm_shadow_visibility(const rsm_shadow_map *sm, const rsm_light *L, v3 x, v3 ng, v3 wi,
                            uint32_t rnd)
{
    int vi = rsm_light_view_for(&sm->views, L, x);
    if (vi < 0 || !sm->depth[vi]) return 1.0f;
    const rsm_view *v = &sm->views.view[vi];
    const float *depth = sm->depth[vi];
    const int size = v->width;

    float px, py, d;
    if (!rsm_view_project(v, x, &px, &py, &d)) return 1.0f;
    /* World size of one texel at the receiver. */
    const float plane_texel = (v->r - v->l) / (float)size;
    const float texel = v->ortho ? plane_texel : plane_texel * d;
    /* Normal offset: move the receiver off its surface, toward the light's side. */
    v3 n_l = v3_dot(ng, wi) >= 0.0f ? ng : v3_neg(ng);
    float cos_t = fabsf(v3_dot(n_l, wi));
    float sin_t = sqrtf(fmaxf(0.0f, 1.0f - cos_t * cos_t));
    float tan_t = fminf(sin_t / fmaxf(cos_t, 1e-3f), 8.0f);
    v3 xo = v3_add(x, v3_mul(n_l, texel * (0.5f + sin_t)));
    if (!rsm_view_project(v, xo, &px, &py, &d)) return 1.0f;
    if (px < 0.0f || py < 0.0f || px > (float)size || py > (float)size) return 1.0f;
    /* Slope-scaled depth bias: a tilted surface spans tan(theta) texels of depth per texel, and
       a texel's stored depth is that of its centre. */
    const float bias = texel * (0.5f + 0.75f * tan_t);
    const float dr = d - bias;
    /* The receiver plane's depth gradient per texel: moving (dx, dy) texels across the map
       moves the depth by texel (n.x dx + n.y dy) / (n . toward the light), in view space. */
    receiver_plane rp = {px, py, dr, 0.0f, 0.0f};
    {
        v3 nv = frame_dir_to_local(&v->frame, n_l);
        v3 q = frame_to_local(&v->frame, xo);
        float u = v->ortho ? 0.0f : q.x / d, w = v->ortho ? 0.0f : q.y / d;
        float ray = sqrtf(1.0f + u * u + w * w);
        float den = fmaxf(nv.z - nv.x * u - nv.y * w, 0.05f * ray); /* up to ~87 degrees */
        rp.gx = clampf(texel * nv.x / den, -20.0f * texel, 20.0f * texel);
        rp.gy = clampf(texel * nv.y / den, -20.0f * texel, 20.0f * texel);
    }

    float angle = rsm_u01(rnd) * 2.0f * RSM_PI;
    float ca = cosf(angle), sa = sinf(angle);

    float filter = 1.0f; /* texels */
    if (L->radius > 0.0f) {
        /* How big the light looks from the receiver, in texels at the receiver's depth. */
        float light_texels = L->type == RSM_LIGHT_SUN
                                 ? tanf(0.5f * L->radius) * d / texel
                                 : L->radius / texel;
        float search = clampf(light_texels, 1.0f, 16.0f);
        float sum_b = 0.0f;
        int n_b = 0;
        for (int i = 0; i < N_TAPS; i++) {
            float ox = (ca * POISSON[i][0] - sa * POISSON[i][1]) * search;
            float oy = (sa * POISSON[i][0] + ca * POISSON[i][1]) * search;
            float zb = texel_depth(depth, size, px + ox, py + oy);
            if (zb < dr + rp.gx * ox + rp.gy * oy) { sum_b += zb; n_b++; }
        }
        if (n_b == 0) return 1.0f;
        float zb = sum_b / (float)n_b;
        /* Penumbra width at the receiver: light size x (receiver - blocker) / blocker. */
        float w = L->type == RSM_LIGHT_SUN ? 2.0f * tanf(0.5f * L->radius) * (d - zb)
                                           : 2.0f * L->radius * (d - zb) / fmaxf(zb, 1e-6f);
        filter = clampf(0.5f * w / texel, 1.0f, (float)RSM_SHADOW_MARGIN - 2.0f);
    }
    float sum = 0.0f;
    for (int i = 0; i < N_TAPS; i++) {
        float ox = (ca * POISSON[i][0] - sa * POISSON[i][1]) * filter;
        float oy = (sa * POISSON[i][0] + ca * POISSON[i][1]) * filter;
        sum += pcf_bilinear(depth, size, &rp, px + ox, py + oy);
    }
    return sum / (float)N_TAPS;
}
