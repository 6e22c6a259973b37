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

/* A world direction on the map: its (u, v), the texel (x, y) it falls in and the cosine of
   its latitude. Found once per direction and shared by its lookups (the density, the
   radiance): from the direction (map_locate), or as drawn (map_sample). */
typedef struct map_point {
    float u, v, cos_lat;
    int x, y;
} map_point;

static map_point map_locate(const rsm_scene *sc, v3 d)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    const v3 dm = mat3_apply(sc->world_map_rotation, d);
    map_point q;
    map_uv(dm, &q.u, &q.v);
    q.x = clampi((int)(q.u * (float)W), 0, W - 1);
    q.y = clampi((int)(q.v * (float)H), 0, H - 1);
    q.cos_lat = sqrtf(fmaxf(0.0f, 1.0f - dm.z * dm.z));
    return q;
}

/* One part of the map at a map point, linearly interpolated. The parts add up to the whole
   map (the interpolation is linear in the texels). */
static v3 map_part_at(const rsm_scene *sc, const unsigned char *sun, int part, const map_point *q)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    /* Texel centres at (i + 0.5) / W: repeat across u, clamp at the poles. */
    const float x = q->u * (float)W - 0.5f, y = clampf(q->v * (float)H - 0.5f, 0.0f, (float)(H - 1));
    /* Their floors, without floorf's call: y >= 0 truncates to it, x >= -0.5 once below 0. */
    const float xt = (float)(int)x, xf = xt > x ? xt - 1.0f : xt, yf = (float)(int)y;
    const float fx = x - xf, fy = y - yf;
    /* u is in [0, 1]: the floor is in [-1, W] and rarely outside [0, W) (a division). */
    int x0 = (int)xf;
    if (x0 < 0 || x0 >= W) {
        x0 %= W;
        if (x0 < 0) x0 += W;
    }
    const int x1 = x0 + 1 < W ? x0 + 1 : 0;
    const int y0 = clampi((int)yf, 0, H - 1), y1 = y0 + 1 < H ? y0 + 1 : H - 1;
    const v3 a = v3_add(v3_mul(texel(sc, sun, part, x0, y0), 1.0f - fx),
                        v3_mul(texel(sc, sun, part, x1, y0), fx));
    const v3 b = v3_add(v3_mul(texel(sc, sun, part, x0, y1), 1.0f - fx),
                        v3_mul(texel(sc, sun, part, x1, y1), fx));
    return v3_add(v3_mul(a, 1.0f - fy), v3_mul(b, fy));
}

v3 rsm_world_map_at(const rsm_scene *sc, v3 d)
{
    const map_point q = map_locate(sc, d);
    return map_part_at(sc, NULL, PART_ALL, &q);
}

/* Cosine of the latitude of row y's centre: the solid angle of its texels, relative. */
static float row_cos(int y, int H) { return cosf(((float)y + 0.5f) / (float)H * RSM_PI - 0.5f * RSM_PI); }

/* The larger of two numbers that are not NaN (inlined, where fmaxf is a call). */
static inline float max2f(float a, float b) { return a > b ? a : b; }

/* The start table of a cumulative distribution cdf[0..n] (non-decreasing, cdf[0] = 0, cdf[n]
   = 1) in `buckets` buckets: start[k] (k = 0 .. buckets) is the last interval i < n with
   cdf[i] <= k / buckets, so that the interval holding a xi of bucket k lies in
   [start[k], start[k + 1]] (invert_cdf). */
static void fill_start(const float *cdf, int n, int buckets, int *start)
{
    int i = 0;
    for (int k = 0; k <= buckets; k++) {
        const float t = (float)k / (float)buckets;
        while (i + 1 < n && cdf[i + 1] <= t) i++;
        start[k] = i;
    }
}

/* The interval i of a cumulative distribution cdf[0..n] (its start table in `buckets`
   buckets) that holds xi in [0, 1), and where in it xi lies, in [0, 1). The table narrows the
   binary search to the few intervals of xi's bucket; the search's bounds are checked (a xi
   at a bucket's edge, rounded), so the interval is the one the search over all of them finds:
   the last i < n with cdf[i] <= xi. */
static int invert_cdf(const float *cdf, int n, const int *start, int buckets, float xi, float *frac)
{
    const int k = clampi((int)(xi * (float)buckets), 0, buckets - 1);
    int lo = start[k], hi = start[k + 1] + 1; /* cdf[lo] <= xi < cdf[hi], or hi = n */
    if (cdf[lo] > xi) lo = 0;
    if (hi >= n || cdf[hi] <= xi) hi = n;
    while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (cdf[mid] <= xi) lo = mid; else hi = mid;
    }
    const float width = cdf[lo + 1] - cdf[lo];
    *frac = width > 0.0f ? clampf((xi - cdf[lo]) / width, 0.0f, 0.99999994f) : 0.5f;
    return lo;
}

/* Buckets of the start table of a row of W cells: one per two cells (W + 1 ints a row beside
   its W + 1 floats would double the distribution's memory, for a search one step shorter). */
static int texel_buckets(int W) { return W > 1 ? W / 2 : 1; }

/* Fills a sampling distribution over a W x H latitude-longitude grid from the weight of each
   cell, weight(user, x, y) >= 0 (its share of the light times its solid angle): rows, then
   cells within a row, with their start tables. Sums in double, in a fixed order (each row's
   alone, the rows' in turn), its rows in parallel. Returns the sum of the weights (0: all
   black, the distribution uniform). */
typedef double (*cell_weight_fn)(const void *user, int x, int y);

typedef struct cdf_job {
    int W;
    cell_weight_fn weight;
    const void *user;
    rsm_world_distribution *dist;
    double *row_sum;
} cdf_job;

static rsm_status cdf_row_task(void *user, int64_t row, int thread)
{
    (void)thread;
    const cdf_job *job = (const cdf_job *)user;
    const int W = job->W, y = (int)row;
    rsm_world_distribution *dist = job->dist;
    float *cdf = dist->texel_cdf + (size_t)y * ((size_t)W + 1);
    double sum = 0.0;
    cdf[0] = 0.0f;
    for (int x = 0; x < W; x++) {
        sum += job->weight(job->user, x, y);
        cdf[x + 1] = (float)sum;
    }
    /* A black row: uniform within it (it is never chosen, its cdf must still rise). */
    for (int x = 1; x <= W; x++) cdf[x] = sum > 0.0 ? (float)(cdf[x] / sum) : (float)x / (float)W;
    cdf[W] = 1.0f;
    job->row_sum[y] = sum;
    const int kb = dist->texel_buckets;
    fill_start(cdf, W, kb, dist->texel_start + (size_t)y * ((size_t)kb + 1));
    return RSM_OK;
}

static double build_cdf(rsm_ctx *ctx, int W, int H, cell_weight_fn weight, const void *user,
                        rsm_world_distribution *dist, rsm_status *st)
{
    dist->texel_buckets = texel_buckets(W);
    dist->row_cdf = rsm_alloc(ctx, (size_t)H + 1, sizeof(float));
    dist->texel_cdf = rsm_alloc(ctx, (size_t)H * ((size_t)W + 1), sizeof(float));
    dist->row_start = rsm_alloc(ctx, (size_t)H + 1, sizeof(int));
    dist->texel_start = rsm_alloc(ctx, (size_t)H * ((size_t)dist->texel_buckets + 1), sizeof(int));
    double *row_sum = rsm_alloc(ctx, (size_t)H, sizeof(double));
    if (!dist->row_cdf || !dist->texel_cdf || !dist->row_start || !dist->texel_start || !row_sum) {
        rsm_free(ctx, row_sum);
        *st = RSM_ERR_NOMEM;
        return 0.0;
    }
    cdf_job job = {W, weight, user, dist, row_sum};
    *st = rsm_parallel_for(ctx, H, cdf_row_task, &job);
    if (*st != RSM_OK) {
        rsm_free(ctx, row_sum);
        return 0.0;
    }
    double total = 0.0;
    for (int y = 0; y < H; y++) total += row_sum[y];
    double acc = 0.0;
    dist->row_cdf[0] = 0.0f;
    for (int y = 0; y < H; y++) {
        acc += row_sum[y];
        dist->row_cdf[y + 1] = total > 0.0 ? (float)(acc / total) : (float)(y + 1) / (float)H;
    }
    dist->row_cdf[H] = 1.0f;
    fill_start(dist->row_cdf, H, H, dist->row_start);
    rsm_free(ctx, row_sum);
    return total;
}

static void free_distribution(rsm_ctx *ctx, rsm_world_distribution *dist)
{
    rsm_free(ctx, dist->row_cdf);
    rsm_free(ctx, dist->texel_cdf);
    rsm_free(ctx, dist->row_start);
    rsm_free(ctx, dist->texel_start);
    memset(dist, 0, sizeof *dist);
}

/* A map's luminance, per texel, as the distributions weigh it (rows in parallel). */
typedef struct lum_job {
    const rsm_scene *sc;
    const unsigned char *sun; /* with a part: the sun's mask */
    int part;                 /* PART_ALL: the map as it is; a part: under multiplier m */
    v3 m;
    const float *in;          /* dilate_row_task: the luminance it dilates */
    float *out;               /* W x H */
} lum_job;

static rsm_status luminance_row_task(void *user, int64_t row, int thread)
{
    (void)thread;
    const lum_job *job = (const lum_job *)user;
    const int W = job->sc->world_map_width, y = (int)row;
    float *out = job->out + (size_t)y * (size_t)W;
    if (job->part == PART_ALL)
        for (int x = 0; x < W; x++) out[x] = luminance(texel(job->sc, NULL, PART_ALL, x, y));
    else
        for (int x = 0; x < W; x++) out[x] = luminance(v3_hadamard(job->m, texel(job->sc, job->sun, job->part, x, y)));
    return RSM_OK;
}

/* Row y of the brightest of each texel and its eight neighbours (across u the map repeats, at
   the poles it stops): the rows' maxima, then along the row. */
static rsm_status dilate_row_task(void *user, int64_t row, int thread)
{
    (void)thread;
    const lum_job *job = (const lum_job *)user;
    const int W = job->sc->world_map_width, H = job->sc->world_map_height, y = (int)row;
    const float *a = job->in + (size_t)(y > 0 ? y - 1 : 0) * (size_t)W, *b = job->in + (size_t)y * (size_t)W,
                *c = job->in + (size_t)(y + 1 < H ? y + 1 : H - 1) * (size_t)W;
    float *out = job->out + (size_t)y * (size_t)W;
    for (int x = 0; x < W; x++) out[x] = max2f(a[x], max2f(b[x], c[x]));
    const float first = out[0];
    float prev = out[W - 1];
    for (int x = 0; x < W; x++) {
        const float cur = out[x];
        out[x] = max2f(0.0f, max2f(prev, max2f(cur, x + 1 < W ? out[x + 1] : first)));
        prev = cur;
    }
    return RSM_OK;
}

/* A texel's weight in build_distribution: its (dilated) luminance times its row's solid
   angle. */
typedef struct map_part_weight {
    int W;
    const float *lum;
    const double *row_c;
} map_part_weight;

static double map_texel_weight(const void *user, int x, int y)
{
    const map_part_weight *mw = (const map_part_weight *)user;
    return mw->row_c[y] * (double)mw->lum[(size_t)y * (size_t)mw->W + (size_t)x];
}

/* The distribution over one part of the map: each texel weighted by its luminance (under the
   multiplier m) times its solid angle; with `dilate`, by the brightest luminance of it and its
   eight neighbours in that part. The neighbours because the map is interpolated: a bright
   texel lights half a texel around it, and a texel there that the distribution left dark
   would only be found by the cosine-weighted rays (rarely: fireflies). `lum` and `dilated`
   are scratch of W x H floats, row_c the rows' row_cos. Returns the sum of the weights (0: the
   part is black, the distribution uniform). */
static double build_distribution(rsm_ctx *ctx, const rsm_scene *sc, v3 m, const unsigned char *sun,
                                 int part, int dilate, float *lum, float *dilated, const double *row_c,
                                 rsm_world_distribution *dist, rsm_status *st)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    lum_job job = {sc, sun, part, m, NULL, lum};
    *st = rsm_parallel_for(ctx, H, luminance_row_task, &job);
    if (*st != RSM_OK) return 0.0;
    if (dilate) {
        job.in = lum;
        job.out = dilated;
        *st = rsm_parallel_for(ctx, H, dilate_row_task, &job);
        if (*st != RSM_OK) return 0.0;
    }
    const map_part_weight mw = {W, dilate ? dilated : lum, row_c};
    return build_cdf(ctx, W, H, map_texel_weight, &mw, dist, st);
}

/* Marks the map's sun, if it has one (see RSM_WORLD_SUN_CONTRAST); leaves w->sun NULL if not.
   lum: the map's luminance per texel, row_c the rows' row_cos. */
static rsm_status find_sun(rsm_ctx *ctx, const rsm_scene *sc, const float *lum, const double *row_c,
                           rsm_world_light *w)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    double weighted = 0.0, solid = 0.0;
    for (int y = 0; y < H; y++) {
        const double c = row_c[y];
        const float *row = lum + (size_t)y * (size_t)W;
        for (int x = 0; x < W; x++) weighted += c * (double)row[x];
        solid += c * (double)W;
    }
    const double threshold = RSM_WORLD_SUN_CONTRAST * weighted / solid;
    if (!(threshold > 0.0)) return RSM_OK;
    double sun_solid = 0.0;
    const size_t n = (size_t)W * (size_t)H;
    for (size_t i = 0; i < n; i++)
        if ((double)lum[i] > threshold) sun_solid += row_c[i / (size_t)W];
    if (sun_solid == 0.0 || sun_solid > RSM_WORLD_SUN_MAX_SHARE * solid) return RSM_OK;
    w->sun = rsm_alloc(ctx, n, 1);
    if (!w->sun) return RSM_ERR_NOMEM;
    for (size_t i = 0; i < n; i++) w->sun[i] = (double)lum[i] > threshold;
    return RSM_OK;
}

/* The sun, and the distributions of the sky and of the sun, with their scratch. */
static rsm_status prepare_map(rsm_ctx *ctx, const rsm_scene *sc, rsm_world_light *w, float *lum,
                              float *dilated, double *row_c)
{
    const int H = sc->world_map_height;
    for (int y = 0; y < H; y++) row_c[y] = (double)row_cos(y, H);
    lum_job job = {sc, NULL, PART_ALL, v3_make(1, 1, 1), NULL, lum};
    rsm_status st = rsm_parallel_for(ctx, H, luminance_row_task, &job);
    if (st != RSM_OK) return st;
    st = find_sun(ctx, sc, lum, row_c, w);
    if (st != RSM_OK) return st;
    const double sky = build_distribution(ctx, sc, w->radiance, w->sun, PART_SKY, 1, lum, dilated, row_c,
                                          &w->sky_dist, &st);
    if (st != RSM_OK) return st;
    double sun = 0.0;
    if (w->sun) {
        /* The sun is read per texel (below): no dilation, and the estimate of a sun that is
           not hidden has no noise. */
        sun = build_distribution(ctx, sc, w->radiance, w->sun, PART_SUN, 0, lum, dilated, row_c,
                                 &w->sun_dist, &st);
        if (st != RSM_OK) return st;
    }
    if (!(sky + sun > 0.0)) w->radiance = v3_make(0, 0, 0); /* a black map lights nothing */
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
    const size_t n = (size_t)sc->world_map_width * (size_t)sc->world_map_height;
    float *lum = rsm_alloc(ctx, n, sizeof(float)), *dilated = rsm_alloc(ctx, n, sizeof(float));
    double *row_c = rsm_alloc(ctx, (size_t)sc->world_map_height, sizeof(double));
    const rsm_status st = !lum || !dilated || !row_c ? RSM_ERR_NOMEM : prepare_map(ctx, sc, w, lum, dilated, row_c);
    rsm_free(ctx, lum);
    rsm_free(ctx, dilated);
    rsm_free(ctx, row_c);
    return st;
}

void rsm_world_free(rsm_ctx *ctx, rsm_world_light *w)
{
    rsm_free(ctx, w->sun);
    free_distribution(ctx, &w->sky_dist);
    free_distribution(ctx, &w->sun_dist);
    free_distribution(ctx, &w->guide_dist);
    memset(w, 0, sizeof *w);
}

/* Density per steradian of a distribution over the map at a map point. */
static float map_pdf(const rsm_scene *sc, const rsm_world_distribution *dist, const map_point *q)
{
    const int W = sc->world_map_width, H = sc->world_map_height, x = q->x, y = q->y;
    const float *cdf = dist->texel_cdf + (size_t)y * ((size_t)W + 1);
    const float p_texel = (dist->row_cdf[y + 1] - dist->row_cdf[y]) * (cdf[x + 1] - cdf[x]);
    const float cos_lat = q->cos_lat;
    if (!(cos_lat > 1e-6f)) return 0.0f;
    /* Uniform in (u, v) within the texel: dw = 2 pi^2 cos(lat) du dv. */
    return p_texel * (float)W * (float)H / (2.0f * RSM_PI * RSM_PI * cos_lat);
}

/* A direction drawn from a distribution over the map by the point (xi1, xi2) of [0, 1)^2, and
   where it was drawn (*q): its texel is the one whose probability drew it. */
static v3 map_sample(const rsm_scene *sc, const rsm_world_distribution *dist, float xi1, float xi2,
                     map_point *q)
{
    const int W = sc->world_map_width, H = sc->world_map_height;
    float fy, fx;
    const int kb = dist->texel_buckets;
    const int y = invert_cdf(dist->row_cdf, H, dist->row_start, H, xi1, &fy);
    const int x = invert_cdf(dist->texel_cdf + (size_t)y * ((size_t)W + 1), W,
                             dist->texel_start + (size_t)y * ((size_t)kb + 1), kb, xi2, &fx);
    const float u = ((float)x + fx) / (float)W, v = ((float)y + fy) / (float)H;
    const float phi = (0.5f - u) * 2.0f * RSM_PI, lat = (v - 0.5f) * RSM_PI;
    const float cos_lat = cosf(lat);
    q->u = u;
    q->v = v;
    q->x = x;
    q->y = y;
    q->cos_lat = cos_lat;
    const v3 dm = v3_make(cos_lat * cosf(phi), cos_lat * sinf(phi), sinf(lat));
    return mat3_apply_transposed(sc->world_map_rotation, dm);
}

/* The guide's cells: each face of the world's box (lo, hi) divided into G x G, numbered as
   the rows of a distribution G wide: row face * G + j, column i (face 2 a + 1 is the +a side
   of axis a, its cells across the next two axes in turn). */
enum { GUIDE_G = RSM_WORLD_GUIDE_G, GUIDE_ROWS = 6 * RSM_WORLD_GUIDE_G };

/* Distance along d from x to the box's face across one axis (FLT_MAX along the face). */
static inline float face_distance(float x, float d, float lo, float hi)
{
    return d > 0.0f ? (hi - x) / d : d < 0.0f ? (lo - x) / d : FLT_MAX;
}

/* Where the ray from x (inside the box) along d (unit) leaves it: distance *t, the cell's row
   (*cr) and column (*ci), and the cosine between d and the face's normal (*cos_face). */
static void guide_exit(const rsm_world_light *w, v3 x, v3 d, float *t, int *ci, int *cr,
                       float *cos_face)
{
    const v3 lo = w->guide_lo, hi = w->guide_hi;
    const float tx = face_distance(x.x, d.x, lo.x, hi.x), ty = face_distance(x.y, d.y, lo.y, hi.y),
                tz = face_distance(x.z, d.z, lo.z, hi.z);
    /* The nearest face: across axis a, the point's place along the next two axes in turn
       (ub, uc), as fractions of the box. */
    int a;
    float tb, ub, uc, da;
    if (tx <= ty && tx <= tz) {
        a = 0, tb = fmaxf(tx, 0.0f), da = d.x;
        ub = (x.y + tb * d.y - lo.y) * w->guide_inv.y;
        uc = (x.z + tb * d.z - lo.z) * w->guide_inv.z;
    } else if (ty <= tz) {
        a = 1, tb = fmaxf(ty, 0.0f), da = d.y;
        ub = (x.z + tb * d.z - lo.z) * w->guide_inv.z;
        uc = (x.x + tb * d.x - lo.x) * w->guide_inv.x;
    } else {
        a = 2, tb = fmaxf(tz, 0.0f), da = d.z;
        ub = (x.x + tb * d.x - lo.x) * w->guide_inv.x;
        uc = (x.y + tb * d.y - lo.y) * w->guide_inv.y;
    }
    *t = tb;
    *cos_face = fabsf(da);
    *ci = clampi((int)(ub * (float)GUIDE_G), 0, GUIDE_G - 1);
    *cr = (2 * a + (da > 0.0f)) * GUIDE_G + clampi((int)(uc * (float)GUIDE_G), 0, GUIDE_G - 1);
}

/* Density per steradian of the guide toward a point of cell (cr, ci) at distance t, seen at
   cos_face to the face's normal: the cell's probability over its area, times distance^2 over
   the cosine (the solid angle of a small area). */
static float guide_density(const rsm_world_light *w, int ci, int cr, float t, float cos_face)
{
    const rsm_world_distribution *g = &w->guide_dist;
    const float *cdf = g->texel_cdf + (size_t)cr * (GUIDE_G + 1);
    const float p_cell = (g->row_cdf[cr + 1] - g->row_cdf[cr]) * (cdf[ci + 1] - cdf[ci]);
    if (!(cos_face > 1e-6f) || !(p_cell > 0.0f)) return 0.0f;
    return p_cell * w->guide_inv_area[cr / GUIDE_G / 2] * t * t / cos_face;
}

/* The guide's density at x toward d (unit). */
static float guide_pdf(const rsm_world_light *w, v3 x, v3 d)
{
    float t, cos_face;
    int ci, cr;
    guide_exit(w, x, d, &t, &ci, &cr, &cos_face);
    return guide_density(w, ci, cr, t, cos_face);
}

/* A direction from x toward a point of the guide's cells drawn by (xi1, xi2), and the guide's
   density for it (*pdf). */
static v3 guide_sample(const rsm_world_light *w, v3 x, float xi1, float xi2, float *pdf)
{
    float fr, fc;
    const rsm_world_distribution *g = &w->guide_dist;
    const int kb = g->texel_buckets;
    const int row = invert_cdf(g->row_cdf, GUIDE_ROWS, g->row_start, GUIDE_ROWS, xi1, &fr);
    const int col = invert_cdf(g->texel_cdf + (size_t)row * (GUIDE_G + 1), GUIDE_G,
                               g->texel_start + (size_t)row * ((size_t)kb + 1), kb, xi2, &fc);
    const int face = row / GUIDE_G, axis = face / 2;
    const float lo[3] = {w->guide_lo.x, w->guide_lo.y, w->guide_lo.z};
    const float hi[3] = {w->guide_hi.x, w->guide_hi.y, w->guide_hi.z};
    const float xs[3] = {x.x, x.y, x.z};
    float q[3];
    q[axis] = face & 1 ? hi[axis] : lo[axis];
    const int b = (axis + 1) % 3, c = (axis + 2) % 3;
    q[b] = lo[b] + ((float)col + fc) / (float)GUIDE_G * (hi[b] - lo[b]);
    q[c] = lo[c] + ((float)(row % GUIDE_G) + fr) / (float)GUIDE_G * (hi[c] - lo[c]);
    const v3 v = v3_make(q[0] - xs[0], q[1] - xs[1], q[2] - xs[2]);
    const float t = sqrtf(v3_dot(v, v));
    *pdf = 0.0f;
    if (!(t > 0.0f)) return v3_make(0, 0, 1);
    const float cos_face = fabsf(axis == 0 ? v.x : axis == 1 ? v.y : v.z) / t;
    *pdf = guide_density(w, col, row, t, cos_face);
    return v3_mul(v, 1.0f / t);
}

/* One evaluation of the world's light at a point: what its samples need. */
typedef struct world_eval {
    const rsm_world_light *w;
    frame3 f;            /* about the shading normal */
    v3 p, n, ng;
    float s1, s2, s3, s4, s5, s6; /* the lattices' shifts */
    /* The first n_cos rays are cosine-weighted, the next n_map follow the map (with one), the
       last n_guide the guide (when the world is guided). */
    int n_cos, n_map, n_guide;
} world_eval;

/* Sample i of the sky: a cosine-weighted direction, one drawn from the map or one drawn from
   the guide, weighted (with a map or a guide) by L(w) cos / (n_cos p_cos + n_map p_map +
   n_guide p_guide), the balance heuristic's estimate (L(w) = 1 for a constant world, whose
   radiance multiplies the sum). */
static int sky_sample(const void *user, int i, rsm_segment *seg, v3 *weight)
{
    const world_eval *e = (const world_eval *)user;
    const rsm_world_light *w = e->w;
    v3 dir;
    float a, b, p_guide = -1.0f; /* the guide's density, when the guide drew dir */
    map_point q;
    int located = 0; /* q holds dir's place on the map */
    if (i < e->n_cos) {
        /* Cosine-weighted: uniform on the unit disk, lifted onto the hemisphere. */
        rsm_lattice(i, e->n_cos, e->s1, e->s2, &a, &b);
        const float r = sqrtf(a), phi = 2.0f * RSM_PI * b;
        const v3 local = v3_make(r * cosf(phi), r * sinf(phi), sqrtf(fmaxf(0.0f, 1.0f - a)));
        dir = v3_normalize_or(
            v3_add(v3_add(v3_mul(e->f.x, local.x), v3_mul(e->f.y, local.y)), v3_mul(e->f.z, local.z)), e->n);
    } else if (i < e->n_cos + e->n_map) {
        rsm_lattice(i - e->n_cos, e->n_map, e->s3, e->s4, &a, &b);
        dir = map_sample(w->scene, &w->sky_dist, a, b, &q);
        located = 1;
    } else {
        rsm_lattice(i - e->n_cos - e->n_map, e->n_guide, e->s5, e->s6, &a, &b);
        dir = guide_sample(w, e->p, a, b, &p_guide);
    }
    if (v3_dot(dir, e->ng) <= 0.0f) return 0; /* into the surface itself */
    *weight = v3_make(1.0f, 1.0f, 1.0f);
    if (w->scene || e->n_guide > 0) {
        const float cos_n = v3_dot(dir, e->n);
        if (!(cos_n > 0.0f)) return 0;
        if (w->scene && !located) q = map_locate(w->scene, dir);
        float pdf = (float)e->n_cos * cos_n * RSM_INV_PI;
        if (e->n_map > 0) pdf += (float)e->n_map * map_pdf(w->scene, &w->sky_dist, &q);
        if (e->n_guide > 0) pdf += (float)e->n_guide * (p_guide >= 0.0f ? p_guide : guide_pdf(w, e->p, dir));
        if (!(pdf > 0.0f)) return 0;
        const v3 L = w->scene ? map_part_at(w->scene, w->sun, PART_SKY, &q) : v3_make(1.0f, 1.0f, 1.0f);
        *weight = v3_mul(L, cos_n / pdf);
    }
    *seg = rsm_rays_toward(w->rays, e->p, e->ng, dir, FLT_MAX);
    return 1;
}

/* The evaluation of the world's light at p by n_cos cosine-weighted, n_map map and n_guide
   guided rays. */
static world_eval world_eval_at(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash,
                                int n_cos, int n_map, int n_guide)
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
    e.s5 = rsm_u01(rsm_hash(hash ^ 0x2c1b3c6du));
    e.s6 = rsm_u01(rsm_hash(hash ^ 0x297a2d39u));
    e.n_cos = n_cos;
    e.n_map = n_map;
    e.n_guide = n_guide;
    return e;
}

v3 rsm_world_irradiance(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int64_t *rays)
{
    const int N = w->samples;
    /* Guided: half the rays toward where the world was seen, the rest as unguided. */
    const int n_guide = w->guided ? N / 2 : 0, rest = N - n_guide;
    const int n_cos = w->scene ? (rest + 1) / 2 : rest;
    world_eval e = world_eval_at(w, p, n, ng, hash, n_cos, rest - n_cos, n_guide);
    int n_free = 0;
    const v3 sum = rsm_rays_free_sum(w->rays, N, sky_sample, &e, rays, &n_free);
    if (w->scene || n_guide > 0) return v3_hadamard(w->radiance, sum);
    return v3_mul(w->radiance, RSM_PI * (float)n_free / (float)N);
}

/* Segments one pilot evaluation casts at a time. */
enum { PILOT_RUN = 64 };

void rsm_world_pilot(const rsm_world_light *w, v3 p, v3 n, v3 ng, uint32_t hash, int n_rays,
                     double *cells, int64_t *rays, int64_t *n_free)
{
    const world_eval e = world_eval_at(w, p, n, ng, hash, n_rays, 0, 0);
    rsm_segment seg[PILOT_RUN];
    v3 weight[PILOT_RUN];
    unsigned char occluded[PILOT_RUN];
    for (int i0 = 0; i0 < n_rays; i0 += PILOT_RUN) {
        const int m = n_rays - i0 < PILOT_RUN ? n_rays - i0 : PILOT_RUN;
        int k = 0;
        for (int j = 0; j < m; j++) k += sky_sample(&e, i0 + j, &seg[k], &weight[k]) != 0;
        rsm_rays_occluded(w->rays, k, seg, 0, occluded);
        *rays += k;
        for (int j = 0; j < k; j++) {
            if (occluded[j]) continue;
            float t, cos_face;
            int ci, cr;
            guide_exit(w, p, seg[j].dir, &t, &ci, &cr, &cos_face);
            cells[cr * GUIDE_G + ci] += (double)luminance(weight[j]);
            (*n_free)++;
        }
    }
}

void rsm_world_guide_box(rsm_world_light *w, v3 lo, v3 hi)
{
    /* Every surface point lies strictly inside, and no side is flat. */
    const v3 e = v3_sub(hi, lo);
    const float pad = 1e-3f * fmaxf(e.x, fmaxf(e.y, e.z)) + 1e-4f;
    w->guide_lo = v3_sub(lo, v3_make(pad, pad, pad));
    w->guide_hi = v3_add(hi, v3_make(pad, pad, pad));
    const v3 size = v3_sub(w->guide_hi, w->guide_lo);
    w->guide_inv = v3_make(1.0f / size.x, 1.0f / size.y, 1.0f / size.z);
    const float cells = (float)(GUIDE_G * GUIDE_G);
    w->guide_inv_area[0] = cells / (size.y * size.z);
    w->guide_inv_area[1] = cells / (size.z * size.x);
    w->guide_inv_area[2] = cells / (size.x * size.y);
}

int rsm_world_pilot_step(int W, int H)
{
    const int step = (int)ceil(sqrt((double)W * (double)H / RSM_WORLD_PILOT_POINTS));
    return step > RSM_WORLD_PILOT_MIN_STEP ? step : RSM_WORLD_PILOT_MIN_STEP;
}

int rsm_world_pilot_rows(int W, int H)
{
    const int step = rsm_world_pilot_step(W, H);
    return H > step / 2 ? (H - step / 2 - 1) / step + 1 : 0;
}

/* The guide's weight of a cell: the most light the pilot saw leave through it or its eight
   neighbours on its face, so that the guide also covers the cells next to where the pilot's
   rays got out. */
static double guide_cell_weight(const void *user, int x, int y)
{
    const double *cells = (const double *)user;
    const int face = y / GUIDE_G, j = y % GUIDE_G;
    double most = 0.0;
    for (int dj = -1; dj <= 1; dj++)
        for (int di = -1; di <= 1; di++) {
            const int jj = j + dj, ii = x + di;
            if (jj < 0 || jj >= GUIDE_G || ii < 0 || ii >= GUIDE_G) continue;
            most = fmax(most, cells[(face * GUIDE_G + jj) * GUIDE_G + ii]);
        }
    return most;
}

rsm_status rsm_world_guide(rsm_ctx *ctx, rsm_world_light *w, const double *cells, int64_t cast,
                           int64_t n_free)
{
    w->free_share = cast > 0 ? (float)((double)n_free / (double)cast) : 0.0f;
    if (n_free == 0 || !(w->free_share <= RSM_WORLD_GUIDE_MAX_FREE) || w->samples < 2) return RSM_OK;
    rsm_status st = RSM_OK;
    const double total = build_cdf(ctx, GUIDE_G, GUIDE_ROWS, guide_cell_weight,
                                   cells, &w->guide_dist, &st);
    if (st != RSM_OK) return st;
    w->guided = total > 0.0;
    return RSM_OK;
}

/* Sample i of the sun: a direction drawn from its texels, weighted by L_sun(w) cos / (N p). */
static int sun_sample(const void *user, int i, rsm_segment *seg, v3 *weight)
{
    const world_eval *e = (const world_eval *)user;
    const rsm_world_light *w = e->w;
    float a, b;
    rsm_lattice(i, w->sun_samples, e->s1, e->s2, &a, &b);
    map_point q;
    const v3 dir = map_sample(w->scene, &w->sun_dist, a, b, &q);
    const float cos_n = v3_dot(dir, e->n);
    if (v3_dot(dir, e->ng) <= 0.0f || !(cos_n > 0.0f)) return 0;
    const float pdf = (float)w->sun_samples * map_pdf(w->scene, &w->sun_dist, &q);
    if (!(pdf > 0.0f)) return 0;
    /* The sun's texel as it is (see rsm_world_sun_irradiance). */
    *weight = v3_mul(texel(w->scene, w->sun, PART_SUN, q.x, q.y), cos_n / pdf);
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
