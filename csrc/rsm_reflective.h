/* rsm_reflective.h: Reflective Shadow Maps: per texel the world position, normal and reflected
 * flux of the surface the light reaches, stored as separate planes (structure of arrays). */
#ifndef RSM_REFLECTIVE_H
#define RSM_REFLECTIVE_H

#include "rsm_light.h"

typedef struct rsm_rsm_view {
    int size;              /* texels per side */
    float *px, *py, *pz;   /* texel world position x_p, m */
    float *nx, *ny, *nz;   /* texel normal n_p, facing the light */
    float *fr, *fg, *fb;   /* reflected flux Phi_p = albedo x flux reaching the texel, W */
    float *r2;             /* (texel surface area)/pi, m^2: the radius^2 of a disk of equal area */
} rsm_rsm_view;

typedef struct rsm_rsm {
    rsm_light_views views;
    rsm_rsm_view map[RSM_MAX_VIEWS];
    double flux[3];        /* sum of Phi_p over every texel, W */
    int light_index;       /* the light's row in the scene: seeds its gather pattern, so that
                              skipping another light changes nothing about this one */
} rsm_rsm;

/* Renders the light's RSM faces at `size` texels (with `cull`, only faces that see some of the
   scene). A sun's map covers what the camera sees grown by `grow` of its extent (the region
   whose bounce can reach the view), clipped to the scene. */
rsm_status rsm_rsm_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_light *light, int size,
                         rsm_bounds scene_bounds, rsm_bounds visible, float grow, int cull,
                         rsm_rsm *rsm);

/* An upper bound of the radiance the RSM's bounce can add to any surface inside `visible`
   whose albedo is at most `albedo_max`: L <= albedo_max/pi * 1/pi * sum_p Phi_p / (d_p^2 + r_p^2),
   d_p the distance from texel p to the box (each texel's term with both cosines at 1). */
double rsm_rsm_radiance_bound(const rsm_rsm *rsm, rsm_bounds visible, float albedo_max);
void rsm_rsm_free(rsm_ctx *ctx, rsm_rsm *rsm);

#endif
