/* rsm_gather.h: indirect irradiance at a shading point from the texels of the RSMs. */
#ifndef RSM_GATHER_H
#define RSM_GATHER_H

#include "rsm_rays.h"
#include "rsm_reflective.h"

/* The gather's weighting (rsm_settings.weighting). */
enum { RSM_WEIGHTING_CONSISTENT = 0, RSM_WEIGHTING_PAPER = 1, RSM_WEIGHTING_MIXTURE = 2 };

typedef struct rsm_gather_params {
    int samples;      /* per light */
    float radius;     /* fraction of the map side */
    int weighting;    /* RSM_WEIGHTING_* */
    int brute_force;  /* every texel, weight 1 */
    const float *directions; /* sin then cos (`samples` each) of 2 pi frac(k phi): the pattern's
                                angles before the per-pixel rotation (rsm_gather_directions) */
    const rsm_rays *rays;    /* NULL: no visibility (every texel reaches every receiver) */
    int vis_rays;            /* rays per gather; 0: one for every sample that adds light */
    const struct rsm_points *points; /* light that has bounced more than once (the further
                                        bounces' points, rsm_bounces.h), each summed, not
                                        sampled; NULL: none */
} rsm_gather_params;

/* Points of the further bounces as the gather reads them: one array per coordinate, each
   32-byte aligned, so that its loop over them loads each in step without decoding anything
   (the maps' texels are records with packed normals: a map is read a few texels at a time,
   the points all at once). */
typedef struct rsm_points {
    float *x, *y, *z;        /* position, m */
    float *nx, *ny, *nz;     /* unit normal */
    float *fr, *fg, *fb;     /* flux, W */
    const rsm_texel *record; /* the same points as records (not owned): the visibility rays'
                                ends, and the near field's squares */
    float r2;                /* area / pi, m^2, the same for every point */
    int n;
    void *block;             /* the allocation the arrays live in */
} rsm_points;

/* The gather's arrays for n records of one size (record[0].r2); `record` must outlive them. */
rsm_status rsm_points_make(rsm_ctx *ctx, const rsm_texel *record, int n, rsm_points *out);
void rsm_points_free(rsm_ctx *ctx, rsm_points *p);

enum { RSM_RESAMPLE_BLOCK = 16 };

/* Per-thread room for a gather with visibility: each sample's contribution and texel, and the
   segments traced. */
typedef struct rsm_gather_scratch {
    int cap;                 /* samples it holds */
    float *c;                /* 3 per sample: what it adds, before visibility */
    float *lum;              /* per sample: its r + g + b */
    const rsm_texel **t;     /* per sample of the maps: its texel (a point's is its record) */
    int *pick;               /* the samples traced */
    float *pick_w;           /* their weights */
    float *block_lum;        /* what each run of RSM_RESAMPLE_BLOCK samples adds, luminance */
    rsm_segment *seg;
    unsigned char *occluded;
} rsm_gather_scratch;

/* Samples one gather holds, for `n_rsm` maps: the sampled gather's, or every texel's, and the
   points of params. */
size_t rsm_gather_capacity(const rsm_rsm *const *rsm, int n_rsm, const rsm_gather_params *params);
/* Room for `threads` gathers of `cap` samples each, in one allocation (freed by
   rsm_gather_scratch_free on the first). */
rsm_status rsm_gather_scratch_alloc(rsm_ctx *ctx, int threads, size_t cap, rsm_gather_scratch *dst);
void rsm_gather_scratch_free(rsm_ctx *ctx, rsm_gather_scratch *first);

/* The sampled gather's implementations: AVX-512 (16 samples at a time, FMA, F16C) where the
   CPU has it, else the portable one (written for the compiler to vectorize, cloned for AVX2).
   They agree to a few float roundings per sample (tests/c/test_render.c,
   test_gather_paths_agree). */
enum { RSM_GATHER_PATH_AUTO = 0, RSM_GATHER_PATH_PORTABLE = 1, RSM_GATHER_PATH_AVX512 = 2 };
#if defined(__GNUC__) && defined(__x86_64__)
#define RSM_GATHER_AVX512 1
#else
#define RSM_GATHER_AVX512 0
#endif
/* Forces a path for every later gather (RSM_GATHER_PATH_AUTO: the CPU's best); a path the CPU
   lacks falls back to the portable one. For tests and benchmarks: not for use mid-render. */
void rsm_gather_set_path(int path);
/* The path gathers take now. */
int rsm_gather_path(void);

/* Fills dst (2 x n floats) with the sampling pattern's unrotated directions: n sines, then
   their n cosines. */
void rsm_gather_directions(float *dst, int n);

/* E = 1/pi sum_p Phi_p cos(theta_p) cos(theta_x) / (d^2 + r_p^2), W/m^2, over the RSMs of
   `n_rsm` lights, at x with unit normal n. Each texel is taken as a disk of its own area, so
   the d^2 + r_p^2 (the exact on-axis irradiance of such a disk) never divides by zero and is
   bounded by Phi_p / (pi r_p^2), however close the receiver comes; the 7 x 7 texels around x's
   projection into a map are added once each rather than sampled, and those x is within 8 radii
   of are integrated over their footprint instead (exact where a wall meets a lit floor, which
   no point or disk formula is). `rnd` rotates the sampling pattern per pixel. `evals` counts
   the texels visited.
   With params->rays, a sample adds its light only where the segment from x to its texel is free.
   Tracing each sample is the reference; with vis_rays = K, K samples are drawn by stratified
   resampling in proportion to what they add (over all the lights' samples at once), and each
   drawn sample stands for share C/K of the unoccluded sum C. That is unbiased against tracing
   every sample, and it traces where the light comes from. `scratch` (the calling thread's) is
   only read with rays. `rays_traced` counts the segments. `variance` (may be NULL) gets an
   estimate of the variance of E's luminance (r + g + b), (W/m^2)^2, from the spread of the
   samples: what the bilateral filter over the coarse grid weighs differences against.
   params->points are added as texels are, each one (no sampling noise), by the disk formula,
   and share the visibility rays with the maps' samples. */
v3 rsm_gather(const rsm_rsm *const *rsm, int n_rsm, const rsm_gather_params *params, v3 x, v3 n,
              uint32_t rnd, rsm_gather_scratch *scratch, int64_t *evals, int64_t *rays_traced,
              float *variance);

#endif
