/* rsm_bsdf.h: the diffuse lobes a material can have (rsm.h's mat_bsdf), as ratios to Lambert's:
 * a surface of albedo rho reflects rho / pi x g(L, V) x cos(L) of the light from L toward V.
 *
 *   RSM_DIFFUSE_LAMBERT: g = 1 (the Diffuse BSDF, and Blender 4.x's Principled BSDF, whose
 *     diffuse is Lambert's; its specular layer is not rendered).
 *   RSM_DIFFUSE_BURLEY: Blender 3.x's Principled BSDF, Burley's "Disney" diffuse as Cycles
 *     evaluates it (kernel/closure/bsdf_principled_diffuse.h, its full lobe): with
 *     F(u) = (1 - u)^5 and RR = roughness (1 + L.V),
 *       g = (1 - F(N.V) / 2) (1 - F(N.L) / 2) + RR (F_L + F_V + F_L F_V (RR - 1)).
 *     Darker than Lambert facing the light at roughness 0, brighter at grazing angles as the
 *     roughness grows (its retro-reflection).
 *
 * Where the light comes from many directions at once (the bounce, the world's light), a
 * surface is given the lobe's cosine-weighted mean over the directions of the light:
 *   a(V) = 1/pi x integral over the hemisphere of g(L, V) cos(L) dL,
 * which is exact for light the same from every direction, and which is also what the lobe
 * reflects in all of the light arriving from V (g is symmetric in L and V): the RSM texels'
 * reflected flux, Phi = rho a(light's direction) x the flux arriving. */
#ifndef RSM_BSDF_H
#define RSM_BSDF_H

#include "rsm.h"
#include "rsm_math.h"

/* g(L, V) of a lobe: the cosines of L and V to the normal (clamped to [0, 1]) and L.V. */
float rsm_diffuse_lobe(int model, float roughness, float cos_l, float cos_v, float cos_lv);

/* a(V) of a lobe, exactly (its integral in closed form), cos_v clamped to [0, 1]. */
float rsm_diffuse_albedo(int model, float roughness, float cos_v);

/* The largest a(V) over every direction (1 for Lambert; Burley's is at grazing V). */
float rsm_diffuse_albedo_max(int model, float roughness);

/* Material m's lobe (Lambert where the scene has no mat_bsdf). */
static inline int rsm_material_model(const rsm_scene *sc, size_t m)
{
    return sc->mat_bsdf ? (int)sc->mat_bsdf[RSM_BSDF_STRIDE * m + RSM_B_model] : RSM_DIFFUSE_LAMBERT;
}
static inline float rsm_material_roughness(const rsm_scene *sc, size_t m)
{
    return sc->mat_bsdf ? sc->mat_bsdf[RSM_BSDF_STRIDE * m + RSM_B_roughness] : 0.0f;
}

/* Whether any material's lobe is not Lambert's (else nothing of this file is needed). */
int rsm_scene_has_lobes(const rsm_scene *sc);

#endif
