/* rsm_albedo_cache.c: the camera samples' albedo, evaluated once per render and packed
 * (rsm_albedo_cache.h). */
#include "rsm_albedo_cache.h"

#include "rsm_texture.h"

typedef struct albedo_job {
    const rsm_scene *scene;
    const rsm_vbuffer *vb;
    int64_t row;      /* entries per row: width x spp */
    uint32_t *packed;
    rsm_ctx *ctx;
} albedo_job;

static rsm_status albedo_row_task(void *user, int64_t y, int thread)
{
    const albedo_job *job = (const albedo_job *)user;
    const rsm_scene *sc = job->scene;
    if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
    const int64_t e0 = y * job->row, e1 = e0 + job->row;
    for (int64_t e = e0; e < e1; e++) {
        const int32_t tri = job->vb->tri[e];
        uint32_t p = 0;
        if (tri >= 0) {
            const size_t m = (size_t)sc->tri_material[tri];
            const int holdout = sc->mat_flags && (sc->mat_flags[m] & RSM_MAT_HOLDOUT);
            if (!holdout && rsm_material_has_varying_albedo(sc, m))
                p = rsm_albedo_pack(rsm_albedo_at(sc, tri, job->vb->b1[e], job->vb->b2[e]));
        }
        job->packed[e] = p;
    }
    return RSM_OK;
}

rsm_status rsm_albedo_cache_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_vbuffer *vb,
                                  int width, int height, int spp, uint32_t **out)
{
    *out = NULL;
    if (!rsm_scene_has_varying_albedo(scene)) return RSM_OK;
    const int64_t row = (int64_t)width * spp;
    uint32_t *packed = rsm_alloc(ctx, (size_t)row * (size_t)height, sizeof(uint32_t));
    if (!packed) return RSM_ERR_NOMEM;
    *out = packed;
    albedo_job job = {scene, vb, row, packed, ctx};
    return rsm_parallel_for(ctx, height, albedo_row_task, &job);
}
