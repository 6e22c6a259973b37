/* rsm_many_lights.h: lights by ray. Where a scene has many lights (more than RSM_MANY_MIN),
 * the plan (rsm_plan.c) keeps maps only for the few that matter alone, each lighting at least
 * RSM_MANY_SHARE of what all of them light in view (at most RSM_MANY_MAPPED of them); every
 * other point, spot and area light is sampled from a light tree (rsm_light_tree.h):
 *   - its direct light at each pixel's surfaces: a light cut of the tree for the surface
 *     (rsm_light_tree_cut: single lights near it, large nodes far from it), RSM_MANY_SAMPLES
 *     lights chosen from it (a node by its estimate, stratified, then a light within it by
 *     the tree), each weighed by its unshadowed irradiance over its probability (unbiased),
 *     and shadowed by a ray to a point of the light (a random point of an area light, or of
 *     a disc of the light's radius facing the receiver: soft shadows as sampled area lights,
 *     where the maps' shadows filter; the share of the light's points in view stands for the
 *     share of its light, exact for a light unshadowed, wholly shadowed or small against its
 *     distance);
 *   - its bounce by the bounce points (rsm_bounces.h), which it seeds beside the world's and
 *     the emitters' light, RSM_MANY_SEED_SAMPLES lights a point.
 * So its cost grows with the pixels and the samples, and only by log n with the lights, and
 * its memory with the lights' records alone (rsm_many_lights_memory). The diffuse lobe takes
 * their light as it takes the world's (rsm_bsdf.h: a(V) for light from every direction); no
 * specular highlight is drawn for them. Internal to the core. */
#ifndef RSM_MANY_LIGHTS_H
#define RSM_MANY_LIGHTS_H

#include "rsm_light_tree.h"
#include "rsm_rays.h"

/* More lights than this: the plan ranks them (fewer render as each always has). */
enum { RSM_MANY_MIN = 16 };
/* At most this many (other than suns) keep their maps. */
enum { RSM_MANY_MAPPED = 8 };
/* A light keeps its maps when it lights at least this share of what all of them light in view. */
#define RSM_MANY_SHARE 0.05
/* Shadow rays per pixel surface, and per bounce point side, and the light cut they choose
   from (rsm_light_tree_cut): at most RSM_MANY_CUT nodes, refined until no node's error bound
   is over RSM_MANY_CUT_ERROR of the whole. Measured on the Cornell box lit by 400 point
   lights (tests/core_scenes.py's cornell_many) at 256 x 256, the direct light's noise (two
   seeds, relative RMSE / sqrt 2): 29 % with the tree alone (a cut of one node) and 16 rays;
   with a cut of 32 nodes, 9.0 % at 16 rays, 6.5 % at 24, 5.2 % at 32, for a render of 0.55,
   0.69 and 0.85 s on one thread (a cut of 24 nodes: 6.8 % at 24 rays, 0.67 s; of 16: 6.1 %
   at 32, 0.79 s). 24 rays keep the 400-light box's error against Cycles (4.4 % at 32 rays,
   its reference's noise taken out) well inside the 10 % for a fifth less time. */
enum { RSM_MANY_SAMPLES = 24, RSM_MANY_SEED_SAMPLES = 64, RSM_MANY_MAX_SAMPLES = 64 };
enum { RSM_MANY_CUT = 32 };
#define RSM_MANY_CUT_ERROR 0.002f

typedef struct rsm_many_lights {
    rsm_light_tree tree;
    const rsm_rays *rays;   /* the scene's ray tracer (set before evaluating) */
} rsm_many_lights;

/* The irradiance, W/m^2, at p (shading normal n, geometric ng) of `samples` (at most
   RSM_MANY_MAX_SAMPLES) lights drawn from the tree, each shadowed by a ray (a light with shadows
   off is not); `bounce_only`: a light with its RSM off (no bounce for it) counts zero.
   `hash` seeds the draws; *rays grows by the rays traced. Unbiased over the hash. */
v3 rsm_many_irradiance(const rsm_many_lights *m, v3 p, v3 n, v3 ng, uint32_t hash, int samples,
                       int bounce_only, int64_t *rays);

/* Bytes a render holds per light besides its maps (its records in the render's state, its
   plan's, and its node in the light tree), for the memory estimate. */
double rsm_many_lights_memory(size_t n_lights);

#endif
