/* rsm_bounces.h: diffuse bounces carried by points spread over the scene.
 *
 * The RSMs give the first bounce of the lamps' light: light that left a light, reflected
 * once, and reaches a receiver. For the next ones, and for every bounce of the world's and
 * the emitters' light (which has no RSM), points are placed over every surface in proportion
 * to area (whether a light sees it or not: a ceiling lit only by the floor), each on both
 * sides, and carry light pass by pass:
 *   pass 0: the world's and the emitters' direct light at the point (shadowed, traced by
 *           rays as on the camera's surfaces), reflected: F_0 = albedo x E_0 x (its area);
 *   pass 1: the first bounce gathered from the RSMs, with visibility, plus what the points of
 *           pass 0 send: F_1 = albedo x E_1 x area;
 *   pass k: what the points of pass k - 1 send: F_k = albedo x E_k x area.
 * A receiver sums the points as it would texels of a map (the render's further-bounces pass, on
 * a grid of its own), each carrying F_0 + ... + F_{B-1} for B diffuse bounces (Cycles' max
 * diffuse bounces), so one sum gives it every bounce but the lamps' first (the RSMs' gather):
 * the world's and the emitters' light arrives through points of passes 0 to B - 1 (bounces 1
 * to B), the lamps' through their RSMs (bounce 1) and points of passes 1 to B - 1 (bounces 2
 * to B). With B = 1 and a world or emitters the points carry F_0 alone and gather nothing.
 *
 * The plan stops at the first pass that cannot add `prune` radiance to any pixel: a surface
 * whose points leave at most exitance M = max F_k / area lights a receiver with at most
 * RSM_BOUNCE_LAYERS x M (its form factors sum to at most that), which the receiver reflects
 * as at most albedo_max / pi of it. A plane under the sun gathers nothing from itself and
 * stops after one bounce; a closed white room goes on. */
#ifndef RSM_BOUNCES_H
#define RSM_BOUNCES_H

#include "rsm_bsdf.h"
#include "rsm_gather.h"

/* The light of pass 0: the irradiance, W/m^2, at point p with normal n (the side being lit;
   its geometric normal too) of triangle tri, shadowed; `hash` seeds its randomness and *rays
   grows by the rays it traced. */
typedef v3 (*rsm_seed_fn)(const void *user, v3 p, v3 n, int32_t tri, uint32_t hash,
                          int64_t *rays);

typedef struct rsm_bounce_seed {
    rsm_seed_fn irradiance; /* NULL: no pass 0 (no world, no emitters) */
    const void *user;
    double direct_bound;    /* the most radiance that light adds to a pixel directly (albedo_max
                               x its brightest radiance): its bounce adds at most albedo_max x
                               RSM_BOUNCE_LAYERS x that */
    const char *what;       /* what it is, for the stats: "the world's", ... */
} rsm_bounce_seed;

typedef struct rsm_bounces {
    rsm_texel *point;  /* n records (position, r2 = area / pi, flux F_0 + ... + F_{B-1},
                          normal), 32-byte aligned: what the receivers' gather sums */
    void *block;
    int n;
    rsm_points points; /* the same n, as the gather reads them */
    int placed;        /* points placed over the surfaces (each has two sides) */
    int ran;           /* diffuse bounces in the image, the RSMs' first included */
    int seeded;        /* pass 0 ran and its light is in the points: the world's or the
                          emitters' light bounces */
    int64_t rays;      /* rays traced by pass 0 */
    double next_bound; /* radiance the first bounce left out could add to a pixel (0: none) */
    char why[160];     /* how many bounces ran, why no more, and whose light bounced */
} rsm_bounces;

/* Places `n_points` points (seeded by `seed`) and carries light through up to `max_bounces`
   diffuse bounces, each pass computed only while its bound is at least `prune`. `first_bound`
   bounds the radiance the RSMs' first bounce adds (the plan's, summed over the lights): their
   second is at most albedo_max x RSM_BOUNCE_LAYERS x that. `direct` (NULL, or its irradiance
   NULL: none) is the light of pass 0, the world's and the emitters'. When neither the RSMs'
   second bounce nor pass 0's can reach `prune` by these bounds, no point is placed at all.
   `gather` holds the maps' gather (its rays give the visibility; its points are not read);
   `scratch` one per thread, each holding rsm_gather_capacity(rsm, n_rsm, gather) + 2 n_points
   samples. `lobes`: the materials' lobes (rsm_lobes_prepare), NULL for Lambert's everywhere. */
rsm_status rsm_bounces_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_lobe *lobes,
                             const rsm_rsm *const *rsm,
                             int n_rsm, const rsm_gather_params *gather,
                             rsm_gather_scratch *scratch, const rsm_bounce_seed *direct,
                             int max_bounces, int n_points, uint32_t seed, float albedo_max,
                             double first_bound, double prune, rsm_bounces *out);
void rsm_bounces_free(rsm_ctx *ctx, rsm_bounces *b);

#endif
