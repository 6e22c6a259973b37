/* rsm_texture.h: the diffuse colour of a surface point: the material's albedo times its image
 * texture (sampled at the interpolated UV, as Cycles' Image Texture node samples) times the
 * interpolated vertex colour, each where the material asks for it. */
#ifndef RSM_TEXTURE_H
#define RSM_TEXTURE_H

#include "rsm.h"
#include "rsm_math.h"
#include "rsm_program.h"

/* RGB of texture `t` at (u, v) (texture space: (0, 0) the bottom-left corner of the image,
   (1, 1) the top-right; texel centres at (i + 0.5) / width), with its extension and
   interpolation. The texture table entry must have been validated. */
v3 rsm_texture_sample(const rsm_scene *scene, int t, float u, float v);

/* The texels a lookup at (u, v) of texture row `tex` (validated) blends, as
   rsm_texture_sample reads them: index[k] among the texture's texels (j * width + i from its
   offset), -1 where it reads black (CLIP outside); Closest reads index[0], Linear blends
   index[0..3] ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)) by fx across and fy up.
   Returns 0, filling nothing, where the whole lookup is black (a coordinate not finite, or a
   CLIP texture outside [0, 1]). For planes laid out as the colours (an alpha plane). */
typedef struct rsm_texture_taps {
    int64_t index[4];
    float fx, fy;
    int closest;
} rsm_texture_taps;
int rsm_texture_taps_at(const int32_t *tex, float u, float v, rsm_texture_taps *taps);

/* The alpha plane of texture t (it must have one: tex_alpha_offset[t] >= 0) at (u, v), sampled
   as rsm_texture_sample samples its colour (never sRGB-decoded). Inline: the alpha test's
   inner loop. */
static inline float rsm_texture_alpha(const rsm_scene *sc, int t, float u, float v)
{
    const int32_t *tex = sc->textures + (size_t)RSM_TEXTURE_STRIDE * (size_t)t;
    rsm_texture_taps taps;
    if (!rsm_texture_taps_at(tex, u, v, &taps)) return 0.0f;
    const float *plane = sc->tex_alpha + (size_t)sc->tex_alpha_offset[t];
    float a[4];
    for (int k = 0; k < (taps.closest ? 1 : 4); k++)
        a[k] = taps.index[k] < 0 ? 0.0f : plane[taps.index[k]];
    if (taps.closest) return a[0];
    const float fx = taps.fx, fy = taps.fy;
    return (a[0] * (1.0f - fx) + a[1] * fx) * (1.0f - fy) + (a[2] * (1.0f - fx) + a[3] * fx) * fy;
}

/* Diffuse albedo of triangle `tri` at barycentric weights (b1, b2) of its 2nd and 3rd vertex. */
v3 rsm_albedo_at(const rsm_scene *scene, int32_t tri, float b1, float b2);

/* Whether material m reads a texture, the vertex colours or a program (else its albedo is
   constant). */
static inline int rsm_material_has_varying_albedo(const rsm_scene *scene, size_t m)
{
    return (scene->mat_texture && scene->mat_texture[m] >= 0) ||
           (scene->mat_flags && (scene->mat_flags[m] & RSM_MAT_VERTEX_COLOR)) ||
           rsm_material_has_program_color(scene, m);
}

/* Whether any material reads a texture or the vertex colours (else the albedo is constant per
   material and rsm_albedo_at is just mat_albedo). */
int rsm_scene_has_varying_albedo(const rsm_scene *scene);

/* Largest value any channel of rsm_albedo_at can take for material m (texture, vertex colours
   and a program's colour are in [0, 1], so at most the material's albedo; an upper bound of
   the bounce). */
float rsm_material_albedo_max(const rsm_scene *scene, size_t m);

#endif
