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

/* The plan's bound, known before any map is rendered, of the radiance a light's bounce can add
   to a visible pixel (at most `albedo_max` albedo anywhere, `visible` the box of what the camera
   sees). Every RSM texel is a disk of radius r_p and exitance M_p = Phi_p / (pi r_p^2), and the
   gather converges to
       L(x) = rho_x/pi * sum_p M_p G_p(x),   G_p = r_p^2 cos_p cos_x / (d_p^2 (d_p^2 + r_p^2)),
   G_p <= 1 being texel p's form factor from x (on-axis exact). Two bounds follow:
     near: M_p <= albedo_max E_max, the brightest irradiance the light gives any surface it
           reaches (I_max / d_min^2 at the nearest triangle for a point or spot, E for a sun, pi
           times the radiance for an area light), and sum_p G_p <= RSM_BOUNCE_LAYERS, the form
           factor of lit surfaces that a visible point sees each at most that many times over
           (1 for a convex room; 2 allows a lit table over a lit floor);
     far:  G_p M_p <= Phi_p / (pi d_p^2) and sum_p Phi_p <= albedo_max Phi_in, the power the
           light sends out, with d_p >= D, the distance from `visible` to the box of the
           triangles the light's faces can see.
   L <= albedo_max/pi * min(near, far). The far bound is rigorous; the near one holds as long as
   lit surfaces overlap no more than RSM_BOUNCE_LAYERS deep as seen from a visible point. */
#define RSM_BOUNCE_LAYERS 2.0
double rsm_rsm_bounce_bound(const rsm_scene *scene, const rsm_light *light, rsm_bounds scene_bounds,
                            rsm_bounds visible, float grow, float albedo_max);
void rsm_rsm_free(rsm_ctx *ctx, rsm_rsm *rsm);

#endif
