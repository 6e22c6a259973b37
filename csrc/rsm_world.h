/* rsm_world.h: light from the world (a constant colour, or an equirectangular map) on the
 * camera's surfaces, shadowed by the scene with traced rays, evaluated at the nodes of a
 * coarse screen grid (the world's light changes slowly over a surface, as the bounce does) and
 * in full where the grid's surfaces do not agree with a pixel's.
 *
 * Irradiance from the world at a point with normal n is E = integral over the unblocked
 * directions w of L(w) max(0, n.w) dw. A constant world gives pi L times the cosine-weighted
 * share of unblocked directions, estimated with cosine-weighted directions (a rotated
 * Fibonacci lattice on the disk, so that a point that sees the whole sky gets exactly pi L).
 * A map's sun, when it has one, is split off and evaluated per pixel (RSM_WORLD_SUN_CONTRAST).
 * The rest of a map is sampled both ways, half the rays cosine-weighted and half by the map's brightness
 * (a piecewise-constant distribution over its texels, each weighted by its luminance and its
 * solid angle), combined by the balance heuristic (multiple importance sampling): a small
 * bright sun in the map gets its share of the rays, a dim wide sky keeps the cosine's. The
 * world is at infinity: a direction is blocked when any triangle lies along it.
 *
 * Where the camera's surfaces see little of the world (a room lit through its windows), most
 * of those rays end on the walls. A pilot then learns where the world's light comes in (a
 * portal, found rather than drawn): a few hundred of the camera's surfaces cast
 * cosine-weighted rays, and where those that got through leave the scene's box (a grid of
 * cells on each of its faces, each cell's weight the light that left through it or its
 * neighbours) becomes the guide: from any point inside the box, half the rays aim at a point
 * drawn from those cells, in the balance heuristic with the others. It changes the noise, not
 * the mean: every direction the cosine's rays can take keeps its density. */
#ifndef RSM_WORLD_H
#define RSM_WORLD_H

#include "rsm_rays.h"

/* Most rays one evaluation traces (the range of the world_samples setting). */
enum { RSM_WORLD_MAX_SAMPLES = 4096 };

/* A sun in a map: texels this many times brighter than the map's mean radiance (weighted by
   solid angle), covering at most RSM_WORLD_SUN_MAX_SHARE of the sphere. Its light is sharp (a
   shadow's edge a few pixels wide): it is evaluated at every pixel, by rays toward it only,
   while the rest of the map (the sky) is evaluated at the grid's nodes. */
#define RSM_WORLD_SUN_CONTRAST 64.0
#define RSM_WORLD_SUN_MAX_SHARE 0.01

/* A sampling distribution over a map's texels: rows, then texels within a row (H rows of W
   cells). Where to start inverting each cdf: its start table, entry k the last interval that
   starts at or below k / buckets (the rows' in H buckets, each row's in texel_buckets). */
typedef struct rsm_world_distribution {
    float *row_cdf;       /* H + 1: the rows' cumulative probability */
    float *texel_cdf;     /* H x (W + 1): within each row */
    int *row_start;       /* H + 1 */
    int *texel_start;     /* H x (texel_buckets + 1) */
    int texel_buckets;
} rsm_world_distribution;

/* The guide's cells on each face of the box (G x G), and the largest share of the pilot's rays
   that may get through for the world to be guided: above it, the cosine-weighted rays find
   the world often enough. */
enum { RSM_WORLD_GUIDE_G = 32, RSM_WORLD_GUIDE_CELLS = 6 * RSM_WORLD_GUIDE_G * RSM_WORLD_GUIDE_G };
#define RSM_WORLD_GUIDE_MAX_FREE 0.25f

typedef struct rsm_world_light {
    v3 radiance;          /* W/(m^2 sr): the constant world's, or the map's multiplier */
    int samples;          /* directions per sky evaluation, [1, RSM_WORLD_MAX_SAMPLES] */
    int sun_samples;      /* directions per sun evaluation (an eighth of samples, >= 1) */
    const rsm_rays *rays; /* the scene's ray tracer */
    /* The map (NULL: a constant world) and its sampling distributions (rsm_world_prepare). */
    const rsm_scene *scene;
    unsigned char *sun;   /* per texel, 1 where the sun is; NULL: no sun in the map */
    rsm_world_distribution sky_dist, sun_dist;
    /* The guide (rsm_world_guide): on when `guided`; the pilot's share of rays that got through. */
    int guided;
    float free_share;
    v3 guide_lo, guide_hi;                 /* the box (rsm_world_guide_box) */
    v3 guide_inv;                          /* 1 / its size on each axis */
    float guide_inv_area[3];               /* 1 / a cell's area on the faces across each axis */
    rsm_world_distribution guide_dist;     /* over its cells */
} rsm_world_light;

/* Readies w for the scene's world: its constant radiance, or its map's multiplier, its sun
   (if any) and the sampling distributions (allocated; free with rsm_world_free). */
rsm_status rsm_world_prepare(rsm_ctx *ctx, const rsm_scene *scene, int samples,
                             rsm_world_light *w);
void rsm_world_free(rsm_ctx *ctx, rsm_world_light *w);

/* Irradiance, W/m^2, from the map's sun alone (0 without one), as rsm_world_irradiance: by
   sun_samples rays drawn from the sun's texels, each texel read as it is (not interpolated
   with its neighbours: the sun's light is the same, and its estimate has no noise where it is
   not hidden). */
v3 rsm_world_sun_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash,
                            int64_t *rays);

/* The scene's world map at world direction d (unit), linearly interpolated, without its
   multiplier; the scene must have a map. */
v3 rsm_world_map_at(const rsm_scene *scene, v3 d);

/* Irradiance, W/m^2, from the world (without the map's sun, if one was split off) at surface
   point p with shading normal n and geometric normal ng (both on the side being lit). A
   direction below the geometric surface is blocked by the surface itself. `hash` rotates the directions; *rays grows by the rays traced. */
v3 rsm_world_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int64_t *rays);

/* Sets the guide's box: the bounds (lo, hi) of every surface, padded a little. */
void rsm_world_guide_box(rsm_world_light *w, v3 lo, v3 hi);

/* The pilot at surface point p (as rsm_world_irradiance): n_rays cosine-weighted rays; each
   that gets through adds the luminance of its estimate to the cell of `cells`
   (RSM_WORLD_GUIDE_CELLS) where it leaves the box, and 1 to *n_free; *rays grows by the rays
   traced. Call after rsm_world_guide_box and before rsm_world_guide. */
void rsm_world_pilot(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int n_rays,
                     double *cells, int64_t *rays, int64_t *n_free);

/* The pilot's surfaces are the pixels (step / 2 + i step, step / 2 + j step) of a W x H image,
   about RSM_WORLD_PILOT_POINTS of them whatever its size; rows: the j that are in it. */
enum { RSM_WORLD_PILOT_POINTS = 512, RSM_WORLD_PILOT_MIN_STEP = 4 };
int rsm_world_pilot_step(int W, int H);
int rsm_world_pilot_rows(int W, int H);

/* Turns the pilot's cells into w's guide when the share of its `cast` rays that got through
   (n_free) is at most RSM_WORLD_GUIDE_MAX_FREE and above 0; leaves w unguided otherwise. */
rsm_status rsm_world_guide(rsm_ctx *ctx, rsm_world_light *w, const double *cells, int64_t cast,
                           int64_t n_free);

/* The hash purposes of a grid node's directions and of the pilot's (pixels use their own, see
   rsm_render.c). */
enum { RSM_WORLD_PURPOSE_NODE = 5, RSM_WORLD_PURPOSE_PILOT = 14 };

#endif
