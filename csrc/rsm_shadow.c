/* rsm_shadow.c: rendering depth maps from the light, and the shadow test: exact for a hard
 * shadow (the ray to the light against the triangles the map names around the receiver), and
 * for a soft one a triangle-ID test plus a small bias and normal offset against acne, bilinear
 * PCF, and PCSS for the penumbra. */
#include "rsm_shadow.h"

#include <float.h>
#include <stdint.h>
#include <string.h>

/* A triangle whose smallest height in the map is below this many texels can pass between
   texel centres, named by none of the texels it crosses. */
#define THIN_TEXELS 1.5f

static int window_names(const int32_t *tri, int size, int cx, int cy, int32_t t)
{
    for (int y = cy - 1; y <= cy + 1; y++) {
        if (y < 0 || y >= size) continue;
        for (int x = cx - 1; x <= cx + 1; x++)
            if (x >= 0 && x < size && tri[(size_t)y * size + x] == t) return 1;
    }
    return 0;
}

typedef struct thin_job {
    rsm_ctx *ctx;
    const rsm_scene *scene;
    const rsm_view *v;
    const uint8_t *mask;
    uint8_t bit;
    const int32_t *tri;
    unsigned char *thin;
} thin_job;

enum { THIN_CHUNK = 4096 };

/* Marks in `thin` (size x size, zeroed) each texel that a thin triangle of the scene overlaps
   (conservatively: any part of the texel's square) while no texel of its 3 x 3 window names
   that triangle, among the triangles `mask` gives this face (`bit`), THIN_CHUNK triangles a
   task. Whether a texel is marked depends on the map and the triangles alone, not on the order
   they come in, so the tasks may share texels: they load and store the marks atomically (a
   relaxed byte each way), and the marks are counted once all are made. */
static rsm_status mark_thin_task(void *user, int64_t chunk, int thread)
{
    const thin_job *job = (const thin_job *)user;
    const rsm_scene *scene = job->scene;
    const rsm_view *v = job->v;
    const int size = v->width;
    if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
    const size_t t0 = (size_t)chunk * THIN_CHUNK;
    const size_t t1 = t0 + THIN_CHUNK < scene->n_triangles ? t0 + THIN_CHUNK : scene->n_triangles;
    for (size_t t = t0; t < t1; t++) {
        if (!(job->mask[t] & job->bit)) continue; /* outside this face */
        const uint32_t *vi = scene->triangles + 3 * t;
        float px[3], py[3], d[3];
        int c = 0; /* the corners projected */
        while (c < 3 && rsm_view_project(v, v3_load(scene->positions + 3 * (size_t)vi[c]), &px[c],
                                         &py[c], &d[c]))
            c++;
        if (c < 3) continue; /* it reaches the light's near plane: not thin as seen from it */
        /* Wholly before the near plane or beyond the far one (the test the raster's setup and
           rsm_raster_classify make): not in the map. */
        if ((d[0] < v->znear && d[1] < v->znear && d[2] < v->znear) ||
            (d[0] > v->zfar && d[1] > v->zfar && d[2] > v->zfar))
            continue;
        const float ex[3] = {px[1] - px[0], px[2] - px[1], px[0] - px[2]};
        const float ey[3] = {py[1] - py[0], py[2] - py[1], py[0] - py[2]};
        const float area2 = fabsf(ex[0] * ey[1] - ey[0] * ex[1]);
        float longest2 = 0.0f;
        for (int k = 0; k < 3; k++) longest2 = maxf(longest2, ex[k] * ex[k] + ey[k] * ey[k]);
        /* A degenerate triangle blocks no ray; a wide one covers texel centres. */
        if (!(area2 > 0.0f) || !(area2 * area2 < THIN_TEXELS * THIN_TEXELS * longest2)) continue;
        const float ymin = minf(py[0], minf(py[1], py[2])), ymax = maxf(py[0], maxf(py[1], py[2]));
        const int r0 = (int)floorf(maxf(ymin, 0.0f)), r1 = (int)floorf(minf(ymax, (float)size - 0.5f));
        for (int row = r0; row <= r1; row++) {
            /* The triangle's x extent inside the band [row, row + 1]: its corners in the band
               and its edges' crossings of the band's two lines. */
            const float y0 = (float)row, y1 = (float)row + 1.0f;
            float xmin = FLT_MAX, xmax = -FLT_MAX;
            for (int k = 0; k < 3; k++) {
                const int k1 = (k + 1) % 3;
                if (py[k] >= y0 && py[k] <= y1) {
                    xmin = minf(xmin, px[k]);
                    xmax = maxf(xmax, px[k]);
                }
                const float ya = py[k], yb = py[k1];
                for (int e = 0; e < 2; e++) {
                    const float yl = e ? y1 : y0;
                    if ((ya - yl) * (yb - yl) < 0.0f) {
                        const float xc = px[k] + (px[k1] - px[k]) * (yl - ya) / (yb - ya);
                        xmin = minf(xmin, xc);
                        xmax = maxf(xmax, xc);
                    }
                }
            }
            if (xmin > xmax) continue;
            const int c0 = (int)floorf(maxf(xmin, 0.0f));
            const int c1 = (int)floorf(minf(xmax, (float)size - 0.5f));
            for (int col = c0; col <= c1; col++) {
                unsigned char *m = &job->thin[(size_t)row * size + col];
                if (__atomic_load_n(m, __ATOMIC_RELAXED) ||
                    window_names(job->tri, size, col, row, (int32_t)t))
                    continue;
                __atomic_store_n(m, (unsigned char)1, __ATOMIC_RELAXED);
            }
        }
    }
    return RSM_OK;
}

/* The bits of a thin[] byte: the texel is marked (THIN_SELF, mark_thin_task's 1), and some
   texel of its 3 x 3 window is (THIN_NEAR), so that near_thin reads one byte per sample, not
   nine. */
enum { THIN_SELF = 1, THIN_NEAR = 2 };

/* Sets THIN_NEAR over a size x size plane of marks: the 3 x 3 window of each marked texel. The
   marks are few (a wire's texels) and the plane large: it is scanned 8 bytes at a time, and
   the windows set where a word holds a mark. */
static void dilate_thin(unsigned char *thin, int size)
{
    const size_t n = (size_t)size * size;
    for (size_t i0 = 0; i0 < n; i0 += 8) {
        uint64_t word = 0;
        const size_t m = n - i0 < 8 ? n - i0 : 8;
        memcpy(&word, thin + i0, m);
        if (!(word & 0x0101010101010101ull)) continue;
        for (size_t i = i0; i < i0 + m; i++) {
            if (!(thin[i] & THIN_SELF)) continue;
            const int x = (int)(i % (size_t)size), y = (int)(i / (size_t)size);
            for (int yy = y > 0 ? y - 1 : 0; yy <= y + 1 && yy < size; yy++)
                for (int xx = x > 0 ? x - 1 : 0; xx <= x + 1 && xx < size; xx++)
                    thin[(size_t)yy * size + xx] |= THIN_NEAR;
        }
    }
}

/* mark_thin_task over the scene's triangles; *marked: how many texels it marked. */
static rsm_status mark_thin(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *v,
                            const uint8_t *mask, uint8_t bit, const int32_t *tri,
                            unsigned char *thin, int64_t *marked)
{
    thin_job job = {ctx, scene, v, mask, bit, tri, thin};
    *marked = 0;
    const rsm_status st = rsm_parallel_for(
        ctx, ((int64_t)scene->n_triangles + THIN_CHUNK - 1) / THIN_CHUNK, mark_thin_task, &job);
    if (st != RSM_OK) return st;
    const int64_t n = (int64_t)v->width * v->height;
    int64_t count = 0;
    for (int64_t i = 0; i < n; i++) count += thin[i];
    *marked = count;
    if (count > 0) dilate_thin(thin, v->width);
    return RSM_OK;
}

/* The tiles of a soft shadow's face (rsm_shadow_map.tile_depth, tile_tri). */
static rsm_status build_tiles(rsm_ctx *ctx, rsm_shadow_map *sm, int v)
{
    const int size = sm->views.view[v].width, nt = (size + RSM_SHADOW_TILE - 1) / RSM_SHADOW_TILE;
    sm->tile_depth[v] = rsm_alloc(ctx, (size_t)nt * nt, 2 * sizeof(float));
    sm->tile_tri[v] = rsm_alloc(ctx, (size_t)nt * nt, sizeof(int32_t));
    if (!sm->tile_depth[v] || !sm->tile_tri[v]) return RSM_ERR_NOMEM;
    const float *depth = sm->depth[v];
    const int32_t *tri = sm->tri[v];
    for (int ty = 0; ty < nt; ty++)
        for (int tx = 0; tx < nt; tx++) {
            float lo = FLT_MAX, hi = -FLT_MAX;
            int32_t one = -1;
            const int y1 = (ty + 1) * RSM_SHADOW_TILE < size ? (ty + 1) * RSM_SHADOW_TILE : size;
            const int x1 = (tx + 1) * RSM_SHADOW_TILE < size ? (tx + 1) * RSM_SHADOW_TILE : size;
            for (int y = ty * RSM_SHADOW_TILE; y < y1; y++)
                for (int x = tx * RSM_SHADOW_TILE; x < x1; x++) {
                    const size_t i = (size_t)y * size + x;
                    lo = rsm_fminf(lo, depth[i]);
                    hi = rsm_fmaxf(hi, depth[i]);
                    if (tri[i] >= 0 && one != -2) one = one == -1 || one == tri[i] ? tri[i] : -2;
                }
            const size_t t = (size_t)ty * nt + tx;
            sm->tile_depth[v][2 * t] = lo;
            sm->tile_depth[v][2 * t + 1] = hi;
            sm->tile_tri[v][t] = one;
        }
    return RSM_OK;
}

rsm_status rsm_shadow_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_light *light,
                            int size, rsm_bounds scene_bounds, rsm_bounds visible, int cull,
                            const float *tri_plane, rsm_shadow_map *sm)
{
    memset(sm, 0, sizeof *sm);
    sm->tri_plane = tri_plane;
    sm->scene = scene;
    /* A sun's shadow map covers exactly what the camera sees (plus the filter margin). */
    rsm_light_make_views(light, size, RSM_SHADOW_MARGIN, scene_bounds, visible, 0.0f,
                         cull ? &visible : NULL, &sm->views);
    const int64_t n = (int64_t)size * size;
    /* Which faces each triangle may fall in, found once for the light's faces together. */
    uint8_t *mask = rsm_alloc(ctx, scene->n_triangles, 1);
    if (!mask) return RSM_ERR_NOMEM;
    rsm_status st = rsm_raster_classify(ctx, scene, sm->views.view, sm->views.n, mask);
    for (int v = 0; v < sm->views.n && st == RSM_OK; v++) {
        /* The depth and triangle planes; no barycentrics (the raster then computes none). */
        sm->depth[v] = rsm_alloc(ctx, (size_t)n, sizeof(float));
        sm->tri[v] = rsm_alloc(ctx, (size_t)n, sizeof(int32_t));
        if (!sm->depth[v] || !sm->tri[v]) {
            st = RSM_ERR_NOMEM;
            break;
        }
        rsm_vbuffer vb = {sm->tri[v], NULL, NULL, sm->depth[v]};
        st = rsm_raster_view_masked(ctx, scene, &sm->views.view[v], &vb, NULL, mask,
                                    (uint8_t)(1u << v));
        if (st != RSM_OK) break;
        /* Hard shadows only: a soft shadow's filter already blurs over its texels. A soft
           one gets its tiles instead. */
        if (light->radius > 0.0f) {
            st = build_tiles(ctx, sm, v);
            continue;
        }
        sm->thin[v] = rsm_calloc(ctx, (size_t)n, 1);
        if (!sm->thin[v]) {
            st = RSM_ERR_NOMEM;
            break;
        }
        int64_t marked = 0;
        st = mark_thin(ctx, scene, &sm->views.view[v], mask, (uint8_t)(1u << v), sm->tri[v],
                       sm->thin[v], &marked);
        if (st != RSM_OK) break;
        if (marked == 0) {
            rsm_free(ctx, sm->thin[v]);
            sm->thin[v] = NULL;
        }
        sm->n_thin += marked;
        if (rsm_poll(ctx, 0)) st = rsm_fail(ctx, RSM_ERR_CANCELLED, "cancelled");
    }
    rsm_free(ctx, mask);
    return st;
}

void rsm_shadow_free(rsm_ctx *ctx, rsm_shadow_map *sm)
{
    for (int v = 0; v < RSM_MAX_VIEWS; v++) {
        rsm_free(ctx, sm->depth[v]);
        rsm_free(ctx, sm->tri[v]);
        rsm_free(ctx, sm->thin[v]);
        rsm_free(ctx, sm->tile_depth[v]);
        rsm_free(ctx, sm->tile_tri[v]);
    }
    memset(sm, 0, sizeof *sm);
}

/* What a filter tap compares: the receiver's depth (bias included) and its surface's plane.
   A texel whose triangle lies in that plane is the receiver's own surface, which cannot shadow
   it (no acne at any angle, hence no slope-dependent bias that would let light leak through the
   seams of thin walls); any other surface shadows it when nearer to the light. */
typedef struct receiver {
    float d;      /* depth minus bias */
    v3 x;         /* position (normal offset included) */
    v3 n;         /* geometric normal of the receiver's surface */
    float tol;    /* how far (m) a triangle's plane may pass from x and count as its own */
    const float *tri_plane;   /* per triangle: unit normal and n . p, 4 floats */
    const int32_t *tri;       /* the texels' triangles */
} receiver;

static inline float lit_by(const receiver *rc, const float *depth, size_t i)
{
    if (rc->d <= depth[i]) return 1.0f;
    const int32_t t = rc->tri[i];
    if (t < 0) return 1.0f;
    const float *q = rc->tri_plane + 4 * (size_t)t;
    /* Its own surface: normals within 30 degrees (either way round, so the neighbouring facets
       of a curved mesh count too) and x on that triangle's plane. */
    if (fabsf(q[0] * rc->n.x + q[1] * rc->n.y + q[2] * rc->n.z) > 0.866f &&
        fabsf(q[0] * rc->x.x + q[1] * rc->x.y + q[2] * rc->x.z - q[3]) < rc->tol)
        return 1.0f;
    return 0.0f;
}

/* Fraction of the 2x2 texels around (px, py) that let light through, bilinearly weighted:
   continuous as the receiver or the light moves. */
static float pcf_bilinear(const float *depth, int size, const receiver *rc, float px, float py)
{
    float fx = px - 0.5f, fy = py - 0.5f;
    float ix = floorf(fx), iy = floorf(fy);
    float ax = fx - ix, ay = fy - iy;
    int x0 = clampi((int)ix, 0, size - 1), x1 = clampi((int)ix + 1, 0, size - 1);
    int y0 = clampi((int)iy, 0, size - 1), y1 = clampi((int)iy + 1, 0, size - 1);
    float s00 = lit_by(rc, depth, (size_t)y0 * size + x0);
    float s10 = lit_by(rc, depth, (size_t)y0 * size + x1);
    float s01 = lit_by(rc, depth, (size_t)y1 * size + x0);
    float s11 = lit_by(rc, depth, (size_t)y1 * size + x1);
    return (s00 * (1 - ax) + s10 * ax) * (1 - ay) + (s01 * (1 - ax) + s11 * ax) * ay;
}

/* Moller and Trumbore's (1997) terms of triangle t for rays along d: a corner, the two edges
   from it, d x e2 and the determinant. Returns 0 where the rays run in the triangle's plane,
   or it is degenerate. */
typedef struct mt_terms { v3 p0, e1, e2, pv; float det; } mt_terms;

static int mt_terms_of(const rsm_scene *sc, int32_t t, v3 d, mt_terms *m)
{
    const uint32_t *vi = sc->triangles + 3 * (size_t)t;
    m->p0 = v3_load(sc->positions + 3 * (size_t)vi[0]);
    m->e1 = v3_sub(v3_load(sc->positions + 3 * (size_t)vi[1]), m->p0);
    m->e2 = v3_sub(v3_load(sc->positions + 3 * (size_t)vi[2]), m->p0);
    m->pv = v3_cross(d, m->e2);
    m->det = v3_dot(m->e1, m->pv);
    return fabsf(m->det) > 0.0f;
}

/* Does the segment from x along unit d, for t in (t_min, t_max), cross triangle t? (Moller and
   Trumbore, both sides.) */
static int segment_hits(const rsm_scene *sc, int32_t t, v3 x, v3 d, float t_min, float t_max,
                        float *hit_u, float *hit_v)
{
    mt_terms m;
    if (!mt_terms_of(sc, t, d, &m)) return 0;
    const v3 p0 = m.p0, e1 = m.e1, e2 = m.e2, pv = m.pv;
    const float inv = 1.0f / m.det;
    const v3 s = v3_sub(x, p0);
    const float u = v3_dot(s, pv) * inv;
    if (u < 0.0f || u > 1.0f) return 0;
    const v3 q = v3_cross(s, e1);
    const float v = v3_dot(d, q) * inv;
    if (v < 0.0f || u + v > 1.0f) return 0;
    const float h = v3_dot(e2, q) * inv;
    *hit_u = u;
    *hit_v = v;
    return h > t_min && h < t_max;
}

/* The distinct triangles other than own_tri that the map holds in texels [x0, x1] x [y0, y1]
   (clipped to the map), at most `cap` of them; returns how many. */
static int window_triangles(const int32_t *tri, int size, int x0, int x1, int y0, int y1,
                            int32_t own_tri, int32_t *out, int cap)
{
    x0 = x0 < 0 ? 0 : x0;
    y0 = y0 < 0 ? 0 : y0;
    x1 = x1 > size - 1 ? size - 1 : x1;
    y1 = y1 > size - 1 ? size - 1 : y1;
    int n = 0;
    for (int y = y0; y <= y1; y++) {
        for (int x = x0; x <= x1; x++) {
            const int32_t t = tri[(size_t)y * size + x];
            if (t < 0 || t == own_tri) continue;
            int dup = 0;
            for (int i = 0; i < n; i++) dup |= out[i] == t;
            if (!dup && n < cap) out[n++] = t;
        }
    }
    return n;
}

/* Hits nearer than this share of a texel are the receiver's neighbours in its own surface. */
static const float NEIGHBOUR_GAP = 0.01f;

/* The share of the light that x's view of it, along unit wi at distance dist (FLT_MAX for a
   sun), lets through the triangles: 0 when an opaque one crosses it, 1 - alpha for each
   alpha-tested one, counting only hits beyond NEIGHBOUR_GAP texels (of size `texel` at x). First each triangle's plane: where the ray crosses it (the neighbours of the
   receiver's own surface, most of what the texels name, it crosses at 0; a degenerate
   triangle nowhere), within bounds a little wider than those of the exact test, which
   decides. */
static float segment_transmittance(const rsm_shadow_map *sm, const int32_t *cand, int n, v3 x,
                                   v3 wi, float dist, float texel)
{
    float through = 1.0f;
    const float t_min = NEIGHBOUR_GAP * texel;
    const float t_max = dist < FLT_MAX ? dist * (1.0f - 1e-5f) : FLT_MAX;
    for (int i = 0; i < n; i++) {
        const float *q = sm->tri_plane + 4 * (size_t)cand[i];
        const float along = q[0] * wi.x + q[1] * wi.y + q[2] * wi.z;
        const float h = (q[3] - (q[0] * x.x + q[1] * x.y + q[2] * x.z)) / along;
        if (!(h > 0.5f * t_min && h < 1.001f * t_max)) continue;
        float u, v;
        if (!segment_hits(sm->scene, cand[i], x, wi, t_min, t_max, &u, &v)) continue;
        /* An alpha-tested surface lets (1 - alpha) through at the crossing (Cycles' transparent
           shadows); any other stops the light. */
        if (!rsm_material_alpha_tested(sm->scene, (size_t)sm->scene->tri_material[cand[i]])) return 0.0f;
        through *= 1.0f - rsm_alpha_at(sm->scene, cand[i], u, v);
        if (through == 0.0f) return 0.0f;
    }
    return through;
}

/* Hard shadow, exact: an occluder of the ray from x to the light covers x's projection, so it
   is among the triangles the map holds in the 3 x 3 texels around it (unless it is thinner than
   a texel and hidden there behind a nearer surface that does not cross the ray). The receiver's
   own triangle cannot shadow it; hits nearer than a hundredth of a texel are its neighbours in
   the same surface. */
static float hard_visibility(const rsm_shadow_map *sm, const int32_t *tri, int size, float px,
                             float py, float texel, v3 x, int32_t own_tri, v3 wi, float dist)
{
    const int cx = (int)floorf(px), cy = (int)floorf(py);
    int32_t cand[9];
    const int n = window_triangles(tri, size, cx - 1, cx + 1, cy - 1, cy + 1, own_tri, cand, 9);
    return segment_transmittance(sm, cand, n, x, wi, dist, texel);
}

/* Whether continuous texel (px, py) lies outside a size x size map (where nothing shadows). */
static inline int outside_map(float px, float py, int size)
{
    return px < 0.0f || py < 0.0f || px > (float)size || py > (float)size;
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
/* How far from the disk's centre a tap can land, in filter radii, whatever its rotation: the
   table's farthest point lies 1.234 from it. */
#define POISSON_REACH 1.25f

float rsm_shadow_visibility(const rsm_shadow_map *sm, const rsm_light *L, v3 x, v3 ng,
                            int32_t own_tri, v3 wi, float dist, uint32_t rnd)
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
    if (!(L->radius > 0.0f)) {
        if (outside_map(px, py, size)) return 1.0f;
        return hard_visibility(sm, sm->tri[vi], size, px, py, texel, x, own_tri, wi, dist);
    }
    /* Normal offset: move the receiver a little off its surface, toward the light's side. */
    v3 n_l = v3_dot(ng, wi) >= 0.0f ? ng : v3_neg(ng);
    v3 xo = v3_add(x, v3_mul(n_l, 0.5f * texel));
    if (!rsm_view_project(v, xo, &px, &py, &d)) return 1.0f;
    if (outside_map(px, py, size)) return 1.0f;
    /* The receiver's own surface is recognised by its triangles (lit_by), so the bias need not
       grow with the slope: half a texel, and light cannot leak through a seam wider than that. */
    receiver rc;
    rc.d = d - 0.5f * texel;
    rc.x = xo;
    rc.n = ng;
    rc.tol = 2.0f * texel;
    rc.tri_plane = sm->tri_plane;
    rc.tri = sm->tri[vi];

    float angle = rsm_u01(rnd) * 2.0f * RSM_PI;
    float ca = cosf(angle), sa = sinf(angle);

    /* Filter radius in texels: half a texel for a hard shadow (with the bilinear taps the
       edge spreads over about two texels; on the sun room it came closer to Cycles than one
       texel, measured when it was chosen in commit a110e50), wider for a light with a radius. */
    float filter = 0.5f;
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
            int tx = clampi((int)floorf(px + ox), 0, size - 1), ty = clampi((int)floorf(py + oy), 0, size - 1);
            size_t ti = (size_t)ty * size + tx;
            if (!lit_by(&rc, depth, ti)) { sum_b += depth[ti]; n_b++; }
        }
        if (n_b == 0) return 1.0f;
        float zb = sum_b / (float)n_b;
        /* Penumbra width at the receiver: light size x (receiver - blocker) / blocker. */
        float w = L->type == RSM_LIGHT_SUN ? 2.0f * tanf(0.5f * L->radius) * (d - zb)
                                           : 2.0f * L->radius * (d - zb) / rsm_fmaxf(zb, 1e-6f);
        filter = clampf(0.5f * w / texel, 0.5f, (float)RSM_SHADOW_MARGIN - 2.0f);
    }
    float sum = 0.0f;
    for (int i = 0; i < N_TAPS; i++) {
        float ox = (ca * POISSON[i][0] - sa * POISSON[i][1]) * filter;
        float oy = (sa * POISSON[i][0] + ca * POISSON[i][1]) * filter;
        sum += pcf_bilinear(depth, size, &rc, px + ox, py + oy);
    }
    return sum / (float)N_TAPS;
}

/* A fragment's samples lie within a pixel, which is most often within a texel or two of the
   map: their 3 x 3 windows are gathered into one (at most WINDOW x WINDOW texels), whose
   triangles are read once, and each sample's ray is tested against all of them. The union
   holds every triangle a sample's own window would, so a sample is shadowed at least where
   rsm_shadow_visibility says, and any more only by a triangle its ray truly crosses. */
enum { WINDOW = 6, WINDOW_TRIANGLES = WINDOW * WINDOW };

/* Drops the candidates whose plane no sample's ray crosses beyond half the NEIGHBOUR_GAP of
   texels at least texel_lo wide (the neighbours of the receiver's own curved surface, most of
   what the texels name): for points x_k of the receiver's plane (normal ng) within r of c, a
   candidate plane (unit q, q . p = q3) is at |q3 - q . x_k| <= |q3 - q . c| + |q - (q . ng) ng| r,
   and the directions toward the light differ from wc's (at c) by at most `spread`, so
   |h_k| <= D / A, and below that gap the plane test of segment_transmittance would turn every
   sample's ray away. Returns the candidates kept. */
static int drop_coplanar(const rsm_shadow_map *sm, const rsm_light *L, int32_t *cand, int n_cand,
                         v3 c, float r, v3 ng, float texel_lo)
{
    v3 wc = ng;
    float dc = 0.0f;
    rsm_light_direction(L, c, &wc, &dc);
    /* The directions from points within r of c to a point light differ from wc by at most
       r / (dc - r); a sun's are all one. */
    const float spread = L->type == RSM_LIGHT_SUN ? 0.0f
                         : dc > 2.0f * r          ? 1.01f * r / (dc - r)
                                                  : FLT_MAX;
    const float t_lo = 0.5f * NEIGHBOUR_GAP * texel_lo;
    int kept = 0;
    for (int i = 0; i < n_cand; i++) {
        const float *q = sm->tri_plane + 4 * (size_t)cand[i];
        const v3 qn = v3_make(q[0], q[1], q[2]);
        const v3 tangential = v3_sub(qn, v3_mul(ng, v3_dot(qn, ng)));
        const float D = fabsf(q[3] - v3_dot(qn, c)) + sqrtf(v3_len2(tangential)) * r;
        const float A = fabsf(v3_dot(qn, wc)) - spread;
        if (!(A > 0.0f && D < t_lo * A)) cand[kept++] = cand[i];
    }
    return kept;
}

/* The samples' distance from their centroid c, at most. */
static float samples_radius(int n, const v3 *x, v3 c)
{
    float r2 = 0.0f;
    for (int k = 0; k < n; k++) r2 = rsm_fmaxf(r2, v3_len2(v3_sub(x[k], c)));
    return sqrtf(r2);
}

/* Whether every ray from a point within r of c along the unit direction d (a sun's: the same
   for all) crosses opaque triangle t beyond t_min, as segment_hits finds it for each. Its
   Moller-Trumbore terms at c, u, v and the distance h, are linear in the ray's origin: across
   the points they move by at most r times the norm of their gradient. Each must clear its
   bound by that, and by a hundred times its own rounding (its terms' size in float's
   precision), so that no point's own test can land on the other side. */
static int covers_all(const rsm_scene *sc, int32_t t, v3 c, float r, v3 d, float t_min)
{
    mt_terms m;
    if (rsm_material_alpha_tested(sc, (size_t)sc->tri_material[t]) || !mt_terms_of(sc, t, d, &m))
        return 0;
    const v3 p0 = m.p0, e1 = m.e1, e2 = m.e2, pv = m.pv;
    const float det = m.det, inv = fabsf(1.0f / det);
    const v3 s = v3_sub(c, p0);
    const v3 q = v3_cross(s, e1);
    const float u = v3_dot(s, pv) / det, v = v3_dot(d, q) / det, h = v3_dot(e2, q) / det;
    const float reach = r + v3_len(s);           /* the farthest a point lies from p0 */
    const float gu = v3_len(pv) * inv;           /* |grad u| */
    const float gv = v3_len(v3_cross(e1, d)) * inv;
    const float gh = v3_len(v3_cross(e1, e2)) * inv;
    const float eps = 1e-5f;                     /* ~100 float roundings */
    const float du = r * gu + eps * reach * gu, dv = r * gv + eps * reach * gv;
    const float dh = r * gh + eps * reach * gh;
    return u > du && v > dv && u + v < 1.0f - du - dv && h - dh > 2.0f * t_min && isfinite(h);
}

/* vis[k] times the light each sample (not flagged in `skip`) lets through the candidates its
   ray to the light crosses (0 for an opaque one); texel[k]: the size of a texel at sample k. The others keep their value.
   Under a sun, an opaque candidate that every sample's ray crosses (covers_all) darkens them
   all at once: what each one's test would find. c: the samples' centroid; r: at least their
   distance from it (the caller's, who has both). */
static void test_samples(const rsm_shadow_map *sm, const rsm_light *L, const int32_t *cand,
                         int n_cand, int n, const v3 *x, const float *texel,
                         const unsigned char *skip, v3 ng, v3 c, float r, float *vis)
{
    int skipped = 0;
    for (int k = 0; skip && k < n; k++) skipped |= skip[k];
    if (L->type == RSM_LIGHT_SUN && n > 1 && n_cand > 0 && !skipped) {
        float texel_hi = 0.0f;
        for (int k = 0; k < n; k++) texel_hi = rsm_fmaxf(texel_hi, texel[k]);
        v3 wi = ng;
        float dist = 0.0f;
        rsm_light_direction(L, c, &wi, &dist);
        for (int i = 0; i < n_cand; i++)
            if (covers_all(sm->scene, cand[i], c, r, wi, NEIGHBOUR_GAP * texel_hi)) {
                for (int k = 0; k < n; k++) vis[k] = 0.0f;
                return;
            }
    }
    for (int k = 0; k < n && n_cand > 0; k++) {
        if (skip && skip[k]) continue;
        v3 wi = ng;
        float dist = 0.0f;
        rsm_light_direction(L, x[k], &wi, &dist);
        vis[k] *= segment_transmittance(sm, cand, n_cand, x[k], wi, dist, texel[k]);
    }
}

/* The hard shadow of n samples in a map of one view, without projecting each: their window is
   bounded from their centroid's projection and their spread r. A point within r of c (view
   space q, depth d) projects within r / (d - r) (1 + |q.x| / d) of c's image-plane x (the same
   for y), in pixels that much times width / (r - l). Returns 0, having done nothing, when some
   sample may fall outside the map or the window would be too large (the caller projects each
   then). */
static int hard_from_centroid(const rsm_shadow_map *sm, const rsm_light *L, int n, const v3 *x,
                              v3 ng, int32_t own_tri, float *vis)
{
    const rsm_view *v = &sm->views.view[0];
    v3 c = v3_make(0, 0, 0);
    for (int k = 0; k < n; k++) c = v3_add(c, x[k]);
    c = v3_mul(c, 1.0f / (float)n);
    const float r = samples_radius(n, x, c) * 1.001f + 1e-7f;
    const v3 q = frame_to_local(&v->frame, c);
    const float d = -q.z;
    if (!v->ortho && !(d > 2.0f * r)) return 0;
    float pcx, pcy, dc;
    if (!rsm_view_project(v, c, &pcx, &pcy, &dc)) return 0;
    const float kx = (float)v->width / (v->r - v->l), ky = (float)v->height / (v->t - v->b);
    const float sx = v->ortho ? r * kx : r / (d - r) * (1.0f + fabsf(q.x) / d) * kx;
    const float sy = v->ortho ? r * ky : r / (d - r) * (1.0f + fabsf(q.y) / d) * ky;
    const int size = v->width;
    if (!(pcx - sx >= 0.0f && pcy - sy >= 0.0f && pcx + sx < (float)size &&
          pcy + sy < (float)size))
        return 0;
    const int x0 = (int)floorf(pcx - sx), x1 = (int)floorf(pcx + sx);
    const int y0 = (int)floorf(pcy - sy), y1 = (int)floorf(pcy + sy);
    if (x1 - x0 + 3 > WINDOW || y1 - y0 + 3 > WINDOW) return 0;
    for (int k = 0; k < n; k++) vis[k] = 1.0f;
    int32_t cand[WINDOW_TRIANGLES];
    int n_cand = window_triangles(sm->tri[0], size, x0 - 1, x1 + 1, y0 - 1, y1 + 1, own_tri, cand,
                                  WINDOW_TRIANGLES);
    if (n_cand == 0) return 1;
    const float plane_texel = (v->r - v->l) / (float)v->width;
    n_cand = drop_coplanar(sm, L, cand, n_cand, c, r, ng,
                           v->ortho ? plane_texel : plane_texel * (d - r));
    if (n_cand == 0) return 1;
    float texel[RSM_MAX_AA];
    for (int k = 0; k < n; k++)
        texel[k] = v->ortho ? plane_texel : plane_texel * rsm_view_depth(v, x[k]);
    test_samples(sm, L, cand, n_cand, n, x, texel, NULL, ng, c, r, vis);
    return 1;
}

/* Whether a sample near x (within a texel of its projection) may be shadowed by a triangle
   the map cannot name. */
static int near_thin(const rsm_shadow_map *sm, const rsm_light *L, v3 x)
{
    const int vi = rsm_light_view_for(&sm->views, L, x);
    if (vi < 0 || !sm->thin[vi]) return 0;
    const rsm_view *v = &sm->views.view[vi];
    float px, py, d;
    if (!rsm_view_project(v, x, &px, &py, &d)) return 0;
    const int size = v->width, cx = (int)floorf(px), cy = (int)floorf(py);
    if (cx >= 0 && cy >= 0 && cx < size && cy < size) /* the window's marks, dilated once */
        return (sm->thin[vi][(size_t)cy * size + cx] & THIN_NEAR) != 0;
    for (int y = cy - 1; y <= cy + 1; y++) { /* a window over the map's edge */
        if (y < 0 || y >= size) continue;
        for (int xx = cx - 1; xx <= cx + 1; xx++)
            if (xx >= 0 && xx < size && (sm->thin[vi][(size_t)y * size + xx] & THIN_SELF)) return 1;
    }
    return 0;
}

/* The hard shadow of n points by rays through the whole scene. */
static void visibility_by_ray(const rsm_shadow_map *sm, const rsm_light *L, int n, const v3 *x,
                              v3 ng, float *vis)
{
    rsm_segment seg[RSM_MAX_AA];
    unsigned char occluded[RSM_MAX_AA];
    for (int k = 0; k < n; k++) {
        v3 wi = ng;
        float dist = 0.0f;
        rsm_light_direction(L, x[k], &wi, &dist);
        seg[k] = rsm_rays_toward(sm->rays, x[k], v3_dot(ng, wi) >= 0.0f ? ng : v3_neg(ng), wi, dist);
    }
    rsm_rays_occluded(sm->rays, n, seg, 1, occluded);
    for (int k = 0; k < n; k++) vis[k] = occluded[k] ? 0.0f : 1.0f;
}

/* The receivers rsm_shadow_visibility makes of a fragment's points for a light with a radius,
   on one face of its map: per point its offset position, the tolerance of its own plane,
   its depth and its texel; what their projections span, and their depths less the bias. */
typedef struct soft_receivers {
    int n, vi, size;
    v3 ng;
    v3 xo[RSM_MAX_AA];
    float tol[RSM_MAX_AA], texel[RSM_MAX_AA], depth[RSM_MAX_AA];
    float reach;                 /* the farthest a blocker search reaches, texels */
    float px_lo, px_hi, py_lo, py_hi; /* the points' projections span these */
    float d_lo, d_hi;            /* the least and greatest biased depth */
} soft_receivers;

static int soft_receivers_make(const rsm_shadow_map *sm, const rsm_light *L, int n, const v3 *x,
                               v3 ng, soft_receivers *r)
{
    const int vi = rsm_light_view_for(&sm->views, L, x[0]);
    if (vi < 0 || !sm->depth[vi] || !sm->tile_depth[vi]) return 0;
    const rsm_view *v = &sm->views.view[vi];
    const float plane_texel = (v->r - v->l) / (float)v->width;
    r->n = n;
    r->vi = vi;
    r->size = v->width;
    r->ng = ng;
    r->d_lo = r->px_lo = r->py_lo = FLT_MAX;
    r->d_hi = r->px_hi = r->py_hi = r->reach = -FLT_MAX;
    for (int k = 0; k < n; k++) {
        if (k > 0 && rsm_light_view_for(&sm->views, L, x[k]) != vi) return 0;
        /* The depth rsm_view_project gives, without the rest of the projection. */
        float d = -v3_dot(v->frame.z, v3_sub(x[k], v->frame.origin));
        if (!v->ortho && !(d > 1e-12f)) return 0;
        const float texel = v->ortho ? plane_texel : plane_texel * d;
        float px, py;
        v3 wi = ng;
        float dist = 0.0f;
        rsm_light_direction(L, x[k], &wi, &dist);
        r->xo[k] = v3_add(x[k], v3_mul(v3_dot(ng, wi) >= 0.0f ? ng : v3_neg(ng), 0.5f * texel));
        if (!rsm_view_project(v, r->xo[k], &px, &py, &d)) return 0;
        /* Inside the map (and no NaN): outside_map's complement. */
        if (!(px >= 0.0f && py >= 0.0f && px <= (float)r->size && py <= (float)r->size)) return 0;
        r->px_lo = rsm_fminf(r->px_lo, px);
        r->px_hi = rsm_fmaxf(r->px_hi, px);
        r->py_lo = rsm_fminf(r->py_lo, py);
        r->py_hi = rsm_fmaxf(r->py_hi, py);
        r->depth[k] = d;
        r->texel[k] = texel;
        r->tol[k] = 2.0f * texel;
        r->d_lo = rsm_fminf(r->d_lo, d - 0.5f * texel);
        r->d_hi = rsm_fmaxf(r->d_hi, d - 0.5f * texel);
        const float light_texels = L->type == RSM_LIGHT_SUN ? tanf(0.5f * L->radius) * d / texel
                                                            : L->radius / texel;
        r->reach = rsm_fmaxf(r->reach, clampf(light_texels, 1.0f, 16.0f) * POISSON_REACH);
    }
    return 1;
}

/* The texels (a box, inclusive, clamped to the map) within `reach` of every point's
   projection: the points' own boxes, and a little more where their reaches differ. */
typedef struct texel_box { int x0, x1, y0, y1; } texel_box;

static texel_box soft_box(const soft_receivers *r, float reach)
{
    const texel_box b = {clampi((int)floorf(r->px_lo - reach), 0, r->size - 1),
                         clampi((int)floorf(r->px_hi + reach), 0, r->size - 1),
                         clampi((int)floorf(r->py_lo - reach), 0, r->size - 1),
                         clampi((int)floorf(r->py_hi + reach), 0, r->size - 1)};
    return b;
}

/* Of triangle t's plane q, by lit_by's own-surface test against every receiver: 1 if it is
   every one's own surface, 0 if none's, -1 if some's. */
static int own_plane_of(const float *q, const soft_receivers *r)
{
    if (!(fabsf(q[0] * r->ng.x + q[1] * r->ng.y + q[2] * r->ng.z) > 0.866f)) return 0;
    int own = 0;
    for (int k = 0; k < r->n; k++)
        own += fabsf(q[0] * r->xo[k].x + q[1] * r->xo[k].y + q[2] * r->xo[k].z - q[3]) < r->tol[k];
    return own == r->n ? 1 : own == 0 ? 0 : -1;
}

/* Whether triangle t lets the test pass (soft_box_all: `lit`, every receiver's own surface;
   dark, none's); seen holds the last two found to, which are not tested again. */
static int triangle_passes(const rsm_shadow_map *sm, const soft_receivers *r, int32_t t, int lit,
                           int32_t seen[2])
{
    if (t == seen[0] || t == seen[1]) return 1;
    if (own_plane_of(sm->tri_plane + 4 * (size_t)t, r) != lit) return 0;
    seen[1] = seen[0];
    seen[0] = t;
    return 1;
}

/* Whether every texel of box b lets light through to every receiver (lit 1: lit_by is 1 for
   each) or stops it for every one (lit 0: lit_by is 0 for each). A tile passes whole by its
   depths (beyond the deepest receiver; before the nearest) or by its one triangle; the tiles
   of several triangles pass texel by texel. */
static int soft_box_all(const rsm_shadow_map *sm, const soft_receivers *r, texel_box b, int lit)
{
    const int vi = r->vi, size = r->size, T = RSM_SHADOW_TILE;
    const int nt = (size + T - 1) / T;
    const float *depth = sm->depth[vi], *tile_depth = sm->tile_depth[vi];
    const int32_t *tri = sm->tri[vi];
    int32_t seen[2] = {-1, -1}; /* triangles found to pass (own surfaces, or foreign ones) */
    for (int ty = b.y0 / T; ty <= b.y1 / T; ty++)
        for (int tx = b.x0 / T; tx <= b.x1 / T; tx++) {
            const size_t ti = (size_t)ty * nt + tx;
            const float lo = tile_depth[2 * ti], hi = tile_depth[2 * ti + 1];
            if (lit && r->d_hi <= lo) continue; /* every texel beyond every receiver */
            int32_t t = sm->tile_tri[vi][ti];
            /* One triangle in every texel (lit: or none), before every receiver when dark. */
            if (t >= 0 && (lit || hi < r->d_lo)) {
                if (!triangle_passes(sm, r, t, lit, seen)) return 0;
                continue;
            }
            const int ya = ty * T > b.y0 ? ty * T : b.y0, yb = ty * T + T - 1 < b.y1 ? ty * T + T - 1 : b.y1;
            const int xa = tx * T > b.x0 ? tx * T : b.x0, xb = tx * T + T - 1 < b.x1 ? tx * T + T - 1 : b.x1;
            for (int y = ya; y <= yb; y++)
                for (int x = xa; x <= xb; x++) {
                    const size_t i = (size_t)y * size + x;
                    if (lit && r->d_hi <= depth[i]) continue;
                    if (!lit && !(depth[i] < r->d_lo)) return 0;
                    t = tri[i];
                    if (t < 0) {
                        if (lit) continue;
                        return 0;
                    }
                    if (!triangle_passes(sm, r, t, lit, seen)) return 0;
                }
        }
    return 1;
}

/* The least depth of the texels of box b (from its tiles: at most the least of them). */
static float soft_box_least_depth(const rsm_shadow_map *sm, const soft_receivers *r, texel_box b)
{
    const int T = RSM_SHADOW_TILE, nt = (r->size + T - 1) / T;
    float lo = FLT_MAX;
    for (int ty = b.y0 / T; ty <= b.y1 / T; ty++)
        for (int tx = b.x0 / T; tx <= b.x1 / T; tx++)
            lo = rsm_fminf(lo, sm->tile_depth[r->vi][2 * ((size_t)ty * nt + tx)]);
    return lo;
}

/* The fragment's points' soft shadow where it is the same for all of them and found from the
   tiles: 1 (vis all 1 or all 0) or 0 (the caller tests each). Per point, rsm_shadow_visibility
   returns 1 when its blocker search (taps within reach[k]) finds no blocker, else the mean of
   bilinear taps within its filter radius, which its blockers' mean depth zb sets; zb is at
   least the search box's least depth, so the filter is at most the radius that depth gives.
   So every texel of the search box lit for every point gives 1; every texel within the
   largest filter (and a texel for the bilinear taps) lit gives 1 too (their weights sum to 1:
   the point's own test may round to 1 - 6e-8); and every texel of both dark gives 0. */
static int soft_fragment(const rsm_shadow_map *sm, const rsm_light *L, int n, const v3 *x, v3 ng,
                         float *vis)
{
    soft_receivers r;
    if (!soft_receivers_make(sm, L, n, x, ng, &r)) return 0;
    const texel_box search = soft_box(&r, r.reach);
    float value = 1.0f;
    if (!soft_box_all(sm, &r, search, 1)) {
        const float zb = soft_box_least_depth(sm, &r, search);
        float filter_reach = 0.0f;
        for (int k = 0; k < n; k++) {
            const float gap = rsm_fmaxf(r.depth[k] - zb, 0.0f);
            const float w = L->type == RSM_LIGHT_SUN ? 2.0f * tanf(0.5f * L->radius) * gap
                                                     : 2.0f * L->radius * gap / rsm_fmaxf(zb, 1e-6f);
            const float filter = clampf(0.5f * w / r.texel[k], 0.5f, (float)RSM_SHADOW_MARGIN - 2.0f);
            filter_reach = rsm_fmaxf(filter_reach, filter * POISSON_REACH);
        }
        /* A bilinear tap reads the texel past its point too. */
        const texel_box taps = soft_box(&r, filter_reach + 1.0f);
        if (!soft_box_all(sm, &r, taps, 1)) {
            const texel_box both = {search.x0 < taps.x0 ? search.x0 : taps.x0,
                                    search.x1 > taps.x1 ? search.x1 : taps.x1,
                                    search.y0 < taps.y0 ? search.y0 : taps.y0,
                                    search.y1 > taps.y1 ? search.y1 : taps.y1};
            if (!soft_box_all(sm, &r, both, 0)) return 0;
            value = 0.0f;
        }
    }
    for (int k = 0; k < n; k++) vis[k] = value;
    return 1;
}

void rsm_shadow_visibility_n(const rsm_shadow_map *sm, const rsm_light *L, int n, const v3 *x,
                             v3 ng, int32_t own_tri, const uint32_t *rnd, float *vis)
{
    if (L->radius > 0.0f && n > 1 && n <= RSM_MAX_AA && soft_fragment(sm, L, n, x, ng, vis))
        return;
    if (sm->n_thin > 0 && sm->rays && !(L->radius > 0.0f) && n <= RSM_MAX_AA) {
        int thin = 0;
        for (int k = 0; k < n && !thin; k++) thin = near_thin(sm, L, x[k]);
        if (thin) {
            visibility_by_ray(sm, L, n, x, ng, vis);
            return;
        }
    }
    float px[RSM_MAX_AA], py[RSM_MAX_AA], texel[RSM_MAX_AA];
    unsigned char outside[RSM_MAX_AA];
    int vi = -1, ok = !(L->radius > 0.0f) && n <= RSM_MAX_AA && n > 0;
    if (ok) {
        vi = rsm_light_view_for(&sm->views, L, x[0]);
        ok = vi >= 0 && sm->depth[vi] != NULL;
    }
    if (ok && !sm->views.cube && hard_from_centroid(sm, L, n, x, ng, own_tri, vis)) return;
    int x0 = INT32_MAX, x1 = INT32_MIN, y0 = INT32_MAX, y1 = INT32_MIN;
    float texel_min = FLT_MAX;
    v3 c = v3_make(0, 0, 0);
    for (int k = 0; ok && k < n; k++) {
        const rsm_view *v = &sm->views.view[vi];
        float d;
        ok = rsm_light_view_for(&sm->views, L, x[k]) == vi &&
             rsm_view_project(v, x[k], &px[k], &py[k], &d);
        if (!ok) break;
        const float plane_texel = (v->r - v->l) / (float)v->width;
        texel[k] = v->ortho ? plane_texel : plane_texel * d;
        texel_min = rsm_fminf(texel_min, texel[k]);
        c = v3_add(c, x[k]);
        outside[k] = (unsigned char)outside_map(px[k], py[k], v->width);
        if (outside[k]) continue; /* lit, as rsm_shadow_visibility says */
        const int cx = (int)floorf(px[k]), cy = (int)floorf(py[k]);
        x0 = cx < x0 ? cx : x0;
        x1 = cx > x1 ? cx : x1;
        y0 = cy < y0 ? cy : y0;
        y1 = cy > y1 ? cy : y1;
    }
    if (ok && x0 <= x1 && (x1 - x0 + 3 > WINDOW || y1 - y0 + 3 > WINDOW)) ok = 0;
    if (!ok) { /* a soft shadow, or samples spread over faces or texels: one at a time */
        for (int k = 0; k < n; k++) {
            v3 wi = ng;
            float dist = 0.0f;
            rsm_light_direction(L, x[k], &wi, &dist);
            vis[k] = rsm_shadow_visibility(sm, L, x[k], ng, own_tri, wi, dist, rnd ? rnd[k] : 0u);
        }
        return;
    }
    for (int k = 0; k < n; k++) vis[k] = 1.0f;
    if (x0 > x1) return; /* every sample outside the map */
    int32_t cand[WINDOW_TRIANGLES];
    const int size = sm->views.view[vi].width;
    int n_cand = window_triangles(sm->tri[vi], size, x0 - 1, x1 + 1, y0 - 1, y1 + 1, own_tri,
                                  cand, WINDOW_TRIANGLES);
    float r = 0.0f;
    if (n_cand > 0) {
        c = v3_mul(c, 1.0f / (float)n);
        r = samples_radius(n, x, c);
        n_cand = drop_coplanar(sm, L, cand, n_cand, c, r, ng, texel_min);
    }
    test_samples(sm, L, cand, n_cand, n, x, texel, outside, ng, c, r * 1.001f + 1e-7f, vis);
}

void rsm_triangle_planes(const rsm_scene *scene, float *dst)
{
    for (size_t t = 0; t < scene->n_triangles; t++) {
        const uint32_t *vi = scene->triangles + 3 * t;
        const v3 p0 = v3_load(scene->positions + 3 * (size_t)vi[0]);
        const v3 p1 = v3_load(scene->positions + 3 * (size_t)vi[1]);
        const v3 p2 = v3_load(scene->positions + 3 * (size_t)vi[2]);
        const v3 n = v3_normalize_or(v3_cross(v3_sub(p1, p0), v3_sub(p2, p0)), v3_make(0, 0, 0));
        dst[4 * t] = n.x;
        dst[4 * t + 1] = n.y;
        dst[4 * t + 2] = n.z;
        dst[4 * t + 3] = v3_dot(n, p0);
    }
}
