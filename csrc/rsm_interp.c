/* rsm_interp.c: the coarse gather grid and the agreement test that decides where to reuse it. */
#include "rsm_interp.h"

#include <float.h>
#include <string.h>

float rsm_pixel_world(const rsm_view *view, float depth)
{
    float plane = (view->r - view->l) / (float)view->width;
    return view->ortho ? plane : plane * depth;
}

uint32_t rsm_pixel_hash(uint32_t seed, int x, int y, int k, uint32_t purpose)
{
    return rsm_hash3((uint32_t)x * 0x8da6b343u ^ (uint32_t)y * 0xd8163841u,
                     (uint32_t)k ^ (purpose << 24), seed * 0x9E3779B9u + purpose);
}

typedef struct coarse_job {
    rsm_ctx *ctx;
    const rsm_camera_surfaces *cam;
    const rsm_rsm *const *rsm;
    int n_rsm;
    const rsm_gather_params *params;
    uint32_t seed;
    rsm_gather_scratch *scratch; /* one per thread */
    rsm_coarse *c;
} coarse_job;

enum { PURPOSE_GATHER = 3 };

static rsm_status coarse_row_task(void *user, int64_t gy, int thread)
{
    coarse_job *job = (coarse_job *)user;
    rsm_coarse *c = job->c;
    const rsm_view *view = job->cam->view;
    int64_t evals = 0, rays = 0;
    for (int gx = 0; gx < c->gw; gx++) {
        if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
        const size_t node = (size_t)gy * c->gw + gx;
        const int x = c->xs[gx], y = c->ys[gy];
        /* The node takes the surface of its pixel's first sample. */
        const int64_t e = ((int64_t)y * view->width + x) * view->spp;
        c->valid[node] = 0;
        c->depth[node] = 0.0f;
        c->var[node] = 0.0f;
        for (int k = 0; k < 3; k++)
            c->E_raw[3 * node + k] = c->p[3 * node + k] = c->n[3 * node + k] = 0.0f;
        int32_t tri = job->cam->vb->tri[e];
        if (tri < 0) continue;
        rsm_surface s = rsm_surface_at(job->cam->scene, view, tri, job->cam->vb->b1[e],
                                       job->cam->vb->b2[e]);
        v3 E = rsm_gather(job->rsm, job->n_rsm, job->params, s.p, s.n,
                          rsm_pixel_hash(job->seed, x, y, 0, PURPOSE_GATHER),
                          job->scratch ? &job->scratch[thread] : NULL, &evals, &rays,
                          &c->var[node]);
        c->E_raw[3 * node] = E.x; c->E_raw[3 * node + 1] = E.y; c->E_raw[3 * node + 2] = E.z;
        c->depth[node] = rsm_view_depth(view, s.p);
        c->p[3 * node] = s.p.x; c->p[3 * node + 1] = s.p.y; c->p[3 * node + 2] = s.p.z;
        c->n[3 * node] = s.n.x; c->n[3 * node + 1] = s.n.y; c->n[3 * node + 2] = s.n.z;
        c->valid[node] = 1;
    }
    c->row_evals[gy] = evals;
    c->row_rays[gy] = rays;
    return RSM_OK;
}

/* Node surfaces agree with a pixel's when their normals are within ~25 degrees. */
#define NODE_COS_MIN 0.9f

/* A small bilateral filter over the coarse grid (rsm.md: the per-pixel rotation trades banding
   for noise that such a filter takes): each node averages the 5 x 5 nodes around it whose
   surfaces agree with its own (normals within ~25 degrees, on its plane within the node
   spacing), weighted by a Gaussian of their distance in nodes. */
enum { FILTER_RADIUS = 2 };
/* How many standard deviations of two nodes' noise a difference between them may be before the
   filter stops averaging them (the variances are upper bounds, see rsm_gather). */
#define FILTER_NOISE_SIGMAS 1.5f

static rsm_status filter_row_task(void *user, int64_t gy, int thread)
{
    (void)thread;
    coarse_job *job = (coarse_job *)user;
    rsm_coarse *c = job->c;
    static const float gauss[FILTER_RADIUS + 1] = {1.0f, 0.6065307f, 0.1353353f}; /* e^(-d^2/2) */
    for (int gx = 0; gx < c->gw; gx++) {
        const size_t i = (size_t)gy * c->gw + gx;
        for (int k = 0; k < 3; k++) c->E[3 * i + k] = c->E_raw[3 * i + k];
        if (!c->valid[i]) continue;
        const v3 p = v3_load(c->p + 3 * i), n = v3_load(c->n + 3 * i);
        const float tol = (float)c->step * rsm_pixel_world(job->cam->view, c->depth[i]);
        const float lum_i = c->E_raw[3 * i] + c->E_raw[3 * i + 1] + c->E_raw[3 * i + 2];
        v3 sum = v3_make(0, 0, 0);
        float wsum = 0.0f;
        for (int dy = -FILTER_RADIUS; dy <= FILTER_RADIUS; dy++) {
            const int y = (int)gy + dy;
            if (y < 0 || y >= c->gh) continue;
            for (int dx = -FILTER_RADIUS; dx <= FILTER_RADIUS; dx++) {
                const int x = gx + dx;
                if (x < 0 || x >= c->gw) continue;
                const size_t j = (size_t)y * c->gw + x;
                if (!c->valid[j]) continue;
                if (!rsm_surfaces_agree(p, n, v3_load(c->p + 3 * j), v3_load(c->n + 3 * j), NODE_COS_MIN, tol))
                    continue;
                /* Range weight: a difference the two nodes' noise explains is averaged
                   away; one well beyond it is a real change of the light (a corner, a
                   contact) and is kept. */
                const float lum_j = c->E_raw[3 * j] + c->E_raw[3 * j + 1] + c->E_raw[3 * j + 2];
                const float diff = lum_i - lum_j;
                const float noise = FILTER_NOISE_SIGMAS * FILTER_NOISE_SIGMAS * (c->var[i] + c->var[j]) +
                                    1e-30f;
                const float range = diff * diff < 16.0f * noise ? expf(-0.5f * diff * diff / noise) : 0.0f;
                const float w = gauss[dx < 0 ? -dx : dx] * gauss[dy < 0 ? -dy : dy] * range;
                sum = v3_madd(sum, v3_load(c->E_raw + 3 * j), w);
                wsum += w;
            }
        }
        if (wsum > 0.0f) {
            const v3 E = v3_mul(sum, 1.0f / wsum);
            c->E[3 * i] = E.x; c->E[3 * i + 1] = E.y; c->E[3 * i + 2] = E.z;
        }
    }
    return RSM_OK;
}

rsm_status rsm_coarse_nodes(rsm_ctx *ctx, int W, int H, int step, rsm_coarse *c)
{
    memset(c, 0, sizeof *c);
    c->step = step;
    /* Nodes every `step` pixels, and one on the last row and column so every pixel is inside. */
    c->gw = (W - 1 + step - 1) / step + 1;
    c->gh = (H - 1 + step - 1) / step + 1;
    c->xs = rsm_alloc(ctx, (size_t)c->gw, sizeof(int));
    c->ys = rsm_alloc(ctx, (size_t)c->gh, sizeof(int));
    if (!c->xs || !c->ys) return RSM_ERR_NOMEM;
    for (int i = 0; i < c->gw; i++) c->xs[i] = i * step < W - 1 ? i * step : W - 1;
    for (int i = 0; i < c->gh; i++) c->ys[i] = i * step < H - 1 ? i * step : H - 1;
    return RSM_OK;
}

rsm_status rsm_coarse_build(rsm_ctx *ctx, const rsm_camera_surfaces *cam, const rsm_rsm *const *rsm,
                            int n_rsm, const rsm_gather_params *params, int step, uint32_t seed,
                            rsm_gather_scratch *scratch, rsm_coarse *c)
{
    rsm_status st = rsm_coarse_nodes(ctx, cam->view->width, cam->view->height, step, c);
    if (st != RSM_OK) return st;
    const size_t n = (size_t)c->gw * c->gh;
    c->E = rsm_alloc(ctx, n * 3, sizeof(float));
    c->E_raw = rsm_alloc(ctx, n * 3, sizeof(float));
    c->var = rsm_alloc(ctx, n, sizeof(float));
    c->depth = rsm_alloc(ctx, n, sizeof(float));
    c->p = rsm_alloc(ctx, n * 3, sizeof(float));
    c->n = rsm_alloc(ctx, n * 3, sizeof(float));
    c->valid = rsm_alloc(ctx, n, 1);
    c->row_evals = rsm_calloc(ctx, (size_t)c->gh, sizeof(int64_t));
    c->row_rays = rsm_calloc(ctx, (size_t)c->gh, sizeof(int64_t));
    if (!c->E || !c->E_raw || !c->var || !c->depth || !c->p || !c->n || !c->valid ||
        !c->row_evals || !c->row_rays)
        return RSM_ERR_NOMEM;
    coarse_job job = {ctx, cam, rsm, n_rsm, params, seed, scratch, c};
    st = rsm_parallel_for(ctx, c->gh, coarse_row_task, &job);
    if (st != RSM_OK) return st;
    return rsm_parallel_for(ctx, c->gh, filter_row_task, &job);
}

void rsm_coarse_free(rsm_ctx *ctx, rsm_coarse *c)
{
    rsm_free(ctx, c->xs);
    rsm_free(ctx, c->ys);
    rsm_free(ctx, c->E);
    rsm_free(ctx, c->E_raw);
    rsm_free(ctx, c->var);
    rsm_free(ctx, c->depth);
    rsm_free(ctx, c->p);
    rsm_free(ctx, c->n);
    rsm_free(ctx, c->valid);
    rsm_free(ctx, c->row_evals);
    rsm_free(ctx, c->row_rays);
    memset(c, 0, sizeof *c);
}

int64_t rsm_coarse_evals(const rsm_coarse *c)
{
    int64_t s = 0;
    for (int i = 0; i < c->gh; i++) s += c->row_evals[i];
    return s;
}

int64_t rsm_coarse_rays(const rsm_coarse *c)
{
    int64_t s = 0;
    for (int i = 0; i < c->gh; i++) s += c->row_rays[i];
    return s;
}

/* Where the nodes around a pixel differ by more than this factor, and by more than this many
   standard deviations of their noise, the pixel is gathered, not interpolated. */
#define NODE_CONTRAST 1.5f
#define NODE_CONTRAST_SIGMAS 2.0f

/* Node index gi below continuous coordinate `pos` and the weight of node gi + 1. */
static void locate(const int *coords, int count, int step, float pos, int *gi, float *frac)
{
    int i = (int)floorf((pos - 0.5f) / (float)step);
    i = clampi(i, 0, count > 1 ? count - 2 : 0);
    *gi = i;
    if (count < 2) { *frac = 0.0f; return; }
    float a = (float)coords[i] + 0.5f, b = (float)coords[i + 1] + 0.5f;
    *frac = clampf((pos - a) / (b - a), 0.0f, 1.0f);
}

int rsm_coarse_lookup(const rsm_coarse *c, const rsm_view *view, float px, float py, v3 p, v3 n,
                      float depth, int min_agree, v3 *E)
{
    int gx, gy;
    float fx, fy;
    locate(c->xs, c->gw, c->step, px, &gx, &fx);
    locate(c->ys, c->gh, c->step, py, &gy, &fy);
    const int gx1 = c->gw > 1 ? gx + 1 : gx, gy1 = c->gh > 1 ? gy + 1 : gy;
    const int nodes[4] = {gy * c->gw + gx, gy * c->gw + gx1, gy1 * c->gw + gx, gy1 * c->gw + gx1};
    const float w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
    const float plane_tol = 0.5f * (float)c->step * rsm_pixel_world(view, depth);
    float wsum = 0.0f;
    int agree = 0;
    v3 sum = v3_make(0, 0, 0);
    float lo = FLT_MAX, hi = 0.0f, var_lo = 0.0f, var_hi = 0.0f;
    for (int i = 0; i < 4; i++) {
        const int j = nodes[i];
        if (!c->valid[j]) continue;
        if (!rsm_surfaces_agree(p, n, v3_load(c->p + 3 * j), v3_load(c->n + 3 * j), NODE_COS_MIN,
                                plane_tol))
            continue;
        agree++;
        wsum += w[i];
        sum = v3_madd(sum, v3_load(c->E + 3 * j), w[i]);
        const float lum = c->E[3 * j] + c->E[3 * j + 1] + c->E[3 * j + 2];
        if (lum < lo) { lo = lum; var_lo = c->var ? c->var[j] : 0.0f; }
        if (lum > hi) { hi = lum; var_hi = c->var ? c->var[j] : 0.0f; }
    }
    if (agree < min_agree || !(wsum > 1e-6f)) return 0;
    /* Light that changes by more than a factor NODE_CONTRAST across the cell, and by more than
       the nodes' noise explains, changes faster than the grid can follow (a contact line, the
       edge of a lit patch's bounce): gathered in full. */
    const float beyond = hi - lo;
    if (c->var && hi > NODE_CONTRAST * lo &&
        beyond * beyond > NODE_CONTRAST_SIGMAS * NODE_CONTRAST_SIGMAS * (var_lo + var_hi))
        return 0;
    *E = v3_mul(sum, 1.0f / wsum);
    return 1;
}

enum { LAZY_EMPTY = 0, LAZY_BUSY = 1, LAZY_READY = 2 };

rsm_status rsm_coarse_plain(rsm_ctx *ctx, int W, int H, int step, rsm_coarse *c)
{
    rsm_status st = rsm_coarse_nodes(ctx, W, H, step, c);
    if (st != RSM_OK) return st;
    const size_t n = (size_t)c->gw * c->gh;
    c->E = rsm_alloc(ctx, n * 3, sizeof(float));
    c->depth = rsm_alloc(ctx, n, sizeof(float));
    c->p = rsm_alloc(ctx, n * 3, sizeof(float));
    c->n = rsm_alloc(ctx, n * 3, sizeof(float));
    c->valid = rsm_alloc(ctx, n, 1);
    return c->E && c->depth && c->p && c->n && c->valid ? RSM_OK : RSM_ERR_NOMEM;
}

rsm_status rsm_lazy_grid_alloc(rsm_ctx *ctx, int W, int H, int step, rsm_lazy_grid *g)
{
    g->state = NULL;
    rsm_coarse *c = &g->c;
    rsm_status st = rsm_coarse_plain(ctx, W, H, step, c);
    if (st != RSM_OK) return st;
    const size_t n = (size_t)c->gw * c->gh;
    g->state = rsm_alloc(ctx, n, sizeof(atomic_uchar));
    if (!g->state) return RSM_ERR_NOMEM;
    for (size_t i = 0; i < n; i++) atomic_init(&g->state[i], LAZY_EMPTY);
    return RSM_OK;
}

void rsm_lazy_grid_free(rsm_ctx *ctx, rsm_lazy_grid *g)
{
    rsm_coarse_free(ctx, &g->c);
    rsm_free(ctx, (void *)g->state);
    g->state = NULL;
}

/* Node j (at node column gx, row gy) evaluated, by this thread if no other has begun it, else
   once the one that has is done. The one that claims it writes it and only then marks it
   ready (release); a reader sees it ready (acquire) before reading it. */
static void lazy_node(rsm_lazy_grid *g, const rsm_view *view, int gx, int gy, rsm_node_fn node,
                      void *user, int thread, int64_t *evals, int64_t *rays)
{
    rsm_coarse *c = &g->c;
    const size_t j = (size_t)gy * c->gw + gx;
    unsigned char s = atomic_load_explicit(&g->state[j], memory_order_acquire);
    if (s == LAZY_READY) return;
    unsigned char expect = LAZY_EMPTY;
    if (s == LAZY_EMPTY &&
        atomic_compare_exchange_strong_explicit(&g->state[j], &expect, LAZY_BUSY,
                                                memory_order_acq_rel, memory_order_acquire)) {
        v3 p = v3_make(0, 0, 0), n = v3_make(0, 0, 0), E = v3_make(0, 0, 0);
        const int hit = node(user, c->xs[gx], c->ys[gy], thread, &p, &n, &E, evals, rays);
        c->valid[j] = (unsigned char)(hit != 0);
        c->depth[j] = hit ? rsm_view_depth(view, p) : 0.0f;
        c->E[3 * j] = E.x; c->E[3 * j + 1] = E.y; c->E[3 * j + 2] = E.z;
        c->p[3 * j] = p.x; c->p[3 * j + 1] = p.y; c->p[3 * j + 2] = p.z;
        c->n[3 * j] = n.x; c->n[3 * j + 1] = n.y; c->n[3 * j + 2] = n.z;
        atomic_store_explicit(&g->state[j], LAZY_READY, memory_order_release);
        return;
    }
    /* Another thread is evaluating it (one gather): wait for it. */
    while (atomic_load_explicit(&g->state[j], memory_order_acquire) != LAZY_READY) {
    }
}

int rsm_lazy_lookup(rsm_lazy_grid *g, const rsm_view *view, float px, float py, v3 p, v3 n,
                    float depth, int min_agree, rsm_node_fn node, void *user, int thread,
                    int64_t *evals, int64_t *rays, v3 *E)
{
    const rsm_coarse *c = &g->c;
    int gx, gy;
    float fx, fy;
    locate(c->xs, c->gw, c->step, px, &gx, &fx);
    locate(c->ys, c->gh, c->step, py, &gy, &fy);
    const int gx1 = c->gw > 1 ? gx + 1 : gx, gy1 = c->gh > 1 ? gy + 1 : gy;
    lazy_node(g, view, gx, gy, node, user, thread, evals, rays);
    lazy_node(g, view, gx1, gy, node, user, thread, evals, rays);
    lazy_node(g, view, gx, gy1, node, user, thread, evals, rays);
    lazy_node(g, view, gx1, gy1, node, user, thread, evals, rays);
    return rsm_coarse_lookup(c, view, px, py, p, n, depth, min_agree, E);
}
