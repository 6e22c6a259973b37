/* rsm_albedo_cache.h: the albedo stage. Right after the camera's raster, each camera sample's
 * albedo is evaluated once and summed per fragment (a pixel's samples on one triangle,
 * rsm_pixel_fragments), in the order every pass summed it, and kept for the stages that read
 * it: each irradiance pass (the maps' bounce, the world's light, the emitters', the further
 * bounces) weighs a fragment's light by that sum, and the shade stage too wherever the
 * fragment's samples are lit alike (all but a shadow's edge, where it evaluates each sample's
 * albedo again, by its own light). Before, every one of those passes evaluated every sample's
 * albedo anew: a texture's taps or a material program, several times per sample.
 *
 * The sums are the very floats the passes computed, so their pixels are unchanged; the shade
 * stage's (sum rho_k) E for sum (rho_k E) differs by the rounding of the product's order (a
 * float's 1e-7 relative). Only where some material's albedo varies (a texture, vertex colours,
 * a program) is anything kept, for every fragment (3 floats) and pixel (its first fragment's
 * index); a plain scene allocates nothing. The room is counted for RSM_ALBEDO_FRAGMENTS
 * fragments a pixel (at most the samples); a view with more (dense geometry: most of its
 * pixels split among several triangles) keeps none, and its passes evaluate the albedo as
 * before. Internal to the core. */
#ifndef RSM_ALBEDO_CACHE_H
#define RSM_ALBEDO_CACHE_H

#include "rsm_pipeline.h"

/* Fragments a pixel the sums have room for, on average over the image. */
enum { RSM_ALBEDO_FRAGMENTS = 4 };

/* Bytes of the sums for a width x height render with spp samples a pixel (the most it takes). */
double rsm_albedo_cache_memory(int width, int height, int spp);

/* Fragment i's albedo sum over its samples (of the pixel whose first entry is e0), evaluated:
   rsm_albedo_at per sample, in sample order. */
v3 rsm_fragment_albedo_eval(const render_state *rs, const fragment *f, int i, const int16_t *of,
                            int64_t e0);

/* The stage: rs->albedo_first and rs->albedo_sum (left NULL where no material's albedo varies
   or the view has more fragments than the room counted). Rows in parallel, each writing its own
   range: the same sums for any thread count. */
rsm_status rsm_albedo_stage(render_state *rs);

#endif
