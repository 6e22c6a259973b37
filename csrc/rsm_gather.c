/* rsm_gather.c: the importance-sampled gather (Dachsbacher and Stamminger 2005, section 4).
 *
 * Around the receiver's projection (s, t) into a map, sample k lands at
 * (s + R xi1 sin 2 pi xi2, t + R xi1 cos 2 pi xi2), R in texels. With xi1 uniform the density
 * per unit map area is 1 / (2 pi r R) at distance r = R xi1, so the weight that makes the sum
 * converge to the sum over the texels in the disk is 2 pi R r / N = 2 pi R^2 xi1 / N (texel
 * area 1). The paper's xi1^2 weight is kept as an option, scaled by 3 pi R^2 / N so it is exact
 * for a constant integrand; it is biased otherwise.
 *
 * The near field: the (2 NEAR_K + 1)^2 texels around the projection are not sampled but each
 * added once, and those the receiver is close to are integrated over their footprint (the
 * texel's square of the map cast onto its surface) by Lambert's formula for a polygon, clipped
 * to the receiver's horizon. A texel as a point (or as a disk seen on its axis) gives nothing
 * to a wall where it meets a lit floor, since the floor's texels lie in the wall's plane as
 * seen from there, while the floor fills a quarter of the wall's sky: the lit contact lines of
 * a room would come out dark. The sampled rest never lands in the window. */
#include "rsm_gather.h"

#include <float.h>
#include <stdatomic.h>
#include <string.h>

/* Texels: the log-uniform density starts this far from the receiver's projection, when there
   is no near-field window (a map of fewer than 2 NEAR_K + 1 texels a side); with one, it
   starts at the window's edge. */
#define MIX_R0 0.5f
/* The near-field window's half-width, texels. */
enum { NEAR_K = 3 };
/* Squared distances, in texel radii^2 (r_p^2), below which a window texel is integrated over
   its footprint: beyond 8 radii the disk's 1 / (d^2 + r_p^2) is within 1.6 % of it. */
#define NEAR_EXACT_R2 64.0f
/* The same for the further bounces' points (rsm_bounces.h): within 4 of their radii. They are
   few and large (a 2 m box's 1024 are 8.6 cm across), so 8 radii would take in a quarter of
   them near a corner; 4 keeps the energy a closed box's walls pass on within 0.4 % of 8's. */
#define NEAR_POINT_R2 16.0f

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

/* Where the ray of map point (u, v) (texel units) meets the plane through p with normal np. */
static int map_point_on_plane(const rsm_view *view, int size, float u, float v, v3 p, v3 np, v3 *q)
{
    const float vu = view->l + (view->r - view->l) * u / (float)size;
    const float vv = view->b + (view->t - view->b) * v / (float)size;
    v3 o, d;
    if (view->ortho) {
        o = frame_to_world(&view->frame, v3_make(vu, vv, 0.0f));
        d = v3_neg(view->frame.z);
    } else {
        o = view->frame.origin;
        d = v3_add(v3_mul(view->frame.x, vu), v3_add(v3_mul(view->frame.y, vv), v3_neg(view->frame.z)));
    }
    const float denom = v3_dot(d, np);
    if (!(fabsf(denom) > 1e-6f * v3_len(d))) return 0;
    const float t = v3_dot(v3_sub(p, o), np) / denom;
    if (!(t > 0.0f) || !isfinite(t)) return 0;
    *q = v3_add(o, v3_mul(d, t));
    return 1;
}

/* The integral of cos(theta) over the solid angle of polygon q[0..nq) (points relative to the
   receiver, all on or above its horizon): Lambert's formula, half the sum over the edges of
   the angle each subtends times the cosine of its plane's normal with n. */
static float polygon_cosine_integral(const v3 *q, int nq, v3 n)
{
    v3 u[5];
    for (int i = 0; i < nq; i++) u[i] = v3_normalize_or(q[i], n);
    float sum = 0.0f;
    for (int i = 0; i < nq; i++) {
        const v3 a = u[i], b = u[i + 1 < nq ? i + 1 : 0];
        const v3 c = v3_cross(a, b);
        const float len = v3_len(c);
        if (!(len > 1e-9f)) continue;
        sum += atan2f(len, v3_dot(a, b)) * v3_dot(c, n) / len;
    }
    return 0.5f * fabsf(sum);
}

/* The factor of Phi for a patch of area `area` whose corners are c[0..3] (in order around
   it): its radiance Phi / (pi area) times pi times the cosine-weighted solid angle of the patch
   clipped to x's horizon. Heights under eps count as the horizon (near_eps). */
static float patch_term(const v3 c[4], float area, v3 x, v3 n, float eps)
{
    /* Clip the patch, relative to x, to x's horizon (Sutherland-Hodgman on one plane). */
    v3 q[5];
    int nq = 0;
    for (int i = 0; i < 4; i++) {
        const v3 a = v3_sub(c[i], x), b = v3_sub(c[(i + 1) % 4], x);
        const float ha = v3_dot(a, n) - eps, hb = v3_dot(b, n) - eps;
        if (ha >= 0.0f) q[nq++] = a;
        if ((ha >= 0.0f) != (hb >= 0.0f)) q[nq++] = v3_add(a, v3_mul(v3_sub(b, a), ha / (ha - hb)));
    }
    if (nq < 3) return 0.0f;
    return polygon_cosine_integral(q, nq, n) / area;
}

/* patch_term for a texel's footprint (its square of the map cast onto its plane); -1 where the
   footprint cannot be made (a map ray parallel to the texel's plane). */
static float footprint_term(const rsm_view *view, int size, const rsm_texel *t, int tx, int ty,
                            v3 x, v3 n, float eps)
{
    const v3 p = v3_make(t->px, t->py, t->pz), np = rsm_oct_decode(t->n_oct);
    v3 c[4];
    const float cu[4] = {0.0f, 1.0f, 1.0f, 0.0f}, cv[4] = {0.0f, 0.0f, 1.0f, 1.0f};
    for (int i = 0; i < 4; i++)
        if (!map_point_on_plane(view, size, (float)tx + cu[i], (float)ty + cv[i], p, np, &c[i]))
            return -1.0f;
    const float area = 0.5f * v3_len(v3_cross(v3_sub(c[2], c[0]), v3_sub(c[3], c[1])));
    if (!(area > 0.0f) || !isfinite(area)) return -1.0f;
    return patch_term(c, area, x, n, eps);
}

/* patch_term for a point of the further bounces, taken as the square of its area in its
   plane (the disk it stands for, squared off along a frame made from its normal). */
static float point_patch_term(const rsm_texel *t, v3 x, v3 n, float eps)
{
    const v3 p = v3_make(t->px, t->py, t->pz), np = rsm_oct_decode(t->n_oct);
    /* An orthonormal frame from the normal alone (Duff et al. 2017, branchless). */
    const float sign = copysignf(1.0f, np.z), a = -1.0f / (sign + np.z), b = np.x * np.y * a;
    const v3 t1 = v3_make(1.0f + sign * np.x * np.x * a, sign * b, -sign * np.x);
    const v3 t2 = v3_make(b, sign + np.y * np.y * a, -np.y);
    const float area = RSM_PI * t->r2, h = 0.5f * sqrtf(area);
    const v3 u = v3_mul(t1, h), v = v3_mul(t2, h);
    const v3 c[4] = {v3_sub(v3_sub(p, u), v), v3_sub(v3_add(p, u), v), v3_add(v3_add(p, u), v),
                     v3_add(v3_sub(p, u), v)};
    return patch_term(c, area, x, n, eps);
}

/* The disk formula's factor of Phi_p for the texel at float offset i of a map (what
   texel_irradiance computes), 0 where the texel and x do not face each other; *height gets
   x's height over the texel's plane and *d2 its squared distance. Branch-free and inlined,
   so that the loops calling it vectorize. */
static inline __attribute__((always_inline)) float disk_term(const float *tf, const int32_t *ti,
                                                             int32_t i, v3 x, v3 n, float *height,
                                                             float *dist2)
{
    const float vx = x.x - tf[i], vy = x.y - tf[i + 1], vz = x.z - tf[i + 2]; /* x - x_p */
    const float d2 = vx * vx + vy * vy + vz * vz;
    const float cos_x = -(n.x * vx + n.y * vy + n.z * vz); /* x d */
    /* The texel's normal as decoded, before it is made unit length: its length goes into the
       one division (cos_p = (u . v) / |u|). */
    const v3 u = rsm_oct_unnormalized((uint32_t)ti[i + 7]);
    const float u_dot_v = u.x * vx + u.y * vy + u.z * vz;
    const float len = sqrtf(u.x * u.x + u.y * u.y + u.z * u.z);
    const float g = u_dot_v * cos_x / (len * d2 * (d2 + tf[i + 3]));
    *height = u_dot_v / len;
    *dist2 = d2;
    return (u_dot_v > 0.0f) & (cos_x > 0.0f) & (d2 > 1e-20f) ? g : 0.0f;
}

/* Heights over a texel's plane under this are the rounding of positions on one plane (a
   thousandth of the texel's radius, or float's step at x's coordinates): a receiver in the
   texel's plane, its own texel say, must see none of it, and one just under its footprint
   would see it fill the sky. */
static inline float near_eps(float r2, v3 x)
{
    return 1e-3f * sqrtf(r2) + 4e-7f * rsm_fmaxf(fabsf(x.x), rsm_fmaxf(fabsf(x.y), fabsf(x.z)));
}

enum { NEAR_N = (2 * NEAR_K + 1) * (2 * NEAR_K + 1) };
/* Samples whose texels the AVX-512 path prefetches before it reads them. */
enum { PREFETCH_CHUNK = 128 };

/* One chunk of samples after the AVX-512 path's first pass: those that land on the map outside
   the window, packed (texel index, texel coordinates, and the weight or, with the mixture
   weighting, the radius the second pass makes it from), and where each block of 16 samples'
   packed ones start (off) and which of its lanes they were (in). */
typedef struct packed_chunk {
    /* 64-byte aligned as declared: the compiler may use aligned vector moves on them, and
       AddressSanitizer's relocated frames keep declared alignments only. */
    int32_t idx[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    int32_t tx[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    int32_t ty[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    float w[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    uint16_t in[PREFETCH_CHUNK / 16];
    int off[PREFETCH_CHUNK / 16];
    int packed;
} packed_chunk;

/* Where a gather with visibility puts what each of its samples adds: c (3 floats a sample),
   lum (their sum) and t (its texel), each at the sample's place in the scratch; all NULL
   without visibility. */
typedef struct sink {
    float *c, *lum;
    const rsm_texel **t;
} sink;

/* The sink from sample k of o on. */
static inline sink sink_at(sink o, size_t k)
{
    if (!o.c) return o;
    return (sink){o.c + 3 * k, o.lum + k, o.t + k};
}

/* Sample j's colour and luminance into o. */
static inline __attribute__((always_inline)) void sink_put(sink o, size_t j, v3 c)
{
    o.c[3 * j] = c.x;
    o.c[3 * j + 1] = c.y;
    o.c[3 * j + 2] = c.z;
    o.lum[j] = c.x + c.y + c.z;
}

/* The window's texels, each added once (they bring no noise): the disk formula for all of them
   in one vectorized pass, then the footprint integral for those that x is within
   sqrt(NEAR_EXACT_R2) radii of. Returns their sum; with out_c, what each adds (3 floats) and
   its texel, as the sampled gather's; *n_out counts them. */
static v3 gather_window(const rsm_view *view, const rsm_rsm_view *m, const int win[4], v3 x, v3 n,
                        sink out, int *n_out)
{
    const int size = m->size;
    const float *tf = (const float *)m->texel;
    const int32_t *ti = (const int32_t *)m->texel;
    int32_t idx[NEAR_N];
    int count = 0;
    for (int ty = win[2]; ty <= win[3]; ty++)
        for (int tx = win[0]; tx <= win[1]; tx++) idx[count++] = (ty * size + tx) * TEXEL_FLOATS;
    float g[NEAR_N], h[NEAR_N], d2[NEAR_N];
    for (int j = 0; j < count; j++) g[j] = disk_term(tf, ti, idx[j], x, n, &h[j], &d2[j]);
    v3 E = v3_make(0, 0, 0);
    for (int j = 0; j < count; j++) {
        const rsm_texel *t = (const rsm_texel *)(tf + idx[j]);
        const int lit = t->fr != 0.0f || t->fg != 0.0f || t->fb != 0.0f;
        float gj = g[j];
        if (lit && d2[j] <= NEAR_EXACT_R2 * t->r2) {
            const float eps = near_eps(t->r2, x);
            const int texel = idx[j] / TEXEL_FLOATS;
            const float f = h[j] > eps ? footprint_term(view, size, t, texel % size, texel / size, x, n, eps)
                                       : 0.0f; /* behind the texel's plane, or in it */
            gj = f >= 0.0f ? f : gj;
        }
        const v3 Ei = v3_make(t->fr * gj, t->fg * gj, t->fb * gj);
        E = v3_add(E, Ei);
        if (out.c) {
            sink_put(out, (size_t)j, Ei);
            out.t[j] = t;
        }
    }
    *n_out = count;
    return E;
}

/* The window of near-field texels around map point (s, t), clipped to the map: [x0, x1] x
   [y0, y1], inclusive; empty (x0 > x1) for a map too small to hold one. */
static void near_window(int size, float s, float t, int w[4])
{
    if (size < 2 * NEAR_K + 1) {
        w[0] = w[2] = 0;
        w[1] = w[3] = -1;
        return;
    }
    const int cs = clampi((int)floorf(s), 0, size - 1), ct = clampi((int)floorf(t), 0, size - 1);
    w[0] = cs - NEAR_K > 0 ? cs - NEAR_K : 0;
    w[1] = cs + NEAR_K < size - 1 ? cs + NEAR_K : size - 1;
    w[2] = ct - NEAR_K > 0 ? ct - NEAR_K : 0;
    w[3] = ct + NEAR_K < size - 1 ? ct + NEAR_K : size - 1;
}

/* What the m_n samples of a block add (r, g, b each), interleaved as the visibility's scratch
   holds them, and their sums. */
static inline __attribute__((always_inline)) void store_block(sink o, int m_n, const float *r,
                                                              const float *g, const float *b)
{
    for (int j = 0; j < m_n; j++) {
        o.c[3 * j] = r[j];
        o.c[3 * j + 1] = g[j];
        o.c[3 * j + 2] = b[j];
        o.lum[j] = r[j] + g[j] + b[j];
    }
}

/* One map's sampled gather: what gather_view hands each implementation. */
typedef struct sample_set {
    const rsm_ctexel *ct;        /* the map's compact texels */
    const rsm_texel *texel;      /* its records (the visibility's texel pointers) */
    const rsm_compact_view *cv;
    int size;
    const float *dir_s, *dir_c;  /* the pattern's directions, sines and cosines (n each) */
    int n;
    float s, t, R;               /* the projection and the radius, texels */
    float scale;                 /* the weights' factor, times the map's flux scale */
    int weighting;
    float u1, rot_s, rot_c;      /* the per-pixel offset of xi1 and rotation */
    int wx0, wx1, wy0, wy1;      /* the near-field window, inclusive (empty: wx0 > wx1) */
    v3 x, nrm;                   /* the receiver */
} sample_set;

/* A compact texel's disk term (disk_term's formula) depends on d^2 only through d^2 (d^2 + r^2):
   both paths take a texel only with 1e-18 < d^2 < 1e18 (1 nm to 1e6 km), so that the product
   stays a normal float and the AVX-512 path's reciprocal needs no other guard. */
#define SAMPLE_D2_MIN 1e-18f
#define SAMPLE_D2_MAX 1e18f

/* The portable sampled gather, in blocks of GATHER_BLOCK samples, as loops the compiler
   vectorizes (gcc -fopt-info-vec lists them): where each sample lands, what its texel adds,
   and the sum. Nothing in them branches on the data, so no sample costs a mispredicted
   branch; a sample outside the map, or in the near-field window, reads texel 0 with weight 0.
   The sum runs in LANES lanes in a fixed order: the same pixels for any thread count. */
RSM_AVX2_CLONES
static v3 gather_samples_portable(const sample_set *set, sink out, float *sum_sq)
{
    /* Locals, not loads through set: with them gcc vectorizes the first loop. */
    const rsm_ctexel *ct = set->ct;
    const rsm_compact_view cv = *set->cv;
    const int size = set->size, n_samples = set->n, weighting = set->weighting;
    const float *dir_s = set->dir_s, *dir_c = set->dir_c;
    const float s = set->s, t = set->t, R = set->R, scale = set->scale, u1 = set->u1;
    const float rot_s = set->rot_s, rot_c = set->rot_c;
    const int wx0 = set->wx0, wx1 = set->wx1, wy0 = set->wy0, wy1 = set->wy1;
    const v3 x = set->x, n = set->nrm;
    float acc_r[LANES] = {0}, acc_g[LANES] = {0}, acc_b[LANES] = {0}, acc_q[LANES] = {0};
    const float inv_n = 1.0f / (float)n_samples;
    /* The weight's extra xi1 of the paper's weighting, as 0 or 1: exact, and no branch. */
    const float paper = weighting == RSM_WEIGHTING_PAPER ? 1.0f : 0.0f;
    int32_t bi[GATHER_BLOCK];
    float bw[GATHER_BLOCK], bcx[GATHER_BLOCK], bcy[GATHER_BLOCK];
    float br[GATHER_BLOCK], bgc[GATHER_BLOCK], bb[GATHER_BLOCK], r_log[GATHER_BLOCK];
    /* The mixture's two radial densities, each as p(r) 2 pi r: uniform in r, 1/R; uniform in
       log r over [r0, R], 1/(r L). Each takes every other sample of the stratified sequence,
       and a sample's weight is 1/(N p) under their half-half mixture (one-sample MIS with the
       balance heuristic), so neither strategy's samples are weighted as if drawn alone. */
    const int mix = weighting == RSM_WEIGHTING_MIXTURE;
    /* Inside radius NEAR_K every sample would land in the window. */
    const float r_start = wx0 <= wx1 ? (float)NEAR_K : MIX_R0;
    const float r0 = mix ? fminf(r_start, 0.5f * R) : 0.0f;
    const float L = mix ? logf(R / r0) : 0.0f;
    const float uniform_term = mix ? 0.5f / R : 1.0f / R;
    /* r0 e^(L xi1) of the odd samples, xi1 = (k + u1) / N, by a running product. */
    const float log_step = mix ? expf(2.0f * L * inv_n) : 1.0f;
    float r_next = mix ? r0 * expf(L * (1.0f + u1) * inv_n) : 0.0f;
    /* x relative to c0, and the receiver's normal negated (cos_x = -n.v). */
    const float xo_x = x.x - cv.c0[0], xo_y = x.y - cv.c0[1], xo_z = x.z - cv.c0[2];
    const float r2_base = cv.r2_base, persp = cv.ortho ? 0.0f : 1.0f;
    for (int k0 = 0; k0 < n_samples; k0 += GATHER_BLOCK) {
        const int m_n = n_samples - k0 < GATHER_BLOCK ? n_samples - k0 : GATHER_BLOCK;
        if (mix) {
            for (int j = 1; j < m_n; j += 2) { /* k0 is even, so k = k0 + j is odd */
                r_log[j] = r_next;
                r_next *= log_step;
            }
        }
        for (int j = 0; j < m_n; j++) {
            const int k = k0 + j;
            const float xi1 = ((float)k + u1) * inv_n;
            const float bs = dir_s[k], bc = dir_c[k];
            const float sin_a = bs * rot_c + bc * rot_s, cos_a = bc * rot_c - bs * rot_s;
            const int from_log = mix & k;
            const float r = from_log ? r_log[j] : R * xi1;
            const float fx = s + r * sin_a, fy = t + r * cos_a;
            /* floor, written so that it vectorizes without SSE4.1 */
            int32_t tx = (int32_t)fx, ty = (int32_t)fy;
            tx -= fx < (float)tx;
            ty -= fy < (float)ty;
            const int inside = (tx >= 0) & (ty >= 0) & (tx < size) & (ty < size) &
                               ((tx < wx0) | (tx > wx1) | (ty < wy0) | (ty > wy1));
            bi[j] = (ty * size + tx) * inside;
            bcx[j] = inside ? (float)tx : 0.0f;
            bcy[j] = inside ? (float)ty : 0.0f;
            const float log_term = mix && r >= r0 ? 0.5f / (r * L) : 0.0f;
            const float w = mix ? scale * r / (uniform_term + log_term)
                                : scale * xi1 * (paper * xi1 + (1.0f - paper));
            bw[j] = inside ? w : 0.0f;
        }
        for (int j = 0; j < m_n; j++) {
            const rsm_ctexel *c = &ct[bi[j]];
            const float depth = c->depth, cx = bcx[j], cy = bcy[j];
            /* x - x_p, x_p = c0 + cx c1 + cy c2 + depth (d0 + cx d1 + cy d2) */
            const float vx = xo_x - cx * cv.c1[0] - cy * cv.c2[0] -
                             depth * (cv.d0[0] + cx * cv.d1[0] + cy * cv.d2[0]);
            const float vy = xo_y - cx * cv.c1[1] - cy * cv.c2[1] -
                             depth * (cv.d0[1] + cx * cv.d1[1] + cy * cv.d2[1]);
            const float vz = xo_z - cx * cv.c1[2] - cy * cv.c2[2] -
                             depth * (cv.d0[2] + cx * cv.d1[2] + cy * cv.d2[2]);
            const float d2 = vx * vx + vy * vy + vz * vz;
            const float cos_x = -(n.x * vx + n.y * vy + n.z * vz);
            const v3 u = rsm_oct_unnormalized(c->n_oct);
            const float u_dot_v = u.x * vx + u.y * vy + u.z * vz;
            const float len = sqrtf(u.x * u.x + u.y * u.y + u.z * u.z);
            const uint32_t frg = c->frg, fbr = c->fbr;
            const float rel = rsm_half_to_float(fbr >> 16);
            const float r2 = rel * r2_base * (persp * depth * depth + (1.0f - persp));
            const float g = u_dot_v * cos_x / (len * d2 * (d2 + r2));
            const int take = (u_dot_v > 0.0f) & (cos_x > 0.0f) & (d2 > SAMPLE_D2_MIN) &
                             (d2 < SAMPLE_D2_MAX);
            const float gw = take ? g * bw[j] : 0.0f;
            br[j] = rsm_half_to_float(frg & 0xffffu) * gw;
            bgc[j] = rsm_half_to_float(frg >> 16) * gw;
            bb[j] = rsm_half_to_float(fbr & 0xffffu) * gw;
        }
        /* For visibility: what each sample adds, and its texel. */
        if (out.c) {
            store_block(sink_at(out, (size_t)k0), m_n, br, bgc, bb);
            for (int j = 0; j < m_n; j++) out.t[k0 + j] = set->texel + bi[j];
        }
        /* Sample j adds to lane j % LANES of each sum: the lanes are independent chains the
           compiler keeps in vector registers (one chain would make every add wait for the one
           before it), and the order of the additions is fixed. */
        for (int j0 = 0; j0 < m_n; j0 += LANES) {
            const int m_l = m_n - j0 < LANES ? m_n - j0 : LANES;
            for (int l = 0; l < m_l; l++) {
                const float lum = br[j0 + l] + bgc[j0 + l] + bb[j0 + l];
                acc_q[l] += lum * lum;
                acc_r[l] += br[j0 + l];
                acc_g[l] += bgc[j0 + l];
                acc_b[l] += bb[j0 + l];
            }
        }
    }
    *sum_sq = lane_sum(acc_q);
    return v3_make(lane_sum(acc_r), lane_sum(acc_g), lane_sum(acc_b));
}

#if RSM_GATHER_AVX512
#include <immintrin.h>

#define AVX512_TARGET __attribute__((target("avx512f,avx512bw,fma,f16c")))
#define AVX512_INLINE static inline __attribute__((always_inline)) AVX512_TARGET

/* 16 samples' r, g, b as 48 interleaved floats, three vectors: lane e of vector o is channel
   (16 o + e) % 3 of sample (16 o + e) / 3. INTERLEAVE_RG[o] merges r (lanes 0-15) and g (16-31)
   for it, INTERLEAVE_B[o] then puts b (16-31) in the blue lanes. */
static const int32_t INTERLEAVE_RG[3][16] __attribute__((aligned(64))) = {
    {0, 16, 16, 1, 17, 17, 2, 18, 18, 3, 19, 19, 4, 20, 20, 5},
    {21, 21, 6, 22, 22, 7, 23, 23, 8, 24, 24, 9, 25, 25, 10, 26},
    {26, 11, 27, 27, 12, 28, 28, 13, 29, 29, 14, 30, 30, 15, 31, 31}};
static const int32_t INTERLEAVE_B[3][16] __attribute__((aligned(64))) = {
    {0, 1, 16, 3, 4, 17, 6, 7, 18, 9, 10, 19, 12, 13, 20, 15},
    {0, 21, 2, 3, 22, 5, 6, 23, 8, 9, 24, 11, 12, 25, 14, 15},
    {26, 1, 2, 27, 4, 5, 28, 7, 8, 29, 10, 11, 30, 13, 14, 31}};

/* Word j picks fr of texel j (j < 16) or fg of texel j - 16 from the two gathered vectors of
   8 texels' 4 halves each (texel i's at words 4 i .. 4 i + 3 of the pair); 2 words on, fb and
   r2. */
static const int16_t HALF_RG[32] __attribute__((aligned(64))) = {
    0, 4, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44, 48, 52, 56, 60,
    1, 5, 9, 13, 17, 21, 25, 29, 33, 37, 41, 45, 49, 53, 57, 61};

/* What the AVX-512 path's passes share: the sample set's numbers, each in all 16 lanes. */
typedef struct lanes16 {
    __m512 u1, inv_n, rot_s, rot_c, s, t, R, scale, r0, L, uniform, paper, not_paper;
    __m512 log_pow;                /* lane j: log_step^(j / 2), for the odd lanes' radii */
    __mmask16 odd;                 /* the lanes the log-uniform density draws (mixture only) */
    __m512i size, wx0, wy0, wx_span, wy_span;
    __m512 xo[3], minus_n[3];      /* x - c0; -n */
    __m512 c1[3], c2[3], d0[3], d1[3], d2[3], r2_base;
    __m512i half_rg, half_br;      /* words picking fr|fg and fb|r2 of 16 texels (gather16) */
    __m512i even, odd_i;           /* dword indices 0, 2, .. 30 and 1, 3, .. 31 */
} lanes16;

/* The mixture weighting's weight of a sample at radius r: scale r / (uniform + 0.5 / (r L)),
   with one division as scale r^2 L / (uniform r L + 0.5) where r >= r0; else scale r / uniform. */
AVX512_INLINE __m512 mixture_weight(const lanes16 *k, __m512 r)
{
    const __mmask16 far = _mm512_cmp_ps_mask(r, k->r0, _CMP_GE_OQ);
    const __m512 rL = _mm512_mul_ps(r, k->L);
    const __m512 num = _mm512_mask_mul_ps(r, far, r, rL);
    const __m512 den = _mm512_mask_fmadd_ps(rL, far, k->uniform, _mm512_set1_ps(0.5f));
    return _mm512_mul_ps(_mm512_mul_ps(k->scale, num),
                         _mm512_rcp14_ps(_mm512_mask_blend_ps(far, k->uniform, den)));
}

/* Pass 1 over samples k0 .. k0 + m_n - 1 (block q of chunk c; kf: k0 .. k0 + 15 as floats):
   where each lands and its weight, or with the mixture weighting its radius (the portable
   path's formulas); those that land on the map outside the window are packed into c from
   c->packed on. r_first: the block's first odd sample's log-uniform radius. */
AVX512_INLINE void pack_block(const lanes16 *k, const sample_set *set, int k0, int m_n, int q,
                              const int mix, float r_first, __m512 kf, packed_chunk *c)
{
    const __mmask16 live = (__mmask16)((1u << m_n) - 1u);
    const __m512 xi1 = _mm512_mul_ps(_mm512_add_ps(kf, k->u1), k->inv_n);
    const __m512 bs = _mm512_maskz_loadu_ps(live, set->dir_s + k0);
    const __m512 bc = _mm512_maskz_loadu_ps(live, set->dir_c + k0);
    const __m512 sin_a = _mm512_fmadd_ps(bs, k->rot_c, _mm512_mul_ps(bc, k->rot_s));
    const __m512 cos_a = _mm512_fmsub_ps(bc, k->rot_c, _mm512_mul_ps(bs, k->rot_s));
    const __m512 r = _mm512_mask_mul_ps(_mm512_mul_ps(k->R, xi1), k->odd, _mm512_set1_ps(r_first),
                                        k->log_pow);
    const __m512 fx = _mm512_fmadd_ps(r, sin_a, k->s), fy = _mm512_fmadd_ps(r, cos_a, k->t);
    const __m512i tx = _mm512_cvt_roundps_epi32(fx, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const __m512i ty = _mm512_cvt_roundps_epi32(fy, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    /* On the map (the unsigned compare rejects negative values too) and outside the window
       (tx - wx0 <= wx1 - wx0, unsigned). */
    __mmask16 in = _mm512_mask_cmplt_epu32_mask(live, tx, k->size);
    in = _mm512_mask_cmplt_epu32_mask(in, ty, k->size);
    __mmask16 win = _mm512_cmple_epu32_mask(_mm512_sub_epi32(tx, k->wx0), k->wx_span);
    win = _mm512_mask_cmple_epu32_mask(win, _mm512_sub_epi32(ty, k->wy0), k->wy_span);
    in = (__mmask16)(in & ~win);
    const __m512i idx = _mm512_maskz_add_epi32(in, _mm512_mullo_epi32(ty, k->size), tx);
    /* The mixture's weight depends on r alone: pass 2 makes it from r for the packed samples
       only (mixture_weight). The other weightings': scale xi1 (paper xi1 + 1 - paper). */
    const __m512 w = mix ? r : _mm512_mul_ps(_mm512_mul_ps(k->scale, xi1),
                                             _mm512_fmadd_ps(k->paper, xi1, k->not_paper));
    /* Each vector stored whole: the next block's overwrite what lies past its lanes. */
    const int at = c->packed;
    _mm512_storeu_si512(c->idx + at, _mm512_maskz_compress_epi32(in, idx));
    _mm512_storeu_si512(c->tx + at, _mm512_maskz_compress_epi32(in, tx));
    _mm512_storeu_si512(c->ty + at, _mm512_maskz_compress_epi32(in, ty));
    _mm512_storeu_ps(c->w + at, _mm512_maskz_compress_ps(in, w));
    c->in[q] = in;
    c->off[q] = at;
    c->packed = at + __builtin_popcount((unsigned)in);
}

/* Pass 2: what packed samples p0 .. p0 + 15 of c add (at most 16, the rest of the lanes off),
   r g b and their luminance, added to acc[0..3] (r, g, b, luminance squared) and, with rgb,
   stored at rgb[0..2] + p0. */
AVX512_INLINE void eval_packed(const lanes16 *k, const sample_set *set, const packed_chunk *c,
                               int p0, const int ortho, const int mix, __m512 acc[4],
                               float *const rgb[3])
{
    const int m_p = c->packed - p0 < 16 ? c->packed - p0 : 16;
    const __mmask16 in = (__mmask16)((1u << m_p) - 1u);
    const __m512i tx = _mm512_loadu_si512(c->tx + p0), ty = _mm512_loadu_si512(c->ty + p0);
    const __m512 packed_w = _mm512_loadu_ps(c->w + p0); /* the radius with the mixture */
    const __m512 w = mix ? mixture_weight(k, packed_w) : packed_w;
    /* The texels as two 8-byte halves, (depth, n_oct) and (fr fg, fb r2), 8 lanes a gather. */
    const __m512i qi = _mm512_slli_epi32(_mm512_loadu_si512(c->idx + p0), 1); /* 8-byte units */
    const __m256i qi_lo = _mm512_castsi512_si256(qi), qi_hi = _mm512_extracti64x4_epi64(qi, 1);
    const __mmask8 in_lo = (__mmask8)(in & 0xffu), in_hi = (__mmask8)(in >> 8);
    const long long *base = (const long long *)set->ct;
    const __m512i zero_i = _mm512_setzero_si512();
    const __m512i a_lo = _mm512_mask_i32gather_epi64(zero_i, in_lo, qi_lo, base, 8);
    const __m512i a_hi = _mm512_mask_i32gather_epi64(zero_i, in_hi, qi_hi, base, 8);
    const __m512i b_lo = _mm512_mask_i32gather_epi64(zero_i, in_lo, qi_lo, base + 1, 8);
    const __m512i b_hi = _mm512_mask_i32gather_epi64(zero_i, in_hi, qi_hi, base + 1, 8);
    const __m512 depth = _mm512_castsi512_ps(_mm512_permutex2var_epi32(a_lo, k->even, a_hi));
    const __m512i oct = _mm512_permutex2var_epi32(a_lo, k->odd_i, a_hi);
    /* The halves, 32 to a vector: fr of the 16 texels then fg; fb then r2. */
    const __m512i rg = _mm512_permutex2var_epi16(b_lo, k->half_rg, b_hi);
    const __m512i br2 = _mm512_permutex2var_epi16(b_lo, k->half_br, b_hi);
    /* The octahedral normal, unnormalized (rsm_oct_unnormalized). */
    const __m512 one = _mm512_set1_ps(1.0f), zero = _mm512_setzero_ps();
    const __m512 unit = _mm512_set1_ps(1.0f / 32767.0f);
    __m512 nu = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_srai_epi32(_mm512_slli_epi32(oct, 16), 16)), unit);
    __m512 nv = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_srai_epi32(oct, 16)), unit);
    const __m512 au = _mm512_abs_ps(nu), av = _mm512_abs_ps(nv);
    const __m512 nz = _mm512_sub_ps(_mm512_sub_ps(one, au), av);
    const __mmask16 fold = _mm512_cmp_ps_mask(nz, zero, _CMP_LT_OQ);
    const __m512i sign = _mm512_set1_epi32((int)0x80000000u);
    const __m512 fu = _mm512_castsi512_ps(_mm512_or_si512(_mm512_castps_si512(_mm512_sub_ps(one, av)),
                                                          _mm512_and_si512(_mm512_castps_si512(nu), sign)));
    const __m512 fv = _mm512_castsi512_ps(_mm512_or_si512(_mm512_castps_si512(_mm512_sub_ps(one, au)),
                                                          _mm512_and_si512(_mm512_castps_si512(nv), sign)));
    nu = _mm512_mask_blend_ps(fold, nu, fu);
    nv = _mm512_mask_blend_ps(fold, nv, fv);
    /* v = x - x_p, x_p from the depth (rsm_compact_view), and r2. */
    const __m512 cx = _mm512_cvtepi32_ps(tx), cy = _mm512_cvtepi32_ps(ty);
    const __m512 rel = _mm512_cvtph_ps(_mm512_extracti64x4_epi64(br2, 1));
    __m512 v[3], r2;
    for (int a = 0; a < 3; a++)
        v[a] = ortho ? _mm512_fnmadd_ps(depth, k->d0[a],
                                        _mm512_fnmadd_ps(cy, k->c2[a], _mm512_fnmadd_ps(cx, k->c1[a], k->xo[a])))
                     : _mm512_fnmadd_ps(depth, _mm512_fmadd_ps(cy, k->d2[a], _mm512_fmadd_ps(cx, k->d1[a], k->d0[a])),
                                        k->xo[a]);
    r2 = ortho ? _mm512_mul_ps(rel, k->r2_base)
               : _mm512_mul_ps(_mm512_mul_ps(rel, k->r2_base), _mm512_mul_ps(depth, depth));
    const __m512 d2 = _mm512_fmadd_ps(v[2], v[2], _mm512_fmadd_ps(v[1], v[1], _mm512_mul_ps(v[0], v[0])));
    const __m512 cos_x = _mm512_fmadd_ps(k->minus_n[2], v[2],
                                         _mm512_fmadd_ps(k->minus_n[1], v[1], _mm512_mul_ps(k->minus_n[0], v[0])));
    const __m512 udv = _mm512_fmadd_ps(nz, v[2], _mm512_fmadd_ps(nv, v[1], _mm512_mul_ps(nu, v[0])));
    const __m512 len2 = _mm512_fmadd_ps(nz, nz, _mm512_fmadd_ps(nv, nv, _mm512_mul_ps(nu, nu)));
    __mmask16 take = _mm512_mask_cmp_ps_mask(in, udv, zero, _CMP_GT_OQ);
    take = _mm512_mask_cmp_ps_mask(take, cos_x, zero, _CMP_GT_OQ);
    take = _mm512_mask_cmp_ps_mask(take, d2, _mm512_set1_ps(SAMPLE_D2_MIN), _CMP_GT_OQ);
    take = _mm512_mask_cmp_ps_mask(take, d2, _mm512_set1_ps(SAMPLE_D2_MAX), _CMP_LT_OQ);
    /* g = (u.v) cos_x / (|u| d^2 (d^2 + r^2)), times the weight. */
    const __m512 den = _mm512_mul_ps(d2, _mm512_add_ps(d2, r2));
    const __m512 g = _mm512_mul_ps(_mm512_mul_ps(udv, cos_x),
                                   _mm512_mul_ps(_mm512_rsqrt14_ps(len2), _mm512_rcp14_ps(den)));
    const __m512 gw = _mm512_maskz_mul_ps(take, g, w);
    const __m512 er = _mm512_mul_ps(_mm512_cvtph_ps(_mm512_castsi512_si256(rg)), gw);
    const __m512 eg = _mm512_mul_ps(_mm512_cvtph_ps(_mm512_extracti64x4_epi64(rg, 1)), gw);
    const __m512 eb = _mm512_mul_ps(_mm512_cvtph_ps(_mm512_castsi512_si256(br2)), gw);
    const __m512 lum = _mm512_add_ps(_mm512_add_ps(er, eg), eb);
    acc[0] = _mm512_add_ps(acc[0], er);
    acc[1] = _mm512_add_ps(acc[1], eg);
    acc[2] = _mm512_add_ps(acc[2], eb);
    acc[3] = _mm512_fmadd_ps(lum, lum, acc[3]);
    if (rgb[0]) {
        _mm512_storeu_ps(rgb[0] + p0, er);
        _mm512_storeu_ps(rgb[1] + p0, eg);
        _mm512_storeu_ps(rgb[2] + p0, eb);
    }
}

/* Pass 3 (with visibility): block q of chunk c (samples k0 .. k0 + m_n - 1) back in its samples'
   order, 0 where a sample packed out, into the sink as the visibility's scratch holds it. */
AVX512_INLINE void unpack_block(const sample_set *set, const packed_chunk *c, int q, int k0, int m_n,
                                float *const rgb[3], sink out)
{
    const __mmask16 live = (__mmask16)((1u << m_n) - 1u), in = (__mmask16)c->in[q];
    const int at = c->off[q];
    const __m512 er = _mm512_maskz_expand_ps(in, _mm512_loadu_ps(rgb[0] + at));
    const __m512 eg = _mm512_maskz_expand_ps(in, _mm512_loadu_ps(rgb[1] + at));
    const __m512 eb = _mm512_maskz_expand_ps(in, _mm512_loadu_ps(rgb[2] + at));
    const __m512i idx = _mm512_maskz_expand_epi32(in, _mm512_loadu_si512(c->idx + at));
    _mm512_mask_storeu_ps(out.lum + k0, live, _mm512_add_ps(_mm512_add_ps(er, eg), eb));
    /* r g b interleaved (INTERLEAVE_RG, INTERLEAVE_B). */
    float *dst = out.c + 3 * (size_t)k0;
    for (int o = 0; o < 3; o++) {
        const __m512 rg = _mm512_permutex2var_ps(er, _mm512_load_si512(INTERLEAVE_RG[o]), eg);
        const __m512 all = _mm512_permutex2var_ps(rg, _mm512_load_si512(INTERLEAVE_B[o]), eb);
        const int left = 3 * m_n - 16 * o;
        const __mmask16 keep = (__mmask16)(left >= 16 ? 0xffffu : left > 0 ? (1u << left) - 1u : 0u);
        _mm512_mask_storeu_ps(dst + 16 * o, keep, all);
    }
    /* Each sample's record: texel + idx, 32 bytes a record. */
    const __m512i tb = _mm512_set1_epi64((long long)(uintptr_t)set->texel);
    const __m512i lo = _mm512_cvtepu32_epi64(_mm512_castsi512_si256(idx));
    const __m512i hi = _mm512_cvtepu32_epi64(_mm512_extracti64x4_epi64(idx, 1));
    _mm512_mask_storeu_epi64((void *)(out.t + k0), (__mmask8)(live & 0xffu),
                             _mm512_add_epi64(tb, _mm512_slli_epi64(lo, 5)));
    _mm512_mask_storeu_epi64((void *)(out.t + k0 + 8), (__mmask8)(live >> 8),
                             _mm512_add_epi64(tb, _mm512_slli_epi64(hi, 5)));
}

/* The sampled gather 16 samples at a time (AVX-512F and BW, FMA, F16C): the portable path's
   estimator, with its two divisions and square root as the instructions' reciprocal
   estimates (relative error under 2^-14 each, a quarter of the half-precision flux's 2^-11,
   so no Newton step) and its products fused. `ortho` and `mix` (the mixture weighting) are
   constants at each call, so the unused terms drop out.
   The samples go a chunk of PREFETCH_CHUNK at a time, in three passes: pack_block (where each
   lands; the half or so that land on the map outside the window are packed), eval_packed
   (what those add), and with visibility unpack_block (the results back in the samples'
   order). Chunk ci's first pass runs before chunk ci - 1's second, whose blocks each prefetch
   16 of chunk ci's texels: a map beyond L2 is read at random, and the loads would otherwise
   wait on memory a block at a time. The sums run in 16 lanes, in an order fixed by the
   samples alone, and are reduced in a fixed order: the same pixels for any thread count. */
AVX512_INLINE v3 gather16(const sample_set *set, sink out, float *sum_sq, const int ortho, const int mix)
{
    const rsm_compact_view *cv = set->cv;
    const int n_samples = set->n;
    const float inv_n = 1.0f / (float)n_samples, R = set->R;
    const float paper = set->weighting == RSM_WEIGHTING_PAPER ? 1.0f : 0.0f;
    const float r_start = set->wx0 <= set->wx1 ? (float)NEAR_K : MIX_R0;
    const float r0 = mix ? fminf(r_start, 0.5f * R) : 0.0f;
    const float L = mix ? logf(R / r0) : 0.0f;
    const float log_step = mix ? expf(2.0f * L * inv_n) : 1.0f;
    lanes16 k;
    /* Lane j: log_step^(j / 2), built in registers (a stack array loaded as a vector is given
       64-byte alignment, which AddressSanitizer's relocated frames do not keep). */
    float pw[8], p = 1.0f;
    for (int i = 0; i < 8; i++) {
        pw[i] = p;
        p *= log_step;
    }
    const float log_step8 = p; /* a block holds 8 odd samples: its first one's radius advances by this */
    k.log_pow = _mm512_setr_ps(pw[0], pw[0], pw[1], pw[1], pw[2], pw[2], pw[3], pw[3], pw[4], pw[4], pw[5],
                               pw[5], pw[6], pw[6], pw[7], pw[7]);
    k.odd = mix ? (__mmask16)0xaaaau : 0;
    k.u1 = _mm512_set1_ps(set->u1);
    k.inv_n = _mm512_set1_ps(inv_n);
    k.rot_s = _mm512_set1_ps(set->rot_s);
    k.rot_c = _mm512_set1_ps(set->rot_c);
    k.s = _mm512_set1_ps(set->s);
    k.t = _mm512_set1_ps(set->t);
    k.R = _mm512_set1_ps(R);
    k.scale = _mm512_set1_ps(set->scale);
    k.r0 = _mm512_set1_ps(r0);
    k.L = _mm512_set1_ps(L);
    k.uniform = _mm512_set1_ps(mix ? 0.5f / R : 1.0f / R);
    k.paper = _mm512_set1_ps(paper);
    k.not_paper = _mm512_set1_ps(1.0f - paper);
    k.size = _mm512_set1_epi32(set->size);
    /* An empty window starts past the map, where no sample on the map lands. */
    const int win_empty = set->wx0 > set->wx1 || set->wy0 > set->wy1;
    k.wx0 = _mm512_set1_epi32(win_empty ? set->size + 1 : set->wx0);
    k.wy0 = _mm512_set1_epi32(win_empty ? set->size + 1 : set->wy0);
    k.wx_span = _mm512_set1_epi32(win_empty ? 0 : set->wx1 - set->wx0);
    k.wy_span = _mm512_set1_epi32(win_empty ? 0 : set->wy1 - set->wy0);
    const float x[3] = {set->x.x, set->x.y, set->x.z}, n[3] = {set->nrm.x, set->nrm.y, set->nrm.z};
    for (int a = 0; a < 3; a++) {
        k.xo[a] = _mm512_set1_ps(x[a] - cv->c0[a]);
        k.minus_n[a] = _mm512_set1_ps(-n[a]);
        k.c1[a] = _mm512_set1_ps(cv->c1[a]);
        k.c2[a] = _mm512_set1_ps(cv->c2[a]);
        k.d0[a] = _mm512_set1_ps(cv->d0[a]);
        k.d1[a] = _mm512_set1_ps(cv->d1[a]);
        k.d2[a] = _mm512_set1_ps(cv->d2[a]);
    }
    k.r2_base = _mm512_set1_ps(cv->r2_base);
    k.half_rg = _mm512_load_si512(HALF_RG);
    k.half_br = _mm512_add_epi16(k.half_rg, _mm512_set1_epi16(2));
    k.even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    k.odd_i = _mm512_add_epi32(k.even, _mm512_set1_epi32(1));

    __m512 acc[4] = {_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps()};
    packed_chunk chunk[2];
    float c_r[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    float c_g[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    float c_b[PREFETCH_CHUNK + 16] __attribute__((aligned(64)));
    float *const rgb[3] = {out.c ? c_r : NULL, c_g, c_b};
    float r_first = mix ? r0 * expf(L * (1.0f + set->u1) * inv_n) : 0.0f;
    const int n_chunks = (n_samples + PREFETCH_CHUNK - 1) / PREFETCH_CHUNK;
    __m512 kf = _mm512_setr_ps(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    for (int ci = 0; ci <= n_chunks; ci++) {
        if (ci < n_chunks) {
            packed_chunk *next = &chunk[ci & 1];
            next->packed = 0;
            const int c0 = ci * PREFETCH_CHUNK;
            for (int k0 = c0; k0 < n_samples && k0 < c0 + PREFETCH_CHUNK; k0 += 16) {
                pack_block(&k, set, k0, n_samples - k0 < 16 ? n_samples - k0 : 16, (k0 - c0) / 16, mix,
                           r_first, kf, next);
                r_first *= log_step8;
                kf = _mm512_add_ps(kf, _mm512_set1_ps(16.0f)); /* exact: k < 2^24 */
            }
            /* The last block of 16 that eval_packed reads runs past the packed samples: zeros
               there, not what an earlier chunk left (or nothing written at all). */
            _mm512_storeu_si512(next->idx + next->packed, _mm512_setzero_si512());
            _mm512_storeu_si512(next->tx + next->packed, _mm512_setzero_si512());
            _mm512_storeu_si512(next->ty + next->packed, _mm512_setzero_si512());
            _mm512_storeu_ps(next->w + next->packed, _mm512_setzero_ps());
            if (ci == 0)
                for (int j = 0; j < next->packed; j++)
                    _mm_prefetch((const char *)(set->ct + next->idx[j]), _MM_HINT_T0);
        }
        if (ci == 0) continue;
        const packed_chunk *cur = &chunk[(ci - 1) & 1];
        const int32_t *ahead = chunk[ci & 1].idx;
        const int n_ahead = ci < n_chunks ? chunk[ci & 1].packed : 0;
        int fetched = 0;
        for (int p0 = 0; p0 < cur->packed; p0 += 16) {
            for (const int end = fetched + 16 < n_ahead ? fetched + 16 : n_ahead; fetched < end; fetched++)
                _mm_prefetch((const char *)(set->ct + ahead[fetched]), _MM_HINT_T0);
            eval_packed(&k, set, cur, p0, ortho, mix, acc, rgb);
        }
        for (; fetched < n_ahead; fetched++) _mm_prefetch((const char *)(set->ct + ahead[fetched]), _MM_HINT_T0);
        const int c0 = (ci - 1) * PREFETCH_CHUNK;
        for (int k0 = c0; out.c && k0 < n_samples && k0 < c0 + PREFETCH_CHUNK; k0 += 16)
            unpack_block(set, cur, (k0 - c0) / 16, k0, n_samples - k0 < 16 ? n_samples - k0 : 16, rgb, out);
    }
    *sum_sq = _mm512_reduce_add_ps(acc[3]);
    return v3_make(_mm512_reduce_add_ps(acc[0]), _mm512_reduce_add_ps(acc[1]), _mm512_reduce_add_ps(acc[2]));
}

AVX512_TARGET
static v3 gather_samples_avx512(const sample_set *set, sink out, float *sum_sq)
{
    if (set->weighting == RSM_WEIGHTING_MIXTURE)
        return set->cv->ortho ? gather16(set, out, sum_sq, 1, 1) : gather16(set, out, sum_sq, 0, 1);
    return set->cv->ortho ? gather16(set, out, sum_sq, 1, 0) : gather16(set, out, sum_sq, 0, 0);
}
#endif

/* The implementation the CPU runs: AVX-512 where it has AVX-512F (its F16C and FMA come with
   it), else the portable one (itself cloned for AVX2); or as rsm_gather_set_path forced. */
static _Atomic int forced_path = RSM_GATHER_PATH_AUTO;

void rsm_gather_set_path(int path) { forced_path = path; }

int rsm_gather_path(void)
{
    const int forced = forced_path;
#if RSM_GATHER_AVX512
    if (forced == RSM_GATHER_PATH_AUTO || forced == RSM_GATHER_PATH_AVX512) {
        __builtin_cpu_init();
        if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw"))
            return RSM_GATHER_PATH_AVX512;
    }
#endif
    (void)forced;
    return RSM_GATHER_PATH_PORTABLE;
}

static v3 gather_samples(const sample_set *set, sink out, float *sum_sq)
{
#if RSM_GATHER_AVX512
    static _Atomic int cached = -1;
    int path = cached;
    if (path < 0 || forced_path != RSM_GATHER_PATH_AUTO) {
        path = rsm_gather_path();
        if (forced_path == RSM_GATHER_PATH_AUTO) cached = path;
    }
    if (path == RSM_GATHER_PATH_AVX512) return gather_samples_avx512(set, out, sum_sq);
#endif
    return gather_samples_portable(set, out, sum_sq);
}

/* The gather over one face of a map; with out.c, what each of its samples adds and its texel
   go to out, and *n_out counts them. */
static v3 gather_view(const rsm_view *view, const rsm_rsm_view *m, const rsm_gather_params *p,
                      int n_samples, v3 x, v3 n, uint32_t rnd, int64_t *evals, sink out,
                      int *n_out, float *var)
{
    const int size = m->size;
    float s, t, depth;
    if (rsm_view_project(view, x, &s, &t, &depth)) {
        s = clampf(s, 0.0f, (float)size);
        t = clampf(t, 0.0f, (float)size);
    } else {
        /* Behind this face of a cube: start from its centre. */
        s = t = 0.5f * (float)size;
    }
    int win[4];
    near_window(size, s, t, win);
    if (p->brute_force) {
        /* Every texel outside the window by the disk formula, then the window's. */
        v3 E = v3_make(0, 0, 0);
        int k = 0;
        for (int ty = 0; ty < size; ty++) {
            for (int tx = 0; tx < size; tx++) {
                if (tx >= win[0] && tx <= win[1] && ty >= win[2] && ty <= win[3]) continue;
                const rsm_texel *tex = &m->texel[(size_t)ty * size + tx];
                const v3 Ei = texel_irradiance(tex, x, n);
                E = v3_add(E, Ei);
                if (out.c) {
                    sink_put(out, (size_t)k, Ei);
                    out.t[k] = tex;
                }
                k++;
            }
        }
        int n_win = 0;
        E = v3_add(E, gather_window(view, m, win, x, n, sink_at(out, (size_t)k), &n_win));
        if (n_out) *n_out = k + n_win;
        *evals += (int64_t)size * size;
        *var = 0.0f; /* the sum itself: no sampling noise */
        return E;
    }
    /* The window's texels, each once: no noise of their own. */
    int n_near = 0;
    const v3 E_near = gather_window(view, m, win, x, n, out, &n_near);
    const float R = p->radius * (float)size;
    const float scale = p->weighting == RSM_WEIGHTING_PAPER ? 3.0f * RSM_PI * R * R / (float)n_samples
                      : p->weighting == RSM_WEIGHTING_MIXTURE ? 2.0f * RSM_PI / (float)n_samples
                                                              : 2.0f * RSM_PI * R * R / (float)n_samples;
    const float u1 = rsm_u01(rnd), u2 = rsm_u01(rsm_hash(rnd));
    /* xi2 = frac(k phi + u2): the per-pixel u2 rotates every direction by the same angle. */
    const float rot_s = sinf(2.0f * RSM_PI * u2), rot_c = cosf(2.0f * RSM_PI * u2);
    *evals += n_samples + n_near;
    if (n_out) *n_out = n_near + n_samples;
    float sum_sq;
    const sample_set set = {m->ctexel, m->texel, &m->cv, size, p->directions,
                            p->directions + p->samples, n_samples, s, t, R,
                            scale * m->cv.flux_scale, p->weighting, u1, rot_s, rot_c, win[0], win[1],
                            win[2], win[3], x, n};
    const v3 E = gather_samples(&set, sink_at(out, (size_t)n_near), &sum_sq);
    /* The variance of a sum of N samples taken as independent, N/(N-1) sum (c_k - mean)^2 from
       the sum of their squares: an upper bound for the stratified pattern's. */
    const float sum = E.x + E.y + E.z;
    *var = n_samples > 1 ? rsm_fmaxf(sum_sq - sum * sum / (float)n_samples, 0.0f) *
                               ((float)n_samples / (float)(n_samples - 1))
                         : sum * sum;
    return v3_add(E, E_near);
}

void rsm_gather_directions(float *dst, int n)
{
    for (int k = 0; k < n; k++) {
        /* frac in double: k phi loses its fraction in float for large k. */
        double f = (double)k * 0.6180339887498949;
        float a = (float)(2.0 * 3.14159265358979323846 * (f - floor(f)));
        dst[k] = sinf(a);
        dst[n + k] = cosf(a);
    }
}

/* A light's samples are shared among its faces (a point light's six). */
static int samples_per_view(const rsm_rsm *r, const rsm_gather_params *params)
{
    const int per_view = params->samples / (r->views.n > 0 ? r->views.n : 1);
    return per_view < 1 ? 1 : per_view;
}

size_t rsm_gather_capacity(const rsm_rsm *const *rsm, int n_rsm, const rsm_gather_params *params)
{
    size_t cap = 0;
    for (int l = 0; l < n_rsm; l++)
        for (int v = 0; v < rsm[l]->views.n; v++)
            cap += params->brute_force ? (size_t)rsm[l]->map[v].size * (size_t)rsm[l]->map[v].size
                                       : (size_t)samples_per_view(rsm[l], params) +
                                             (2 * NEAR_K + 1) * (2 * NEAR_K + 1);
    return cap + (size_t)(params->points ? params->points->n : 0);
}

rsm_status rsm_gather_scratch_alloc(rsm_ctx *ctx, int threads, size_t cap, rsm_gather_scratch *dst)
{
    /* A multiple of 8, so that each thread's block (whose last member is cap bytes of flags)
       leaves the next one aligned for its pointers. */
    cap = (cap + 7) & ~(size_t)7;
    if (cap < 8) cap = 8;
    /* Per sample: 3 floats and their sum, a texel pointer, a pick and its weight, a segment, a
       flag; and (more than) a block's sum. */
    const size_t per = 4 * sizeof(float) + sizeof(rsm_texel *) + sizeof(int) + 2 * sizeof(float) +
                       sizeof(rsm_segment) + 1;
    char *block = rsm_alloc(ctx, (size_t)threads * cap, per);
    if (!block) return RSM_ERR_NOMEM;
    char *p = block;
    for (int i = 0; i < threads; i++) {
        rsm_gather_scratch *s = &dst[i];
        s->cap = (int)cap;
        /* The members in order of alignment, pointers and segments first. */
        s->t = (const rsm_texel **)p;
        p += cap * sizeof(rsm_texel *);
        s->seg = (rsm_segment *)p;
        p += cap * sizeof(rsm_segment);
        s->c = (float *)p;
        p += cap * 3 * sizeof(float);
        s->pick_w = (float *)p;
        p += cap * sizeof(float);
        s->lum = (float *)p;
        p += cap * sizeof(float);
        s->block_lum = (float *)p;
        p += cap * sizeof(float);
        s->pick = (int *)p;
        p += cap * sizeof(int);
        s->occluded = (unsigned char *)p;
        p += cap;
    }
    return RSM_OK;
}

void rsm_gather_scratch_free(rsm_ctx *ctx, rsm_gather_scratch *first)
{
    if (first && first->t) rsm_free(ctx, (void *)first->t);
}

/* What sample j of a gather adds before visibility, as luminance (r + g + b). */
static inline float sample_lum(const rsm_gather_scratch *sc, int j)
{
    return sc->lum[j];
}

/* sc->block_lum[b]: the luminance that samples b B to b B + B - 1 add (B = RSM_RESAMPLE_BLOCK),
   from sc->lum (which the gathers fill with each sample's r + g + b), each block's in a loop
   the compiler vectorizes; returns the number of blocks. */
RSM_AVX2_CLONES
static int block_lums(rsm_gather_scratch *sc, int m)
{
    const float *lum = sc->lum;
    const int full = m / RSM_RESAMPLE_BLOCK;
    for (int b = 0; b < full; b++) {
        const float *l = lum + RSM_RESAMPLE_BLOCK * (size_t)b;
        float lanes[LANES] = {0};
        for (int k0 = 0; k0 < RSM_RESAMPLE_BLOCK; k0 += LANES)
            for (int i = 0; i < LANES; i++) lanes[i] += l[k0 + i];
        sc->block_lum[b] = lane_sum(lanes);
    }
    if (full * RSM_RESAMPLE_BLOCK == m) return full;
    float tail = 0.0f;
    for (int j = full * RSM_RESAMPLE_BLOCK; j < m; j++) tail += lum[j];
    sc->block_lum[full] = tail;
    return full + 1;
}

/* sum_j c_j V_j over the m samples in scratch (C = sum_j c_j, luminance), V_j = 1 where the
   segment from x to sample j's texel is free: every sample that adds light traced (vis_rays
   0), or K = vis_rays draws in proportion to what they add, by stratified (systematic)
   resampling of their running sum with one offset from `rnd`; a sample drawn more than once
   is traced once. Samples from m_maps on are the points of p, in order (their records are not
   copied into sc->t). */
static v3 visible_sum(const rsm_gather_params *p, rsm_gather_scratch *sc, int m, int m_maps, v3 x,
                      v3 n, float C, uint32_t rnd, int64_t *rays_traced)
{
    if (!(C > 0.0f)) return v3_make(0, 0, 0);
    int n_pick = 0;
    const int K = p->vis_rays;
    const int n_blocks = block_lums(sc, m);
    if (K <= 0) {
        for (int j = 0; j < m; j++) {
            if (!(sample_lum(sc, j) > 0.0f)) continue;
            sc->pick[n_pick] = j;
            sc->pick_w[n_pick] = 1.0f;
            n_pick++;
        }
    } else {
        /* Sample j is drawn once for each of the points (i + u) C / K, i < K, that fall in its
           stretch of the running sum; a draw stands for C / K of light, so sample j adds
           c_j (C / K) / lum_j per draw. The sum is walked a block of samples at a time, and a
           block that no point falls in is passed over by its total: with the further bounces'
           thousand points the walk then costs about K blocks, not all m samples. */
        const float step = C / (float)K;
        float target = rsm_u01(rnd) * step, run = 0.0f;
        int drawn = 0, last = -1;
        for (int b = 0; b < n_blocks && drawn < K; b++) {
            const float block = sc->block_lum[b];
            if (!(target < run + block)) {
                run += block;
                continue;
            }
            /* The block's running sums first (in order, as the walk adds them: adding a
               sample that adds nothing changes no sum), then straight to each sample a point
               falls in: no branch on each sample's light. */
            const int j0 = b * RSM_RESAMPLE_BLOCK;
            const int len = m - j0 < RSM_RESAMPLE_BLOCK ? m - j0 : RSM_RESAMPLE_BLOCK;
            float upto[RSM_RESAMPLE_BLOCK];
            for (int i = 0; i < len; i++) {
                run += sample_lum(sc, j0 + i);
                upto[i] = run;
            }
            for (int i = 0; drawn < K && target < run; i++) {
                while (!(target < upto[i])) i++; /* the first whose sum passes the point */
                int draws = 0;
                while (drawn < K && target < upto[i]) {
                    draws++;
                    drawn++;
                    target += step;
                }
                sc->pick[n_pick] = j0 + i;
                sc->pick_w[n_pick] = (float)draws * step / sample_lum(sc, j0 + i);
                n_pick++;
            }
        }
        /* The running sum may end a rounding short of C: the draws left over are the last
           sample's that adds light. */
        if (drawn < K)
            for (int j = m - 1; j >= 0; j--)
                if (sample_lum(sc, j) > 0.0f) {
                    last = j;
                    break;
                }
        if (drawn < K && last >= 0) {
            const float lum = sample_lum(sc, last);
            if (n_pick == 0 || sc->pick[n_pick - 1] != last) {
                sc->pick[n_pick] = last;
                sc->pick_w[n_pick] = 0.0f;
                n_pick++;
            }
            sc->pick_w[n_pick - 1] += (float)(K - drawn) * step / lum;
        }
    }
    /* The drawn samples whose segments are traced are packed to the front; a sample whose ends
       touch has nothing between them and is seen. Their records are fetched first, all at
       once: each is a random one of a map's (not in cache, since the gather read the compact
       texels), and one at a time each would wait for memory. */
    for (int i = 0; i < n_pick; i++) {
        const int j = sc->pick[i];
        __builtin_prefetch(j < m_maps ? sc->t[j] : p->points->record + (j - m_maps));
    }
    double E[3] = {0.0, 0.0, 0.0};
    int n_trace = 0;
    const v3 x_off = rsm_rays_lift(p->rays, x, n); /* every segment's receiver end */
    for (int i = 0; i < n_pick; i++) {
        const int j = sc->pick[i];
        const float w = sc->pick_w[i];
        const rsm_texel *t = j < m_maps ? sc->t[j] : p->points->record + (j - m_maps);
        if (rsm_rays_segment_from(p->rays, x_off, v3_make(t->px, t->py, t->pz),
                                  rsm_oct_decode(t->n_oct), &sc->seg[n_trace])) {
            sc->pick[n_trace] = j;
            sc->pick_w[n_trace] = w;
            n_trace++;
        } else {
            for (int k = 0; k < 3; k++) E[k] += (double)sc->c[3 * j + k] * w;
        }
    }
    rsm_rays_occluded(p->rays, n_trace, sc->seg, 0, sc->occluded);
    *rays_traced += n_trace;
    for (int i = 0; i < n_trace; i++) {
        if (sc->occluded[i]) continue;
        const float *c = sc->c + 3 * (size_t)sc->pick[i];
        for (int k = 0; k < 3; k++) E[k] += (double)c[k] * sc->pick_w[i];
    }
    return v3_make((float)E[0], (float)E[1], (float)E[2]);
}

/* Every point's disk term at x, in blocks the compiler vectorizes; with out_c, what each adds.
   The sum runs in lanes in a fixed order (deterministic, as the samples'). */
RSM_AVX2_CLONES
static v3 gather_points(const rsm_points *pt, v3 x, v3 n, sink out)
{
    float acc_r[LANES] = {0}, acc_g[LANES] = {0}, acc_b[LANES] = {0};
    float br[GATHER_BLOCK], bgc[GATHER_BLOCK], bb[GATHER_BLOCK], bh[GATHER_BLOCK], bd2[GATHER_BLOCK];
    const float r2 = pt->r2, near2 = NEAR_POINT_R2 * pt->r2;
    for (int k0 = 0; k0 < pt->n; k0 += GATHER_BLOCK) {
        const int m_n = pt->n - k0 < GATHER_BLOCK ? pt->n - k0 : GATHER_BLOCK;
        const float *px = pt->x + k0, *py = pt->y + k0, *pz = pt->z + k0;
        const float *qx = pt->nx + k0, *qy = pt->ny + k0, *qz = pt->nz + k0;
        int any_near = 0;
        /* disk_term's formula, with the normal already of unit length. */
        for (int j = 0; j < m_n; j++) {
            const float vx = x.x - px[j], vy = x.y - py[j], vz = x.z - pz[j];
            const float d2 = vx * vx + vy * vy + vz * vz;
            const float cos_x = -(n.x * vx + n.y * vy + n.z * vz);
            const float h = qx[j] * vx + qy[j] * vy + qz[j] * vz;
            const float g0 = h * cos_x / (d2 * (d2 + r2));
            const float g = (h > 0.0f) & (cos_x > 0.0f) & (d2 > 1e-20f) ? g0 : 0.0f;
            br[j] = pt->fr[k0 + j] * g;
            bgc[j] = pt->fg[k0 + j] * g;
            bb[j] = pt->fb[k0 + j] * g;
            bh[j] = h;
            bd2[j] = d2;
            any_near |= d2 <= near2;
        }
        /* Points x is near: their patch's exact integral instead of the disk formula (a block
           with none near is passed over whole). */
        for (int j = 0; j < m_n && any_near; j++) {
            if (!(bd2[j] <= near2)) continue;
            const rsm_texel *t = pt->record + k0 + j;
            const float eps = near_eps(r2, x);
            const float g = bh[j] > eps ? point_patch_term(t, x, n, eps) : 0.0f;
            br[j] = t->fr * g;
            bgc[j] = t->fg * g;
            bb[j] = t->fb * g;
        }
        if (out.c) store_block(sink_at(out, (size_t)k0), m_n, br, bgc, bb);
        for (int j0 = 0; j0 < m_n; j0 += LANES) {
            const int m_l = m_n - j0 < LANES ? m_n - j0 : LANES;
            for (int l = 0; l < m_l; l++) {
                acc_r[l] += br[j0 + l];
                acc_g[l] += bgc[j0 + l];
                acc_b[l] += bb[j0 + l];
            }
        }
    }
    return v3_make(lane_sum(acc_r), lane_sum(acc_g), lane_sum(acc_b));
}

rsm_status rsm_points_make(rsm_ctx *ctx, const rsm_texel *record, int n, rsm_points *out)
{
    memset(out, 0, sizeof *out);
    if (n <= 0) return RSM_OK;
    /* Each of the 9 arrays rounded up to 8 floats, so each starts 32-byte aligned. */
    const size_t stride = ((size_t)n + 7u) & ~(size_t)7u;
    out->block = rsm_alloc(ctx, 9 * stride + 8, sizeof(float));
    if (!out->block) return RSM_ERR_NOMEM;
    float *a = (float *)(((uintptr_t)out->block + 31u) & ~(uintptr_t)31u);
    float **arr[9] = {&out->x, &out->y, &out->z, &out->nx, &out->ny, &out->nz, &out->fr, &out->fg, &out->fb};
    for (int k = 0; k < 9; k++) *arr[k] = a + (size_t)k * stride;
    for (int i = 0; i < n; i++) {
        const rsm_texel *t = &record[i];
        const v3 nn = rsm_oct_decode(t->n_oct);
        out->x[i] = t->px;
        out->y[i] = t->py;
        out->z[i] = t->pz;
        out->nx[i] = nn.x;
        out->ny[i] = nn.y;
        out->nz[i] = nn.z;
        out->fr[i] = t->fr;
        out->fg[i] = t->fg;
        out->fb[i] = t->fb;
    }
    out->record = record;
    out->r2 = record[0].r2;
    out->n = n;
    return RSM_OK;
}

void rsm_points_free(rsm_ctx *ctx, rsm_points *p)
{
    rsm_free(ctx, p->block);
    memset(p, 0, sizeof *p);
}

v3 rsm_gather(const rsm_rsm *const *rsm, int n_rsm, const rsm_gather_params *params, v3 x, v3 n,
              uint32_t rnd, rsm_gather_scratch *scratch, int64_t *evals, int64_t *rays_traced,
              float *variance)
{
    v3 E = v3_make(0, 0, 0);
    float var = 0.0f;
    const int traced = params->rays != NULL;
    int m = 0;
    const sink none = {NULL, NULL, NULL};
    const sink all = traced ? (sink){scratch->c, scratch->lum, scratch->t} : none;
    for (int l = 0; l < n_rsm; l++) {
        const rsm_rsm *r = rsm[l];
        const int per_view = samples_per_view(r, params);
        for (int v = 0; v < r->views.n; v++) {
            uint32_t h = rsm_hash3(rnd, (uint32_t)r->light_index, (uint32_t)v);
            int got = 0;
            float var_view;
            E = v3_add(E, gather_view(&r->views.view[v], &r->map[v], params, per_view, x, n, h, evals,
                                      sink_at(all, (size_t)m), traced ? &got : NULL, &var_view));
            var += var_view;
            m += got;
        }
    }
    const int m_maps = m;
    if (params->points && params->points->n > 0) {
        E = v3_add(E, gather_points(params->points, x, n, sink_at(all, (size_t)m)));
        *evals += params->points->n;
        m += traced ? params->points->n : 0;
    }
    if (traced) {
        /* Blocked light takes its share of the noise with it. */
        const float unoccluded = E.x + E.y + E.z;
        E = visible_sum(params, scratch, m, m_maps, x, n, unoccluded, rsm_hash(rnd ^ 0x5bd1e995u),
                        rays_traced);
        const float seen = E.x + E.y + E.z;
        var = unoccluded > 0.0f ? var * (seen / unoccluded) : 0.0f;
        /* Drawing K of the samples to trace adds noise of its own: each draw finds its share
           C / K of the light seen or blocked, so the K draws estimate the seen fraction
           f = seen / C with variance f (1 - f) / K (at most: the draws are stratified), which
           is C^2 f (1 - f) / K = seen (C - seen) / K of E. Where much of the unoccluded light
           is blocked (an interior lit through windows, whose map sees the light's pool from
           outside) this noise is the larger part, and the coarse grid's filter and contrast
           test must weigh differences against it. */
        if (params->vis_rays > 0 && unoccluded > 0.0f)
            var += seen * rsm_fmaxf(unoccluded - seen, 0.0f) / (float)params->vis_rays;
    }
    if (variance) *variance = var * (RSM_INV_PI * RSM_INV_PI);
    return v3_mul(E, RSM_INV_PI);
}
