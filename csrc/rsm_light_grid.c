/* rsm_light_grid.c: a light's irradiance at the coarse grid's nodes (see rsm_light_grid.h). */
#include "rsm_light_grid.h"

#include <string.h>

typedef struct grid_job {
    rsm_ctx *ctx;
    const rsm_camera_surfaces *cam;
    rsm_grid_irradiance_fn fn;
    const void *user;
    uint32_t purpose;
    uint32_t seed;
    rsm_coarse *c;
} grid_job;

static rsm_status grid_row_task(void *user, int64_t gy, int thread)
{
    grid_job *job = (grid_job *)user;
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
        const v3 E = job->fn(job->user, &s, tri, rsm_pixel_hash(job->seed, x, y, 0, job->purpose),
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

rsm_status rsm_light_grid_build(rsm_ctx *ctx, const rsm_camera_surfaces *cam,
                                rsm_grid_irradiance_fn fn, const void *user, uint32_t purpose,
                                int step, uint32_t seed, rsm_coarse *c)
{
    rsm_status st = rsm_coarse_plain(ctx, cam->view->width, cam->view->height, step, c);
    if (st != RSM_OK) return st;
    c->row_rays = rsm_calloc(ctx, (size_t)c->gh, sizeof(int64_t));
    if (!c->row_rays) return RSM_ERR_NOMEM;
    grid_job job = {ctx, cam, fn, user, purpose, seed, c};
    return rsm_parallel_for(ctx, c->gh, grid_row_task, &job);
}
