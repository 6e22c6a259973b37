/* rsm_emission_stage.c: the emitters' stage of the pipeline (rsm_pipeline.h): its plan and the
 * emissive surfaces' light on the others at every pixel (the emitters themselves are
 * rsm_emission.c's). */
#include "rsm_pipeline.h"

static v3 emit_full(const render_state *rs, const rsm_surface *s, int32_t tri, uint32_t hash,
                    int thread, int64_t *evals, int64_t *rays)
{
    (void)thread;
    (void)evals;
    return rsm_emitters_irradiance(&rs->emitters, s->p, s->n, s->ng, tri, hash, rays);
}

/* The plan of the emissive surfaces' light on others: left out when nothing emits, when the
   camera sees no surface, and when it cannot change a pixel by prune_radiance, neither
   directly (a surface of albedo rho lit by emitters no brighter than L_e reflects at most
   rho L_e) nor by its bounce (as the world's, plan_world). */
rsm_status rsm_emitters_plan(render_state *rs)
{
    const rsm_settings *set = rs->set;
    if (!rs->has_emission) {
        rsm_stage_reason(rs->stats ? rs->stats->emit_reason : NULL, "no surface emits: no emitter light");
        return RSM_OK;
    }
    if (rs->visible.empty && !set->force_all) {
        rsm_stage_reason(rs->stats ? rs->stats->emit_reason : NULL, "the camera sees no surface: no emitter light");
        return RSM_OK;
    }
    rsm_status st = rsm_emitters_build(rs->ctx, rs->scene, set->emitter_samples, &rs->emitters);
    if (st != RSM_OK) return st;
    if (rs->emitters.n == 0) {
        rsm_stage_reason(rs->stats ? rs->stats->emit_reason : NULL, "the emitting triangles have no area: no emitter light");
        return RSM_OK;
    }
    const double bound = (double)rs->albedo_max * (double)rs->emitters.radiance_max;
    rs->emit_bound = bound;
    const double bounce = set->indirect ? (double)rs->albedo_max * RSM_BOUNCE_LAYERS * bound : 0.0;
    if (!set->force_all && !(bound >= (double)set->prune_radiance) &&
        !(bounce >= (double)set->prune_radiance)) {
        rsm_stage_reason(rs->stats ? rs->stats->emit_reason : NULL, "the emitters add at most %.3g to a pixel (%.3g by their "
                    "bounce), below %.3g: no emitter light", bound, bounce, (double)set->prune_radiance);
        return RSM_OK;
    }
    rs->use_emitters = 1;
    return RSM_OK;
}

/* The emitters' stage: their light at every pixel. Not on the grid: near an emitter its light
   changes over less than the grid's spacing (the glow on a ceiling around a lamp), and its
   shadows are sharper than the sky's: on the Cornell box lit by its ceiling quad the grid's
   error against Cycles, away from the lamp, was nine times the per-pixel one (measured when
   the stage was written; the test's figures are in tests/figures.json). */
rsm_status rsm_emitters_stage(render_state *rs)
{
    rs->emitters.rays = &rs->rays;
    return rsm_pipeline_pass(rs, NULL, NODES_AGREE, emit_full, PURPOSE_EMIT_PIXEL, &rs->emit_direct, &rs->emit_rows,
                    rs->stats ? &rs->stats->emitter_rays : NULL);
}
