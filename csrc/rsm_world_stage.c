/* rsm_world_stage.c: the world's stage of the pipeline (rsm_pipeline.h): its plan, its
 * irradiance at the coarse grid's nodes and at the pixels off them, and its sun's at every
 * pixel (the light itself is rsm_world.c's). */
#include "rsm_pipeline.h"

#include <string.h>

#include "rsm_light_grid.h"

/* The world's light at a grid node (rsm_grid_irradiance_fn) and at a pixel. */
static v3 world_node(const void *user, const rsm_surface *s, int32_t tri, uint32_t hash, int64_t *rays)
{
    (void)tri;
    return rsm_world_irradiance((const rsm_world_light *)user, s->p, s->n, s->ng, hash, rays);
}

static v3 world_full(const render_state *rs, const rsm_surface *s, int32_t tri, uint32_t hash,
                     int thread, int64_t *evals, int64_t *rays)
{
    (void)thread;
    (void)evals;
    return world_node(&rs->world_light, s, tri, hash, rays);
}

static v3 world_sun_full(const render_state *rs, const rsm_surface *s, int32_t tri, uint32_t hash,
                         int thread, int64_t *evals, int64_t *rays)
{
    (void)thread;
    (void)evals;
    (void)tri;
    return rsm_world_sun_irradiance(&rs->world_light, s->p, s->n, s->ng, hash, rays);
}

/* The pilot (rsm_world.h): the camera's surfaces at every `step`-th pixel each way, a row of
   them per task, each row's cells and counts its own (summed in row order: the same guide for
   any number of threads). */
typedef struct pilot_job {
    render_state *rs;
    int step, rows, n_rays;
    double *cells;        /* rows x the guide's cells */
    int64_t *cast, *free; /* per row */
} pilot_job;

enum { PILOT_CELLS = RSM_WORLD_GUIDE_CELLS };

static rsm_status pilot_row_task(void *user, int64_t row, int thread)
{
    pilot_job *job = (pilot_job *)user;
    const render_state *rs = job->rs;
    const rsm_view *view = &rs->cam;
    double *cells = job->cells + (size_t)row * PILOT_CELLS;
    memset(cells, 0, PILOT_CELLS * sizeof(double));
    job->cast[row] = job->free[row] = 0;
    const int y = (int)row * job->step + job->step / 2;
    for (int x = job->step / 2; x < view->width; x += job->step) { /* y < height: rsm_world_pilot_rows */
        if (rsm_poll(rs->ctx, thread)) return RSM_ERR_CANCELLED;
        const int64_t e = ((int64_t)y * view->width + x) * view->spp;
        const int32_t tri = rs->vb.tri[e];
        if (tri < 0) continue;
        const rsm_surface s = rsm_surface_at(rs->scene, view, tri, rs->vb.b1[e], rs->vb.b2[e]);
        rsm_world_pilot(&rs->world_light, s.p, s.n, s.ng,
                        rsm_pixel_hash((uint32_t)rs->set->seed, x, y, 0, RSM_WORLD_PURPOSE_PILOT),
                        job->n_rays, cells, &job->cast[row], &job->free[row]);
    }
    return RSM_OK;
}

/* Runs the pilot and makes the world's guide from it (or leaves it unguided). */
static rsm_status world_guide_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const int W = rs->set->width, H = rs->set->height;
    const int step = rsm_world_pilot_step(W, H);
    rsm_world_guide_box(&rs->world_light, rs->world.lo, rs->world.hi);
    pilot_job job = {rs, step, rsm_world_pilot_rows(W, H),
                     rs->set->world_samples / 2 > 1 ? rs->set->world_samples / 2 : 1, NULL, NULL, NULL};
    job.cells = rsm_alloc(ctx, (size_t)job.rows * PILOT_CELLS, sizeof(double));
    job.cast = rsm_alloc(ctx, (size_t)job.rows, sizeof(int64_t));
    job.free = rsm_alloc(ctx, (size_t)job.rows, sizeof(int64_t));
    rsm_status st = !job.cells || !job.cast || !job.free ? RSM_ERR_NOMEM
                                                         : rsm_parallel_for(ctx, job.rows, pilot_row_task, &job);
    if (st == RSM_OK) {
        int64_t cast = 0, n_free = 0;
        for (int r = 0; r < job.rows; r++) {
            cast += job.cast[r];
            n_free += job.free[r];
            if (r > 0)
                for (int c = 0; c < PILOT_CELLS; c++) job.cells[c] += job.cells[(size_t)r * PILOT_CELLS + c];
        }
        if (rs->stats) rs->stats->world_rays += cast; /* a pilot's rays are all traced */
        st = rsm_world_guide(ctx, &rs->world_light, job.cells, cast, n_free);
        if (rs->stats) {
            rs->stats->world_guided = rs->world_light.guided;
            rs->stats->world_free_share = rs->world_light.free_share;
        }
    }
    rsm_free(ctx, job.cells);
    rsm_free(ctx, job.cast);
    rsm_free(ctx, job.free);
    return st;
}

/* The brightest radiance the world sends from any direction: its colour, or its map's
   multiplier times the map's brightest texel. */
static float world_max_radiance(const rsm_scene *sc)
{
    const float L = v3_max3(v3_load(sc->world));
    if (!sc->world_map) return L;
    /* The texels are finite and >= 0 (rsm_validate): a plain comparison, not fmaxf's call. */
    float texel_max = 0.0f;
    const size_t n = (size_t)sc->world_map_width * (size_t)sc->world_map_height * 3;
    for (size_t i = 0; i < n; i++) texel_max = sc->world_map[i] > texel_max ? sc->world_map[i] : texel_max;
    return L * texel_max;
}

/* The plan of the world's light: left out for a black world, when the camera sees no surface,
   and when it cannot change a pixel by prune_radiance, neither directly (a surface of albedo
   rho under a world no brighter than L reflects at most rho L) nor by its bounce (with the
   indirect light on: at most albedo_max x RSM_BOUNCE_LAYERS x that, rsm_bounces.h). */
rsm_status rsm_world_plan(render_state *rs)
{
    const rsm_settings *set = rs->set;
    const float L_max = world_max_radiance(rs->scene);
    const int force = set->force_all;
    if (!(L_max > 0.0f)) {
        rsm_stage_reason(rs->stats ? rs->stats->world_reason : NULL, "the world is black (or of strength 0): no world light");
        return RSM_OK;
    }
    if (rs->visible.empty && !force) {
        rsm_stage_reason(rs->stats ? rs->stats->world_reason : NULL, "the camera sees no surface: no world light");
        return RSM_OK;
    }
    const double bound = (double)rs->albedo_max * (double)L_max;
    rs->world_bound = bound;
    const double bounce = set->indirect ? (double)rs->albedo_max * RSM_BOUNCE_LAYERS * bound : 0.0;
    if (!force && !(bound >= (double)set->prune_radiance) && !(bounce >= (double)set->prune_radiance)) {
        rsm_stage_reason(rs->stats ? rs->stats->world_reason : NULL, "the world adds at most %.3g to a pixel (%.3g by its bounce), below %.3g: no world light",
                     bound, bounce, (double)set->prune_radiance);
        return RSM_OK;
    }
    rs->use_world = 1;
    return rsm_world_prepare(rs->ctx, rs->scene, set->world_samples, &rs->world_light);
}

/* The world's stage: its grid (unless interpolation is off), then its pass over the pixels.
   When no node of the grid sees the world (a closed room seen from inside), the pixels are
   left out: what the grid's nodes cannot see, the surfaces between them hardly can. */
rsm_status rsm_world_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const rsm_settings *set = rs->set;
    rs->world_light.rays = &rs->rays;
    rsm_status st = world_guide_stage(rs);
    if (st != RSM_OK) return st;
    const int use_grid = rs->grid_step > 1;
    if (use_grid) {
        rsm_camera_surfaces cs = {rs->scene, &rs->cam, &rs->vb};
        st = rsm_light_grid_build(ctx, &cs, world_node, &rs->world_light,
                                             RSM_WORLD_PURPOSE_NODE, rs->grid_step,
                                             (uint32_t)set->seed, &rs->world_grid);
        if (st != RSM_OK) return st;
        const size_t n = (size_t)rs->world_grid.gw * rs->world_grid.gh;
        int lit = 0, nodes = 0;
        for (size_t i = 0; i < n; i++) {
            nodes += rs->world_grid.valid[i];
            lit |= rs->world_grid.valid[i] && v3_max3(v3_load(rs->world_grid.E + 3 * i)) > 0.0f;
        }
        if (rs->stats) rs->stats->world_rays += rsm_coarse_rays(&rs->world_grid);
        if (!lit && !set->force_all) {
            rsm_stage_reason(rs->stats ? rs->stats->world_reason : NULL, "none of the %d grid nodes on a surface sees the world (a closed "
                         "room): no world light on the pixels", nodes);
            rs->use_world = 0;
            return RSM_OK;
        }
    }
    st = rsm_pipeline_pass(rs, use_grid ? &rs->world_grid : NULL, NODES_AGREE, world_full, PURPOSE_WORLD_PIXEL,
                             &rs->world_direct, &rs->world_rows,
                             rs->stats ? &rs->stats->world_rays : NULL);
    if (st != RSM_OK || !rs->world_light.sun) return st;
    /* A map's sun: sharp, so at every pixel (its rays toward the sun only). */
    return rsm_pipeline_pass(rs, NULL, NODES_AGREE, world_sun_full, PURPOSE_WORLD_SUN, &rs->world_sun, &rs->world_rows,
                    rs->stats ? &rs->stats->world_rays : NULL);
}
