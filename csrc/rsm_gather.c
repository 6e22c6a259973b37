/* rsm_gather.c: the importance-sampled gather (Dachsbacher and Stamminger 2005, section 4).
 *
 * Around the receiver's projection (s, t) into a map, sample k lands at
 * (s + R xi1 sin 2 pi xi2, t + R xi1 cos 2 pi xi2), R in texels. With xi1 uniform the density
 * per unit map area is 1 / (2 pi r R) at distance r = R xi1, so the weight that makes the sum
 * converge to the sum over the texels in the disk is 2 pi R r / N = 2 pi R^2 xi1 / N (texel
 * area 1). The paper's xi1^2 weight is kept as an option, scaled by 3 pi R^2 / N so it is exact
 * for a constant integrand; it is biased otherwise. */
#include "rsm_gather.h"

#include <float.h>

static inline v3 texel_irradiance(const rsm_rsm_view *m, size_t i, v3 x, v3 n)
{
    const float fr = m->fr[i], fg = m->fg[i], fb = m->fb[i];
    if (fr == 0.0f && fg == 0.0f && fb == 0.0f) return v3_make(0, 0, 0);
    const v3 v = v3_make(x.x - m->px[i], x.y - m->py[i], x.z - m->pz[i]); /* x - x_p */
    const float d2 = v3_dot(v, v);
    if (!(d2 > 1e-20f)) return v3_make(0, 0, 0);
    const float cos_p = m->nx[i] * v.x + m->ny[i] * v.y + m->nz[i] * v.z; /* x d */
    const float cos_x = -(n.x * v.x + n.y * v.y + n.z * v.z);              /* x d */
    if (cos_p <= 0.0f || cos_x <= 0.0f) return v3_make(0, 0, 0);
    const float g = cos_p * cos_x / (d2 * (d2 + m->r2[i]));
    return v3_make(fr * g, fg * g, fb * g);
}

static v3 gather_view(const rsm_view *view, const rsm_rsm_view *m, const rsm_gather_params *p,
                      int n_samples, v3 x, v3 n, uint32_t rnd, int64_t *evals)
{
    v3 E = v3_make(0, 0, 0);
    const int size = m->size;
    if (p->brute_force) {
        for (size_t i = 0; i < (size_t)size * size; i++) E = v3_add(E, texel_irradiance(m, i, x, n));
        *evals += (int64_t)size * size;
        return E;
    }
    float s, t, depth;
    if (rsm_view_project(view, x, &s, &t, &depth)) {
        s = clampf(s, 0.0f, (float)size);
        t = clampf(t, 0.0f, (float)size);
    } else {
        /* Behind this face of a cube: start from its centre. */
        s = t = 0.5f * (float)size;
    }
    const float R = p->radius * (float)size;
    const float scale = p->weighting ? 3.0f * RSM_PI * R * R / (float)n_samples
                                     : 2.0f * RSM_PI * R * R / (float)n_samples;
    const float u1 = rsm_u01(rnd), u2 = rsm_u01(rsm_hash(rnd));
    /* xi2 = frac(k phi + u2): the per-pixel u2 rotates every direction by the same angle. */
    const float rot_s = sinf(2.0f * RSM_PI * u2), rot_c = cosf(2.0f * RSM_PI * u2);
    for (int k = 0; k < n_samples; k++) {
        const float xi1 = ((float)k + u1) / (float)n_samples;
        const float bs = p->directions[2 * k], bc = p->directions[2 * k + 1];
        const float sin_a = bs * rot_c + bc * rot_s, cos_a = bc * rot_c - bs * rot_s;
        const float r = R * xi1;
        const int tx = (int)floorf(s + r * sin_a), ty = (int)floorf(t + r * cos_a);
        if (tx < 0 || ty < 0 || tx >= size || ty >= size) continue;
        const float w = scale * (p->weighting ? xi1 * xi1 : xi1);
        E = v3_madd(E, texel_irradiance(m, (size_t)ty * size + tx, x, n), w);
    }
    *evals += n_samples;
    return E;
}

void rsm_gather_directions(float *dst, int n)
{
    for (int k = 0; k < n; k++) {
        /* frac in double: k phi loses its fraction in float for large k. */
        double f = (double)k * 0.6180339887498949;
        float a = (float)(2.0 * 3.14159265358979323846 * (f - floor(f)));
        dst[2 * k] = sinf(a);
        dst[2 * k + 1] = cosf(a);
    }
}

v3 rsm_gather(const rsm_rsm *const *rsm, int n_rsm, const rsm_gather_params *params, v3 x, v3 n,
              uint32_t rnd, int64_t *evals)
{
    v3 E = v3_make(0, 0, 0);
    for (int l = 0; l < n_rsm; l++) {
        const rsm_rsm *r = rsm[l];
        /* A light's samples are shared among its faces (a point light's six). */
        int per_view = params->samples / (r->views.n > 0 ? r->views.n : 1);
        if (per_view < 1) per_view = 1;
        for (int v = 0; v < r->views.n; v++) {
            uint32_t h = rsm_hash3(rnd, (uint32_t)r->light_index, (uint32_t)v);
            E = v3_add(E, gather_view(&r->views.view[v], &r->map[v], params, per_view, x, n, h, evals));
        }
    }
    return v3_mul(E, RSM_INV_PI);
}
