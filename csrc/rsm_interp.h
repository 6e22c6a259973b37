/* rsm_interp.h: screen-space interpolation of indirect light (the paper's section 5): gather on
 * a coarse grid of pixels, and reuse it where the neighbours' surfaces agree with the pixel's. */
#ifndef RSM_INTERP_H
#define RSM_INTERP_H

#include <stdatomic.h>

#include "rsm_gather.h"

typedef struct rsm_coarse {
    int gw, gh;            /* nodes across and down */
    int step;              /* pixels between nodes */
    int *xs, *ys;          /* node pixel coordinates */
    float *E;              /* 3 per node: irradiance, W/m^2 (after the bilateral filter) */
    float *E_raw;          /* 3 per node: as gathered */
    float *var;            /* per node: variance estimate of E_raw's luminance (rsm_gather);
                              NULL on a light's grid (rsm_light_grid.c) */
    float *depth;          /* per node: camera depth of its surface */
    float *p, *n;          /* 3 per node: surface position and normal */
    unsigned char *valid;  /* a surface was hit at the node */
    int64_t *row_evals;    /* texel evaluations per node row */
    int64_t *row_rays;     /* visibility segments traced per node row */
} rsm_coarse;

/* Where the camera's surfaces come from: the camera view and its visibility buffer. */
typedef struct rsm_camera_surfaces {
    const rsm_scene *scene;
    const rsm_view *view;
    const rsm_vbuffer *vb;
} rsm_camera_surfaces;

/* Whether surface (pj, nj) continues the surface (p, n): normals at most acos(cos_min) apart and
   pj within `tol` of the plane through p. */
static inline int rsm_surfaces_agree(v3 p, v3 n, v3 pj, v3 nj, float cos_min, float tol)
{
    return v3_dot(nj, n) >= cos_min && fabsf(v3_dot(v3_sub(pj, p), n)) <= tol;
}

/* World size of a pixel at depth `depth`. */
float rsm_pixel_world(const rsm_view *view, float depth);
/* The hash that seeds pixel (x, y)'s randomness for a given purpose. */
uint32_t rsm_pixel_hash(uint32_t seed, int x, int y, int k, uint32_t purpose);

/* Lays out the grid's nodes for a W x H image (gw, gh, step, xs, ys; every other field zeroed):
   every `step` pixels, and on the last row and column. Free with rsm_coarse_free. */
rsm_status rsm_coarse_nodes(rsm_ctx *ctx, int W, int H, int step, rsm_coarse *coarse);
/* rsm_coarse_nodes, and the arrays of a grid without filter or noise (E, depth, p, n, valid;
   E_raw, var and the row counters NULL). */
rsm_status rsm_coarse_plain(rsm_ctx *ctx, int W, int H, int step, rsm_coarse *coarse);

rsm_status rsm_coarse_build(rsm_ctx *ctx, const rsm_camera_surfaces *cam, const rsm_rsm *const *rsm,
                            int n_rsm, const rsm_gather_params *params, int step, uint32_t seed,
                            rsm_gather_scratch *scratch, rsm_coarse *coarse);
void rsm_coarse_free(rsm_ctx *ctx, rsm_coarse *coarse);
int64_t rsm_coarse_evals(const rsm_coarse *coarse);
int64_t rsm_coarse_rays(const rsm_coarse *coarse);

/* Indirect irradiance for the camera sample at continuous pixel position (px, py) with surface
   (p, n) at `depth`, interpolated from at least `min_agree` (1 to 4) of its 4 surrounding nodes
   whose surfaces agree (normals within ~25 degrees, on the pixel's plane within half the node
   spacing).
   Returns 0, leaving E untouched, where they do not, or, on a grid that knows its nodes'
   noise (var, the bounce's), where the light changes across the nodes faster than they can
   follow (by more than a factor 1.5, beyond their noise): the caller gathers in full there. */
int rsm_coarse_lookup(const rsm_coarse *coarse, const rsm_view *view, float px, float py, v3 p,
                      v3 n, float depth, int min_agree, v3 *E);

/* A grid whose nodes are evaluated where a lookup first needs them, not all ahead: the finer
   grid that pixels no node of a coarse grid agrees with fall back to (dense geometry, whose
   normals change from pixel to pixel, as a fluted column's). A node's value is a function of
   the node alone (its pixel's first camera sample, its own hash), so the pixels are the same
   whichever thread evaluates it, and it is evaluated once. */
typedef struct rsm_lazy_grid {
    rsm_coarse c;          /* E, depth, p, n, valid (no E_raw, no var: no filter, no contrast
                              test); row counters unused */
    atomic_uchar *state;   /* per node: LAZY_EMPTY, LAZY_BUSY, LAZY_READY (rsm_interp.c) */
} rsm_lazy_grid;

/* Evaluates a lazy grid's node at pixel (x, y) on `thread`: its surface (*p, *n) and
   irradiance *E; returns 0 (nothing else set) where the pixel's first sample sees no surface.
   *evals and *rays grow by the evaluation's counts. */
typedef int (*rsm_node_fn)(void *user, int x, int y, int thread, v3 *p, v3 *n, v3 *E,
                           int64_t *evals, int64_t *rays);

rsm_status rsm_lazy_grid_alloc(rsm_ctx *ctx, int W, int H, int step, rsm_lazy_grid *grid);
void rsm_lazy_grid_free(rsm_ctx *ctx, rsm_lazy_grid *grid);

/* rsm_coarse_lookup on a lazy grid, its 4 nodes around (px, py) evaluated by `node` first
   where no lookup has yet (their counts added to *evals, *rays by the thread that does). */
int rsm_lazy_lookup(rsm_lazy_grid *grid, const rsm_view *view, float px, float py, v3 p, v3 n,
                    float depth, int min_agree, rsm_node_fn node, void *user, int thread,
                    int64_t *evals, int64_t *rays, v3 *E);

#endif
