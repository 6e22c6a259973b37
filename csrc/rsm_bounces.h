/* rsm_bounces.h: diffuse bounces after the first, from points spread over the scene.
 *
 * The RSMs give the first bounce: light that left a light, reflected once, and reaches a
 * receiver. For the next ones, points are placed over every surface in proportion to area
 * (whether a light sees it or not: a ceiling lit only by the floor), each on both sides. Each
 * point gathers the first bounce from the RSMs, with visibility, and reflects it: flux
 * Phi_1 = albedo x E_1 x (its area). The points then gather from each other (Phi_1 lights
 * them again, Phi_2 = albedo x E_2 x area), and so on. A receiver sums the points as it
 * would texels of a map, with the flux Phi_1 + Phi_2 + ... each carries, so one sum gives it
 * every bounce after the first (the render's further-bounces pass, on a grid of its own).
 *
 * The plan stops at the first bounce that cannot add `prune` radiance to any pixel: a surface
 * whose points leave at most exitance M = max Phi_b / area lights a receiver with at most
 * RSM_BOUNCE_LAYERS x M (its form factors sum to at most that), which the receiver reflects
 * as at most albedo_max / pi of it. A plane under the sky gathers nothing from itself and
 * stops after one bounce; a closed white room goes on. */
#ifndef RSM_BOUNCES_H
#define RSM_BOUNCES_H

#include "rsm_gather.h"

typedef struct rsm_bounces {
    rsm_texel *point;  /* n records (position, r2 = area / pi, flux after the first bounce,
                          normal), 32-byte aligned: what the receivers' gather sums */
    void *block;
    int n;
    rsm_points points; /* the same n, as the gather reads them */
    int placed;        /* points placed over the surfaces (each has two sides) */
    int ran;           /* diffuse bounces in the image, the RSMs' first included */
    double next_bound; /* radiance the first bounce left out could add to a pixel (0: none) */
    char why[160];     /* how many bounces ran and why no more */
} rsm_bounces;

/* Places `n_points` points (seeded by `seed`) and carries light through up to `max_bounces`
   diffuse bounces (1: none after the RSMs'), each computed only while its bound is at least
   `prune`. `first_bound` bounds the radiance the first bounce adds (the plan's, summed over
   the lights): the second's is at most albedo_max x RSM_BOUNCE_LAYERS x that, so when that is
   under `prune` no point is placed at all. `gather` holds the maps' gather (its rays give the
   visibility; its points are not read); `scratch` one per thread, each holding
   rsm_gather_capacity(rsm, n_rsm, gather) + 2 n_points samples. */
rsm_status rsm_bounces_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_rsm *const *rsm,
                             int n_rsm, const rsm_gather_params *gather,
                             rsm_gather_scratch *scratch, int max_bounces, int n_points,
                             uint32_t seed, float albedo_max, double first_bound, double prune,
                             rsm_bounces *out);
void rsm_bounces_free(rsm_ctx *ctx, rsm_bounces *b);

#endif
