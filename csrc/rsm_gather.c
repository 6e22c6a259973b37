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

enum { GATHER_BLOCK = 64, TEXEL_FLOATS = (int)(sizeof(rsm_texel) / sizeof(float)), LANES = 8 };

/* The lanes of a sum added pairwise, always in this order. */
static inline float lane_sum(const float a[LANES])
{
    return ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
}

static inline v3 texel_irradiance(const rsm_texel *t, v3 x, v3 n)
{
    if (t->fr == 0.0f && t->fg == 0.0f && t->fb == 0.0f) return v3_make(0, 0, 0);
    const v3 v = v3_make(x.x - t->px, x.y - t->py, x.z - t->pz); /* x - x_p */
    const float d2 = v3_dot(v, v);
    if (!(d2 > 1e-20f)) return v3_make(0, 0, 0);
    const float cos_x = -v3_dot(n, v); /* x d */
    if (cos_x <= 0.0f) return v3_make(0, 0, 0);
    const float cos_p = v3_dot(rsm_oct_decode(t->n_oct), v); /* x d */
    if (cos_p <= 0.0f) return v3_make(0, 0, 0);
    const float g = cos_p * cos_x / (d2 * (d2 + t->r2));
    return v3_make(t->fr * g, t->fg * g, t->fb * g);
}

/* The sampled gather over one map, in blocks of GATHER_BLOCK samples, as three loops the
   compiler vectorizes (gcc -fopt-info-vec lists them): where each sample lands, what its texel
   adds, and the sum. Nothing in them branches on the data, so no sample costs a mispredicted
   branch; a sample outside the map reads texel 0 with weight 0. The AVX2 clone (chosen at run
   time where the CPU has it) does the same operations in the same order, so every machine gets
   the same pixels. */
RSM_AVX2_CLONES
static v3 gather_samples(const rsm_texel *texel, int size, const float *directions, int n_samples,
                         float s, float t, float R, float scale, int weighting, float u1,
                         float rot_s, float rot_c, v3 x, v3 n)
{
    float acc_r[LANES] = {0}, acc_g[LANES] = {0}, acc_b[LANES] = {0};
    const float inv_n = 1.0f / (float)n_samples;
    /* The weight's extra xi1 of the paper's weighting, as 0 or 1: exact, and no branch. */
    const float paper = weighting ? 1.0f : 0.0f;
    /* The texels as floats (rsm_texel: px, py, pz, r2, fr, fg, fb, n_oct), indexed by float. */
    const float *tf = (const float *)texel;
    const int32_t *ti = (const int32_t *)texel;
    int32_t bi[GATHER_BLOCK];
    float bw[GATHER_BLOCK], br[GATHER_BLOCK], bgc[GATHER_BLOCK], bb[GATHER_BLOCK];
    for (int k0 = 0; k0 < n_samples; k0 += GATHER_BLOCK) {
        const int m_n = n_samples - k0 < GATHER_BLOCK ? n_samples - k0 : GATHER_BLOCK;
        for (int j = 0; j < m_n; j++) {
            const int k = k0 + j;
            const float xi1 = ((float)k + u1) * inv_n;
            const float bs = directions[2 * k], bc = directions[2 * k + 1];
            const float sin_a = bs * rot_c + bc * rot_s, cos_a = bc * rot_c - bs * rot_s;
            const float r = R * xi1;
            const float fx = s + r * sin_a, fy = t + r * cos_a;
            /* floor, written so that it vectorizes without SSE4.1 */
            int32_t tx = (int32_t)fx, ty = (int32_t)fy;
            tx -= fx < (float)tx;
            ty -= fy < (float)ty;
            const int inside = (tx >= 0) & (ty >= 0) & (tx < size) & (ty < size);
            bi[j] = (ty * size + tx) * inside * TEXEL_FLOATS;
            bw[j] = inside ? scale * xi1 * (paper * xi1 + (1.0f - paper)) : 0.0f;
        }
        for (int j = 0; j < m_n; j++) {
            const int32_t i = bi[j];
            const float vx = x.x - tf[i], vy = x.y - tf[i + 1], vz = x.z - tf[i + 2]; /* x - x_p */
            const float d2 = vx * vx + vy * vy + vz * vz;
            const float cos_x = -(n.x * vx + n.y * vy + n.z * vz); /* x d */
            /* The texel's normal as decoded, before it is made unit length: its length goes
               into the one division (cos_p = (u . v) / |u|). */
            const v3 u = rsm_oct_unnormalized((uint32_t)ti[i + 7]);
            const float u_dot_v = u.x * vx + u.y * vy + u.z * vz;
            const float g = u_dot_v * cos_x /
                            (sqrtf(u.x * u.x + u.y * u.y + u.z * u.z) * d2 * (d2 + tf[i + 3]));
            const int faces = (u_dot_v > 0.0f) & (cos_x > 0.0f) & (d2 > 1e-20f);
            const float gw = faces ? g * bw[j] : 0.0f;
            br[j] = tf[i + 4] * gw;
            bgc[j] = tf[i + 5] * gw;
            bb[j] = tf[i + 6] * gw;
        }
        /* Sample j adds to lane j % LANES of each sum: the lanes are independent chains the
           compiler keeps in vector registers (one chain would make every add wait for the one
           before it), and the order of the additions is fixed, so every clone and thread
           count gives the same sum. */
        for (int j0 = 0; j0 < m_n; j0 += LANES) {
            const int m_l = m_n - j0 < LANES ? m_n - j0 : LANES;
            for (int l = 0; l < m_l; l++) {
                acc_r[l] += br[j0 + l];
                acc_g[l] += bgc[j0 + l];
                acc_b[l] += bb[j0 + l];
            }
        }
    }
    float E[3];
    E[0] = lane_sum(acc_r);
    E[1] = lane_sum(acc_g);
    E[2] = lane_sum(acc_b);
    return v3_make(E[0], E[1], E[2]);
}

static v3 gather_view(const rsm_view *view, const rsm_rsm_view *m, const rsm_gather_params *p,
                      int n_samples, v3 x, v3 n, uint32_t rnd, int64_t *evals)
{
    const int size = m->size;
    if (p->brute_force) {
        v3 E = v3_make(0, 0, 0);
        for (size_t i = 0; i < (size_t)size * size; i++) E = v3_add(E, texel_irradiance(&m->texel[i], x, n));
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
    *evals += n_samples;
    return gather_samples(m->texel, size, p->directions, n_samples, s, t, R, scale, p->weighting,
                          u1, rot_s, rot_c, x, n);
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
