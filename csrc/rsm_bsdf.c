/* rsm_bsdf.c: the diffuse lobes (rsm_bsdf.h). */
#include "rsm_bsdf.h"

#include <math.h>

static float schlick_weight(float u)
{
    const float m = 1.0f - clampf(u, 0.0f, 1.0f);
    const float m2 = m * m;
    return m2 * m2 * m;
}

float rsm_diffuse_lobe(int model, float roughness, float cos_l, float cos_v, float cos_lv)
{
    if (model != RSM_DIFFUSE_BURLEY) return 1.0f;
    const float fl = schlick_weight(cos_l), fv = schlick_weight(cos_v);
    const float rr = roughness * (1.0f + cos_lv);
    return (1.0f - 0.5f * fv) * (1.0f - 0.5f * fl) + rr * (fl + fv + fl * fv * (rr - 1.0f));
}

/* a(V) of Burley's lobe. Averaged over the azimuth of L, with c = 1 + mu_l mu_v:
     <RR> = r c,  <RR^2> = r^2 (c^2 + (1 - mu_l^2)(1 - mu_v^2) / 2),
   and a = 2 x integral over mu_l in [0, 1] of <g> mu_l, whose terms are the moments
     integral of mu^k = 1 / (k + 1),  J_k = integral of (1 - mu)^5 mu^k = 5! k! / (k + 6)!. */
float rsm_diffuse_albedo(int model, float roughness, float cos_v)
{
    if (model != RSM_DIFFUSE_BURLEY) return 1.0f;
    const double J1 = 1.0 / 42.0, J2 = 1.0 / 168.0, J3 = 1.0 / 504.0;
    const double mv = clampf(cos_v, 0.0f, 1.0f), fv = schlick_weight((float)mv);
    const double r = roughness;
    const double lambert = (1.0 - 0.5 * fv) * (0.5 - 0.5 * J1);
    const double retro = r * (fv * (0.5 + mv / 3.0) + (J1 + mv * J2));
    const double both = fv * (r * r * (J1 + 2.0 * mv * J2 + mv * mv * J3 +
                                       0.5 * (1.0 - mv * mv) * (J1 - J3)) -
                              r * (J1 + mv * J2));
    return (float)(2.0 * (lambert + retro + both));
}

/* a(V) is a polynomial of degree 7 in mu_v; its maximum is taken over 257 cosines and raised
   by 1 %: its slope is below 2.5 for every roughness in [0, 1] (measured, 2.44 at roughness 0),
   so between two cosines 1/256 apart it exceeds the larger of their values by less than 0.005,
   inside the 1 % of their maximum (0.976 or more at every roughness). */
float rsm_diffuse_albedo_max(int model, float roughness)
{
    if (model != RSM_DIFFUSE_BURLEY) return 1.0f;
    float most = 0.0f;
    for (int i = 0; i <= 256; i++)
        most = fmaxf(most, rsm_diffuse_albedo(model, roughness, (float)i / 256.0f));
    return most * 1.01f;
}

int rsm_scene_has_lobes(const rsm_scene *sc)
{
    if (!sc->mat_bsdf) return 0;
    for (size_t m = 0; m < sc->n_materials; m++)
        if (rsm_material_model(sc, m) != RSM_DIFFUSE_LAMBERT) return 1;
    return 0;
}
