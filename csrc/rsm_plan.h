/* rsm_plan.h: the render plan (stage 2 of rsm_render.c): before any light's pass, what each
 * light gets (direct light, a shadow map, an RSM and its gather) and why, then the world's and
 * the emitters' plans. The reasons go into rsm_stats' plan entries, which the add-on shows.
 * Internal to the core. */
#ifndef RSM_PLAN_H
#define RSM_PLAN_H

#include "rsm_pipeline.h"

/* Sun RSMs cover what the camera sees grown by this share of its extent on each side: bounce
   light comes from surfaces near the visible ones. */
#define RSM_SUN_RSM_GROW 0.5f

/* The coarse grids' spacing in an image's longer side of this many pixels or fewer is the
   interp_step setting; beyond it the spacing grows with that side, so that the grid is as dense
   in the scene as at this size: the indirect light's detail is the scene's, and a larger image
   does not add to it, while the grid's gathers would grow with its pixels. */
#define RSM_GRID_REFERENCE_SIDE 960

/* The spacing, pixels, of the coarse grids (the maps' bounce, the further bounces', the
   world's) of an image of these settings: interp_step up to RSM_GRID_REFERENCE_SIDE pixels on
   the longer side, then in proportion to it, rounded; 1 (no grid) stays 1, and it is 1 with
   interpolation off. */
int rsm_plan_grid_step(const rsm_settings *set);

/* Makes the plan: rs->grid_step, then rs->light_direct, light_shadow, light_rsm, light_bound,
   lights, parts and n_parts for every light (making rs->occluders when a light could be
   hidden), then rsm_world_plan and rsm_emitters_plan. Reads rs->world, rs->visible,
   rs->albedo_max and rs->cam; writes the plan entries of rs->stats (may be NULL). */
rsm_status rsm_plan_render(render_state *rs);

/* Light l's entry of the plan in stats (plan_all when given, else plan), NULL past its room
   or without stats. */
rsm_light_plan *rsm_plan_entry(rsm_stats *stats, int l);

/* Adds a sentence to light l's plan (after "; " when it holds one already): what was skipped
   and why. Nothing without stats, or past the plan's room (rsm_plan_entry). */
void rsm_plan_reason(rsm_stats *stats, int l, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif
