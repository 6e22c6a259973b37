/* rsm_bsdf.h: what a material reflects (rsm.h's mat_bsdf), as Cycles of each Blender version
 * evaluates it.
 *
 * Diffuse lobes, as ratios to Lambert's: a surface of albedo rho reflects rho / pi x g(L, V)
 * x cos(L) of the light from L toward V.
 *   RSM_DIFFUSE_LAMBERT: g = 1.
 *   RSM_DIFFUSE_BURLEY: Blender 3.x's Principled BSDF, Burley's "Disney" diffuse as Cycles
 *     evaluates it (kernel/closure/bsdf_principled_diffuse.h, its full lobe): with
 *     F(u) = (1 - u)^5 and RR = roughness (1 + L.V),
 *       g = (1 - F(N.V) / 2) (1 - F(N.L) / 2) + RR (F_L + F_V + F_L F_V (RR - 1)).
 * Where the light comes from many directions at once (the bounce, the world's light), a
 * surface is given the lobe's cosine-weighted mean over the directions of the light,
 *   a(V) = 1/pi x integral over the hemisphere of g(L, V) cos(L) dL,
 * exact for light the same from every direction; it is also what the lobe reflects in all of
 * the light arriving from V (g is symmetric in L and V): an RSM texel's reflected flux.
 *
 * Specular lobes (GGX, alpha = roughness^2, D(h) = alpha^2 / (pi (1 + (alpha^2 - 1) cos^2)^2)):
 *   f = F(L.H) D G / (4 cos(L) cos(V)), G Smith's: separable (G1(L) G1(V)) in 3.x, height-
 *   correlated (1 / (1 + Lambda(L) + Lambda(V))) in 4.x. Nothing below alpha^2 = 1e-7 (3.x),
 *   5e-7 (4.x): Cycles treats those as mirrors, which reflect no point light.
 *   RSM_SPEC_PRINCIPLED_3: F = c0 (1 - F_H) + F_H, F_H the dielectric Fresnel of the IOR
 *     2 / (1 - sqrt(0.08 Specular)) - 1 rescaled from its F0..1 to 0..1, c0 = 0.08 Specular x
 *     mix(1, the base colour's hue, Specular Tint) x (1 - Metallic) + base x Metallic; the
 *     diffuse is x (1 - Metallic).
 *   RSM_SPEC_PRINCIPLED_4: a metal lobe of weight Metallic, F = F82-tint (F0 = base, F82 =
 *     Specular Tint), and a dielectric lobe of weight 1 - Metallic, F = mix(f0, 1, s) with
 *     f0 = F0(IOR) x 2 Specular IOR Level x Specular Tint and s the dielectric Fresnel of the
 *     IOR this f0 gives, rescaled from its F0..1; the diffuse is x (1 - Metallic) x (1 - the
 *     dielectric lobe's albedo toward V), Cycles' layering.
 *   RSM_SPEC_GLOSSY_3 / _4: F = the colour, G as above.
 * Multiscatter GGX (4.x's default) multiplies a lobe by 1 + F_ms (1 - E(V)) / E(V), Cycles'
 * energy compensation: E the lobe's albedo with F = 1, F_ms = F_ss E_avg / (1 - F_ss (1 -
 * E_avg)), F_ss the Fresnel's cosine-weighted mean. The tables E, E_avg and the dielectric's
 * lobe-averaged s are integrated here per material when the render starts (Cycles reads
 * precomputed tables of the same integrals). 3.x's stochastic multiscatter GGX gets the same
 * compensation, with 3.x's G. */
#ifndef RSM_BSDF_H
#define RSM_BSDF_H

#include "rsm.h"
#include "rsm_context.h"
#include "rsm_math.h"

/* g(L, V) of a diffuse lobe: the cosines of L and V to the normal (clamped to [0, 1]), L.V. */
float rsm_diffuse_lobe(int model, float roughness, float cos_l, float cos_v, float cos_lv);

/* a(V) of a diffuse lobe, exactly (its integral in closed form), cos_v clamped to [0, 1]. */
float rsm_diffuse_albedo(int model, float roughness, float cos_v);

/* The largest a(V) over every direction (1 for Lambert; Burley's is at grazing V). */
float rsm_diffuse_albedo_max(int model, float roughness);

enum { RSM_LOBE_MU = 33 }; /* view cosines of the per-material tables: i / 32 */

/* One material's lobes, ready to evaluate. */
typedef struct rsm_lobe {
    int model;            /* enum rsm_diffuse_model */
    float roughness;
    float diffuse_scale;  /* 1 - metallic for the Principled BSDF, else 1 */
    int spec;             /* enum rsm_spec_model; RSM_SPEC_NONE where it reflects nothing */
    float weight;         /* spec_weight */
    float metallic;
    float alpha2;
    int correlated;       /* 4.x's height-correlated G */
    int compensate;       /* multiscatter energy compensation */
    float eta, F0_eta;    /* the dielectric Fresnel's IOR and its F0 (PRINCIPLED_3 and _4) */
    v3 f0;                /* PRINCIPLED_3: 0.08 Specular x the tint's white part (the base's
                             hue part is added per point); PRINCIPLED_4: the dielectric's f0;
                             GLOSSY: the colour */
    float tint3;          /* PRINCIPLED_3's Specular Tint */
    v3 f82;               /* PRINCIPLED_4's metal F82 tint */
    int dielectric;       /* PRINCIPLED_4: the dielectric lobe exists (its IOR is not 1) */
    float s_avg;          /* PRINCIPLED_3, _4: the dielectric Fresnel's F0..1 share, averaged */
    float E[RSM_LOBE_MU]; /* GGX albedo with F = 1 at each view cosine */
    float E_avg;
    float s[RSM_LOBE_MU]; /* PRINCIPLED_4: the dielectric's lobe-averaged s at each view cosine */
    float layer[RSM_LOBE_MU]; /* what the diffuse keeps under the dielectric (PRINCIPLED_4; else 1) */
    float layer_mean;     /* its cosine-weighted mean over the view directions */
    float albedo_mean;    /* the diffuse lobe's a(V), likewise */
} rsm_lobe;

/* Every material's lobes (n_materials of them, from the caller's allocator), or *out = NULL
   when no material has anything but Lambert's diffuse (nothing of this file is then needed). */
rsm_status rsm_lobes_prepare(rsm_ctx *ctx, const rsm_scene *scene, rsm_lobe **out);

/* What the diffuse of a material reflects, as a factor of rho / pi x the irradiance, of a
   light from L toward V (the cosines to the normal, L.V). */
float rsm_lobe_diffuse(const rsm_lobe *lobe, float cos_l, float cos_v, float cos_lv);
/* ... of light from every direction alike, toward V. */
float rsm_lobe_diffuse_view(const rsm_lobe *lobe, float cos_v);
/* ... of the light from L, toward every direction (an RSM texel). */
float rsm_lobe_diffuse_out(const rsm_lobe *lobe, float cos_l);
/* ... of light from every direction alike, toward every direction (its cosine-weighted mean
   over both: a bounce point's reflectance). */
float rsm_lobe_diffuse_mean(const rsm_lobe *lobe);
/* The largest of these over every direction. */
float rsm_lobe_diffuse_max(const rsm_lobe *lobe);
/* What the diffuse colour is multiplied by toward V: Cycles' Diffuse Color is the base
   colour x this ((1 - metallic) x the layering's share; Burley's lobe is in the light). */
float rsm_lobe_diffuse_color(const rsm_lobe *lobe, float cos_v);

/* The specular BRDF (1/sr) from L toward V, base = the point's base colour; n, l, v unit. */
v3 rsm_lobe_specular(const rsm_lobe *lobe, v3 base, v3 n, v3 l, v3 v);
/* Its colour toward V (Cycles' Glossy Color: each lobe's weight x its Fresnel at V). */
v3 rsm_lobe_glossy_color(const rsm_lobe *lobe, v3 base, float cos_v);

#endif
