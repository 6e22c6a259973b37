/* rsm_world.c: the world's light on the camera's surfaces, at the grid's nodes (see rsm_world.h). */
#include "rsm_world.h"

#include <float.h>
#include <string.h>

static v3 mat3_apply(const float *m, v3 d)
{
    return v3_make(m[0] * d.x + m[1] * d.y + m[2] * d.z, m[3] * d.x + m[4] * d.y + m[5] * d.z,
                   m[6] * d.x + m[7] * d.y + m[8] * d.z);
}

static v3 mat3_apply_transposed(const float *m, v3 d)
{
    return v3_make(m[0] * d.x + m[3] * d.y + m[6] * d.z, m[1] * d.x + m[4] * d.y + m[7] * d.z,
                   m[2] * d.x + m[5] * d.y + m[8] * d.z);
}

/* Which texels of a map a lookup reads: all of them, or one side of the sun's mask. */
enum { PART_ALL = -1, PART_SKY = 0, PART_SUN = 1 };

static v3 texel(const rsm_scene *sc, const unsigned char *sun, int part, int x, int y)
{
    const size_t i = (size_t)y * (size_t)sc->world_map_width + (size_t)x;
    if (part != PART_ALL && (sun ? sun[i] : 0) != part) return v3_make(0, 0, 0);
    return v3_load(sc->world_map + 3 * i);
}

static float luminance(v3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

/* Map coordinates (u, v) in [0, 1] of a direction in the map's frame. */
static void map_uv(v3 d, float *u, float *v)
{
    *u = 0.5f - atan2f(d.y, d.x) * (0.5f * RSM_INV_PI);
    *v = 0.5f + asinf(clampf(d.z, -1.0f, 1.0f)) * RSM_INV_PI;
}

/* One part of the map at world direction d, linearly interpolated. The parts add up to the
   whole map (the interpolation is linear in the texels). */
static v3 map_part_at(const rsm_scene *sc, const unsigned char *sun, int part, v3 d)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    float u, v;
    map_uv(mat3_apply(sc->world_map_rotation, d), &u, &v);
    /* Texel centres at (i + 0.5) / W: repeat across u, clamp at the poles. */
    const float x = u * (float)W - 0.5f, y = clampf(v * (float)H - 0.5f, 0.0f, (float)(H - 1));
    const float xf = floorf(x), yf = floorf(y);
    const float fx = x - xf, fy = y - yf;
    int x0 = (int)xf % W;
    if (x0 < 0) x0 += W;
    const int x1 = x0 + 1 < W ? x0 + 1 : 0;
    const int y0 = clampi((int)yf, 0, H - 1), y1 = y0 + 1 < H ? y0 + 1 : H - 1;
    const v3 a = v3_add(v3_mul(texel(sc, sun, part, x0, y0), 1.0f - fx),
                        v3_mul(texel(sc, sun, part, x1, y0), fx));
    const v3 b = v3_add(v3_mul(texel(sc, sun, part, x0, y1), 1.0f - fx),
                        v3_mul(texel(sc, sun, part, x1, y1), fx));
    return v3_add(v3_mul(a, 1.0f - fy), v3_mul(b, fy));
}

v3 rsm_world_map_at(const rsm_scene *sc, v3 d) { return map_part_at(sc, NULL, PART_ALL, d); }

/* The texel of one part of the map that world direction d falls in (no interpolation). */
static v3 map_part_texel(const rsm_scene *sc, const unsigned char *sun, int part, v3 d)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    float u, v;
    map_uv(mat3_apply(sc->world_map_rotation, d), &u, &v);
    return texel(sc, sun, part, clampi((int)(u * (float)W), 0, W - 1), clampi((int)(v * (float)H), 0, H - 1));
}

/* Cosine of the latitude of row y's centre: the solid angle of its texels, relative. */
static float row_cos(int y, int H) { return cosf(((float)y + 0.5f) / (float)H * RSM_PI - 0.5f * RSM_PI); }

/* The distribution over one part of the map: each texel weighted by its luminance (under the
   multiplier m) times its solid angle; with `dilate`, by the brightest luminance of it and its
   eight neighbours in that part. The neighbours because the map is interpolated: a bright
   texel lights half a texel around it, and a texel there that the distribution left dark
   would only be found by the cosine-weighted rays (rarely: fireflies). Sums in double, in a
   fixed order. Returns the sum of the weights (0: the part is black, the distribution
   uniform). */
static double build_distribution(rsm_ctx *ctx, const rsm_scene *sc, v3 m, const unsigned char *sun,
                                 int part, int dilate, rsm_world_distribution *dist, rsm_status *st)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    dist->row_cdf = rsm_alloc(ctx, (size_t)H + 1, sizeof(float));
    dist->texel_cdf = rsm_alloc(ctx, (size_t)H * ((size_t)W + 1), sizeof(float));
    double *row_sum = rsm_alloc(ctx, (size_t)H, sizeof(double));
    if (!dist->row_cdf || !dist->texel_cdf || !row_sum) {
        rsm_free(ctx, row_sum);
        *st = RSM_ERR_NOMEM;
        return 0.0;
    }
    double total = 0.0;
    for (int y = 0; y < H; y++) {
        float *cdf = dist->texel_cdf + (size_t)y * ((size_t)W + 1);
        const double c = (double)row_cos(y, H);
        double sum = 0.0;
        cdf[0] = 0.0f;
        for (int x = 0; x < W; x++) {
            float lum = 0.0f;
            for (int dy = -dilate; dy <= dilate; dy++)
                for (int dx = -dilate; dx <= dilate; dx++)
                    lum = fmaxf(lum, luminance(v3_hadamard(
                                         m, texel(sc, sun, part, (x + dx + W) % W, clampi(y + dy, 0, H - 1)))));
            sum += c * (double)lum;
            cdf[x + 1] = (float)sum;
        }
        /* A black row: uniform within it (it is never chosen, its cdf must still rise). */
        for (int x = 1; x <= W; x++) cdf[x] = sum > 0.0 ? (float)(cdf[x] / sum) : (float)x / (float)W;
        cdf[W] = 1.0f;
        row_sum[y] = sum;
        total += sum;
    }
    double acc = 0.0;
    dist->row_cdf[0] = 0.0f;
    for (int y = 0; y < H; y++) {
        acc += row_sum[y];
        dist->row_cdf[y + 1] = total > 0.0 ? (float)(acc / total) : (float)(y + 1) / (float)H;
    }
    dist->row_cdf[H] = 1.0f;
    rsm_free(ctx, row_sum);
    *st = RSM_OK;
    return total;
}

/* Marks the map's sun, if it has one (see RSM_WORLD_SUN_CONTRAST); leaves w->sun NULL if not. */
static rsm_status find_sun(rsm_ctx *ctx, const rsm_scene *sc, rsm_world_light *w)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    double weighted = 0.0, solid = 0.0;
    for (int y = 0; y < H; y++) {
        const double c = (double)row_cos(y, H);
        for (int x = 0; x < W; x++) weighted += c * (double)luminance(texel(sc, NULL, PART_ALL, x, y));
        solid += c * (double)W;
    }
    const double threshold = RSM_WORLD_SUN_CONTRAST * weighted / solid;
    if (!(threshold > 0.0)) return RSM_OK;
    double sun_solid = 0.0;
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++)
            if ((double)luminance(texel(sc, NULL, PART_ALL, x, y)) > threshold) sun_solid += (double)row_cos(y, H);
    if (sun_solid == 0.0 || sun_solid > RSM_WORLD_SUN_MAX_SHARE * solid) return RSM_OK;
    w->sun = rsm_alloc(ctx, (size_t)W * (size_t)H, 1);
    if (!w->sun) return RSM_ERR_NOMEM;
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++)
            w->sun[(size_t)y * W + x] = (double)luminance(texel(sc, NULL, PART_ALL, x, y)) > threshold;
    return RSM_OK;
}

rsm_status rsm_world_prepare(rsm_ctx *ctx, const rsm_scene *sc, int samples, rsm_world_light *w)
{
    memset(w, 0, sizeof *w);
    w->radiance = v3_load(sc->world);
    w->samples = samples;
    w->sun_samples = samples / 8 > 1 ? samples / 8 : 1;
    if (!sc->world_map) return RSM_OK;
    w->scene = sc;
    rsm_status st = find_sun(ctx, sc, w);
    if (st != RSM_OK) return st;
    const double sky = build_distribution(ctx, sc, w->radiance, w->sun, PART_SKY, 1, &w->sky_dist, &st);
    if (st != RSM_OK) return st;
    double sun = 0.0;
    if (w->sun) {
        /* The sun is read per texel (below): no dilation, and the estimate of a sun that is
           not hidden has no noise. */
        sun = build_distribution(ctx, sc, w->radiance, w->sun, PART_SUN, 0, &w->sun_dist, &st);
        if (st != RSM_OK) return st;
    }
    if (!(sky + sun > 0.0)) w->radiance = v3_make(0, 0, 0); /* a black map lights nothing */
    return RSM_OK;
}

void rsm_world_free(rsm_ctx *ctx, rsm_world_light *w)
{
    rsm_free(ctx, w->sun);
    rsm_free(ctx, w->sky_dist.row_cdf);
    rsm_free(ctx, w->sky_dist.texel_cdf);
    rsm_free(ctx, w->sun_dist.row_cdf);
    rsm_free(ctx, w->sun_dist.texel_cdf);
    memset(w, 0, sizeof *w);
}

/* The interval i of a cumulative distribution cdf[0..n] (cdf[0] = 0, cdf[n] = 1) that holds
   xi, and where in it xi lies, in [0, 1). */
static int invert_cdf(const float *cdf, int n, float xi, float *frac)
{
    int lo = 0, hi = n; /* cdf[lo] <= xi < cdf[hi] */
    while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (cdf[mid] <= xi) lo = mid; else hi = mid;
    }
    const float width = cdf[lo + 1] - cdf[lo];
    *frac = width > 0.0f ? clampf((xi - cdf[lo]) / width, 0.0f, 0.99999994f) : 0.5f;
    return lo;
}

/* Density per steradian of a distribution over the map at world direction d. */
static float map_pdf(const rsm_scene *sc, const rsm_world_distribution *dist, v3 d)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    const v3 dm = mat3_apply(sc->world_map_rotation, d);
    float u, v;
    map_uv(dm, &u, &v);
    const int x = clampi((int)(u * (float)W), 0, W - 1), y = clampi((int)(v * (float)H), 0, H - 1);
    const float *cdf = dist->texel_cdf + (size_t)y * ((size_t)W + 1);
    const float p_texel = (dist->row_cdf[y + 1] - dist->row_cdf[y]) * (cdf[x + 1] - cdf[x]);
    const float cos_lat = sqrtf(fmaxf(0.0f, 1.0f - dm.z * dm.z));
    if (!(cos_lat > 1e-6f)) return 0.0f;
    /* Uniform in (u, v) within the texel: dw = 2 pi^2 cos(lat) du dv. */
    return p_texel * (float)W * (float)H / (2.0f * RSM_PI * RSM_PI * cos_lat);
}

/* A direction drawn from a distribution over the map by the point (xi1, xi2) of [0, 1)^2. */
static v3 map_sample(const rsm_scene *sc, const rsm_world_distribution *dist, float xi1, float xi2)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    float fy, fx;
    const int y = invert_cdf(dist->row_cdf, H, xi1, &fy);
    const int x = invert_cdf(dist->texel_cdf + (size_t)y * ((size_t)W + 1), W, xi2, &fx);
    const float u = ((float)x + fx) / (float)W, v = ((float)y + fy) / (float)H;
    const float phi = (0.5f - u) * 2.0f * RSM_PI, lat = (v - 0.5f) * RSM_PI;
    const v3 dm = v3_make(cosf(lat) * cosf(phi), cosf(lat) * sinf(phi), sinf(lat));
    return mat3_apply_transposed(sc->world_map_rotation, dm);
}

/* One evaluation of the world's light at a point: what its samples need. */
typedef struct world_eval {
    const rsm_world_light *w;
    frame3 f;            /* about the shading normal */
    v3 p, n, ng;
    float s1, s2, s3, s4; /* the lattices' shifts */
    int n_cos, n_map;    /* with a map, the first n_cos rays are cosine-weighted, the rest follow it */
} world_eval;

/* Sample i of the sky: a cosine-weighted direction or one drawn from the map, weighted (with
   a map) by L(w) cos / (n_cos p_cos + n_map p_map), the balance heuristic's estimate. */
static int sky_sample(const void *user, int i, rsm_segment *seg, v3 *weight)
{
    const world_eval *e = (const world_eval *)user;
    const rsm_world_light *w = e->w;
    v3 dir;
    float a, b;
    if (i < e->n_cos) {
        /* Cosine-weighted: uniform on the unit disk, lifted onto the hemisphere. */
        rsm_lattice(i, e->n_cos, e->s1, e->s2, &a, &b);
        const float r = sqrtf(a), phi = 2.0f * RSM_PI * b;
        const v3 local = v3_make(r * cosf(phi), r * sinf(phi), sqrtf(fmaxf(0.0f, 1.0f - a)));
        dir = v3_normalize_or(
            v3_add(v3_add(v3_mul(e->f.x, local.x), v3_mul(e->f.y, local.y)), v3_mul(e->f.z, local.z)), e->n);
    } else {
        rsm_lattice(i - e->n_cos, e->n_map, e->s3, e->s4, &a, &b);
        dir = map_sample(w->scene, &w->sky_dist, a, b);
    }
    if (v3_dot(dir, e->ng) <= 0.0f) return 0; /* into the surface itself */
    *weight = v3_make(1.0f, 1.0f, 1.0f);
    if (w->scene) {
        const float cos_n = v3_dot(dir, e->n);
        if (!(cos_n > 0.0f)) return 0;
        const float pdf = (float)e->n_cos * cos_n * RSM_INV_PI +
                          (float)e->n_map * map_pdf(w->scene, &w->sky_dist, dir);
        if (!(pdf > 0.0f)) return 0;
        *weight = v3_mul(map_part_at(w->scene, w->sun, PART_SKY, dir), cos_n / pdf);
    }
    *seg = rsm_rays_toward(w->rays, e->p, e->ng, dir, FLT_MAX);
    return 1;
}

v3 rsm_world_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int64_t *rays)
{
    world_eval e;
    e.w = w;
    e.f = frame_looking(v3_make(0, 0, 0), v3_neg(n), v3_make(0, 0, 1));
    e.p = p;
    e.n = n;
    e.ng = ng;
    e.s1 = rsm_u01(rsm_hash(hash));
    e.s2 = rsm_u01(rsm_hash(hash ^ 0x68e31da4u));
    e.s3 = rsm_u01(rsm_hash(hash ^ 0x1b873593u));
    e.s4 = rsm_u01(rsm_hash(hash ^ 0x85ebca6bu));
    const int N = w->samples;
    e.n_cos = w->scene ? (N + 1) / 2 : N;
    e.n_map = N - e.n_cos;
    int n_free = 0;
    const v3 sum = rsm_rays_free_sum(w->rays, N, sky_sample, &e, rays, &n_free);
    if (w->scene) return v3_hadamard(w->radiance, sum);
    return v3_mul(w->radiance, RSM_PI * (float)n_free / (float)N);
}

/* Sample i of the sun: a direction drawn from its texels, weighted by L_sun(w) cos / (N p). */
static int sun_sample(const void *user, int i, rsm_segment *seg, v3 *weight)
{
    const world_eval *e = (const world_eval *)user;
    const rsm_world_light *w = e->w;
    float a, b;
    rsm_lattice(i, w->sun_samples, e->s1, e->s2, &a, &b);
    const v3 dir = map_sample(w->scene, &w->sun_dist, a, b);
    const float cos_n = v3_dot(dir, e->n);
    if (v3_dot(dir, e->ng) <= 0.0f || !(cos_n > 0.0f)) return 0;
    const float pdf = (float)w->sun_samples * map_pdf(w->scene, &w->sun_dist, dir);
    if (!(pdf > 0.0f)) return 0;
    *weight = v3_mul(map_part_texel(w->scene, w->sun, PART_SUN, dir), cos_n / pdf);
    *seg = rsm_rays_toward(w->rays, e->p, e->ng, dir, FLT_MAX);
    return 1;
}

v3 rsm_world_sun_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash,
                            int64_t *rays)
{
    if (!w->sun) return v3_make(0, 0, 0);
    world_eval e;
    memset(&e, 0, sizeof e);
    e.w = w;
    e.p = p;
    e.n = n;
    e.ng = ng;
    e.s1 = rsm_u01(rsm_hash(hash ^ 0xcc9e2d51u));
    e.s2 = rsm_u01(rsm_hash(hash ^ 0xe6546b64u));
    const v3 sum = rsm_rays_free_sum(w->rays, w->sun_samples, sun_sample, &e, rays, NULL);
    return v3_hadamard(w->radiance, sum);
}
