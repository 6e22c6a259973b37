/* rsm_coverage.c: a pixel's fragments' shares from a finer grid of points (rsm_coverage.h). */
#include "rsm_coverage.h"

#include <float.h>

/* The camera ray through image point (px, py), in pixels from the bottom-left corner. */
static void camera_ray(const rsm_view *cam, float px, float py, v3 *org, v3 *dir)
{
    const float lx = cam->l + (cam->r - cam->l) * px / (float)cam->width;
    const float ly = cam->b + (cam->t - cam->b) * py / (float)cam->height;
    const v3 across = v3_add(v3_mul(cam->frame.x, lx), v3_mul(cam->frame.y, ly));
    if (cam->ortho) {
        *org = v3_add(cam->frame.origin, across);
        *dir = v3_neg(cam->frame.z);
    } else {
        *org = cam->frame.origin;
        *dir = v3_normalize_or(v3_sub(across, cam->frame.z), v3_neg(cam->frame.z));
    }
}

/* Distance along the ray to triangle (a, b, c), either side; FLT_MAX where it misses
   (Moller and Trumbore). The bounds are widened by a rounding's worth, so that a point on the
   edge two triangles share hits one of them. */
static float ray_triangle(v3 org, v3 dir, v3 a, v3 b, v3 c)
{
    const v3 e1 = v3_sub(b, a), e2 = v3_sub(c, a);
    const v3 pv = v3_cross(dir, e2);
    const float det = v3_dot(e1, pv);
    if (!(fabsf(det) > 1e-20f)) return FLT_MAX;
    const float inv = 1.0f / det;
    const v3 tv = v3_sub(org, a);
    const float u = v3_dot(tv, pv) * inv;
    const float eps = 1e-6f;
    if (u < -eps || u > 1.0f + eps) return FLT_MAX;
    const v3 qv = v3_cross(tv, e1);
    const float v = v3_dot(dir, qv) * inv;
    if (v < -eps || u + v > 1.0f + eps) return FLT_MAX;
    const float t = v3_dot(e2, qv) * inv;
    return t > 0.0f ? t : FLT_MAX;
}

void rsm_pixel_coverage(const rsm_scene *sc, const rsm_view *cam, int x, int y,
                        const int32_t *tri, const int *of, int n_tri, const int *count, int n,
                        int spp, float *share, float *rest_share)
{
    v3 corner[RSM_COVERAGE_MAX][3];
    int hits[RSM_MAX_AA];
    for (int f = 0; f < n_tri; f++) {
        const uint32_t *t = sc->triangles + 3 * (size_t)tri[f];
        for (int k = 0; k < 3; k++) corner[f][k] = v3_load(sc->positions + 3 * (size_t)t[k]);
    }
    for (int i = 0; i < n; i++) hits[i] = 0;
    int missed = 0;
    for (int j = 0; j < RSM_COVERAGE_POINTS; j++) {
        float u, v;
        rsm_lattice(j, RSM_COVERAGE_POINTS, 0.5f, 0.5f, &u, &v);
        v3 org, dir;
        camera_ray(cam, (float)x + u, (float)y + v, &org, &dir);
        int best = -1;
        float t_best = FLT_MAX;
        for (int f = 0; f < n_tri; f++) {
            const float t = ray_triangle(org, dir, corner[f][0], corner[f][1], corner[f][2]);
            if (t < t_best) {
                t_best = t;
                best = f;
            }
        }
        if (best >= 0 && of[best] >= 0) hits[of[best]]++;
        else missed++;
    }
    /* Points no fragment covers: the background's (or a holdout's) where camera samples hit
       no fragment, else a triangle no camera sample hit, shared by the fragments as their
       samples fell. */
    const float points = (float)RSM_COVERAGE_POINTS;
    const float per_point = (float)spp / points;
    int counted = 0;
    for (int i = 0; i < n; i++) counted += count[i];
    const int rest = spp - counted;
    const float missed_each = rest > 0 ? 0.0f : (float)missed / points;
    for (int i = 0; i < n; i++) share[i] = (float)hits[i] * per_point + missed_each * (float)count[i];
    *rest_share = rest > 0 ? (float)missed * per_point : 0.0f;
}

typedef struct classes_job {
    const rsm_scene *sc;
    const rsm_view *cam;
    const rsm_vbuffer *vb;
    unsigned char *classes;
} classes_job;

static rsm_status classes_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    const classes_job *job = (const classes_job *)user;
    const rsm_scene *sc = job->sc;
    const int W = job->cam->width, spp = job->cam->spp;
    for (int x = 0; x < W; x++) {
        const int32_t *t = job->vb->tri + ((int64_t)y * W + x) * spp;
        unsigned char c = 0;
        int32_t first = -1; /* the material of the first sample on an emitter */
        for (int k = 0; k < spp; k++) {
            const int32_t m = t[k] >= 0 ? sc->tri_material[t[k]] : -1;
            const int holdout = m >= 0 && sc->mat_flags && (sc->mat_flags[m] & RSM_MAT_HOLDOUT);
            const float *Le = m >= 0 ? sc->mat_emission + 3 * (size_t)m : NULL;
            if (m < 0 || holdout || !(Le[0] > 0.0f || Le[1] > 0.0f || Le[2] > 0.0f)) {
                c |= RSM_EDGE_OTHER;
                continue;
            }
            c |= RSM_EDGE_EMITS;
            if (first < 0) first = m;
            else if (m != first) c |= RSM_EDGE_MIXED;
        }
        job->classes[(size_t)y * W + x] = c;
    }
    return RSM_OK;
}

rsm_status rsm_coverage_classes(rsm_ctx *ctx, const rsm_scene *sc, const rsm_view *cam,
                                const rsm_vbuffer *vb, unsigned char *classes)
{
    classes_job job = {sc, cam, vb, classes};
    return rsm_parallel_for(ctx, cam->height, classes_row_task, &job);
}

int rsm_coverage_at_edge(const unsigned char *classes, int W, int H, int x, int y)
{
    unsigned char c = 0;
    for (int py = y > 0 ? y - 1 : 0; py <= y + 1 && py < H; py++)
        for (int px = x > 0 ? x - 1 : 0; px <= x + 1 && px < W; px++) c |= classes[(size_t)py * W + px];
    return (c & RSM_EDGE_EMITS) && (c & (RSM_EDGE_OTHER | RSM_EDGE_MIXED));
}
