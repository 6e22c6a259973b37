/* rsm_world.h: light from the world (a constant colour, or an equirectangular map) on the
 * camera's surfaces, shadowed by the scene with traced rays, evaluated at the nodes of a
 * coarse screen grid (the world's light changes slowly over a surface, as the bounce does) and
 * in full where the grid's surfaces do not agree with a pixel's.
 *
 * Irradiance from the world at a point with normal n is E = integral over the unblocked
 * directions w of L(w) max(0, n.w) dw. A constant world gives pi L times the cosine-weighted
 * share of unblocked directions, estimated with cosine-weighted directions (a rotated
 * Fibonacci lattice on the disk, so that a point that sees the whole sky gets exactly pi L).
 * A map is sampled both ways, half the rays cosine-weighted and half by the map's brightness
 * (a piecewise-constant distribution over its texels, each weighted by its luminance and its
 * solid angle), combined by the balance heuristic (multiple importance sampling): a small
 * bright sun in the map gets its share of the rays, a dim wide sky keeps the cosine's. The
 * world is at infinity: a direction is blocked when any triangle lies along it. */
#ifndef RSM_WORLD_H
#define RSM_WORLD_H

#include "rsm_interp.h"
#include "rsm_rays.h"

/* Most rays one evaluation traces (the range of the world_samples setting). */
enum { RSM_WORLD_MAX_SAMPLES = 4096 };

typedef struct rsm_world_light {
    v3 radiance;          /* W/(m^2 sr): the constant world's, or the map's multiplier */
    int samples;          /* directions per evaluation, [1, RSM_WORLD_MAX_SAMPLES] */
    const rsm_rays *rays; /* the scene's ray tracer */
    /* The map (NULL: a constant world) and its sampling distribution (rsm_world_prepare). */
    const rsm_scene *scene;
    float *row_cdf;       /* world_map_height + 1: the rows' cumulative probability */
    float *texel_cdf;     /* world_map_height x (world_map_width + 1): within each row */
} rsm_world_light;

/* Readies w for the scene's world: its constant radiance, or its map's multiplier and the
   map's sampling distribution (allocated; free with rsm_world_free). */
rsm_status rsm_world_prepare(rsm_ctx *ctx, const rsm_scene *scene, int samples,
                             rsm_world_light *w);
void rsm_world_free(rsm_ctx *ctx, rsm_world_light *w);

/* The scene's world map at world direction d (unit), linearly interpolated, without its
   multiplier; the scene must have a map. */
v3 rsm_world_map_at(const rsm_scene *scene, v3 d);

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
