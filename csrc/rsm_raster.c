/* rsm_raster.c: near-plane clipping, binning into row bands and sample coverage with the
 * top-left rule, so that triangles sharing an edge neither overlap nor leave cracks. */
#include "rsm_raster.h"

#include <float.h>
#include <string.h>

enum { BAND_ROWS = 16, MAX_CLIPPED = 2, POLL_ROWS = 64 };

/* A clipped, projected triangle: screen positions, 1/w, depth, and for each corner its
   barycentric weights in the original triangle (clipping creates new corners). Screen positions
   are doubles: a triangle clipped at a light's near plane can reach 1e6 pixels off screen, where
   float edge functions lose the fraction of a pixel that decides coverage. */
typedef struct tri_setup {
    double px[3], py[3];
    float invw[3], depth[3];
    float bw[3][3];
    int32_t tri;
    int32_t x0, x1, y0, y1; /* pixel bounds, [x0, x1) x [y0, y1) */
} tri_setup;

typedef struct raster_job {
    rsm_ctx *ctx;
    const rsm_scene *scene;
    const rsm_view *view;
    rsm_vbuffer *vb;
    tri_setup *setups;      /* room for MAX_CLIPPED per triangle the mask lets through */
    const uint8_t *mask;    /* NULL, or only triangles with `bit` set in mask[t] are drawn */
    uint8_t bit;
    int64_t *chunk_first;   /* per chunk of SETUP_CHUNK triangles: its first drawn triangle's
                               place among the drawn ones (its setups start at 2 x that) */
    int32_t *chunk_setups;  /* per chunk: the setups it filled, packed from its start */
    int32_t *chunk_drawn;   /* per chunk: its triangles that got at least one setup */
    int64_t *band_start;    /* n_bands + 1 */
    int32_t *band_list;     /* setup indices, ascending within a band */
    int n_bands;
    float *band_depth;      /* without vb->depth: a band of depth per thread */
    float *band_bary;       /* without vb->b1 and b2: a band of each per thread, for the
                               samples whose coverage needs them (alpha tests) */
    int64_t band_entries;   /* entries of one band */
} raster_job;

rsm_surface rsm_surface_detailed(const rsm_scene *scene, const rsm_view *view, int32_t tri,
                                 float b1, float b2)
{
    rsm_surface s = rsm_surface_plain(scene, view, tri, b1, b2);
    const uint32_t *vi = scene->triangles + 3 * (size_t)tri;
    const v3 p0 = v3_load(scene->positions + 3 * (size_t)vi[0]);
    const v3 face = v3_cross(v3_sub(v3_load(scene->positions + 3 * (size_t)vi[1]), p0),
                             v3_sub(v3_load(scene->positions + 3 * (size_t)vi[2]), p0));
    const v3 toward = view->ortho ? view->frame.z : v3_sub(view->frame.origin, s.p);
    /* A Bump over the view's pixels: where the rays through the next pixel across and up meet
       the triangle's plane (Cycles' ray differentials). */
    v3 dp[2];
    int have_dp = 0;
    float px, py, depth;
    if (rsm_material_bump_in_pixels(scene, (size_t)s.material) &&
        rsm_view_project(view, s.p, &px, &py, &depth)) {
        have_dp = 1;
        for (int k = 0; k < 2 && have_dp; k++) {
            v3 o;
            const v3 d = rsm_view_ray(view, px + (k == 0), py + (k == 1), &o);
            const float along = v3_dot(s.ng, d);
            const float t = v3_dot(s.ng, v3_sub(s.p, o)) / along;
            dp[k] = v3_sub(v3_madd(o, d, t), s.p);
            have_dp = fabsf(along) > 1e-6f && isfinite(t) && isfinite(v3_len2(dp[k]));
        }
    }
    s.n = rsm_surface_detail(scene, tri, b1, b2, toward, v3_dot(s.ng, face) < 0.0f, s.n, s.ng,
                             have_dp ? dp : NULL);
    return s;
}

rsm_status rsm_vbuffer_alloc(rsm_ctx *ctx, rsm_vbuffer *vb, int64_t n, int keep_depth)
{
    memset(vb, 0, sizeof *vb);
    vb->tri = rsm_alloc(ctx, (size_t)n, sizeof(int32_t));
    vb->b1 = rsm_alloc(ctx, (size_t)n, sizeof(float));
    vb->b2 = rsm_alloc(ctx, (size_t)n, sizeof(float));
    if (keep_depth) vb->depth = rsm_alloc(ctx, (size_t)n, sizeof(float));
    if (!vb->tri || !vb->b1 || !vb->b2 || (keep_depth && !vb->depth)) {
        rsm_vbuffer_free(ctx, vb);
        return RSM_ERR_NOMEM;
    }
    return RSM_OK;
}

void rsm_vbuffer_free(rsm_ctx *ctx, rsm_vbuffer *vb)
{
    rsm_free(ctx, vb->tri);
    rsm_free(ctx, vb->b1);
    rsm_free(ctx, vb->b2);
    rsm_free(ctx, vb->depth);
    memset(vb, 0, sizeof *vb);
}

void rsm_view_sample_offset(const rsm_view *view, int x, int y, int k, float *ox, float *oy)
{
    float u1, u2;
    rsm_view_pixel_shift(view, x, y, &u1, &u2);
    rsm_view_shifted_offset(view, k, u1, u2, ox, oy);
}

v3 rsm_view_ray(const rsm_view *view, float px, float py, v3 *origin)
{
    float u = view->l + (view->r - view->l) * px / (float)view->width;
    float v = view->b + (view->t - view->b) * py / (float)view->height;
    if (view->ortho) {
        *origin = frame_to_world(&view->frame, v3_make(u, v, 0.0f));
        return v3_neg(view->frame.z);
    }
    *origin = view->frame.origin;
    v3 d = v3_add(v3_mul(view->frame.x, u), v3_add(v3_mul(view->frame.y, v), v3_neg(view->frame.z)));
    return v3_normalize_or(d, v3_neg(view->frame.z));
}

typedef struct clip_vert { v3 p; float bw[3]; } clip_vert;

/* The pixels [*p0, *p1) along one axis (of n) that may hold a sample of a triangle spanning
   [lo, hi] on it (screen, pixels), with a margin well beyond the rounding of the edge functions
   that decide coverage. With one sample per pixel (spp 1) it sits at the pixel's centre k + 1/2,
   and only the pixels whose centre [lo, hi] reaches can hold one: most triangles of a dense mesh
   seen in a small light map reach none, and a triangle a texel wide reaches one or two, not the
   three or four its box touches. Otherwise a pixel's samples lie in [k, k + 1), and the pixels
   from floor(lo) to floor(hi) may hold one. Returns 0 where none may. */
static inline int sample_span(double lo, double hi, int one, double n, int32_t *p0, int32_t *p1)
{
    const double margin = 0.01 + 1e-6 * maxd(fabs(lo), fabs(hi));
    /* Clamped in double before the conversion: a clipped corner can lie far off screen. */
    const double from = maxd(lo - margin, -1.0), to = mind(hi + margin, n);
    const double first = maxd(one ? ceil(from - 0.5) : floor(from), 0.0);
    const double last = mind(one ? floor(to - 0.5) : floor(to), n - 1.0);
    if (!(first <= last)) return 0;
    *p0 = (int32_t)first;
    *p1 = (int32_t)last + 1;
    return 1;
}

/* Pixels per unit of the image plane across and up (the setups' projection scale), made once
   per view: two divisions in double that each triangle's setup made again. */
typedef struct view_scale { double kx, ky; } view_scale;

static view_scale view_scale_of(const rsm_view *view)
{
    return (view_scale){(double)view->width / ((double)view->r - view->l),
                        (double)view->height / ((double)view->t - view->b)};
}

/* Clips a view-space triangle to z <= -znear and projects what is left; returns how many
   setups (0..2) it filled. */
static int setup_triangle(const rsm_view *view, view_scale scale, const v3 q[3], int32_t tri,
                          tri_setup *out)
{
    clip_vert in[3], poly[4];
    for (int i = 0; i < 3; i++) {
        in[i].p = q[i];
        for (int j = 0; j < 3; j++) in[i].bw[j] = (i == j) ? 1.0f : 0.0f;
    }
    int n = 0;
    const float zc = -view->znear;
    /* Wholly in front of the near plane (most triangles): the polygon is the triangle, as the
       clipping loop below would copy it. */
    const clip_vert *poly_of = poly;
    if (q[0].z <= zc && q[1].z <= zc && q[2].z <= zc) {
        poly_of = in;
        n = 3;
    }
    for (int i = 0; i < 3 && poly_of == poly; i++) {
        const clip_vert *a = &in[i], *b = &in[(i + 1) % 3];
        int a_in = a->p.z <= zc, b_in = b->p.z <= zc;
        if (a_in) poly[n++] = *a;
        if (a_in != b_in) {
            /* Interpolate from the inside end, so that two triangles sharing this edge (each
               walking it in its own direction) compute the very same clipped point. */
            const clip_vert *from = a_in ? a : b, *to = a_in ? b : a;
            float t = (zc - from->p.z) / (to->p.z - from->p.z);
            clip_vert c;
            c.p = v3_add(from->p, v3_mul(v3_sub(to->p, from->p), t));
            c.p.z = zc; /* exactly on the plane, so the projection below stays finite */
            for (int j = 0; j < 3; j++) c.bw[j] = from->bw[j] + (to->bw[j] - from->bw[j]) * t;
            poly[n++] = c;
        }
    }
    if (n < 3) return 0;

    double sx[4], sy[4];
    float iw[4], dz[4];
    const double W = (double)view->width, H = (double)view->height;
    const double kx = scale.kx, ky = scale.ky;
    for (int i = 0; i < n; i++) {
        double d = -(double)poly_of[i].p.z, u = poly_of[i].p.x, v = poly_of[i].p.y;
        iw[i] = 1.0f;
        if (!view->ortho) {
            iw[i] = (float)(1.0 / d);
            u /= d;
            v /= d;
        }
        sx[i] = (u - view->l) * kx;
        sy[i] = (v - view->b) * ky;
        dz[i] = (float)d;
    }
    int filled = 0;
    for (int f = 0; f + 2 < n; f++) {
        int idx[3] = {0, f + 1, f + 2};
        double area = (sx[idx[1]] - sx[idx[0]]) * (sy[idx[2]] - sy[idx[0]]) -
                      (sy[idx[1]] - sy[idx[0]]) * (sx[idx[2]] - sx[idx[0]]);
        if (!(fabs(area) > 1e-12) || !isfinite(area)) continue; /* edge-on or degenerate */
        if (area < 0.0) { int t = idx[1]; idx[1] = idx[2]; idx[2] = t; }
        tri_setup *s = &out[filled];
        double xmin = DBL_MAX, xmax = -DBL_MAX, ymin = DBL_MAX, ymax = -DBL_MAX;
        for (int c = 0; c < 3; c++) {
            int i = idx[c];
            s->px[c] = sx[i];
            s->py[c] = sy[i];
            s->invw[c] = iw[i];
            s->depth[c] = dz[i];
            for (int j = 0; j < 3; j++) s->bw[c][j] = poly_of[i].bw[j];
            xmin = mind(xmin, sx[i]); xmax = maxd(xmax, sx[i]);
            ymin = mind(ymin, sy[i]); ymax = maxd(ymax, sy[i]);
        }
        const int one = view->spp == 1;
        if (!sample_span(xmin, xmax, one, W, &s->x0, &s->x1) ||
            !sample_span(ymin, ymax, one, H, &s->y0, &s->y1))
            continue; /* off the view, or (one sample a pixel) between the pixels' samples */
        s->tri = tri;
        filled++;
    }
    return filled;
}

enum { SETUP_CHUNK = 4096 };

static rsm_status setup_task(void *user, int64_t chunk, int thread)
{
    (void)thread;
    raster_job *job = (raster_job *)user;
    const rsm_scene *sc = job->scene;
    int64_t t0 = chunk * SETUP_CHUNK, t1 = t0 + SETUP_CHUNK;
    if (t1 > (int64_t)sc->n_triangles) t1 = (int64_t)sc->n_triangles;
    /* The chunk's setups are packed from its start, in triangle order: binning reads only
       those. */
    tri_setup *first = &job->setups[MAX_CLIPPED * job->chunk_first[chunk]], *s = first;
    int32_t drawn = 0;
    const view_scale scale = view_scale_of(job->view);
    for (int64_t t = t0; t < t1; t++) {
        if (job->mask && !(job->mask[t] & job->bit)) continue; /* cannot cover this view */
        if (job->view->skip_flags && sc->mat_flags &&
            (sc->mat_flags[sc->tri_material[t]] & job->view->skip_flags))
            continue; /* hidden from this view */
        v3 q[3];
        for (int c = 0; c < 3; c++) {
            uint32_t vi = sc->triangles[3 * t + c];
            q[c] = frame_to_local(&job->view->frame, v3_load(sc->positions + 3 * (size_t)vi));
        }
        /* Entirely beyond the far plane, or entirely behind the near plane: nothing to draw. */
        float zmax = maxf(q[0].z, maxf(q[1].z, q[2].z)), zmin = minf(q[0].z, minf(q[1].z, q[2].z));
        if (-zmax > job->view->zfar || -zmin < job->view->znear) continue;
        const int filled = setup_triangle(job->view, scale, q, (int32_t)t, s);
        s += filled;
        drawn += filled > 0;
    }
    job->chunk_setups[chunk] = (int32_t)(s - first);
    job->chunk_drawn[chunk] = drawn;
    return RSM_OK;
}

/* The part of outcode's margin an orthographic view adds, the same at every vertex. */
static inline float ortho_margin(const rsm_view *v)
{
    return 1e-5f * (fabsf(v->l) + fabsf(v->r) + fabsf(v->b) + fabsf(v->t));
}

/* Outcode of view-space point q: a bit for each frustum plane it lies outside of (sides by a
   relative margin that covers the rounding between this test and the setup's projection in
   double, near and far exactly as setup_task tests them). A triangle whose three corners share
   a bit lies wholly outside that plane, and so does all of it that clipping keeps: it covers
   no sample of the view. e_view: the view's share of the margin, ortho_margin(v), computed
   once per view. */
static inline unsigned outcode(const rsm_view *v, v3 q, float e_view)
{
    const float d = -q.z, s = v->ortho ? 1.0f : d;
    float e = 1e-5f * (fabsf(q.x) + fabsf(q.y) + fabsf(q.z));
    if (v->ortho) e += e_view;
    unsigned m = 0;
    if (q.x - v->l * s < -e) m |= 1;
    if (v->r * s - q.x < -e) m |= 2;
    if (q.y - v->b * s < -e) m |= 4;
    if (v->t * s - q.y < -e) m |= 8;
    if (d < v->znear) m |= 16;
    if (d > v->zfar) m |= 32;
    return m;
}

typedef struct classify_job {
    const rsm_scene *scene;
    const rsm_view *views;
    int n_views;
    uint8_t *codes;   /* n_views per vertex */
    uint8_t *mask;
} classify_job;

enum { CLASSIFY_CHUNK = 8192 };

RSM_AVX2_CLONES
static rsm_status vertex_codes_task(void *user, int64_t chunk, int thread)
{
    (void)thread;
    classify_job *job = (classify_job *)user;
    int64_t i0 = chunk * CLASSIFY_CHUNK, i1 = i0 + CLASSIFY_CHUNK;
    if (i1 > (int64_t)job->scene->n_vertices) i1 = (int64_t)job->scene->n_vertices;
    float e_view[8]; /* at most 8 views (a mask byte) */
    for (int v = 0; v < job->n_views; v++) e_view[v] = ortho_margin(&job->views[v]);
    for (int64_t i = i0; i < i1; i++) {
        const v3 p = v3_load(job->scene->positions + 3 * (size_t)i);
        for (int v = 0; v < job->n_views; v++)
            job->codes[(size_t)i * job->n_views + v] = (uint8_t)outcode(
                &job->views[v], frame_to_local(&job->views[v].frame, p), e_view[v]);
    }
    return RSM_OK;
}

static rsm_status triangle_mask_task(void *user, int64_t chunk, int thread)
{
    (void)thread;
    classify_job *job = (classify_job *)user;
    int64_t t0 = chunk * CLASSIFY_CHUNK, t1 = t0 + CLASSIFY_CHUNK;
    if (t1 > (int64_t)job->scene->n_triangles) t1 = (int64_t)job->scene->n_triangles;
    const int nv = job->n_views;
    for (int64_t t = t0; t < t1; t++) {
        const uint32_t *vi = job->scene->triangles + 3 * t;
        const uint8_t *c0 = job->codes + (size_t)vi[0] * nv, *c1 = job->codes + (size_t)vi[1] * nv;
        const uint8_t *c2 = job->codes + (size_t)vi[2] * nv;
        unsigned m = 0;
        for (int v = 0; v < nv; v++)
            if ((c0[v] & c1[v] & c2[v]) == 0) m |= 1u << v;
        job->mask[t] = (uint8_t)m;
    }
    return RSM_OK;
}

rsm_status rsm_raster_classify(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *views,
                               int n_views, uint8_t *mask)
{
    classify_job job = {scene, views, n_views, NULL, mask};
    if (n_views <= 0 || scene->n_triangles == 0) {
        memset(mask, 0, scene->n_triangles);
        return RSM_OK;
    }
    if (n_views == 1) { /* its setup culls as well as the outcodes would (rsm_raster.h) */
        memset(mask, 1, scene->n_triangles);
        return RSM_OK;
    }
    job.codes = rsm_alloc(ctx, scene->n_vertices ? scene->n_vertices : 1, (size_t)n_views);
    if (!job.codes) return RSM_ERR_NOMEM;
    rsm_status st = rsm_parallel_for(
        ctx, ((int64_t)scene->n_vertices + CLASSIFY_CHUNK - 1) / CLASSIFY_CHUNK, vertex_codes_task, &job);
    if (st == RSM_OK)
        st = rsm_parallel_for(ctx, ((int64_t)scene->n_triangles + CLASSIFY_CHUNK - 1) / CLASSIFY_CHUNK,
                              triangle_mask_task, &job);
    rsm_free(ctx, job.codes);
    return st;
}

static inline int top_left(double dx, double dy) { return dy < 0.0 || (dy == 0.0 && dx < 0.0); }

/* What a sample's test and interpolation read of a triangle and a view, in locals: the stores
   of the loops below cannot then be taken for writes to it. */
typedef struct sample_consts {
    int ortho, tl0, tl1, tl2;
    int32_t t;
    float znear, zfar, inv_area, iw0, iw1, iw2, z0, z1, z2, c01, c11, c21, c02, c12, c22;
} sample_consts;

static inline sample_consts sample_consts_of(const tri_setup *s, const rsm_view *view,
                                             const int tl[3], float inv_area)
{
    return (sample_consts){view->ortho, tl[0], tl[1], tl[2], s->tri, view->znear, view->zfar,
                           inv_area, s->invw[0], s->invw[1], s->invw[2], s->depth[0],
                           s->depth[1], s->depth[2], s->bw[0][1], s->bw[1][1], s->bw[2][1],
                           s->bw[0][2], s->bw[1][2], s->bw[2][2]};
}

/* One sample with edge functions (w0, w1, w2): covered by the top-left rule and nearer than
   what *depth holds, it takes the triangle and (bary, a constant where it is called: else b1
   and b2 are not read and the weights not computed) its barycentrics; otherwise all stay. No
   branch, so the loops calling it vectorize (gcc -fopt-info-vec). */
static inline __attribute__((always_inline)) void cover_sample(const sample_consts k,
                                                               const int bary, float w0,
                                                               float w1, float w2, int32_t *tri,
                                                               float *depth, float *b1, float *b2)
{
    /* The top-left rule: a sample on an edge belongs to the triangle whose top or left edge it
       is. */
    const int covered = ((w0 > 0.0f) | ((w0 == 0.0f) & k.tl0)) &
                        ((w1 > 0.0f) | ((w1 == 0.0f) & k.tl1)) &
                        ((w2 > 0.0f) | ((w2 == 0.0f) & k.tl2));
    const float l0 = w0 * k.inv_area, l1 = w1 * k.inv_area, l2 = w2 * k.inv_area;
    /* Perspective: 1/depth is linear in screen space, the weights are made perspective-correct
       with it. Orthographic: depth itself is linear. */
    const float q0 = l0 * k.iw0, q1 = l1 * k.iw1, q2 = l2 * k.iw2;
    const float inv_sum = 1.0f / (q0 + q1 + q2);
    const float z = k.ortho ? l0 * k.z0 + l1 * k.z1 + l2 * k.z2 : inv_sum;
    const float c = k.ortho ? 1.0f : inv_sum;
    const float p0 = q0 * c, p1 = q1 * c, p2 = q2 * c;
    const int wins = covered & (z >= k.znear) & (z <= k.zfar) & (z < *depth);
    *depth = wins ? z : *depth;
    *tri = wins ? k.t : *tri;
    if (!bary) return;
    *b1 = wins ? p0 * k.c01 + p1 * k.c11 + p2 * k.c21 : *b1;
    *b2 = wins ? p0 * k.c02 + p1 * k.c12 + p2 * k.c22 : *b2;
}

/* cover_sample for a triangle whose material is alpha-tested (rsm_surface.h): a sample it
   would win keeps it only where its alpha there exceeds the threshold u, a uniform draw, so
   with probability alpha
   (Cycles' stochastic transparency), else the sample keeps what it holds and a surface behind
   may take it. The same coverage as cover_sample (it is called first), so an opaque part of
   the surface meets its neighbours without cracks. */
static void cover_sample_alpha(const sample_consts k, const rsm_scene *sc, float u, float w0,
                               float w1, float w2, int32_t *tri, float *depth, float *b1,
                               float *b2)
{
    int32_t t = *tri;
    float z = *depth, p1 = *b1, p2 = *b2;
    cover_sample(k, 1, w0, w1, w2, &t, &z, &p1, &p2);
    if (!(z < *depth) || !rsm_alpha_passes_u(sc, k.t, p1, p2, u)) return;
    *tri = t;
    *depth = z;
    *b1 = p1;
    *b2 = p2;
}

/* The alpha test's hash of pixel (x, y) of a view, for triangle t (the draw its stratified
   thresholds start from): independent per pixel, per triangle (stacked cards are tested apart)
   and per view seed. */
static inline uint32_t alpha_hash(const rsm_view *view, int x, int y, int32_t t)
{
    return rsm_hash3((uint32_t)x * 0x8da6b343u ^ (uint32_t)y * 0xd8163841u,
                     (uint32_t)t * 0x9E3779B9u,
                     view->seed * 0x85ebca6bu + RSM_ALPHA_PURPOSE);
}

/* The samples of pixels xs to xe - 1 of row y that an alpha-tested triangle covers: what
   cover_row_one (one sample per pixel) or cover_pixel (each pixel's spp) do, one sample at a
   time with its edge functions computed as they compute them, each through the alpha test. */
static void cover_row_alpha(const sample_consts *kp, const tri_setup *s, const rsm_view *view,
                            const rsm_scene *sc, int y, int xs, int xe, const double A[3],
                            const double BYC[3], const float a[3], const float b[3],
                            const double hi[3], int32_t *tri, float *depth, float *b1, float *b2)
{
    const sample_consts k = *kp;
    const int spp = view->spp;
    if (spp == 1) {
        const float ha0 = a[0] * 0.5f, ha1 = a[1] * 0.5f, ha2 = a[2] * 0.5f;
        const float hb0 = b[0] * 0.5f, hb1 = b[1] * 0.5f, hb2 = b[2] * 0.5f;
        for (int x = xs; x < xe; x++)
            cover_sample_alpha(k, sc, rsm_u01(alpha_hash(view, x, y, s->tri)),
                               (float)(A[0] * (double)x + BYC[0]) + ha0 + hb0,
                               (float)(A[1] * (double)x + BYC[1]) + ha1 + hb1,
                               (float)(A[2] * (double)x + BYC[2]) + ha2 + hb2, tri + x, depth + x,
                               b1 + x, b2 + x);
        return;
    }
    float ox[RSM_MAX_AA], oy[RSM_MAX_AA];
    for (int x = xs; x < xe; x++) {
        const double W0 = A[0] * (double)x + BYC[0], W1 = A[1] * (double)x + BYC[1];
        const double W2 = A[2] * (double)x + BYC[2];
        if (W0 + hi[0] < 0.0 || W1 + hi[1] < 0.0 || W2 + hi[2] < 0.0) continue;
        const float w0 = (float)W0, w1 = (float)W1, w2 = (float)W2;
        float u1, u2;
        rsm_view_pixel_shift(view, x, y, &u1, &u2);
        for (int j = 0; j < spp; j++) rsm_view_shifted_offset(view, j, u1, u2, &ox[j], &oy[j]);
        const int64_t e = (int64_t)x * spp;
        /* The pixel's thresholds are stratified: one uniform draw r per pixel and triangle,
           sample j's at frac(r + j phi) (the golden ratio's sequence, whose spp points split
           [0, 1) into gaps of at most three lengths). Where the alpha is even over the pixel,
           about alpha x spp of its samples pass, not a binomial count of them: the camera's
           noise at fractional alpha falls from sqrt(alpha (1 - alpha) / spp) to about 1 / spp
           of the contrast, and the mean is unchanged (each threshold is uniform). */
        const float r = rsm_u01(alpha_hash(view, x, y, s->tri));
        for (int j = 0; j < spp; j++) {
            const float g = r + (float)j * 0.618033989f;
            const float u = g - floorf(g);
            cover_sample_alpha(k, sc, u < 1.0f ? u : 0.0f, w0 + a[0] * ox[j] + b[0] * oy[j],
                               w1 + a[1] * ox[j] + b[1] * oy[j], w2 + a[2] * ox[j] + b[2] * oy[j],
                               tri + e + j, depth + e + j, b1 + e + j, b2 + e + j);
        }
    }
}

/* Draws the samples of pixel (x, y) that triangle s covers and is nearest at. The edge
   functions come in at the pixel's corner (computed in double from the triangle's setup, then
   rounded: near an edge they are small, so float keeps their fraction of a pixel) and are
   stepped to each sample in float; the AVX2 clone of band_task does 8 samples at a time.
   spp: the view's, passed in so that a call with a constant count (band_task's for 16) gets
   loops of known length, unrolled and without remainders. */
static inline __attribute__((always_inline)) void cover_pixel(
    const sample_consts k, const int spp, const float *ox, const float *oy, const float w[3],
    const float a[3], const float b[3], int32_t *restrict tri, float *restrict depth,
    float *restrict b1, float *restrict b2)
{
    const float w0c = w[0], w1c = w[1], w2c = w[2], a0 = a[0], a1 = a[1], a2 = a[2];
    const float bb0 = b[0], bb1 = b[1], bb2 = b[2];
    for (int j = 0; j < spp; j++)
        cover_sample(k, 1, w0c + a0 * ox[j] + bb0 * oy[j], w1c + a1 * ox[j] + bb1 * oy[j],
                     w2c + a2 * ox[j] + bb2 * oy[j], tri + j, depth + j, b1 + j, b2 + j);
}

/* The offsets of pixel (x, y)'s spp samples (spp > 1, the view's; a constant where the caller
   can, as for cover_pixel). */
static inline __attribute__((always_inline)) void pixel_offsets(const rsm_view *view, int x,
                                                                int y, const int spp,
                                                                float *ox, float *oy)
{
    float u1, u2;
    rsm_view_pixel_shift(view, x, y, &u1, &u2);
    for (int k = 0; k < spp; k++) rsm_view_shifted_offset(view, k, u1, u2, &ox[k], &oy[k]);
}

/* cover_pixel for a one-sample view (a shadow map, an RSM: the sample at each pixel's centre)
   over pixels xs to xe - 1 of a row at once: the loop runs along the row, so it vectorizes
   across pixels where cover_pixel's runs across a pixel's samples (of which there is one).
   Each pixel's edge functions are what band_task hands cover_pixel, computed the same way.
   bary 0 (a constant): b1 and b2 are NULL and no barycentrics are made. */
static inline __attribute__((always_inline)) void cover_row_one(
    const sample_consts k, const int bary, int xs, int xe, const double A[3], const double BYC[3],
    const float a[3], const float b[3], int32_t *restrict tri, float *restrict depth,
    float *restrict b1, float *restrict b2)
{
    const double A0 = A[0], A1 = A[1], A2 = A[2], C0 = BYC[0], C1 = BYC[1], C2 = BYC[2];
    /* The pixel's centre: half a pixel along each axis from its corner. */
    const float ha0 = a[0] * 0.5f, ha1 = a[1] * 0.5f, ha2 = a[2] * 0.5f;
    const float hb0 = b[0] * 0.5f, hb1 = b[1] * 0.5f, hb2 = b[2] * 0.5f;
    for (int x = xs; x < xe; x++)
        cover_sample(k, bary, (float)(A0 * (double)x + C0) + ha0 + hb0,
                     (float)(A1 * (double)x + C1) + ha1 + hb1,
                     (float)(A2 * (double)x + C2) + ha2 + hb2, tri + x, depth + x,
                     bary ? b1 + x : NULL, bary ? b2 + x : NULL);
}

/* Narrows [*xs, *xe) to the pixels x of a row where an edge's A x + c >= 0 may hold (c: the
   rest of its edge function on the row, and how far it rises across a pixel); 0 when none
   does. The bound is found in double and widened by a pixel each way against its rounding:
   the test per pixel still decides, this only spares the pixels of the triangle's box that
   lie wholly outside it (half the box, for a right triangle). */
static inline int row_span(double A, double c, int *xs, int *xe)
{
    if (A == 0.0) return c >= 0.0;
    const double at = -c / A; /* where A x + c = 0 */
    if (A > 0.0) {
        if (at > (double)*xe + 1.0) return 0;
        if (at > (double)*xs + 1.0) *xs = (int)floor(at) - 1;
    } else {
        if (at < (double)*xs - 1.0) return 0;
        if (at < (double)*xe - 2.0) *xe = (int)floor(at) + 2;
    }
    return *xs < *xe;
}

RSM_AVX2_CLONES
static rsm_status band_task(void *user, int64_t band, int thread)
{
    raster_job *job = (raster_job *)user;
    const rsm_view *view = job->view;
    rsm_vbuffer *vb = job->vb;
    const int W = view->width, spp = view->spp;
    const int yb0 = (int)band * BAND_ROWS;
    const int yb1 = yb0 + BAND_ROWS < view->height ? yb0 + BAND_ROWS : view->height;
    const int64_t e0 = (int64_t)yb0 * W * spp, e1 = (int64_t)yb1 * W * spp;
    /* The depth of entry e is depth[e - e0]: the kept plane, or this thread's scratch. */
    float *depth = vb->depth ? vb->depth + e0 : job->band_depth + (int64_t)thread * job->band_entries;
    /* The same for the barycentrics; a view that keeps none (a shadow map, one sample a
       pixel: rsm_raster_view_masked refuses others) computes them only for the alpha test,
       into scratch of its thread. */
    const int bary = vb->b1 != NULL;
    float *b1 = bary ? vb->b1 + e0 : job->band_bary + (int64_t)thread * 2 * job->band_entries;
    float *b2 = bary ? vb->b2 + e0 : b1 + job->band_entries;
    /* The barycentrics are not cleared: a sample's are written with its triangle, and read
       only where it has one (rsm_vbuffer). */
    for (int64_t e = e0; e < e1; e++) {
        vb->tri[e] = -1;
        depth[e - e0] = FLT_MAX;
    }
    float ox[RSM_MAX_AA], oy[RSM_MAX_AA];
    if (spp <= 1) rsm_view_shifted_offset(view, 0, 0.0f, 0.0f, &ox[0], &oy[0]); /* the centre */
    int poll_in = 1; /* polls at the first row, then every POLL_ROWS */
    for (int64_t li = job->band_start[band]; li < job->band_start[band + 1]; li++) {
        const tri_setup *s = &job->setups[job->band_list[li]];
        const double ax = s->px[0], ay = s->py[0], bx = s->px[1], by = s->py[1];
        const double cx = s->px[2], cy = s->py[2];
        const double area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
        const float inv_area = (float)(1.0 / area);
        const int tl[3] = {top_left(cx - bx, cy - by),  /* edge b->c, weight of a */
                           top_left(ax - cx, ay - cy),  /* edge c->a, weight of b */
                           top_left(bx - ax, by - ay)}; /* edge a->b, weight of c */
        const int y0 = s->y0 > yb0 ? s->y0 : yb0, y1 = s->y1 < yb1 ? s->y1 : yb1;
        /* An alpha-tested material's samples go through its test (an opaque one's never). */
        const int alpha = rsm_material_alpha_tested(job->scene, (size_t)job->scene->tri_material[s->tri]);
        /* Edge functions as planes over the screen, w_i = A_i x + B_i y + C_i (w0: edge b->c,
           the weight of a; w1: c->a; w2: a->b), stepped by A_i from pixel to pixel. */
        const double A0 = -(cy - by), B0 = cx - bx, C0 = (cy - by) * bx - (cx - bx) * by;
        const double A1 = -(ay - cy), B1 = ax - cx, C1 = (ay - cy) * cx - (ax - cx) * cy;
        const double A2 = -(by - ay), B2 = bx - ax, C2 = (by - ay) * ax - (bx - ax) * ay;
        const float a[3] = {(float)A0, (float)A1, (float)A2}, b[3] = {(float)B0, (float)B1, (float)B2};
        /* How far each can rise across a pixel from its corner. */
        const double hi0 = maxd(A0, 0.0) + maxd(B0, 0.0), hi1 = maxd(A1, 0.0) + maxd(B1, 0.0);
        const double hi2 = maxd(A2, 0.0) + maxd(B2, 0.0);
        /* What each sample's test reads of the triangle, made once for all its samples. */
        const sample_consts k = sample_consts_of(s, view, tl, inv_area);
        for (int y = y0; y < y1; y++) {
            /* A cancel is seen within POLL_ROWS rows of triangles: a dense mesh's triangles
               span a row or two each, and a poll per row cost more than their setup. */
            if (--poll_in == 0) {
                poll_in = POLL_ROWS;
                if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
            }
            const double Y = (double)y;
            int xs = s->x0, xe = s->x1;
            if (!row_span(A0, B0 * Y + C0 + hi0, &xs, &xe) || !row_span(A1, B1 * Y + C1 + hi1, &xs, &xe) ||
                !row_span(A2, B2 * Y + C2 + hi2, &xs, &xe))
                continue;
            if (alpha) {
                const double A[3] = {A0, A1, A2}, BYC[3] = {B0 * Y + C0, B1 * Y + C1, B2 * Y + C2};
                const double hi[3] = {hi0, hi1, hi2};
                const int64_t e = (int64_t)y * W * spp;
                cover_row_alpha(&k, s, view, job->scene, y, xs, xe, A, BYC, a, b, hi,
                                vb->tri + e, depth + (e - e0), b1 + (e - e0), b2 + (e - e0));
                continue;
            }
            if (spp == 1) {
                const double A[3] = {A0, A1, A2}, BYC[3] = {B0 * Y + C0, B1 * Y + C1, B2 * Y + C2};
                const int64_t e = (int64_t)y * W;
                if (bary)
                    cover_row_one(k, 1, xs, xe, A, BYC, a, b, vb->tri + e, depth + (e - e0),
                                  b1 + (e - e0), b2 + (e - e0));
                else
                    cover_row_one(k, 0, xs, xe, A, BYC, a, b, vb->tri + e, depth + (e - e0),
                                  NULL, NULL);
                continue;
            }
            double W0 = A0 * (double)xs + B0 * Y + C0;
            double W1 = A1 * (double)xs + B1 * Y + C1;
            double W2 = A2 * (double)xs + B2 * Y + C2;
            for (int x = xs; x < xe; x++, W0 += A0, W1 += A1, W2 += A2) {
                /* A pixel wholly outside one edge holds no sample of the triangle. */
                if (W0 + hi0 < 0.0 || W1 + hi1 < 0.0 || W2 + hi2 < 0.0) continue;
                const float w[3] = {(float)W0, (float)W1, (float)W2};
                const int64_t e = ((int64_t)y * W + x) * spp;
                if (spp == 16) { /* the default anti-aliasing: its loops unrolled */
                    pixel_offsets(view, x, y, 16, ox, oy);
                    cover_pixel(k, 16, ox, oy, w, a, b, vb->tri + e,
                                depth + (e - e0), vb->b1 + e, vb->b2 + e);
                } else {
                    pixel_offsets(view, x, y, spp, ox, oy);
                    cover_pixel(k, spp, ox, oy, w, a, b, vb->tri + e,
                                depth + (e - e0), vb->b1 + e, vb->b2 + e);
                }
            }
        }
    }
    return RSM_OK;
}

rsm_status rsm_raster_view(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *view,
                           rsm_vbuffer *vb, int64_t *triangles_drawn)
{
    return rsm_raster_view_masked(ctx, scene, view, vb, triangles_drawn, NULL, 0);
}

rsm_status rsm_raster_view_masked(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *view,
                                  rsm_vbuffer *vb, int64_t *triangles_drawn, const uint8_t *mask,
                                  uint8_t bit)
{
    raster_job job;
    memset(&job, 0, sizeof job);
    job.ctx = ctx;
    job.scene = scene;
    job.view = view;
    job.vb = vb;
    job.mask = mask;
    job.bit = bit;
    job.n_bands = (view->height + BAND_ROWS - 1) / BAND_ROWS;
    const int64_t n_chunks = ((int64_t)scene->n_triangles + SETUP_CHUNK - 1) / SETUP_CHUNK;
    rsm_status st = RSM_OK;
    if (!vb->b1 != !vb->b2 || (!vb->b1 && view->spp != 1))
        return rsm_fail(ctx, RSM_ERR_INVALID, "raster: barycentrics dropped for a view of more "
                                              "than one sample a pixel");

    /* Where each chunk's setups go: only the triangles the mask lets through get slots. */
    job.chunk_first = rsm_alloc(ctx, (size_t)n_chunks + 1, sizeof(int64_t));
    job.chunk_setups = rsm_alloc(ctx, (size_t)n_chunks + 1, sizeof(int32_t));
    job.chunk_drawn = rsm_alloc(ctx, (size_t)n_chunks + 1, sizeof(int32_t));
    if (!job.chunk_first || !job.chunk_setups || !job.chunk_drawn) { st = RSM_ERR_NOMEM; goto done; }
    int64_t n_drawn = 0;
    for (int64_t c = 0; c < n_chunks; c++) {
        job.chunk_first[c] = n_drawn;
        const int64_t t0 = c * SETUP_CHUNK;
        const int64_t t1 = t0 + SETUP_CHUNK < (int64_t)scene->n_triangles ? t0 + SETUP_CHUNK
                                                                         : (int64_t)scene->n_triangles;
        if (!mask) {
            n_drawn += t1 - t0;
            continue;
        }
        for (int64_t t = t0; t < t1; t++) n_drawn += (mask[t] & bit) != 0;
    }
    job.chunk_first[n_chunks] = n_drawn;
    const int64_t n_setups = n_drawn * MAX_CLIPPED;
    job.setups = rsm_alloc(ctx, (size_t)(n_setups ? n_setups : 1), sizeof(tri_setup));
    job.band_start = rsm_calloc(ctx, (size_t)job.n_bands + 1, sizeof(int64_t));
    if (!job.setups || !job.band_start) { st = RSM_ERR_NOMEM; goto done; }
    /* The planes a view does not keep: a band per thread (a thread's index is below both the
       thread count and the number of bands). */
    const int slots = ctx->threads < job.n_bands ? ctx->threads : job.n_bands;
    job.band_entries = (int64_t)BAND_ROWS * view->width * view->spp;
    if (!vb->depth) {
        job.band_depth = rsm_alloc(ctx, (size_t)slots * (size_t)job.band_entries, sizeof(float));
        if (!job.band_depth) { st = RSM_ERR_NOMEM; goto done; }
    }
    if (!vb->b1) { /* zeroed once: a sample the alpha test refuses reads what it held */
        job.band_bary = rsm_calloc(ctx, (size_t)slots * 2 * (size_t)job.band_entries, sizeof(float));
        if (!job.band_bary) { st = RSM_ERR_NOMEM; goto done; }
    }

    st = rsm_parallel_for(ctx, n_chunks, setup_task, &job);
    if (st != RSM_OK) goto done;

    /* Bin the setups into row bands, in triangle order (a counting sort keeps it stable). */
    int64_t drawn = 0;
    for (int64_t c = 0; c < n_chunks; c++) {
        drawn += job.chunk_drawn[c];
        const int64_t i0 = MAX_CLIPPED * job.chunk_first[c], i1 = i0 + job.chunk_setups[c];
        for (int64_t i = i0; i < i1; i++) {
            const tri_setup *s = &job.setups[i];
            for (int b = s->y0 / BAND_ROWS; b <= (s->y1 - 1) / BAND_ROWS; b++) job.band_start[b + 1]++;
        }
    }
    for (int b = 0; b < job.n_bands; b++) job.band_start[b + 1] += job.band_start[b];
    const int64_t n_refs = job.band_start[job.n_bands];
    job.band_list = rsm_alloc(ctx, (size_t)(n_refs ? n_refs : 1), sizeof(int32_t));
    int64_t *fill = rsm_alloc(ctx, (size_t)job.n_bands, sizeof(int64_t));
    if (!job.band_list || !fill) { rsm_free(ctx, fill); st = RSM_ERR_NOMEM; goto done; }
    memcpy(fill, job.band_start, sizeof(int64_t) * (size_t)job.n_bands);
    for (int64_t c = 0; c < n_chunks; c++) {
        const int64_t i0 = MAX_CLIPPED * job.chunk_first[c], i1 = i0 + job.chunk_setups[c];
        for (int64_t i = i0; i < i1; i++) {
            const tri_setup *s = &job.setups[i];
            for (int b = s->y0 / BAND_ROWS; b <= (s->y1 - 1) / BAND_ROWS; b++)
                job.band_list[fill[b]++] = (int32_t)i;
        }
    }
    rsm_free(ctx, fill);
    if (triangles_drawn) *triangles_drawn = drawn;

    st = rsm_parallel_for(ctx, job.n_bands, band_task, &job);
done:
    rsm_free(ctx, job.setups);
    rsm_free(ctx, job.band_depth);
    rsm_free(ctx, job.band_bary);
    rsm_free(ctx, job.band_start);
    rsm_free(ctx, job.band_list);
    rsm_free(ctx, job.chunk_first);
    rsm_free(ctx, job.chunk_setups);
    rsm_free(ctx, job.chunk_drawn);
    return st;
}

