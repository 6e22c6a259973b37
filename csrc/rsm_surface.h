/* rsm_surface.h: a surface point's detail beyond its colour: its shading normal from a Normal
 * Map or Bump node (rsm_shading_normal_at), and its alpha (rsm_alpha_at), as Cycles evaluates
 * them. The material's row of mat_detail (RSM_DETAIL_COLUMNS) says what each reads: a constant,
 * an image texture at the point's UV, or the material program's output (RSM_DETAIL_PROGRAM).
 * A scene without mat_detail has neither: every call below then returns at its first test,
 * and no stage does any of this work. */
#ifndef RSM_SURFACE_H
#define RSM_SURFACE_H

#include "rsm.h"
#include "rsm_math.h"

/* Purpose of the alpha test's hash (apart from the pixel hashes of rsm_pipeline.h). */
enum { RSM_ALPHA_PURPOSE = 0xA1u };

/* The material's detail row, or NULL when the scene has none. */
static inline const float *rsm_detail_row(const rsm_scene *sc, size_t m)
{
    return sc->mat_detail ? sc->mat_detail + (size_t)RSM_DETAIL_STRIDE * m : NULL;
}

/* Whether material m's shading normal is perturbed (a Normal Map or a Bump). */
static inline int rsm_material_has_normal_detail(const rsm_scene *sc, size_t m)
{
    const float *d = rsm_detail_row(sc, m);
    return d && d[RSM_D_normal_space] != (float)RSM_NORMAL_NONE;
}

/* Whether material m's perturbed normal is raised where it would mirror the view below the
   surface (rsm_valid_reflection). */
static inline int rsm_material_raises_normal(const rsm_scene *sc, size_t m)
{
    const float *d = rsm_detail_row(sc, m);
    return d && d[RSM_D_normal_space] != (float)RSM_NORMAL_NONE &&
           d[RSM_D_terminator] == (float)RSM_TERMINATOR_3X;
}

/* Whether material m's Bump differentiates over the view's pixels (rsm_shading_normal_at's
   dp). */
static inline int rsm_material_bump_in_pixels(const rsm_scene *sc, size_t m)
{
    const float *d = rsm_detail_row(sc, m);
    return d && d[RSM_D_normal_space] == (float)RSM_NORMAL_BUMP && d[RSM_D_bump_step] > 0.0f;
}

/* Whether material m can be less than opaque anywhere: the camera, the shadows and the RSMs
   test its alpha; an opaque material (alpha 1, no alpha texture or program alpha) is never
   tested. */
static inline int rsm_material_alpha_tested(const rsm_scene *sc, size_t m)
{
    const float *d = rsm_detail_row(sc, m);
    return d && (d[RSM_D_alpha] < 1.0f || d[RSM_D_alpha_texture] != -1.0f);
}

/* Whether any material is alpha-tested. */
int rsm_scene_has_alpha(const rsm_scene *sc);

/* The shading normal of triangle tri at (b1, b2), in the mesh's orientation (before a view
   flips it to the side it sees): `n` is the interpolated vertex normal (unit; the face's
   on a flat face); dp: the surface's offsets for one pixel of the view along its x and y
   (NULL: unknown; a Bump then takes its texture's own differences). The material's Normal Map (tangent space with the vertex tangents,
   object space through its detail row's matrix, world space) or Bump perturbs it; without
   either, n itself. Always unit and finite: a perturbation that comes out zero or not finite
   gives n. */
v3 rsm_shading_normal_at(const rsm_scene *sc, int32_t tri, float b1, float b2, v3 n,
                         const v3 *dp);

/* rsm_surface_at's part for a scene with mat_detail: n, the interpolated normal as the view
   sees it (flipped with ng, the geometric one, when the triangle is seen from `behind`),
   gives the material's perturbed normal (rsm_shading_normal_at, in the mesh's orientation,
   then flipped likewise), raised where its terminator says (rsm_valid_reflection, the view
   `toward` the viewer, any length); dp as rsm_shading_normal_at's, in either orientation.
   Unchanged for a material without a Normal Map or Bump. */
v3 rsm_surface_detail(const rsm_scene *sc, int32_t tri, float b1, float b2, v3 toward,
                      int behind, v3 n, v3 ng, const v3 *dp);

/* Blender 3.x Cycles' correction of a shading normal n (unit) whose mirror image of the view
   direction I (unit, toward the viewer) would fall below the surface of geometric normal ng
   (unit, on the viewer's side): n turned toward ng, in their plane, just enough that the
   reflection rises min(0.9 I.ng, 0.01) above the surface (its ensure_valid_reflection).
   Cycles 3.x applies it to every BSDF's normal, 4.x (in another form) to its glossy BSDFs'
   only; here to perturbed normals (a Normal Map's or a Bump's) where the material's
   terminator is RSM_TERMINATOR_3X (the 3.x add-on's), for its diffuse and its specular lobe alike, so that
   the interpolated normals of other surfaces stay as they are. */
v3 rsm_valid_reflection(v3 ng, v3 I, v3 n);

/* The factor Cycles dims a light from unit direction wi by at a point of triangle tri whose
   normal a Normal Map or Bump perturbed to n (unit, on the side of ng, the geometric normal,
   that the viewer sees), by the material's terminator: Blender 3.x's bump shadowing term
   (Chiang, Li and Burley 2019: g = ng.wi / (n.wi ng.n), -g^3 + g^2 + g below 1), 4.x's
   microfacet shadowing (Conty Estevez, Lecocq and Stein 2019: GGX's G1 toward wi about the
   interpolated normal, its alpha^2 = tan^2 of the angle between that normal and n over 8);
   1 for other materials. Applied to the diffuse light of the lights. */
float rsm_bump_shadowing(const rsm_scene *sc, int32_t tri, float b1, float b2, v3 ng, v3 n, v3 wi);

/* Alpha of triangle tri at (b1, b2) in [0, 1]: the material's constant times its alpha
   texture's alpha plane (tex_alpha) at the point's UV, or times its program's alpha output;
   1 for an opaque material. */
float rsm_alpha_at(const rsm_scene *sc, int32_t tri, float b1, float b2);

/* The hashed alpha test of one sample (Cycles' stochastic transparency): whether the surface
   is there for a sample whose hash is h, with probability alpha. */
static inline int rsm_alpha_passes(const rsm_scene *sc, int32_t tri, float b1, float b2,
                                   uint32_t h)
{
    return rsm_u01(h) < rsm_alpha_at(sc, tri, b1, b2);
}

/* The same test with its uniform threshold u in [0, 1) given (a stratified one). */
static inline int rsm_alpha_passes_u(const rsm_scene *sc, int32_t tri, float b1, float b2,
                                     float u)
{
    return u < rsm_alpha_at(sc, tri, b1, b2);
}

#endif
