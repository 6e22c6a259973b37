/* rsm_bsdf.c: the materials' lobes, diffuse and specular (rsm_bsdf.h). */
#include "rsm_bsdf.h"

#include <math.h>
#include <string.h>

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


/* ---- Specular lobes ---------------------------------------------------------------------- */

/* Fresnel reflectance of unpolarized light at a dielectric boundary of relative IOR eta, at
   cosine c to the normal (1 past the critical angle). */
static float fresnel_dielectric(float c, float eta)
{
    c = fabsf(c);
    float g = eta * eta - 1.0f + c * c;
    if (g <= 0.0f) return 1.0f;
    g = sqrtf(g);
    const float a = (g - c) / (g + c);
    const float b = (c * (g + c) - 1.0f) / (c * (g - c) + 1.0f);
    return 0.5f * a * a * (1.0f + b * b);
}

static float f0_from_ior(float eta)
{
    const float k = (eta - 1.0f) / (eta + 1.0f);
    return k * k;
}

/* The dielectric Fresnel rescaled from its F0..1 to 0..1 (3.x's F_H, 4.x's s). */
static float fresnel_share(const rsm_lobe *lb, float c)
{
    if (lb->eta == 1.0f) return 0.0f;
    return (fresnel_dielectric(c, lb->eta) - lb->F0_eta) / (1.0f - lb->F0_eta);
}

static float ggx_lambda(float alpha2, float c)
{
    const float c2 = fmaxf(c * c, 1e-12f);
    return 0.5f * (sqrtf(1.0f + alpha2 * fmaxf(1.0f / c2 - 1.0f, 0.0f)) - 1.0f);
}

static float ggx_G(const rsm_lobe *lb, float cos_l, float cos_v)
{
    const float a = ggx_lambda(lb->alpha2, cos_l), b = ggx_lambda(lb->alpha2, cos_v);
    return lb->correlated ? 1.0f / (1.0f + a + b) : 1.0f / ((1.0f + a) * (1.0f + b));
}

static float ggx_D(float alpha2, float cos_h)
{
    const float t = 1.0f + (alpha2 - 1.0f) * cos_h * cos_h;
    return alpha2 / ((float)RSM_PI * t * t);
}

static float table_at(const float *t, float mu)
{
    const float x = clampf(mu, 0.0f, 1.0f) * (float)(RSM_LOBE_MU - 1);
    int i = (int)x;
    if (i > RSM_LOBE_MU - 2) i = RSM_LOBE_MU - 2;
    const float f = x - (float)i;
    return t[i] + (t[i + 1] - t[i]) * f;
}

/* 1 + F_ms (1 - E) / E per channel: the multiscatter energy compensation. */
static v3 compensation(const rsm_lobe *lb, v3 Fss, float cos_v)
{
    if (!lb->compensate) return v3_make(1, 1, 1);
    const float E = table_at(lb->E, cos_v), missing = (1.0f - E) / E, Ea = lb->E_avg;
    const float f[3] = {Fss.x, Fss.y, Fss.z};
    float c[3];
    for (int k = 0; k < 3; k++) c[k] = 1.0f + f[k] * Ea / (1.0f - f[k] * (1.0f - Ea)) * missing;
    return v3_make(c[0], c[1], c[2]);
}

/* E + F_ms (1 - E): what the compensated lobe's weight holds of E (Cycles' albedo estimate). */
static v3 compensated_albedo(const rsm_lobe *lb, v3 Fss, float cos_v)
{
    if (!lb->compensate) return v3_make(1, 1, 1);
    return v3_mul(compensation(lb, Fss, cos_v), table_at(lb->E, cos_v));
}

/* 3.x's c0 at a point of base colour `base`. */
static v3 principled3_c0(const rsm_lobe *lb, v3 base)
{
    const float lum = 0.3f * base.x + 0.6f * base.y + 0.1f * base.z;
    const v3 hue = lum > 0.0f ? v3_mul(base, 1.0f / lum) : v3_make(1, 1, 1);
    const v3 tint = v3_add(v3_mul(v3_make(1, 1, 1), 1.0f - lb->tint3), v3_mul(hue, lb->tint3));
    return v3_add(v3_mul(v3_hadamard(lb->f0, tint), 1.0f - lb->metallic), v3_mul(base, lb->metallic));
}

static v3 mix_white(v3 f0, float s)
{
    return v3_add(v3_mul(f0, 1.0f - s), v3_make(s, s, s));
}

/* 4.x's F82-tint Fresnel of the metal (F0 = base) and its B. */
static v3 f82_b(const rsm_lobe *lb, v3 base)
{
    if (lb->f82.x == 1.0f && lb->f82.y == 1.0f && lb->f82.z == 1.0f) return v3_make(0, 0, 0);
    const float f = 6.0f / 7.0f, f5 = f * f * f * f * f;
    const v3 schlick = v3_add(v3_mul(base, 1.0f - f5), v3_make(f5, f5, f5));
    return v3_hadamard(v3_mul(schlick, 7.0f / (f5 * f)), v3_sub(v3_make(1, 1, 1), lb->f82));
}

static v3 f82(v3 base, v3 b, float c)
{
    const float m = 1.0f - clampf(c, 0.0f, 1.0f), m5 = m * m * m * m * m;
    const v3 F = v3_sub(mix_white(base, m5), v3_mul(b, c * m5 * m));
    return v3_make(clampf(F.x, 0, 1), clampf(F.y, 0, 1), clampf(F.z, 0, 1));
}

static v3 f82_fss(v3 base, v3 b)
{
    return v3_sub(mix_white(base, 1.0f / 21.0f), v3_mul(b, 1.0f / 126.0f));
}

v3 rsm_lobe_specular(const rsm_lobe *lb, v3 base, v3 n, v3 l, v3 v)
{
    const float cl = v3_dot(n, l), cv = v3_dot(n, v);
    if (lb->spec == RSM_SPEC_NONE || !(cl > 0.0f) || !(cv > 0.0f)) return v3_make(0, 0, 0);
    const v3 h = v3_normalize_or(v3_add(l, v), n);
    const float ch = v3_dot(n, h), clh = v3_dot(l, h);
    const float common = ggx_D(lb->alpha2, ch) * ggx_G(lb, cl, cv) / (4.0f * cl * cv) * lb->weight;
    v3 F;
    switch (lb->spec) {
    case RSM_SPEC_PRINCIPLED_3: {
        const v3 c0 = principled3_c0(lb, base);
        F = v3_hadamard(mix_white(c0, fresnel_share(lb, clh)),
                        compensation(lb, mix_white(c0, lb->s_avg), cv));
        break;
    }
    case RSM_SPEC_PRINCIPLED_4: {
        const v3 b = f82_b(lb, base);
        F = v3_mul(v3_hadamard(f82(base, b, clh), compensation(lb, f82_fss(base, b), cv)),
                   lb->metallic);
        if (lb->dielectric)
            F = v3_add(F, v3_mul(v3_hadamard(mix_white(lb->f0, fresnel_share(lb, clh)),
                                             compensation(lb, mix_white(lb->f0, lb->s_avg), cv)),
                                 1.0f - lb->metallic));
        break;
    }
    default: /* the Glossy BSDF */
        F = v3_hadamard(lb->f0, compensation(lb, lb->f0, cv));
        break;
    }
    return v3_mul(F, common);
}

v3 rsm_lobe_glossy_color(const rsm_lobe *lb, v3 base, float cos_v)
{
    if (lb->spec == RSM_SPEC_NONE) return v3_make(0, 0, 0);
    const float c = clampf(cos_v, 0.0f, 1.0f);
    v3 F;
    switch (lb->spec) {
    case RSM_SPEC_PRINCIPLED_3:
        F = mix_white(principled3_c0(lb, base), fresnel_share(lb, c));
        break;
    case RSM_SPEC_PRINCIPLED_4: {
        const v3 b = f82_b(lb, base);
        F = v3_mul(v3_hadamard(f82(base, b, c), compensated_albedo(lb, f82_fss(base, b), c)),
                   lb->metallic);
        if (lb->dielectric)
            F = v3_add(F, v3_mul(v3_hadamard(mix_white(lb->f0, table_at(lb->s, c)),
                                             compensated_albedo(lb, mix_white(lb->f0, lb->s_avg), c)),
                                 1.0f - lb->metallic));
        break;
    }
    case RSM_SPEC_GLOSSY_4:
        F = v3_hadamard(lb->f0, compensated_albedo(lb, lb->f0, c));
        break;
    default:
        F = lb->f0;
        break;
    }
    return v3_mul(F, lb->weight);
}

/* ---- Diffuse, weighted by the specular layer -------------------------------------------- */

float rsm_lobe_diffuse(const rsm_lobe *lb, float cos_l, float cos_v, float cos_lv)
{
    return rsm_diffuse_lobe(lb->model, lb->roughness, cos_l, cos_v, cos_lv) * lb->diffuse_scale *
           table_at(lb->layer, cos_v);
}

float rsm_lobe_diffuse_view(const rsm_lobe *lb, float cos_v)
{
    return rsm_diffuse_albedo(lb->model, lb->roughness, cos_v) * lb->diffuse_scale *
           table_at(lb->layer, cos_v);
}

float rsm_lobe_diffuse_out(const rsm_lobe *lb, float cos_l)
{
    return rsm_diffuse_albedo(lb->model, lb->roughness, cos_l) * lb->diffuse_scale * lb->layer_mean;
}

float rsm_lobe_diffuse_color(const rsm_lobe *lb, float cos_v)
{
    return lb->diffuse_scale * table_at(lb->layer, cos_v);
}

float rsm_lobe_diffuse_mean(const rsm_lobe *lb)
{
    return lb->albedo_mean * lb->diffuse_scale * lb->layer_mean;
}

float rsm_lobe_diffuse_max(const rsm_lobe *lb)
{
    return rsm_diffuse_albedo_max(lb->model, lb->roughness) * lb->diffuse_scale;
}

/* ---- Tables ---------------------------------------------------------------------------- */

/* E(mu) (the GGX albedo with F = 1) and, for a dielectric, s(mu) (its lobe-averaged Fresnel
   share over E), by the midpoint rule over half-vectors drawn by D(h) cos(h): with
   u in (0, 1), tan^2(h) = alpha^2 u / (1 - u), the integral of f cos(L) dL is the mean of
   G (V.H) / (cos(V) cos(h)). u = 1 - (1 - t)^2 over t's midpoints puts more nodes where the
   reflected direction meets the horizon. 64 x 48 nodes (the azimuth over half the circle, V's
   plane being a mirror of the lobe): within 1e-3 of a 4096 x 256 rule at view cosines of 0.1
   and more, 4e-3 at 0.02, for roughness 0.2 to 1 (measured). */
enum { NODES_U = 64, NODES_PHI = 48 };

static void integrate_tables(rsm_lobe *lb)
{
    for (int i = 0; i < RSM_LOBE_MU; i++) {
        const float mu = fmaxf((float)i / (float)(RSM_LOBE_MU - 1), 1e-3f);
        const v3 V = v3_make(sqrtf(1.0f - mu * mu), 0.0f, mu);
        double e = 0.0, es = 0.0;
        for (int a = 0; a < NODES_U; a++) {
            const float t = ((float)a + 0.5f) / (float)NODES_U;
            const float u = 1.0f - (1.0f - t) * (1.0f - t), du = 2.0f * (1.0f - t);
            const float tan2 = lb->alpha2 * u / (1.0f - u);
            const float ch = 1.0f / sqrtf(1.0f + tan2), sh = sqrtf(fmaxf(1.0f - ch * ch, 0.0f));
            for (int b = 0; b < NODES_PHI; b++) {
                const float phi = (float)RSM_PI * ((float)b + 0.5f) / (float)NODES_PHI;
                const v3 H = v3_make(sh * cosf(phi), sh * sinf(phi), ch);
                const float vh = v3_dot(V, H);
                if (vh <= 0.0f) continue;
                const float cl = 2.0f * vh * ch - mu;
                if (cl <= 0.0f) continue;
                const double w = (double)ggx_G(lb, cl, mu) * vh / (mu * ch) * du;
                e += w;
                es += w * fresnel_share(lb, vh);
            }
        }
        const double n = (double)NODES_U * NODES_PHI;
        lb->E[i] = (float)fmin(e / n, 1.0);
        lb->s[i] = e > 0.0 ? (float)(es / e) : 0.0f;
    }
    /* E_avg = 2 x the integral of E mu, by the trapezoid rule over the table's cosines. */
    double avg = 0.0;
    for (int i = 0; i < RSM_LOBE_MU - 1; i++) {
        const double m0 = (double)i / (RSM_LOBE_MU - 1), m1 = (double)(i + 1) / (RSM_LOBE_MU - 1);
        avg += 0.5 * (lb->E[i] * m0 + lb->E[i + 1] * m1) * (m1 - m0);
    }
    lb->E_avg = (float)(2.0 * avg);
}

/* The dielectric Fresnel's cosine-weighted mean, as its F0..1 share (2 x the integral of
   F mu over 256 midpoints). */
static float fresnel_share_mean(const rsm_lobe *lb)
{
    double sum = 0.0;
    for (int i = 0; i < 256; i++) {
        const float mu = ((float)i + 0.5f) / 256.0f;
        sum += (double)fresnel_share(lb, mu) * mu;
    }
    return clampf((float)(2.0 * sum / 256.0), 0.0f, 1.0f);
}

static void prepare_lobe(const float *row, rsm_lobe *lb)
{
    memset(lb, 0, sizeof *lb);
    lb->model = (int)row[RSM_B_model];
    lb->roughness = row[RSM_B_roughness];
    lb->diffuse_scale = 1.0f;
    lb->eta = 1.0f;
    for (int i = 0; i < RSM_LOBE_MU; i++) lb->layer[i] = 1.0f;
    lb->layer_mean = 1.0f;
    const int spec = (int)row[RSM_B_spec_model];
    lb->weight = row[RSM_B_spec_weight];
    const float r = row[RSM_B_roughness], alpha = r * r;
    lb->alpha2 = alpha * alpha;
    lb->metallic = row[RSM_B_metallic];
    lb->correlated = spec == RSM_SPEC_PRINCIPLED_4 || spec == RSM_SPEC_GLOSSY_4;
    lb->compensate = row[RSM_B_multiscatter] != 0.0f;
    const v3 tint = v3_make(row[RSM_B_tint_r], row[RSM_B_tint_g], row[RSM_B_tint_b]);
    const float specular = row[RSM_B_specular];
    int reflects = 0;
    if (spec == RSM_SPEC_PRINCIPLED_3) {
        lb->diffuse_scale = 1.0f - lb->metallic;
        lb->eta = 2.0f / (1.0f - sqrtf(0.08f * specular)) - 1.0f;
        lb->f0 = v3_make(0.08f * specular, 0.08f * specular, 0.08f * specular);
        lb->tint3 = tint.x;
        /* 3.x takes single-scatter GGX at roughness 0.075 and below, whatever the choice. */
        if (r <= 0.075f) lb->compensate = 0;
        reflects = specular > 0.0f || lb->metallic > 0.0f;
    } else if (spec == RSM_SPEC_PRINCIPLED_4) {
        lb->diffuse_scale = 1.0f - lb->metallic;
        float f0 = f0_from_ior(row[RSM_B_ior]), eta = row[RSM_B_ior];
        if (specular != 0.5f) {
            f0 *= 2.0f * specular;
            const float q = sqrtf(clampf(f0, 0.0f, 0.99f));
            eta = (1.0f + q) / (1.0f - q);
        }
        lb->eta = eta;
        lb->dielectric = eta != 1.0f;
        lb->f0 = v3_make(clampf(f0 * tint.x, 0, 1), clampf(f0 * tint.y, 0, 1), clampf(f0 * tint.z, 0, 1));
        lb->f82 = v3_make(fminf(tint.x, 1.0f), fminf(tint.y, 1.0f), fminf(tint.z, 1.0f));
        reflects = lb->dielectric || lb->metallic > 0.0f;
    } else if (spec == RSM_SPEC_GLOSSY_3 || spec == RSM_SPEC_GLOSSY_4) {
        lb->f0 = tint;
        reflects = v3_max3(tint) > 0.0f;
    }
    /* a(V)'s cosine-weighted mean, 2 x the integral of a mu (the midpoint rule over 64
       cosines: a is a polynomial of degree 7 in mu, smooth). */
    double mean = 0.0;
    for (int i = 0; i < 64; i++) {
        const float mu = ((float)i + 0.5f) / 64.0f;
        mean += (double)rsm_diffuse_albedo(lb->model, lb->roughness, mu) * mu;
    }
    lb->albedo_mean = lb->model == RSM_DIFFUSE_LAMBERT ? 1.0f : (float)(2.0 * mean / 64.0);
    lb->F0_eta = f0_from_ior(lb->eta);
    if (spec == RSM_SPEC_NONE || !(lb->weight > 0.0f) || !reflects) return;
    integrate_tables(lb);
    lb->s_avg = fresnel_share_mean(lb);
    if (spec == RSM_SPEC_PRINCIPLED_4 && lb->dielectric) {
        /* Cycles' layering: the diffuse keeps 1 - the largest channel of the dielectric's
           albedo toward V (its compensated weight x mix(f0, 1, s)). */
        const v3 Fss = mix_white(lb->f0, lb->s_avg);
        double mean = 0.0;
        for (int i = 0; i < RSM_LOBE_MU; i++) {
            const float mu = (float)i / (float)(RSM_LOBE_MU - 1);
            const v3 albedo = v3_hadamard(mix_white(lb->f0, lb->s[i]), compensated_albedo(lb, Fss, mu));
            lb->layer[i] = clampf(1.0f - lb->weight * v3_max3(albedo), 0.0f, 1.0f);
        }
        for (int i = 0; i < RSM_LOBE_MU - 1; i++) {
            const double m0 = (double)i / (RSM_LOBE_MU - 1), m1 = (double)(i + 1) / (RSM_LOBE_MU - 1);
            mean += 0.5 * (lb->layer[i] * m0 + lb->layer[i + 1] * m1) * (m1 - m0);
        }
        lb->layer_mean = (float)(2.0 * mean);
    }
    /* Mirrors reflect no point light (Cycles does not evaluate them): the layer stays. */
    const float singular = lb->correlated ? 5e-7f : 1e-7f;
    if (lb->alpha2 > singular) lb->spec = spec;
}

static int lobe_is_lambert(const rsm_lobe *lb)
{
    if (lb->model != RSM_DIFFUSE_LAMBERT || lb->diffuse_scale != 1.0f || lb->spec != RSM_SPEC_NONE)
        return 0;
    for (int i = 0; i < RSM_LOBE_MU; i++)
        if (lb->layer[i] != 1.0f) return 0;
    return 1;
}

rsm_status rsm_lobes_prepare(rsm_ctx *ctx, const rsm_scene *sc, rsm_lobe **out)
{
    *out = NULL;
    if (!sc->mat_bsdf || sc->n_materials == 0) return RSM_OK;
    rsm_lobe *lobes = rsm_alloc(ctx, sc->n_materials, sizeof(rsm_lobe));
    if (!lobes) return RSM_ERR_NOMEM;
    int any = 0;
    for (size_t m = 0; m < sc->n_materials; m++) {
        prepare_lobe(sc->mat_bsdf + (size_t)RSM_BSDF_STRIDE * m, &lobes[m]);
        any |= !lobe_is_lambert(&lobes[m]);
    }
    if (!any) {
        rsm_free(ctx, lobes);
        return RSM_OK;
    }
    *out = lobes;
    return RSM_OK;
}
