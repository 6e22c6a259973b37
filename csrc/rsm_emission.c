/* rsm_emission.c: emissive triangles as area lights, sampled by power (see rsm_emission.h). */
#include "rsm_emission.h"

#include <string.h>

#include "rsm_raster.h"

static float emit_luminance(v3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

static void triangle_corners(const rsm_scene *sc, uint32_t t, v3 *p0, v3 *p1, v3 *p2)
{
    const uint32_t *vi = sc->triangles + 3 * (size_t)t;
    *p0 = v3_load(sc->positions + 3 * (size_t)vi[0]);
    *p1 = v3_load(sc->positions + 3 * (size_t)vi[1]);
    *p2 = v3_load(sc->positions + 3 * (size_t)vi[2]);
}

rsm_status rsm_emitters_build(rsm_ctx *ctx, const rsm_scene *sc, int samples, rsm_emitters *em)
{
    memset(em, 0, sizeof *em);
    em->scene = sc;
    em->samples = samples;
    size_t n = 0;
    for (size_t t = 0; t < sc->n_triangles; t++)
        n += v3_max3(v3_load(sc->mat_emission + 3 * (size_t)sc->tri_material[t])) > 0.0f;
    if (n == 0) return RSM_OK;
    em->tri = rsm_alloc(ctx, n, sizeof(uint32_t));
    em->cdf = rsm_alloc(ctx, n + 1, sizeof(float));
    double *acc = rsm_alloc(ctx, n + 1, sizeof(double));
    if (!em->tri || !em->cdf || !acc) {
        rsm_free(ctx, acc);
        return RSM_ERR_NOMEM;
    }
    /* Power per triangle (one side, without pi): luminance of L_e x area. Summed in double in
       the triangles' order. */
    size_t k = 0;
    acc[0] = 0.0;
    for (size_t t = 0; t < sc->n_triangles; t++) {
        const v3 Le = v3_load(sc->mat_emission + 3 * (size_t)sc->tri_material[t]);
        if (!(v3_max3(Le) > 0.0f)) continue;
        v3 p0, p1, p2;
        triangle_corners(sc, (uint32_t)t, &p0, &p1, &p2);
        const double area = 0.5 * (double)v3_len(v3_cross(v3_sub(p1, p0), v3_sub(p2, p0)));
        const double power = (double)emit_luminance(Le) * area;
        if (!(power > 0.0) || !isfinite(power)) continue;
        em->tri[k] = (uint32_t)t;
        acc[k + 1] = acc[k] + power;
        em->radiance_max = fmaxf(em->radiance_max, v3_max3(Le));
        k++;
    }
    em->n = k;
    em->power = acc[k];
    for (size_t i = 0; i <= k; i++) em->cdf[i] = k > 0 ? (float)(acc[i] / acc[k]) : 0.0f;
    if (k > 0) em->cdf[k] = 1.0f;
    rsm_free(ctx, acc);
    return RSM_OK;
}

void rsm_emitters_free(rsm_ctx *ctx, rsm_emitters *em)
{
    rsm_free(ctx, em->tri);
    rsm_free(ctx, em->cdf);
    memset(em, 0, sizeof *em);
}

/* Solid angles below this (sr) are sampled by area: the spherical triangle's angles lose their
   precision there, and a triangle that small is far enough for 1/d^2 to be tame. */
#define SOLID_ANGLE_MIN 1e-4f

static float angle_between(v3 a, v3 b) { return acosf(clampf(v3_dot(a, b), -1.0f, 1.0f)); }

/* A direction uniform in the solid angle of the triangle (p0, p1, p2) seen from p, by the
   point (xi1, xi2) of [0, 1)^2 (Arvo 1995, stratified sampling of spherical triangles).
   Returns the solid angle, sr; 0 (direction untouched) when it is below SOLID_ANGLE_MIN. */
static float sample_solid_angle(v3 p, v3 p0, v3 p1, v3 p2, float xi1, float xi2, v3 *dir)
{
    const v3 A = v3_normalize_or(v3_sub(p0, p), v3_make(0, 0, 0));
    const v3 B = v3_normalize_or(v3_sub(p1, p), v3_make(0, 0, 0));
    const v3 C = v3_normalize_or(v3_sub(p2, p), v3_make(0, 0, 0));
    const v3 nAB = v3_normalize_or(v3_cross(A, B), v3_make(0, 0, 0));
    const v3 nAC = v3_normalize_or(v3_cross(A, C), v3_make(0, 0, 0));
    const v3 nBC = v3_normalize_or(v3_cross(B, C), v3_make(0, 0, 0));
    if (v3_len2(nAB) == 0.0f || v3_len2(nAC) == 0.0f || v3_len2(nBC) == 0.0f) return 0.0f;
    /* The spherical triangle's angles at A, B and C, between the planes of its sides. */
    const float alpha = angle_between(nAB, nAC);
    const float beta = angle_between(v3_neg(nAB), nBC);
    const float gamma = angle_between(nAC, nBC);
    const float omega = alpha + beta + gamma - RSM_PI;
    if (!(omega > SOLID_ANGLE_MIN)) return 0.0f;
    /* The sub-triangle of area xi1 omega: its third vertex C_hat on the arc AC. */
    const float area = xi1 * omega;
    const float s = sinf(area - alpha), t = cosf(area - alpha);
    const float u = t - cosf(alpha), v = s + sinf(alpha) * v3_dot(A, B);
    const float den = (v * s + u * t) * sinf(alpha);
    if (!(fabsf(den) > 0.0f)) return 0.0f;
    const float q = clampf(((v * t - u * s) * cosf(alpha) - v) / den, -1.0f, 1.0f);
    const v3 C_perp = v3_normalize_or(v3_sub(C, v3_mul(A, v3_dot(C, A))), v3_make(0, 0, 0));
    const v3 C_hat = v3_add(v3_mul(A, q), v3_mul(C_perp, sqrtf(fmaxf(0.0f, 1.0f - q * q))));
    /* Then along the arc from B toward C_hat. */
    const float z = 1.0f - xi2 * (1.0f - v3_dot(C_hat, B));
    const v3 Ch_perp = v3_normalize_or(v3_sub(C_hat, v3_mul(B, v3_dot(C_hat, B))), v3_make(0, 0, 0));
    *dir = v3_normalize_or(v3_add(v3_mul(B, z), v3_mul(Ch_perp, sqrtf(fmaxf(0.0f, 1.0f - z * z)))), B);
    return omega;
}

/* The emitter that holds xi of the power, and where in its share xi lies, in [0, 1). */
static size_t pick_emitter(const rsm_emitters *em, float xi, float *frac)
{
    size_t lo = 0, hi = em->n; /* cdf[lo] <= xi < cdf[hi] */
    while (hi - lo > 1) {
        const size_t mid = (lo + hi) / 2;
        if (em->cdf[mid] <= xi) lo = mid; else hi = mid;
    }
    const float width = em->cdf[lo + 1] - em->cdf[lo];
    *frac = width > 0.0f ? clampf((xi - em->cdf[lo]) / width, 0.0f, 0.99999994f) : 0.5f;
    return lo;
}

/* One evaluation of the emitters' light at a point: what its samples need. */
typedef struct emit_eval {
    const rsm_emitters *em;
    v3 p, n, ng;
    int32_t self;
    float s1, s2;
} emit_eval;

/* Sample i: a triangle by power, then a direction in its solid angle (or a point on its area),
   weighted by L_e cos_x / (N pdf per solid angle). */
static int emit_sample(const void *user, int i, rsm_segment *seg, v3 *weight)
{
    const emit_eval *e = (const emit_eval *)user;
    const rsm_emitters *em = e->em;
    const rsm_scene *sc = em->scene;
    const int N = em->samples;
    float a, b;
    rsm_lattice(i, N, e->s1, e->s2, &a, &b);
    /* The share a picks the triangle; what is left of it and b, a point or direction on it. */
    float frac;
    const size_t k = pick_emitter(em, a, &frac);
    const uint32_t t = em->tri[k];
    if ((int32_t)t == e->self) return 0;
    v3 p0, p1, p2;
    triangle_corners(sc, t, &p0, &p1, &p2);
    const v3 cr = v3_cross(v3_sub(p1, p0), v3_sub(p2, p0));
    const float area = 0.5f * v3_len(cr);
    if (!(area > 0.0f)) return 0;
    const v3 ny = v3_mul(cr, 1.0f / (2.0f * area));
    const float p_tri = em->cdf[k + 1] - em->cdf[k]; /* its share of the power */
    if (!(p_tri > 0.0f)) return 0;
    const v3 Le = v3_load(sc->mat_emission + 3 * (size_t)sc->tri_material[t]);
    /* Near (a wide solid angle): uniform in the solid angle, where 1/d^2 cannot blow up; far:
       uniform on the area. */
    v3 w, y;
    float scale;
    const float omega = sample_solid_angle(e->p, p0, p1, p2, frac, b, &w);
    if (omega > 0.0f) {
        const float along = v3_dot(ny, w);
        if (!(fabsf(along) > 0.0f)) return 0;
        const float dist = v3_dot(ny, v3_sub(p0, e->p)) / along;
        if (!(dist > 0.0f)) return 0;
        y = v3_madd(e->p, w, dist);
        scale = omega / ((float)N * p_tri);
    } else {
        const float r = sqrtf(frac);
        y = v3_add(v3_mul(p0, 1.0f - r), v3_add(v3_mul(p1, r * (1.0f - b)), v3_mul(p2, r * b)));
        const v3 d = v3_sub(y, e->p);
        const float d2 = v3_len2(d);
        if (!(d2 > 0.0f)) return 0;
        w = v3_mul(d, 1.0f / sqrtf(d2));
        /* pdf per unit area p_tri / area, turned into solid angle: d^2 / cos_y. */
        scale = fabsf(v3_dot(ny, w)) * area / (d2 * (float)N * p_tri);
    }
    const float cos_x = v3_dot(e->n, w);
    if (!(cos_x > 0.0f) || !(v3_dot(e->ng, w) > 0.0f) || !(scale > 0.0f) || !isfinite(scale)) return 0;
    const v3 ny_toward = v3_dot(ny, w) < 0.0f ? ny : v3_neg(ny);
    if (!rsm_rays_segment(em->rays, e->p, e->ng, y, ny_toward, seg)) return 0;
    *weight = v3_mul(Le, cos_x * scale);
    return 1;
}

v3 rsm_emitters_irradiance(const rsm_emitters *em, v3 p, v3 n, v3 ng, int32_t self, uint32_t hash,
                           int64_t *rays)
{
    const emit_eval e = {em, p, n, ng, self, rsm_u01(rsm_hash(hash ^ 0x2c1b3c6du)),
                         rsm_u01(rsm_hash(hash ^ 0x297a2d39u))};
    return rsm_rays_free_sum(em->rays, em->samples, emit_sample, &e, rays, NULL);
}
