/* rsm_shadow.h: shadow maps (depth per texel from the light) and the filtered shadow test. */
#ifndef RSM_SHADOW_H
#define RSM_SHADOW_H

#include "rsm_light.h"
#include "rsm_rays.h"

typedef struct rsm_shadow_map {
    rsm_light_views views;
    float *depth[RSM_MAX_VIEWS]; /* width x height per view; FLT_MAX where nothing is */
    int32_t *tri[RSM_MAX_VIEWS]; /* the triangle seen in each texel, -1 where none */
    const float *tri_plane;      /* per scene triangle: unit normal and n . p (not owned) */
    const rsm_scene *scene;      /* the triangles the texels name (not owned) */
    /* Per view, texels near which a triangle thinner than about a texel lies that no texel of
       their 3 x 3 window names: the map cannot see it, so a hard shadow there is found by a
       ray (NULL: no such texel). */
    unsigned char *thin[RSM_MAX_VIEWS];
    int64_t n_thin;              /* such texels over all views */
    /* A light with a radius: per view, per tile of RSM_SHADOW_TILE x RSM_SHADOW_TILE texels,
       the least and the greatest depth of its texels (2 floats), and the one triangle its
       texels name (-1: none, -2: more than one). They let a fragment's soft shadow be found
       wholly lit or wholly dark a tile at a time (rsm_shadow_visibility_n). */
    float *tile_depth[RSM_MAX_VIEWS];
    int32_t *tile_tri[RSM_MAX_VIEWS];
    const rsm_rays *rays;        /* set before shading when n_thin > 0 (not owned) */
} rsm_shadow_map;

/* Texels of border each face keeps so that filter taps stay inside it. */
enum { RSM_SHADOW_MARGIN = 16 };
/* Texels per side of a soft shadow's tiles. */
enum { RSM_SHADOW_TILE = 4 };

/* Renders the faces of the light's shadow map that can hold a visible receiver (all faces
   when `cull` is 0). tri_plane: 4 floats per scene triangle (rsm_triangle_planes). */
rsm_status rsm_shadow_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_light *light,
                            int size, rsm_bounds scene_bounds, rsm_bounds visible, int cull,
                            const float *tri_plane, rsm_shadow_map *sm);

/* Unit normal and n . p of every triangle (zero normal for a degenerate one), 4 floats each. */
void rsm_triangle_planes(const rsm_scene *scene, float *dst);
void rsm_shadow_free(rsm_ctx *ctx, rsm_shadow_map *sm);

/* Fraction in [0, 1] of the light that reaches x, a point of triangle `own_tri`. ng: geometric
   normal facing the viewer; wi: unit direction to the light; dist: distance to it (FLT_MAX for
   a sun); `rnd` a per-sample hash that rotates the filter taps.
   A light without radius casts a hard shadow, and the test is exact: the map only says which
   triangles lie around x's projection, and the ray from x to the light is intersected with
   those triangles, so no bias, filter or texel size decides where a shadow ends. Where the map
   cannot name the triangle in the way (one thinner than a texel: a wire, a pole, a chair leg;
   sm->thin), the ray is traced through the whole scene (sm->rays) instead.
   A light radius (or a sun's angle) widens a filter with the blocker distance (PCSS, Fernando
   2005): an approximation of the penumbra, not a sampled area light. */
float rsm_shadow_visibility(const rsm_shadow_map *sm, const rsm_light *light, v3 x, v3 ng,
                            int32_t own_tri, v3 wi, float dist, uint32_t rnd);

/* rsm_shadow_visibility of n points of triangle own_tri (a pixel's samples on it) into
   vis[0..n-1], each toward the light from its own point; rnd: the samples' hashes, read only
   for a light with a radius (NULL otherwise). A hard shadow reads the map once for all of them;
   a sample may then be shadowed by a triangle just outside its own 3 x 3 texels that its ray
   crosses (exact, as the rest of the test). A soft shadow whose every filter tap of every point
   would be lit, or every one dark, is found so from the map's tiles, with the value each
   point's own test gives (up to the rounding of its bilinear weights' sum). */
void rsm_shadow_visibility_n(const rsm_shadow_map *sm, const rsm_light *light, int n,
                             const v3 *x, v3 ng, int32_t own_tri, const uint32_t *rnd,
                             float *vis);

#endif
