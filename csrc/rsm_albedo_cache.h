/* rsm_albedo_cache.h: each camera sample's albedo, evaluated once per render, right after the
 * camera's raster, and kept for the stages that read it per sample (the shade stage and every
 * irradiance pass: the maps' bounce, the world's light, the emitters', the further bounces).
 * Only samples on materials whose albedo varies (a texture, vertex colours, a program) are
 * evaluated; a scene without such materials allocates nothing and its stages read mat_albedo
 * as before. Internal to the core.
 *
 * Each value is packed in 32 bits, per channel the square root of the albedo (in [0, 1]) in
 * fixed point: red and green 11 bits (Q = 2047), blue 10 (Q = 1023), the eye being least
 * sensitive to blue. Decoding is q / Q squared, so 0 and 1 are exact and the error of a
 * channel of albedo x is at most sqrt(x) / Q + 1 / (4 Q^2): 4.9e-4 (red, green) and 9.8e-4
 * (blue) at x = 1, 4.9e-5 / 9.8e-5 at x = 0.01, i.e. relative 1 / (Q sqrt(x)). As an sRGB
 * display value that is at most 7e-4 of full scale in every channel for any x (the
 * encoding's steps follow the eye's, as sRGB's do), under a fifth of an 8-bit step. */
#ifndef RSM_ALBEDO_CACHE_H
#define RSM_ALBEDO_CACHE_H

#include "rsm.h"
#include "rsm_context.h"
#include "rsm_math.h"
#include "rsm_raster.h"

enum { RSM_ALBEDO_Q_RG = 2047, RSM_ALBEDO_Q_B = 1023 };

/* Bytes per camera sample of the cache (where the scene has a varying albedo). */
enum { RSM_ALBEDO_CACHE_BYTES = 4 };

static inline uint32_t rsm_albedo_pack_channel(float x, int q)
{
    const float s = sqrtf(x > 0.0f ? (x < 1.0f ? x : 1.0f) : 0.0f); /* NaN: 0 */
    return (uint32_t)(s * (float)q + 0.5f);
}

static inline uint32_t rsm_albedo_pack(v3 c)
{
    return rsm_albedo_pack_channel(c.x, RSM_ALBEDO_Q_RG) |
           rsm_albedo_pack_channel(c.y, RSM_ALBEDO_Q_RG) << 11 |
           rsm_albedo_pack_channel(c.z, RSM_ALBEDO_Q_B) << 22;
}

static inline v3 rsm_albedo_unpack(uint32_t p)
{
    const float r = (float)(p & 2047u) * (1.0f / (float)RSM_ALBEDO_Q_RG);
    const float g = (float)((p >> 11) & 2047u) * (1.0f / (float)RSM_ALBEDO_Q_RG);
    const float b = (float)(p >> 22) * (1.0f / (float)RSM_ALBEDO_Q_B);
    return v3_make(r * r, g * g, b * b);
}

/* The cache of the camera's samples `vb` (width x height x spp entries), made here (*out; left
   NULL when no material's albedo varies): per sample on such a material (not a holdout) its
   packed rsm_albedo_at, else 0 (never read). Rows in parallel: the same values for any
   thread count. */
rsm_status rsm_albedo_cache_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_vbuffer *vb,
                                  int width, int height, int spp, uint32_t **out);

#endif
