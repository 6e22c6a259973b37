/* rsm_gather.h: indirect irradiance at a shading point from the texels of the RSMs. */
#ifndef RSM_GATHER_H
#define RSM_GATHER_H

#include "rsm_reflective.h"

typedef struct rsm_gather_params {
    int samples;      /* per light */
    float radius;     /* fraction of the map side */
    int weighting;    /* 0 consistent, 1 the paper's xi1^2 */
    int brute_force;  /* every texel, weight 1 */
    const float *directions; /* `samples` pairs (sin, cos) of 2 pi frac(k phi): the pattern's
                                angles before the per-pixel rotation (rsm_gather_directions) */
} rsm_gather_params;

/* Fills dst (2 x n floats) with the sampling pattern's unrotated directions. */
void rsm_gather_directions(float *dst, int n);

/* E = 1/pi sum_p Phi_p cos(theta_p) cos(theta_x) / (d^2 + r_p^2), W/m^2, over the RSMs of
   `n_rsm` lights, at x with unit normal n. Each texel is taken as a disk of its own area, so
   the d^2 + r_p^2 (the exact on-axis irradiance of such a disk) never divides by zero and is
   bounded by Phi_p / (pi r_p^2), however close the receiver comes. `rnd` rotates the sampling
   pattern per pixel. `evals` counts the texels visited. */
v3 rsm_gather(const rsm_rsm *const *rsm, int n_rsm, const rsm_gather_params *params, v3 x, v3 n,
              uint32_t rnd, int64_t *evals);

#endif
