/* rsm_reflective.c: RSM generation. Flux per texel (rsm.md): a perspective texel at angle theta
 * off the axis subtends Omega_p = a cos^3(theta) (a = its area on the plane at distance 1) and
 * receives I(w) Omega_p; an orthographic texel of area A receives E_sun A. */
#include "rsm_reflective.h"
#include "rsm_texture.h"

#include <float.h>
#include <math.h>
#include <string.h>

typedef struct rsm_job {
    const rsm_scene *scene;
    const rsm_lobe *lobes;     /* per material, or NULL: Lambert's everywhere */
    const rsm_light *light;
    const rsm_view *view;
    const rsm_vbuffer *vb;
    rsm_rsm_view *map;
    double *row_flux; /* 3 per row, summed in row order afterwards (deterministic) */
} rsm_job;

static rsm_status rsm_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    rsm_job *job = (rsm_job *)user;
    const rsm_view *v = job->view;
    const rsm_light *L = job->light;
    rsm_rsm_view *m = job->map;
    const int size = m->size;
    const float du = (v->r - v->l) / (float)size, dv = (v->t - v->b) / (float)size;
    double fsum[3] = {0, 0, 0};
    for (int x = 0; x < size; x++) {
        const size_t i = (size_t)y * size + x;
        rsm_texel *tx = &m->texel[i];
        memset(tx, 0, sizeof *tx);
        tx->r2 = 1.0f;
        tx->n_oct = rsm_oct_encode(v3_make(0, 0, 1));
        int32_t tri = job->vb->tri[i];
        if (tri < 0) continue;
        v3 eye;
        v3 w = rsm_view_ray(v, (float)x + 0.5f, (float)y + 0.5f, &eye); /* from the light */
        rsm_surface s = rsm_surface_at(job->scene, v, tri, job->vb->b1[i], job->vb->b2[i]);
        const v3 albedo = rsm_albedo_at(job->scene, tri, job->vb->b1[i], job->vb->b2[i]);
        v3 flux;          /* W reaching the texel */
        float area_perp;  /* m^2 of the texel's footprint across the light direction */
        if (v->ortho) {
            area_perp = du * dv;
            flux = v3_mul(L->power, area_perp);
        } else {
            float u = v->l + du * ((float)x + 0.5f), t = v->b + dv * ((float)y + 0.5f);
            float cos_axis = 1.0f / sqrtf(1.0f + u * u + t * t);
            float omega = du * dv * cos_axis * cos_axis * cos_axis;
            /* Direction from the light through the texel centre, toward the surface point. */
            v3 wl = v3_normalize_or(v3_sub(s.p, L->pos), w);
            float dist = v3_len(v3_sub(s.p, L->pos));
            flux = v3_mul(rsm_light_intensity_from(L, wl, dist), omega);
            area_perp = omega * dist * dist;
        }
        v3 phi = v3_hadamard(albedo, flux);
        /* A lobe other than Lambert's reflects what it reflects of the light from the light's
           direction toward all others (rsm_bsdf.h). */
        if (job->lobes)
            phi = v3_mul(phi, rsm_lobe_diffuse_out(&job->lobes[s.material], fabsf(v3_dot(s.n, w))));
        /* The texel's area on the surface grows as 1/cos at grazing light; capped at 20x. */
        float cos_s = fmaxf(fabsf(v3_dot(s.ng, w)), 0.05f);
        tx->px = s.p.x; tx->py = s.p.y; tx->pz = s.p.z;
        tx->n_oct = rsm_oct_encode(s.n);
        tx->fr = phi.x; tx->fg = phi.y; tx->fb = phi.z;
        tx->r2 = fmaxf(area_perp / cos_s * RSM_INV_PI, RSM_MIN_DIST2);
        fsum[0] += phi.x; fsum[1] += phi.y; fsum[2] += phi.z;
    }
    for (int c = 0; c < 3; c++) job->row_flux[3 * y + c] = fsum[c];
    return RSM_OK;
}

static rsm_status alloc_map(rsm_ctx *ctx, rsm_rsm_view *m, int size)
{
    const size_t n = (size_t)size * size;
    m->size = size;
    /* The records, then the compact texels; two spare records align both (the records to 32
       bytes, the compact texels, which start a whole number of records later, to 64). */
    m->block = rsm_alloc(ctx, n + n / 2 + 3, sizeof(rsm_texel));
    if (!m->block) return RSM_ERR_NOMEM;
    m->texel = (rsm_texel *)(((uintptr_t)m->block + 31u) & ~(uintptr_t)31u);
    m->ctexel = (rsm_ctexel *)(((uintptr_t)(m->texel + n) + 63u) & ~(uintptr_t)63u);
    return RSM_OK;
}

uint16_t rsm_half_from_float(float f)
{
    if (!(f > 0.0f)) return 0; /* 0, negative zero, NaN */
    if (f >= 65504.0f) return 0x7bffu;
    union { float f; uint32_t u; } b = {f};
    const uint32_t e = (b.u >> 23) & 0xffu, m = b.u & 0x7fffffu;
    if (e < 113) {
        /* Below half's smallest normal (2^-14): a multiple of 2^-24, rounded to nearest even
           (at most 2^-24 away). */
        if (e < 102) return 0;
        const uint32_t full = m | 0x800000u, shift = 126u - e; /* value = full 2^(e - 150) */
        uint32_t q = full >> shift;
        const uint32_t rest = full & ((1u << shift) - 1u), half = 1u << (shift - 1u);
        q += rest > half || (rest == half && (q & 1u));
        return (uint16_t)q;
    }
    /* Normal: 10 of the 23 mantissa bits, rounded to nearest even (a carry into the exponent
       is the right result; 65504 above bounds it). */
    uint32_t h = ((e - 112u) << 10) | (m >> 13);
    const uint32_t rest = m & 0x1fffu;
    h += rest > 0x1000u || (rest == 0x1000u && (h & 1u));
    return (uint16_t)(h > 0x7bffu ? 0x7bffu : h);
}

/* The constants that turn map m's compact texels back into positions (rsm_compact_view), and
   its flux scale: its largest flux over 2^15, so that the largest stored value is 2^15, well
   inside half's range (65504): no texel's flux overflows, whatever the light's power, and those
   down to 2^-29 of the largest keep half's full 11 bits (smaller ones, subnormal, are within
   2^-40 of the largest: nothing a sum over texels can see). The scale follows the light's
   power exactly, so a light k times as bright stores the same halves (but where a float
   rounding moves a value across a half's rounding boundary, about one in 2^12) and renders k
   times the image. */
static void compact_constants(const rsm_view *v, int size, float flux_max, rsm_compact_view *cv)
{
    const float du = (v->r - v->l) / (float)size, dv = (v->t - v->b) / (float)size;
    const float u0 = v->l + 0.5f * du, v0 = v->b + 0.5f * dv;
    const v3 fx = v->frame.x, fy = v->frame.y, fz = v->frame.z, o = v->frame.origin;
    const v3 a0 = v3_add(v3_mul(fx, u0), v3_mul(fy, v0)), ax = v3_mul(fx, du), ay = v3_mul(fy, dv);
    const v3 zero = v3_make(0, 0, 0);
    const v3 c0 = v->ortho ? v3_add(o, a0) : o, c1 = v->ortho ? ax : zero, c2 = v->ortho ? ay : zero;
    const v3 d0 = v->ortho ? v3_neg(fz) : v3_sub(a0, fz), d1 = v->ortho ? zero : ax,
             d2 = v->ortho ? zero : ay;
    const v3 *src[6] = {&c0, &c1, &c2, &d0, &d1, &d2};
    float *dst[6] = {cv->c0, cv->c1, cv->c2, cv->d0, cv->d1, cv->d2};
    for (int k = 0; k < 6; k++) {
        dst[k][0] = src[k]->x;
        dst[k][1] = src[k]->y;
        dst[k][2] = src[k]->z;
    }
    cv->ortho = v->ortho;
    cv->r2_base = fabsf(du * dv) * RSM_INV_PI;
    cv->flux_scale = flux_max > 0.0f && isfinite(flux_max) ? fmaxf(flux_max / 32768.0f, FLT_MIN) : 1.0f;
}

typedef struct compact_job {
    const rsm_view *view;
    rsm_rsm_view *map;
} compact_job;

/* Row y of a map's compact texels from its records. A radius whose ratio to its map's r2_base
   (times depth^2) falls outside half's normal range is clamped to it: only a texel almost at a
   spot light's position, whose disk term nothing near enough to see the difference reads. */
static rsm_status compact_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    const compact_job *job = (const compact_job *)user;
    const rsm_rsm_view *m = job->map;
    const rsm_compact_view *cv = &m->cv;
    const v3 o = job->view->frame.origin, fz = job->view->frame.z;
    const float inv_scale = 1.0f / cv->flux_scale;
    for (int x = 0; x < m->size; x++) {
        const size_t i = (size_t)y * m->size + x;
        const rsm_texel *t = &m->texel[i];
        rsm_ctexel *c = &m->ctexel[i];
        const float depth = v3_dot(v3_sub(o, v3_make(t->px, t->py, t->pz)), fz);
        c->depth = depth;
        c->n_oct = t->n_oct;
        const float base = cv->ortho ? cv->r2_base : cv->r2_base * depth * depth;
        const float rel = base > 0.0f ? t->r2 / base : 65504.0f;
        c->frg = rsm_half_from_float(t->fr * inv_scale) | (uint32_t)rsm_half_from_float(t->fg * inv_scale) << 16;
        c->fbr = rsm_half_from_float(t->fb * inv_scale) |
                 (uint32_t)rsm_half_from_float(clampf(rel, 6.103515625e-5f, 65504.0f)) << 16;
    }
    return RSM_OK;
}

static void free_map(rsm_ctx *ctx, rsm_rsm_view *m)
{
    rsm_free(ctx, m->block);
    memset(m, 0, sizeof *m);
}

rsm_status rsm_rsm_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_lobe *lobes,
                         const rsm_light *light, int size,
                         rsm_bounds scene_bounds, rsm_bounds visible, float grow, int cull,
                         rsm_rsm *rsm)
{
    memset(rsm, 0, sizeof *rsm);
    rsm_light_make_views(light, size, 0, scene_bounds, visible, grow, cull ? &scene_bounds : NULL,
                         &rsm->views);
    double *row_flux = rsm_alloc(ctx, (size_t)size * 3, sizeof(double));
    /* Which faces each triangle may fall in, found once for the light's faces together. */
    uint8_t *mask = rsm_alloc(ctx, scene->n_triangles, 1);
    rsm_status st = row_flux && mask ? RSM_OK : RSM_ERR_NOMEM;
    if (st == RSM_OK) st = rsm_raster_classify(ctx, scene, rsm->views.view, rsm->views.n, mask);
    for (int v = 0; v < rsm->views.n && st == RSM_OK; v++) {
        rsm_vbuffer vb;
        st = alloc_map(ctx, &rsm->map[v], size);
        if (st != RSM_OK) break;
        st = rsm_vbuffer_alloc(ctx, &vb, (int64_t)size * size, 0);
        if (st != RSM_OK) break;
        st = rsm_raster_view_masked(ctx, scene, &rsm->views.view[v], &vb, NULL, mask,
                                    (uint8_t)(1u << v));
        if (st == RSM_OK) {
            rsm_job job = {scene, lobes, light, &rsm->views.view[v], &vb, &rsm->map[v], row_flux};
            st = rsm_parallel_for(ctx, size, rsm_row_task, &job);
        }
        rsm_vbuffer_free(ctx, &vb);
        if (st == RSM_OK) {
            for (int y = 0; y < size; y++)
                for (int c = 0; c < 3; c++) rsm->flux[c] += row_flux[3 * y + c];
            float flux_max = 0.0f;
            const rsm_texel *t = rsm->map[v].texel;
            for (size_t i = 0; i < (size_t)size * size; i++)
                flux_max = fmaxf(flux_max, fmaxf(t[i].fr, fmaxf(t[i].fg, t[i].fb)));
            compact_constants(&rsm->views.view[v], size, flux_max, &rsm->map[v].cv);
            compact_job cj = {&rsm->views.view[v], &rsm->map[v]};
            st = rsm_parallel_for(ctx, size, compact_row_task, &cj);
        }
    }
    rsm_free(ctx, row_flux);
    rsm_free(ctx, mask);
    return st;
}

/* Squared distance from p to triangle (a, b, c): the closest point by Voronoi regions
   (Ericson, Real-Time Collision Detection, 5.1.5), in double. */
static double point_triangle_dist2(const double p[3], const double a[3], const double b[3],
                                   const double c[3])
{
    double ab[3], ac[3], ap[3], q[3];
    for (int k = 0; k < 3; k++) {
        ab[k] = b[k] - a[k];
        ac[k] = c[k] - a[k];
        ap[k] = p[k] - a[k];
    }
#define DOT(u, v) ((u)[0] * (v)[0] + (u)[1] * (v)[1] + (u)[2] * (v)[2])
    const double d1 = DOT(ab, ap), d2 = DOT(ac, ap);
    double bp[3], cp[3];
    for (int k = 0; k < 3; k++) {
        bp[k] = p[k] - b[k];
        cp[k] = p[k] - c[k];
    }
    const double d3 = DOT(ab, bp), d4 = DOT(ac, bp), d5 = DOT(ab, cp), d6 = DOT(ac, cp);
    const double va = d3 * d6 - d5 * d4, vb = d5 * d2 - d1 * d6, vc = d1 * d4 - d3 * d2;
#undef DOT
    double u, v; /* q = a + u ab + v ac */
    if (d1 <= 0 && d2 <= 0) {
        u = 0, v = 0;
    } else if (d3 >= 0 && d4 <= d3) {
        u = 1, v = 0;
    } else if (d6 >= 0 && d5 <= d6) {
        u = 0, v = 1;
    } else if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        u = d1 / (d1 - d3), v = 0;
    } else if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        u = 0, v = d2 / (d2 - d6);
    } else if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
        const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        u = 1 - w, v = w;
    } else {
        const double den = 1.0 / (va + vb + vc);
        u = vb * den, v = vc * den;
    }
    double d = 0.0;
    for (int k = 0; k < 3; k++) {
        q[k] = a[k] + u * ab[k] + v * ac[k] - p[k];
        d += q[k] * q[k];
    }
    return d;
}

static double box_gap2(rsm_bounds a, rsm_bounds b)
{
    const double alo[3] = {a.lo.x, a.lo.y, a.lo.z}, ahi[3] = {a.hi.x, a.hi.y, a.hi.z};
    const double blo[3] = {b.lo.x, b.lo.y, b.lo.z}, bhi[3] = {b.hi.x, b.hi.y, b.hi.z};
    double d = 0.0;
    for (int k = 0; k < 3; k++) {
        const double g = fmax(0.0, fmax(blo[k] - ahi[k], alo[k] - bhi[k]));
        d += g * g;
    }
    return d;
}

rsm_bounds rsm_triangle_group_bounds(const rsm_scene *scene, const uint32_t *order, size_t g)
{
    rsm_bounds b;
    memset(&b, 0, sizeof b);
    b.empty = 1;
    const size_t i0 = g * RSM_GROUP_TRIANGLES;
    size_t i1 = i0 + RSM_GROUP_TRIANGLES;
    if (i1 > scene->n_triangles) i1 = scene->n_triangles;
    for (size_t i = i0; i < i1; i++) {
        const uint32_t *vi = scene->triangles + 3 * (size_t)(order ? order[i] : i);
        for (int k = 0; k < 3; k++) rsm_bounds_add(&b, v3_load(scene->positions + 3 * (size_t)vi[k]));
    }
    return b;
}

/* 10 bits of x spread to every third bit. */
static uint32_t spread_bits(uint32_t x)
{
    x &= 0x3ffu;
    x = (x | (x << 16)) & 0x030000ffu;
    x = (x | (x << 8)) & 0x0300f00fu;
    x = (x | (x << 4)) & 0x030c30c3u;
    x = (x | (x << 2)) & 0x09249249u;
    return x;
}

typedef struct morton_job {
    const rsm_scene *scene;
    rsm_bounds world;
    uint32_t *code, *index;
} morton_job;

enum { MORTON_CHUNK = 16384 };

static rsm_status morton_task(void *user, int64_t chunk, int thread)
{
    (void)thread;
    morton_job *job = (morton_job *)user;
    const rsm_scene *sc = job->scene;
    const size_t t0 = (size_t)chunk * MORTON_CHUNK;
    const size_t t1 = t0 + MORTON_CHUNK < sc->n_triangles ? t0 + MORTON_CHUNK : sc->n_triangles;
    /* In double: a scene spanning 1e38 m overflows a float extent or centroid (the fuzzer's
       -nan), and a NaN cell would be undefined as an integer. */
    const double lo[3] = {job->world.lo.x, job->world.lo.y, job->world.lo.z};
    const double hi[3] = {job->world.hi.x, job->world.hi.y, job->world.hi.z};
    double scale[3];
    for (int a = 0; a < 3; a++) scale[a] = hi[a] > lo[a] ? 1023.0 / (hi[a] - lo[a]) : 0.0;
    for (size_t t = t0; t < t1; t++) {
        const uint32_t *vi = sc->triangles + 3 * t;
        uint32_t q[3];
        for (int a = 0; a < 3; a++) {
            double c = 0.0;
            for (int k = 0; k < 3; k++) c += sc->positions[3 * (size_t)vi[k] + a];
            const double cell = (c / 3.0 - lo[a]) * scale[a];
            q[a] = cell > 0.0 ? (cell < 1023.0 ? (uint32_t)cell : 1023u) : 0u;
        }
        const uint32_t qx = q[0], qy = q[1], qz = q[2];
        job->code[t] = spread_bits(qx) | (spread_bits(qy) << 1) | (spread_bits(qz) << 2);
        job->index[t] = (uint32_t)t;
    }
    return RSM_OK;
}

rsm_status rsm_triangle_spatial_order(rsm_ctx *ctx, const rsm_scene *scene, rsm_bounds world,
                                      uint32_t *order)
{
    const size_t n = scene->n_triangles;
    if (n == 0) return RSM_OK;
    morton_job job = {scene, world, rsm_alloc(ctx, n, sizeof(uint32_t)),
                      rsm_alloc(ctx, n, sizeof(uint32_t))};
    uint32_t *code2 = rsm_alloc(ctx, n, sizeof(uint32_t));
    size_t *count = rsm_alloc(ctx, 1024, sizeof(size_t));
    rsm_status st = job.code && job.index && code2 && count ? RSM_OK : RSM_ERR_NOMEM;
    if (st == RSM_OK)
        st = rsm_parallel_for(ctx, ((int64_t)n + MORTON_CHUNK - 1) / MORTON_CHUNK, morton_task, &job);
    /* A stable radix sort on the 30-bit codes, 10 bits a pass: ties keep index order, so the
       order depends on nothing but the scene. */
    uint32_t *code_in = job.code, *index_in = job.index, *code_out = code2, *index_out = order;
    for (int pass = 0; pass < 3 && st == RSM_OK; pass++) {
        if (rsm_poll(ctx, 0)) {
            st = rsm_fail(ctx, RSM_ERR_CANCELLED, "cancelled");
            break;
        }
        const int shift = 10 * pass;
        memset(count, 0, 1024 * sizeof(size_t));
        for (size_t i = 0; i < n; i++) count[(code_in[i] >> shift) & 1023u]++;
        size_t sum = 0;
        for (int b = 0; b < 1024; b++) {
            const size_t c = count[b];
            count[b] = sum;
            sum += c;
        }
        for (size_t i = 0; i < n; i++) {
            const size_t at = count[(code_in[i] >> shift) & 1023u]++;
            code_out[at] = code_in[i];
            index_out[at] = index_in[i];
        }
        /* The next pass reads what this one wrote; the last one (pass 2) writes `order`. */
        uint32_t *tc = code_in, *ti = index_in;
        code_in = code_out;
        index_in = index_out;
        code_out = tc;
        index_out = pass == 1 ? order : ti;
    }
    rsm_free(ctx, job.code);
    rsm_free(ctx, job.index);
    rsm_free(ctx, code2);
    rsm_free(ctx, count);
    return st;
}

static int box_contains(rsm_bounds outer, rsm_bounds inner)
{
    return !outer.empty && !inner.empty && inner.lo.x >= outer.lo.x && inner.lo.y >= outer.lo.y &&
           inner.lo.z >= outer.lo.z && inner.hi.x <= outer.hi.x && inner.hi.y <= outer.hi.y &&
           inner.hi.z <= outer.hi.z;
}

/* Squared distance from p to box b, at most that to any point in it. */
static double point_box_dist2(const double p[3], rsm_bounds b)
{
    const double lo[3] = {b.lo.x, b.lo.y, b.lo.z}, hi[3] = {b.hi.x, b.hi.y, b.hi.z};
    double d = 0.0;
    for (int k = 0; k < 3; k++) {
        const double g = fmax(0.0, fmax(lo[k] - p[k], p[k] - hi[k]));
        d += g * g;
    }
    return d;
}

static int any_view_may_see(const rsm_light_views *views, rsm_bounds b)
{
    for (int v = 0; v < views->n; v++)
        if (rsm_view_may_see(&views->view[v], b)) return 1;
    return 0;
}

double rsm_rsm_bounce_bound(rsm_ctx *ctx, int thread, const rsm_scene *scene,
                            const rsm_bounds *groups, const uint32_t *order, const rsm_light *L,
                            rsm_bounds scene_bounds, rsm_bounds visible, float grow,
                            float albedo_max)
{
    const double P = v3_max3(L->power); /* W, or W/m^2 for a sun */
    if (!(P > 0.0) || !(albedo_max > 0.0f) || visible.empty) return 0.0;
    /* The faces the RSM would have (their size does not change what they see). */
    rsm_light_views views;
    rsm_light_make_views(L, 1, 0, scene_bounds, visible, grow, &scene_bounds, &views);
    const double lp[3] = {L->pos.x, L->pos.y, L->pos.z};
    const int nearest = L->type == RSM_LIGHT_POINT || L->type == RSM_LIGHT_SPOT;
    double dmin2 = HUGE_VAL;
    rsm_bounds reach;
    memset(&reach, 0, sizeof reach);
    reach.empty = 1;
    const size_t n_groups = (scene->n_triangles + RSM_GROUP_TRIANGLES - 1) / RSM_GROUP_TRIANGLES;
    for (size_t g = 0; g < n_groups; g++) {
        if (ctx && rsm_poll(ctx, thread)) return 0.0;
        if (groups) {
            /* A triangle's box lies in its run's box: what cannot see the run cannot see it,
               and a run inside the reach and no nearer than dmin2 changes neither. */
            if (!any_view_may_see(&views, groups[g])) continue;
            if (box_contains(reach, groups[g]) && (!nearest || point_box_dist2(lp, groups[g]) >= dmin2))
                continue;
        }
        const size_t i0 = g * RSM_GROUP_TRIANGLES;
        size_t i1 = i0 + RSM_GROUP_TRIANGLES;
        if (i1 > scene->n_triangles) i1 = scene->n_triangles;
        for (size_t i = i0; i < i1; i++) {
            const uint32_t *vi = scene->triangles + 3 * (size_t)(groups && order ? order[i] : i);
            double c[3][3];
            rsm_bounds b;
            b.empty = 1;
            for (int k = 0; k < 3; k++) {
                const float *q = scene->positions + 3 * (size_t)vi[k];
                for (int a = 0; a < 3; a++) c[k][a] = q[a];
                rsm_bounds_add(&b, v3_load(q));
            }
            if (!any_view_may_see(&views, b)) continue;
            rsm_bounds_add(&reach, b.lo);
            rsm_bounds_add(&reach, b.hi);
            if (nearest) dmin2 = fmin(dmin2, point_triangle_dist2(lp, c[0], c[1], c[2]));
        }
    }
    if (reach.empty) return 0.0;
    double E_max, phi_in;
    switch (L->type) {
    case RSM_LIGHT_SUN: {
        const rsm_view *v = &views.view[0];
        E_max = P;
        phi_in = P * (double)(v->r - v->l) * (double)(v->t - v->b);
        break;
    }
    case RSM_LIGHT_AREA:
        /* Radiance P/(4A): a receiver facing the whole light gets at most pi times it, and the
           light sends out pi A times it. */
        E_max = 3.14159265358979323846 * P / (4.0 * (double)L->area);
        phi_in = 3.14159265358979323846 * P / 4.0;
        break;
    default: /* point and spot: intensity at most P/(4 pi) (the cone and blend only lower it) */
        E_max = dmin2 > 0.0 ? P / (4.0 * 3.14159265358979323846 * dmin2) : HUGE_VAL;
        phi_in = P;
        break;
    }
    const double near = RSM_BOUNCE_LAYERS * (double)albedo_max * E_max;
    const double gap2 = box_gap2(reach, visible);
    const double far = gap2 > 0.0 ? (double)albedo_max * phi_in / (3.14159265358979323846 * gap2)
                                  : HUGE_VAL;
    return (double)albedo_max / 3.14159265358979323846 * fmin(near, far);
}

void rsm_rsm_free(rsm_ctx *ctx, rsm_rsm *rsm)
{
    for (int v = 0; v < RSM_MAX_VIEWS; v++) free_map(ctx, &rsm->map[v]);
    memset(rsm, 0, sizeof *rsm);
}
