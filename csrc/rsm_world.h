/* rsm_world.h: light from the world (a constant world colour) on the camera's surfaces, shadowed
 * by the scene with traced rays, evaluated at the nodes of a coarse screen grid (the world's
 * light changes slowly over a surface, as the bounce does) and in full where the grid's
 * surfaces do not agree with a pixel's.
 *
 * Irradiance from a world of constant radiance L at a point with normal n is
 * E = L * integral over the unblocked directions w of max(0, n.w) dw, which is pi L times the
 * cosine-weighted share of unblocked directions: that share is estimated with cosine-weighted
 * directions (a rotated Fibonacci lattice on the disk, so that a point that sees the whole sky
 * gets exactly pi L). The world is at infinity: a direction is blocked when any triangle lies
 * along it, whatever the distance. */
#ifndef RSM_WORLD_H
#define RSM_WORLD_H

#include "rsm_interp.h"
#include "rsm_rays.h"

/* Most rays one evaluation traces (the range of the world_samples setting). */
enum { RSM_WORLD_MAX_SAMPLES = 4096 };

typedef struct rsm_world_light {
    v3 radiance;          /* W/(m^2 sr), the same from every direction */
    int samples;          /* directions per evaluation, [1, RSM_WORLD_MAX_SAMPLES] */
    const rsm_rays *rays; /* the scene's ray tracer */
} rsm_world_light;

/* Irradiance, W/m^2, from the world at surface point p with shading normal n and geometric
   normal ng (both on the side being lit). A direction below the geometric surface is blocked
   by the surface itself. `hash` rotates the directions; *rays grows by the rays traced. */
v3 rsm_world_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int64_t *rays);

/* The world's irradiance at the nodes of a grid with `step` pixels between nodes, laid out as
   rsm_coarse_build's (so rsm_coarse_lookup reads it), each node taking the surface of its
   pixel's first camera sample. `grid` is zeroed first; free it with rsm_coarse_free. The rays
   traced are rsm_coarse_rays(grid). */
rsm_status rsm_world_grid_build(rsm_ctx *ctx, const rsm_camera_surfaces *cam,
                                const rsm_world_light *w, int step, uint32_t seed,
                                rsm_coarse *grid);

/* The hash purpose of a node's directions (pixels use their own, see rsm_render.c). */
enum { RSM_WORLD_PURPOSE_NODE = 5 };

#endif
