/* rsm_light_grid.h: the irradiance of a light that is smooth over a surface (the world's, the
 * emitters') at the nodes of a coarse screen grid, laid out as the bounce's grid
 * (rsm_coarse_nodes), so that rsm_coarse_lookup interpolates it between the nodes. */
#ifndef RSM_LIGHT_GRID_H
#define RSM_LIGHT_GRID_H

#include "rsm_interp.h"

/* Irradiance, W/m^2, at camera surface s of triangle tri; `hash` seeds its randomness; *rays
   grows by the rays it traced. */
typedef v3 (*rsm_grid_irradiance_fn)(const void *user, const rsm_surface *s, int32_t tri,
                                     uint32_t hash, int64_t *rays);

/* fn at the nodes of a grid with `step` pixels between nodes, each node taking the surface of
   its pixel's first camera sample, hashed with `purpose`. `grid` is zeroed first; free it with
   rsm_coarse_free. The rays traced are rsm_coarse_rays(grid). */
rsm_status rsm_light_grid_build(rsm_ctx *ctx, const rsm_camera_surfaces *cam,
                                rsm_grid_irradiance_fn fn, const void *user, uint32_t purpose,
                                int step, uint32_t seed, rsm_coarse *grid);

#endif
