/* rsm_light.h: the light model in Cycles' units, and the views (faces) a light's maps use. */
#ifndef RSM_LIGHT_H
#define RSM_LIGHT_H

#include <float.h>

#include "rsm.h"
#include "rsm_math.h"
#include "rsm_raster.h"

typedef struct rsm_light {
    int type, shape, use_shadow, use_rsm, map_size, spot_cos;
    v3 power;            /* colour x energy: W, or W/m^2 for a sun */
    v3 pos, dir;         /* dir: where it points, unit */
    frame3 frame;        /* x, y = the light's axes, z = -dir */
    float radius;        /* m; a sun's angular diameter, rad */
    float cos_half_spot, spot_smooth_inv; /* spot cone and blend (Cycles' smoothstep) */
    float size_x, size_y, area;           /* area light extent, m, and area, m^2 */
} rsm_light;

void rsm_light_load(const float *row, rsm_light *light);

/* The parts a light's direct light and shadows are computed in: a rectangular area light
   splits into its 2 x 2 quarters (each with the same radiance and its own shadow map, so that
   penumbrae come from where the light is, not from one point); any other light is one part.
   Returns the number of parts written to `parts` (at most RSM_MAX_PARTS). */
enum { RSM_MAX_PARTS = 4 };
int rsm_light_parts(const rsm_light *light, rsm_light *parts);

/* Radiant intensity (W/sr) a point, spot or area light sends along unit direction `w` (from
   the light); the spot cone and blend included. Zero for a sun. */
v3 rsm_light_intensity(const rsm_light *light, v3 w);
/* The same seen from dist m away: a spot with a radius has its cone's mask averaged over the
   directions toward its sphere, as Cycles samples it (a point in its cone's blend sees part of
   the sphere outside it). */
v3 rsm_light_intensity_from(const rsm_light *light, v3 w, float dist);

/* Unshadowed irradiance (W/m^2) at x on a surface with normal n, and the unit direction to the
   light and its distance (FLT_MAX for a sun) for the shadow test. */
v3 rsm_light_irradiance(const rsm_light *light, v3 x, v3 n, v3 *wi, float *dist);

/* The unit direction from x to the light and its distance (FLT_MAX for a sun); both are left
   as they are at the light's own point, where there is no direction. */
static inline void rsm_light_direction(const rsm_light *light, v3 x, v3 *wi, float *dist)
{
    if (light->type == RSM_LIGHT_SUN) {
        *wi = v3_neg(light->dir);
        *dist = FLT_MAX;
        return;
    }
    const v3 d = v3_sub(light->pos, x);
    const float d2 = v3_len2(d);
    if (!(d2 > 0.0f)) return;
    /* A receiver closer than a micrometre to a point light: the 1/d^2 stays finite (power is
       at most 1e20 W, so E stays below 1e31). */
    const float dl = sqrtf(fmaxf(d2, RSM_MIN_DIST2));
    *wi = v3_mul(d, 1.0f / dl);
    *dist = dl;
}

/* Axis-aligned bounds. */
typedef struct rsm_bounds { v3 lo, hi; int empty; } rsm_bounds;

/* Grows b to hold p (an empty b becomes the point). */
static inline void rsm_bounds_add(rsm_bounds *b, v3 p)
{
    if (b->empty) {
        b->lo = b->hi = p;
        b->empty = 0;
        return;
    }
    b->lo = v3_make(minf(b->lo.x, p.x), minf(b->lo.y, p.y), minf(b->lo.z, p.z));
    b->hi = v3_make(maxf(b->hi.x, p.x), maxf(b->hi.y, p.y), maxf(b->hi.z, p.z));
}

/* The faces a light's shadow map or RSM is made of. */
enum { RSM_MAX_VIEWS = 6 };
typedef struct rsm_light_views {
    int n;
    int cube;                     /* faces of a cube around the light, aligned to light->frame */
    int view_of_face[6];          /* cube face (+x, -x, +y, -y, +z, -z) -> view, -1 if absent */
    rsm_view view[RSM_MAX_VIEWS];
} rsm_light_views;

/* Chooses the views of `light` at `size` texels per side. `margin` texels of border keep
   filters inside a face. A sun's orthographic view covers `focus` (what the camera sees,
   grown by `grow` of its extent, clipped to the scene) and looks through all of `scene`.
   Faces whose frustum cannot contain any point of `need` are left out (NULL: keep all). */
void rsm_light_make_views(const rsm_light *light, int size, int margin, rsm_bounds scene,
                          rsm_bounds focus, float grow, const rsm_bounds *need,
                          rsm_light_views *views);

/* Whether some point of box b may lie inside the view's frustum (conservative: a box that
   straddles no single frustum plane's outside is kept). */
int rsm_view_may_see(const rsm_view *view, rsm_bounds b);

/* How many faces one map of the light has at most (1 for a sun or a spot up to 120 degrees,
   5 for an area light, 6 for a point light or a wider spot), before any are culled. */
int rsm_light_max_faces(const rsm_light *light);

/* Whether the light can reach a point of `visible`: some face of its maps looks at the box (a
   spot's cone, a point light's sphere), and for an area light the box is not wholly behind it.
   A sun reaches everything. `scene` bounds the whole scene. */
int rsm_light_reaches(const rsm_light *light, rsm_bounds scene, rsm_bounds visible);

/* The view of `views` that holds world point x (-1 if none): the cube face its direction falls
   in, or the single view. Inline: the shadow tests ask it for every camera sample. */
static inline int rsm_light_view_for(const rsm_light_views *views, const rsm_light *L, v3 x)
{
    if (views->n == 0) return -1;
    if (!views->cube) return 0;
    v3 d = frame_dir_to_local(&L->frame, v3_sub(x, L->pos));
    float ax = fabsf(d.x), ay = fabsf(d.y), az = fabsf(d.z);
    int face;
    if (ax >= ay && ax >= az) face = d.x >= 0 ? 0 : 1;
    else if (ay >= az) face = d.y >= 0 ? 2 : 3;
    else face = d.z >= 0 ? 4 : 5;
    return views->view_of_face[face];
}

#endif
