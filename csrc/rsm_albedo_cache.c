/* rsm_albedo_cache.c: the albedo stage (rsm_albedo_cache.h): each camera sample's albedo
 * evaluated once, summed per fragment. */
#include "rsm_albedo_cache.h"

#include "rsm_texture.h"

double rsm_albedo_cache_memory(int width, int height, int spp)
{
    const double px = (double)width * (double)height;
    const int frags = spp < RSM_ALBEDO_FRAGMENTS ? spp : RSM_ALBEDO_FRAGMENTS;
    /* Per fragment 3 floats; per pixel its first fragment's index; per row its count. */
    return px * (12.0 * frags + 8.0) + ((double)height + 1.0) * 8.0;
}

v3 rsm_fragment_albedo_eval(const render_state *rs, const fragment *f, int i, const int16_t *of,
                            int64_t e0)
{
    v3 sum = v3_make(0, 0, 0);
    for (int k = f[i].first; k < rs->cam.spp; k++)
        if (of[k] == i)
            sum = v3_add(sum, rsm_albedo_at(rs->scene, f[i].tri, rs->vb.b1[e0 + k], rs->vb.b2[e0 + k]));
    return sum;
}

typedef struct albedo_job {
    render_state *rs;
    int64_t *row_start; /* per row: its first fragment (after the count: the count) */
    int fill;           /* 0: count the fragments of each row; 1: write them */
} albedo_job;

static rsm_status albedo_row_task(void *user, int64_t y, int thread)
{
    const albedo_job *job = (const albedo_job *)user;
    render_state *rs = job->rs;
    const rsm_scene *sc = rs->scene;
    if (rsm_poll(rs->ctx, thread)) return RSM_ERR_CANCELLED;
    const int W = rs->cam.width, spp = rs->cam.spp;
    fragment frag[RSM_MAX_AA];
    int16_t of[RSM_MAX_AA];
    int64_t next = job->fill ? job->row_start[y] : 0;
    for (int x = 0; x < W; x++) {
        const int64_t p = y * W + x, e0 = p * spp;
        const int n = rsm_pixel_fragments(rs, e0, frag, of);
        if (job->fill) {
            rs->albedo_first[p] = next;
            for (int i = 0; i < n; i++) {
                const size_t m = (size_t)sc->tri_material[frag[i].tri];
                /* A constant albedo is never read from here (fragment_albedo_sum). */
                const v3 sum = rsm_material_has_varying_albedo(sc, m)
                                   ? rsm_fragment_albedo_eval(rs, frag, i, of, e0)
                                   : v3_make(0, 0, 0);
                float *dst = rs->albedo_sum + 3 * (size_t)(next + i);
                dst[0] = sum.x;
                dst[1] = sum.y;
                dst[2] = sum.z;
            }
        }
        next += n;
    }
    if (!job->fill) job->row_start[y] = next;
    return RSM_OK;
}

rsm_status rsm_albedo_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    if (!rsm_scene_has_varying_albedo(rs->scene)) return RSM_OK;
    const int W = rs->cam.width, H = rs->cam.height, spp = rs->cam.spp;
    int64_t *row_start = rsm_alloc(ctx, (size_t)H + 1, sizeof(int64_t));
    if (!row_start) return RSM_ERR_NOMEM;
    albedo_job job = {rs, row_start, 0};
    rsm_status st = rsm_parallel_for(ctx, H, albedo_row_task, &job);
    /* The rows' counts, in order, become their first fragments. */
    int64_t total = 0;
    for (int y = 0; st == RSM_OK && y < H; y++) {
        const int64_t n = row_start[y];
        row_start[y] = total;
        total += n;
    }
    const int frags = spp < RSM_ALBEDO_FRAGMENTS ? spp : RSM_ALBEDO_FRAGMENTS;
    if (st == RSM_OK && total <= (int64_t)W * H * frags) {
        rs->albedo_first = rsm_alloc(ctx, (size_t)W * H, sizeof(int64_t));
        rs->albedo_sum = rsm_alloc(ctx, total > 0 ? (size_t)total : 1, 3 * sizeof(float));
        if (!rs->albedo_first || !rs->albedo_sum) st = RSM_ERR_NOMEM;
        job.fill = 1;
        if (st == RSM_OK) st = rsm_parallel_for(ctx, H, albedo_row_task, &job);
    }
    rsm_free(ctx, row_start);
    return st;
}
