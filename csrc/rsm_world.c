/* rsm_world.c: the world's light on the camera's surfaces, at the grid's nodes (see rsm_world.h). */
#include "rsm_world.h"

#include <float.h>
#include <string.h>

/* The golden ratio's fractional part: consecutive lattice points fall in the largest gap. */
#define FIBONACCI_STEP 0.61803398874989485f

/* Rays traced together (a stack buffer); an evaluation with more samples takes several runs. */
enum { WORLD_RUN = 256 };

v3 rsm_world_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int64_t *rays)
{
    /* A frame about the shading normal; the lattice is rotated and shifted per point. */
    const frame3 f = frame_looking(v3_make(0, 0, 0), v3_neg(n), v3_make(0, 0, 1));
    const float shift_r = rsm_u01(rsm_hash(hash)), shift_phi = rsm_u01(rsm_hash(hash ^ 0x68e31da4u));
    const int N = w->samples;
    rsm_segment seg[WORLD_RUN];
    unsigned char occluded[WORLD_RUN];
    int unblocked = 0;
    int64_t traced = 0;
    for (int i0 = 0; i0 < N; i0 += WORLD_RUN) {
        const int m = N - i0 < WORLD_RUN ? N - i0 : WORLD_RUN;
        int n_seg = 0;
        for (int j = 0; j < m; j++) {
            const int i = i0 + j;
            /* Cosine-weighted: uniform on the unit disk, lifted onto the hemisphere. */
            float u = ((float)i + shift_r) / (float)N;
            float v = (float)i * FIBONACCI_STEP + shift_phi;
            v -= floorf(v);
            const float r = sqrtf(u), phi = 2.0f * RSM_PI * v;
            const v3 local = v3_make(r * cosf(phi), r * sinf(phi), sqrtf(fmaxf(0.0f, 1.0f - u)));
            const v3 dir = v3_normalize_or(
                v3_add(v3_add(v3_mul(f.x, local.x), v3_mul(f.y, local.y)), v3_mul(f.z, local.z)), n);
            if (v3_dot(dir, ng) <= 0.0f) continue; /* into the surface itself */
            seg[n_seg++] = rsm_rays_toward(w->rays, p, ng, dir, FLT_MAX);
        }
        rsm_rays_occluded(w->rays, n_seg, seg, 0, occluded);
        for (int j = 0; j < n_seg; j++) unblocked += !occluded[j];
        traced += n_seg;
    }
    *rays += traced;
    return v3_mul(w->radiance, RSM_PI * (float)unblocked / (float)N);
}

typedef struct world_job {
    rsm_ctx *ctx;
    const rsm_camera_surfaces *cam;
    const rsm_world_light *w;
    uint32_t seed;
    rsm_coarse *c;
} world_job;

static rsm_status world_row_task(void *user, int64_t gy, int thread)
{
    world_job *job = (world_job *)user;
    rsm_coarse *c = job->c;
    const rsm_view *view = job->cam->view;
    int64_t rays = 0;
    for (int gx = 0; gx < c->gw; gx++) {
        if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
        const size_t node = (size_t)gy * c->gw + gx;
        const int x = c->xs[gx], y = c->ys[gy];
        const int64_t e = ((int64_t)y * view->width + x) * view->spp;
        memset(c->E + 3 * node, 0, 3 * sizeof(float));
        memset(c->p + 3 * node, 0, 3 * sizeof(float));
        memset(c->n + 3 * node, 0, 3 * sizeof(float));
        c->depth[node] = 0.0f;
        c->valid[node] = 0;
        const int32_t tri = job->cam->vb->tri[e];
        if (tri < 0) continue;
        const rsm_surface s = rsm_surface_at(job->cam->scene, view, tri, job->cam->vb->b1[e],
                                             job->cam->vb->b2[e]);
        const v3 E = rsm_world_irradiance(job->w, s.p, s.n, s.ng,
                                          rsm_pixel_hash(job->seed, x, y, 0, RSM_WORLD_PURPOSE_NODE),
                                          &rays);
        c->E[3 * node] = E.x; c->E[3 * node + 1] = E.y; c->E[3 * node + 2] = E.z;
        c->p[3 * node] = s.p.x; c->p[3 * node + 1] = s.p.y; c->p[3 * node + 2] = s.p.z;
        c->n[3 * node] = s.n.x; c->n[3 * node + 1] = s.n.y; c->n[3 * node + 2] = s.n.z;
        c->depth[node] = rsm_view_depth(view, s.p);
        c->valid[node] = 1;
    }
    c->row_rays[gy] = rays;
    return RSM_OK;
}

rsm_status rsm_world_grid_build(rsm_ctx *ctx, const rsm_camera_surfaces *cam,
                                const rsm_world_light *w, int step, uint32_t seed, rsm_coarse *c)
{
    rsm_status st = rsm_coarse_nodes(ctx, cam->view->width, cam->view->height, step, c);
    if (st != RSM_OK) return st;
    const size_t n = (size_t)c->gw * c->gh;
    c->E = rsm_alloc(ctx, n * 3, sizeof(float));
    c->depth = rsm_alloc(ctx, n, sizeof(float));
    c->p = rsm_alloc(ctx, n * 3, sizeof(float));
    c->n = rsm_alloc(ctx, n * 3, sizeof(float));
    c->valid = rsm_alloc(ctx, n, 1);
    c->row_rays = rsm_calloc(ctx, (size_t)c->gh, sizeof(int64_t));
    if (!c->E || !c->depth || !c->p || !c->n || !c->valid || !c->row_rays) return RSM_ERR_NOMEM;
    world_job job = {ctx, cam, w, seed, c};
    return rsm_parallel_for(ctx, c->gh, world_row_task, &job);
}
