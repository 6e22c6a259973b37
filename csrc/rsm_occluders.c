/* rsm_occluders.c: the proof that closed surfaces hide a light from the view (rsm_occluders.h).
 * Everything is in double: the planes, their 2-D sections, the clipping and the edge tests. */
#include "rsm_occluders.h"

#include <stdlib.h>
#include <string.h>

/* A light is at most 8 points (or a sun 4 directions), so a section is the hull of at most
   8 x 8 crossings; clipping it to the region adds at most one vertex per plane, and shrinking
   it by its own edges at most one per edge: MAX_POLY holds every polygon made. */
enum { MAX_LIGHT_POINTS = 8, MAX_CROSS = 8 * MAX_LIGHT_POINTS,
       MAX_POLY = 2 * (MAX_CROSS + RSM_OCCLUDER_PLANES) + 8 };

typedef struct p2 { double x, y; } p2;

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void load3(const float *f, double *d)
{
    d[0] = f[0];
    d[1] = f[1];
    d[2] = f[2];
}

/* An orthonormal basis of the plane with unit normal n (Duff et al. 2017). */
static void plane_basis(const double n[3], double u[3], double v[3])
{
    const double sign = n[2] >= 0.0 ? 1.0 : -1.0, a = -1.0 / (sign + n[2]), b = n[0] * n[1] * a;
    u[0] = 1.0 + sign * n[0] * n[0] * a;
    u[1] = sign * b;
    u[2] = -sign * n[0];
    v[0] = b;
    v[1] = sign + n[1] * n[1] * a;
    v[2] = -n[1];
}

static p2 project(const rsm_occluder_plane *pl, const double *p)
{
    p2 q = {dot3(pl->u, p), dot3(pl->v, p)};
    return q;
}

/* A triangle whose plane qualifies, before the planes are grouped. */
typedef struct candidate {
    double n[3], d, gap;
    long long key[3]; /* the normal rounded to 1/4096: coplanar triangles sort together */
    uint32_t tri;
} candidate;

static int compare_candidates(const void *pa, const void *pb)
{
    const candidate *a = (const candidate *)pa, *b = (const candidate *)pb;
    for (int k = 0; k < 3; k++)
        if (a->key[k] != b->key[k]) return a->key[k] < b->key[k] ? -1 : 1;
    if (a->d != b->d) return a->d < b->d ? -1 : 1;
    return a->tri < b->tri ? -1 : a->tri > b->tri;
}

/* A run of coplanar candidates. */
typedef struct group {
    int first, n;
    double gap;
} group;

static int compare_groups(const void *pa, const void *pb)
{
    const group *a = (const group *)pa, *b = (const group *)pb;
    if (a->gap != b->gap) return a->gap < b->gap ? -1 : 1;
    return a->first - b->first;
}

/* An edge of a plane's triangles of one layer, found through a hash table: keyed by its ends'
   exact coordinates (the smaller end first), with the sum of the directions it was met in (+1
   from the smaller end, -1 the other way): 0 when two triangles share it as neighbours do. */
typedef struct edge_rec {
    uint32_t key[6];
    int32_t net;
    uint32_t layer;
} edge_rec;

/* The table: each slot 0 (empty) or a 32-bit tag of the key's hash over 1 + the edge's index
   in the list, so that a probe reads a record only when the tags agree. */
typedef struct edge_table {
    uint64_t *slot;
    size_t mask;   /* slots - 1, a power of two less one; never more than half full */
    edge_rec *edge;
    int n;
} edge_table;

static void point_bits(const float *p, uint32_t *dst)
{
    for (int k = 0; k < 3; k++) {
        float f = p[k] == 0.0f ? 0.0f : p[k]; /* -0 and +0 are one point */
        memcpy(&dst[k], &f, sizeof f);
    }
}

static int bits_less(const uint32_t *a, const uint32_t *b)
{
    for (int k = 0; k < 3; k++)
        if (a[k] != b[k]) return a[k] < b[k];
    return 0;
}

/* Adds the edge from f0 to f1 of a triangle of the layer to the table. */
static void add_edge(edge_table *t, const float *f0, const float *f1, uint32_t layer)
{
    uint32_t a[3], b[3], key[6];
    point_bits(f0, a);
    point_bits(f1, b);
    const int fwd = bits_less(a, b);
    memcpy(key, fwd ? a : b, sizeof a);
    memcpy(key + 3, fwd ? b : a, sizeof b);
    uint32_t h = 0x811c9dc5u + layer;
    for (int k = 0; k < 6; k++) h = rsm_hash(h ^ key[k]);
    const uint64_t tag = (uint64_t)(h | 1u) << 32;
    for (size_t i = (h >> 7) & t->mask;; i = (i + 1) & t->mask) {
        const uint64_t sl = t->slot[i];
        if (!sl) {
            edge_rec *e = &t->edge[t->n++];
            t->slot[i] = tag | (uint64_t)t->n;
            memcpy(e->key, key, sizeof key);
            e->net = fwd ? 1 : -1;
            e->layer = layer;
            return;
        }
        if ((sl & 0xffffffff00000000u) != tag) continue;
        edge_rec *e = &t->edge[(sl & 0xffffffffu) - 1];
        if (e->layer == layer && !memcmp(e->key, key, sizeof key)) {
            e->net += fwd ? 1 : -1;
            return;
        }
    }
}

/* The end (0 or 1) of edge e, in plane pl's basis. */
static p2 edge_end(const rsm_occluder_plane *pl, const edge_rec *e, int end)
{
    float f[3];
    memcpy(f, e->key + 3 * end, sizeof f);
    double p[3];
    load3(f, p);
    return project(pl, p);
}

/* Clips polygon p (n vertices) to a + b x + c y <= 0 (Sutherland and Hodgman); returns the
   vertices kept in out. */
static int clip_half(const p2 *p, int n, double a, double b, double c, p2 *out)
{
    int m = 0;
    for (int i = 0; i < n; i++) {
        const p2 s = p[i], e = p[(i + 1) % n];
        const double fs = a + b * s.x + c * s.y, fe = a + b * e.x + c * e.y;
        if (fs <= 0.0 && m < MAX_POLY) out[m++] = s;
        if ((fs <= 0.0) != (fe <= 0.0) && m < MAX_POLY) {
            const double t = fs / (fs - fe);
            out[m].x = s.x + (e.x - s.x) * t;
            out[m].y = s.y + (e.y - s.y) * t;
            m++;
        }
    }
    return m;
}

/* Clips the polygon of plane g (in its 2-D basis) to the inner side of every other plane of
   the region (those `in` marks; NULL: all), grown by tol. Returns its vertex count (0: empty). */
static int clip_to_region(const rsm_occluders *occ, int g, const unsigned char *in, p2 *poly, int n)
{
    const rsm_occluder_plane *pl = &occ->plane[g];
    p2 tmp[MAX_POLY];
    double o[3];
    for (int k = 0; k < 3; k++) o[k] = pl->n[k] * pl->d;
    for (int h = 0; h < occ->n && n > 0; h++) {
        if (h == g || (in && !in[h])) continue;
        const rsm_occluder_plane *q = &occ->plane[h];
        const double a = dot3(q->n, o) - q->d - occ->tol, b = dot3(q->n, pl->u), c = dot3(q->n, pl->v);
        n = clip_half(poly, n, a, b, c, tmp);
        memcpy(poly, tmp, (size_t)n * sizeof(p2));
    }
    return n;
}

static double cross2(p2 o, p2 a, p2 b) { return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x); }

static int compare_p2(const void *pa, const void *pb)
{
    const p2 *a = (const p2 *)pa, *b = (const p2 *)pb;
    if (a->x != b->x) return a->x < b->x ? -1 : 1;
    return (a->y > b->y) - (a->y < b->y);
}

/* The convex hull of pts (n <= 64, reordered), counter-clockwise (Andrew's monotone chain). */
static int hull(p2 *pts, int n, p2 *out)
{
    qsort(pts, (size_t)n, sizeof(p2), compare_p2);
    if (n < 3) {
        memcpy(out, pts, (size_t)n * sizeof(p2));
        return n;
    }
    int k = 0;
    for (int i = 0; i < n; i++) {
        while (k >= 2 && cross2(out[k - 2], out[k - 1], pts[i]) <= 0.0) k--;
        out[k++] = pts[i];
    }
    for (int i = n - 2, lo = k + 1; i >= 0; i--) {
        while (k >= lo && cross2(out[k - 2], out[k - 1], pts[i]) <= 0.0) k--;
        out[k++] = pts[i];
    }
    return k - 1;
}

/* Whether point q lies in a triangle of layer k of plane pl (its edges grown by tol). */
static int in_triangles(const rsm_occluders *occ, const rsm_occluder_plane *pl, int k_layer, p2 q)
{
    for (int i = 0; i < pl->n_tri[k_layer]; i++) {
        const double *t = occ->tri + 6 * (size_t)(pl->first_tri[k_layer] + i);
        int inside = 1;
        for (int k = 0; k < 3 && inside; k++) {
            const p2 a = {t[2 * k], t[2 * k + 1]}, b = {t[(2 * k + 2) % 6], t[(2 * k + 3) % 6]};
            const double len = hypot(b.x - a.x, b.y - a.y);
            inside = cross2(a, b, q) >= -occ->tol * len;
        }
        if (inside) return 1;
    }
    return 0;
}

/* Whether the triangles of layer k of plane pl cover convex polygon poly (counter-clockwise, n
   vertices) but for a band of width 2 tol along its border (the region's planes are grown by
   tol): no open edge enters the polygon shrunk by that, and a point of it is covered
   (rsm_occluders.h). */
static int covers_layer(const rsm_occluders *occ, const rsm_occluder_plane *pl, int k_layer,
                        const p2 *poly, int n)
{
    /* The shrunk polygon: each edge's line moved inward by 2 tol (a polygon of fewer than 3
       vertices, a segment or a point, shrinks to nothing). */
    double line[MAX_POLY][3]; /* a + b x + c y <= 0 inside the shrunk polygon */
    int n_line = 0;
    p2 shrunk[MAX_POLY], tmp[MAX_POLY];
    int ns = 0;
    if (n >= 3) {
        memcpy(shrunk, poly, (size_t)n * sizeof(p2));
        ns = n;
        for (int i = 0; i < n && ns > 0; i++) {
            const p2 a = poly[i], b = poly[(i + 1) % n];
            const double len = hypot(b.x - a.x, b.y - a.y);
            if (!(len > 0.0)) continue;
            /* Inside: cross(b - a, q - a) / len >= 2 tol, as a + b x + c y <= 0. */
            const double lb = (b.y - a.y) / len, lc = -(b.x - a.x) / len;
            const double la = 2.0 * occ->tol - (lb * a.x + lc * a.y);
            line[n_line][0] = la;
            line[n_line][1] = lb;
            line[n_line][2] = lc;
            n_line++;
            ns = clip_half(shrunk, ns, la, lb, lc, tmp);
            memcpy(shrunk, tmp, (size_t)ns * sizeof(p2));
        }
    }
    if (ns > 0) {
        for (int e = 0; e < pl->n_edge[k_layer]; e++) {
            const double *s = occ->edge + 4 * (size_t)(pl->first_edge[k_layer] + e);
            const p2 a = {s[0], s[1]}, d = {s[2] - s[0], s[3] - s[1]};
            double t0 = 0.0, t1 = 1.0;
            for (int i = 0; i < n_line && t0 <= t1; i++) {
                const double fa = line[i][0] + line[i][1] * a.x + line[i][2] * a.y;
                const double fd = line[i][1] * d.x + line[i][2] * d.y;
                if (fd == 0.0) {
                    if (fa > 0.0) t1 = -1.0;
                } else if (fd > 0.0) {
                    t1 = fmin(t1, -fa / fd);
                } else {
                    t0 = fmax(t0, -fa / fd);
                }
            }
            if (t0 <= t1) return 0; /* an open edge runs through the section */
        }
        p2 c = {0.0, 0.0};
        for (int i = 0; i < ns; i++) {
            c.x += shrunk[i].x / ns;
            c.y += shrunk[i].y / ns;
        }
        return in_triangles(occ, pl, k_layer, c);
    }
    /* Thinner than the band: each of its corners covered. */
    for (int i = 0; i < n; i++)
        if (!in_triangles(occ, pl, k_layer, poly[i])) return 0;
    return 1;
}

static void plane_triangles(rsm_occluders *occ, int g);

/* Whether one layer of the plane's triangles covers the polygon: those wound one way round the
   plane's normal, or the other. A surface's triangles are wound alike, and a box standing on a
   floor overlaps the floor with its bottom, wound the other way: each layer's edges are then
   those of one surface. A polygon reaching out of the box of the plane's triangles (by more
   than the border's band) is not covered, which is decided before the edges are found. */
static int covers(rsm_occluders *occ, int g, const p2 *poly, int n)
{
    if (n == 0) return 1;
    rsm_occluder_plane *pl = &occ->plane[g];
    const double band = 2.0 * occ->tol;
    for (int i = 0; i < n; i++)
        if (poly[i].x < pl->lo[0] - band || poly[i].x > pl->hi[0] + band ||
            poly[i].y < pl->lo[1] - band || poly[i].y > pl->hi[1] + band)
            return 0;
    plane_triangles(occ, g);
    return covers_layer(occ, pl, 0, poly, n) || covers_layer(occ, pl, 1, poly, n);
}

/* The plane's face of the region (`in` marks its planes): 1 when bounded and covered, 0 when
   bounded but not covered, -1 when unbounded (a square that holds the scene, clipped to the
   region, reaches the square's border). */
static int face_state(rsm_occluders *occ, int g, const unsigned char *in)
{
    const double E = occ->extent;
    p2 poly[MAX_POLY] = {{-E, -E}, {E, -E}, {E, E}, {-E, E}};
    const int n = clip_to_region(occ, g, in, poly, 4);
    for (int i = 0; i < n; i++)
        if (fabs(poly[i].x) >= 0.999 * E || fabs(poly[i].y) >= 0.999 * E) return -1;
    return covers(occ, g, poly, n);
}

/* The region that closes: planes whose bounded face is not covered (the face of a box in the
   room, say, that cuts the region short) are dropped one round at a time, which widens the
   others' faces, until every plane left has a covered or an unbounded face. Sealed when all
   are covered. */
int rsm_occluders_seal(rsm_occluders *occ)
{
    if (occ->seal_done) return occ->sealed;
    occ->seal_done = 1;
    for (int g = 0; g < occ->n; g++) occ->in[g] = 1;
    unsigned char state[RSM_OCCLUDER_PLANES];
    for (int round = 0; round < occ->n; round++) {
        int dropped = 0, open = 0;
        for (int g = 0; g < occ->n; g++)
            state[g] = occ->in[g] ? (unsigned char)(face_state(occ, g, occ->in) + 1) : 2;
        for (int g = 0; g < occ->n; g++) {
            if (!occ->in[g]) continue;
            if (state[g] == 1) {
                occ->in[g] = 0;
                dropped = 1;
            }
            open |= state[g] == 0;
        }
        if (!dropped) {
            int any = 0;
            for (int g = 0; g < occ->n; g++) any |= occ->in[g];
            occ->sealed = any && !open;
            return occ->sealed;
        }
    }
    return 0;
}

int rsm_occluders_may_block(const rsm_light *L, rsm_bounds visible)
{
    if (!(v3_max3(L->power) > 0.0f) || visible.empty) return 0;
    if (L->type == RSM_LIGHT_SUN) return 1;
    const v3 p = L->pos;
    return !(p.x >= visible.lo.x && p.x <= visible.hi.x && p.y >= visible.lo.y &&
             p.y <= visible.hi.y && p.z >= visible.lo.z && p.z <= visible.hi.z);
}

void rsm_occluders_free(rsm_ctx *ctx, rsm_occluders *occ)
{
    rsm_free(ctx, occ->plane);
    rsm_free(ctx, occ->tri);
    rsm_free(ctx, occ->edge);
    rsm_free(ctx, occ->cand);
    rsm_free(ctx, occ->table_slot);
    rsm_free(ctx, occ->table_edge);
    rsm_free(ctx, occ->other);
    memset(occ, 0, sizeof *occ);
}

/* Orients the plane (n, d) so that the box's corners are on its inner side (heights <= tol),
   where the camera sees them from when they touch it. Returns 0 when the box lies on both sides,
   or no orientation has the camera on the inner side of points on the plane. */
static int orient(const rsm_occluders *occ, const rsm_view *cam, double n[3], double *d, double *gap)
{
    double hmin = HUGE_VAL, hmax = -HUGE_VAL;
    for (int i = 0; i < 8; i++) {
        const double h = dot3(n, occ->box[i]) - *d;
        hmin = fmin(hmin, h);
        hmax = fmax(hmax, h);
    }
    double o[3] = {cam->frame.origin.x, cam->frame.origin.y, cam->frame.origin.z};
    const double z[3] = {cam->frame.z.x, cam->frame.z.y, cam->frame.z.z};
    for (int flip = 0; flip < 2; flip++) {
        const double s = flip ? -1.0 : 1.0;
        const double top = flip ? -hmin : hmax; /* the box's greatest height, this way round */
        if (!(top <= occ->tol)) continue;
        if (top >= -occ->tol) {
            /* Points of V may lie on the plane: the camera must see them from the inner side
               (a perspective camera in it, an orthographic one looking from it). */
            const double hc = s * (dot3(n, o) - *d);
            const double along = -s * dot3(n, z);
            if (cam->ortho ? !(along > 1e-9) : !(hc < -occ->tol)) continue;
        }
        for (int k = 0; k < 3; k++) n[k] *= s;
        *d *= s;
        *gap = top < 0.0 ? -top : 0.0;
        return 1;
    }
    return 0;
}

rsm_status rsm_occluders_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *cam,
                               rsm_bounds visible, rsm_bounds world, rsm_occluders *occ)
{
    memset(occ, 0, sizeof *occ);
    if (visible.empty || scene->n_triangles == 0) return RSM_OK;
    double big = 1e-3;
    const v3 ends[4] = {visible.lo, visible.hi, world.lo, world.hi};
    for (int i = 0; i < 4; i++)
        big = fmax(big, fmax(fabs(ends[i].x), fmax(fabs(ends[i].y), fabs(ends[i].z))));
    occ->tol = 1e-6 * big;
    occ->extent = 4.0 * big;
    for (int i = 0; i < 8; i++) {
        occ->box[i][0] = (i & 1) ? visible.hi.x : visible.lo.x;
        occ->box[i][1] = (i & 2) ? visible.hi.y : visible.lo.y;
        occ->box[i][2] = (i & 4) ? visible.hi.z : visible.lo.z;
    }
    const double dx = (double)visible.hi.x - visible.lo.x, dy = (double)visible.hi.y - visible.lo.y,
                 dz = (double)visible.hi.z - visible.lo.z;
    const double reach = sqrt(dx * dx + dy * dy + dz * dz) + occ->tol;

    /* 1. The triangles whose planes qualify. */
    candidate *cand = rsm_alloc(ctx, scene->n_triangles, sizeof(candidate));
    if (!cand) return RSM_ERR_NOMEM;
    size_t n_cand = 0;
    for (size_t t = 0; t < scene->n_triangles; t++) {
        if ((t & 65535) == 0 && rsm_poll(ctx, 0)) {
            rsm_free(ctx, cand);
            return rsm_fail(ctx, RSM_ERR_CANCELLED, "cancelled");
        }
        /* A surface with alpha lets light through: it proves nothing hidden. */
        if (rsm_material_alpha_tested(scene, (size_t)scene->tri_material[t])) continue;
        const uint32_t *vi = scene->triangles + 3 * t;
        double p[3][3];
        for (int k = 0; k < 3; k++) load3(scene->positions + 3 * (size_t)vi[k], p[k]);
        const double e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
        const double e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
        double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                       e1[0] * e2[1] - e1[1] * e2[0]};
        const double len = sqrt(dot3(n, n));
        if (!(len > 1e-12 * sqrt(dot3(e1, e1) * dot3(e2, e2))) || !isfinite(len)) continue;
        for (int k = 0; k < 3; k++) n[k] /= len;
        double d = dot3(n, p[0]), gap;
        if (!orient(occ, cam, n, &d, &gap) || gap > reach) continue;
        candidate *c = &cand[n_cand++];
        memcpy(c->n, n, sizeof n);
        c->d = d;
        c->gap = gap;
        for (int k = 0; k < 3; k++) c->key[k] = llround(n[k] * 4096.0);
        c->tri = (uint32_t)t;
    }
    rsm_status st = RSM_OK;
    group *groups = NULL;
    occ->cand = cand;
    occ->scene = scene;
    if (n_cand == 0) goto done;
    qsort(cand, n_cand, sizeof(candidate), compare_candidates);

    /* 2. Runs of coplanar ones (within tol of the run's first plane), the nearest kept. */
    groups = rsm_alloc(ctx, n_cand, sizeof(group));
    if (!groups) {
        st = RSM_ERR_NOMEM;
        goto done;
    }
    int n_groups = 0;
    for (size_t i = 0; i < n_cand;) {
        const candidate *c0 = &cand[i];
        size_t j = i + 1;
        while (j < n_cand && !memcmp(cand[j].key, c0->key, sizeof c0->key) &&
               fabs(cand[j].d - c0->d) <= occ->tol && dot3(cand[j].n, c0->n) >= 1.0 - 1e-9)
            j++;
        groups[n_groups++] = (group){(int)i, (int)(j - i), c0->gap};
        i = j;
    }
    qsort(groups, (size_t)n_groups, sizeof(group), compare_groups);
    if (n_groups > RSM_OCCLUDER_PLANES) n_groups = RSM_OCCLUDER_PLANES;
    size_t n_tri = 0, most = 0;
    for (int g = 0; g < n_groups; g++) {
        n_tri += (size_t)groups[g].n;
        most = (size_t)groups[g].n > most ? (size_t)groups[g].n : most;
    }
    size_t slots = 8;
    while (slots < 6 * most) slots *= 2; /* at most half full: 3 edges per triangle */
    occ->plane = rsm_calloc(ctx, (size_t)n_groups, sizeof(rsm_occluder_plane));
    occ->tri = rsm_alloc(ctx, n_tri, 6 * sizeof(double));
    occ->edge = rsm_alloc(ctx, 3 * n_tri, 4 * sizeof(double));
    occ->table_slot = rsm_alloc(ctx, slots, sizeof(uint64_t));
    occ->table_edge = rsm_alloc(ctx, 3 * most, sizeof(edge_rec));
    occ->other = rsm_alloc(ctx, most, 6 * sizeof(double));
    if (!occ->plane || !occ->tri || !occ->edge || !occ->table_slot || !occ->table_edge ||
        !occ->other) {
        st = RSM_ERR_NOMEM;
        goto done;
    }

    /* 3. Each plane's equation, its candidates, where its triangles and open edges will go
       (found when a proof first needs them: plane_triangles), and the box of its triangles. */
    size_t at = 0;
    for (int g = 0; g < n_groups; g++) {
        rsm_occluder_plane *pl = &occ->plane[g];
        const candidate *c0 = &cand[groups[g].first];
        memcpy(pl->n, c0->n, sizeof pl->n);
        pl->d = c0->d;
        pl->gap = groups[g].gap;
        plane_basis(pl->n, pl->u, pl->v);
        pl->first_cand = groups[g].first;
        pl->n_cand = groups[g].n;
        pl->first_tri[0] = (int)at;
        pl->first_edge[0] = (int)(3 * at);
        at += (size_t)groups[g].n;
        pl->lo[0] = pl->lo[1] = HUGE_VAL;
        pl->hi[0] = pl->hi[1] = -HUGE_VAL;
        for (int i = 0; i < pl->n_cand; i++) {
            const uint32_t *vi = scene->triangles + 3 * (size_t)cand[pl->first_cand + i].tri;
            for (int k = 0; k < 3; k++) {
                double p[3];
                load3(scene->positions + 3 * (size_t)vi[k], p);
                const p2 q = project(pl, p);
                pl->lo[0] = fmin(pl->lo[0], q.x);
                pl->lo[1] = fmin(pl->lo[1], q.y);
                pl->hi[0] = fmax(pl->hi[0], q.x);
                pl->hi[1] = fmax(pl->hi[1], q.y);
            }
        }
    }
    occ->n = n_groups;
done:
    rsm_free(ctx, groups);
    if (st != RSM_OK) rsm_occluders_free(ctx, occ);
    return st;
}

/* Plane g's triangles in its basis, counter-clockwise, by layer, and its open edges: those
   whose two directions do not cancel over a layer's triangles. Made once, into the room the
   build set aside. */
static void plane_triangles(rsm_occluders *occ, int g)
{
    rsm_occluder_plane *pl = &occ->plane[g];
    if (pl->ready) return;
    pl->ready = 1;
    const rsm_scene *scene = occ->scene;
    const candidate *cand = (const candidate *)occ->cand;
    edge_table table = {occ->table_slot, 7, occ->table_edge, 0};
    while (table.mask + 1 < 6 * (size_t)pl->n_cand) table.mask = 2 * table.mask + 1;
    memset(table.slot, 0, (table.mask + 1) * sizeof(uint64_t));
    int tri_at = pl->first_tri[0], edge_at = pl->first_edge[0], n_other = 0;
    for (int i = 0; i < pl->n_cand; i++) {
        const uint32_t *vi = scene->triangles + 3 * (size_t)cand[pl->first_cand + i].tri;
        const float *f[3];
        p2 q[3];
        for (int k = 0; k < 3; k++) {
            f[k] = scene->positions + 3 * (size_t)vi[k];
            double p[3];
            load3(f[k], p);
            q[k] = project(pl, p);
        }
        const double area2 = cross2(q[0], q[1], q[2]);
        if (area2 == 0.0) continue; /* covers nothing; its neighbours' edges stay open */
        const uint32_t layer = area2 < 0.0;
        if (layer) { /* counter-clockwise in the plane */
            const p2 sq = q[1];
            q[1] = q[2];
            q[2] = sq;
            const float *sf = f[1];
            f[1] = f[2];
            f[2] = sf;
        }
        double *dst = layer ? occ->other + 6 * (size_t)n_other++ : occ->tri + 6 * (size_t)tri_at++;
        for (int k = 0; k < 3; k++) {
            dst[2 * k] = q[k].x;
            dst[2 * k + 1] = q[k].y;
            add_edge(&table, f[k], f[(k + 1) % 3], layer);
        }
    }
    pl->n_tri[0] = tri_at - pl->first_tri[0];
    pl->first_tri[1] = tri_at;
    pl->n_tri[1] = n_other;
    memcpy(occ->tri + 6 * (size_t)tri_at, occ->other, (size_t)n_other * 6 * sizeof(double));
    for (uint32_t layer = 0; layer < 2; layer++) {
        pl->first_edge[layer] = edge_at;
        for (int i = 0; i < table.n; i++) {
            const edge_rec *e = &table.edge[i];
            if (e->net == 0 || e->layer != layer) continue;
            const p2 a = edge_end(pl, e, 0), b = edge_end(pl, e, 1);
            double *dst = occ->edge + 4 * (size_t)edge_at++;
            dst[0] = a.x;
            dst[1] = a.y;
            dst[2] = b.x;
            dst[3] = b.y;
        }
        pl->n_edge[layer] = edge_at - pl->first_edge[layer];
    }
}

/* The proof for the light's points pts (a sun's directions). The region starts with every
   plane; a plane the light is outside of whose section is not covered (a box's side in the room,
   that cuts the region short) is dropped, which widens the others' sections, until every one
   left is covered (proved) or none is left. */
static int block_with(rsm_occluders *occ, const double (*pts)[3], int n_pts, int sun, int *planes)
{
    unsigned char in[RSM_OCCLUDER_PLANES], facing[RSM_OCCLUDER_PLANES];
    /* The planes the light is outside of: all of it, or none of it. */
    int n_facing = 0;
    for (int g = 0; g < occ->n; g++) {
        in[g] = 1;
        const rsm_occluder_plane *pl = &occ->plane[g];
        int out = 0;
        for (int i = 0; i < n_pts; i++)
            out += sun ? dot3(pl->n, pts[i]) > 1e-9 : dot3(pl->n, pts[i]) - pl->d > occ->tol;
        if (out != 0 && out != n_pts) return 0;
        facing[g] = out == n_pts;
        n_facing += facing[g];
    }
    while (n_facing > 0) { /* 0: the light is inside the region, it sees V */
        /* On each plane it is outside of, the section the segments (a sun's rays) cross,
           clipped to the region, must be covered. */
        int dropped = 0;
        for (int g = 0; g < occ->n; g++) {
            if (!in[g] || !facing[g]) continue;
            const rsm_occluder_plane *pl = &occ->plane[g];
            p2 cross[MAX_CROSS], poly[MAX_POLY];
            int n_cross = 0;
            for (int b = 0; b < 8; b++) {
                const double hb = fmin(dot3(pl->n, occ->box[b]) - pl->d, 0.0);
                for (int i = 0; i < n_pts; i++) {
                    double q[3];
                    if (sun) {
                        const double t = -hb / dot3(pl->n, pts[i]);
                        for (int k = 0; k < 3; k++) q[k] = occ->box[b][k] + pts[i][k] * t;
                    } else {
                        const double ha = dot3(pl->n, pts[i]) - pl->d, t = ha / (ha - hb);
                        for (int k = 0; k < 3; k++) q[k] = pts[i][k] + (occ->box[b][k] - pts[i][k]) * t;
                    }
                    cross[n_cross++] = project(pl, q);
                }
            }
            int n = hull(cross, n_cross, poly);
            n = clip_to_region(occ, g, in, poly, n);
            if (!covers(occ, g, poly, n)) {
                in[g] = 0;
                n_facing--;
                dropped = 1;
            }
        }
        if (!dropped) {
            *planes = n_facing;
            return 1;
        }
    }
    return 0;
}

int rsm_occluders_block(rsm_occluders *occ, const rsm_light *L, int *planes)
{
    *planes = 0;
    if (occ->n == 0) return 0;
    /* The light's points (the corners of a box around it), or a sun's directions toward it
       (the edges of a square pyramid around its cone). */
    double pts[MAX_LIGHT_POINTS][3];
    int n_pts = 0;
    const int sun = L->type == RSM_LIGHT_SUN;
    if (sun) {
        const double w[3] = {-L->dir.x, -L->dir.y, -L->dir.z};
        const double half = 0.5 * (double)L->radius;
        if (!(half < 1.4)) return 0; /* a cone near a half-space: nothing to prove */
        const double t = half > 0.0 ? tan(half) * (1.0 + 1e-6) : 0.0;
        const double fx[3] = {L->frame.x.x, L->frame.x.y, L->frame.x.z};
        const double fy[3] = {L->frame.y.x, L->frame.y.y, L->frame.y.z};
        n_pts = t > 0.0 ? 4 : 1;
        for (int i = 0; i < n_pts; i++)
            for (int k = 0; k < 3; k++)
                pts[i][k] = w[k] + ((i & 1) ? t : -t) * fx[k] + ((i & 2) ? t : -t) * fy[k];
    } else {
        /* The corners of a box that holds the light: its point, or an area light's rectangle
           (or ellipse), grown by its radius. */
        const double p[3] = {L->pos.x, L->pos.y, L->pos.z};
        double lo[3], hi[3];
        memcpy(lo, p, sizeof p);
        memcpy(hi, p, sizeof p);
        if (L->type == RSM_LIGHT_AREA) {
            const double hx = 0.5 * (double)L->size_x, hy = 0.5 * (double)L->size_y;
            const double fx[3] = {L->frame.x.x, L->frame.x.y, L->frame.x.z};
            const double fy[3] = {L->frame.y.x, L->frame.y.y, L->frame.y.z};
            for (int i = 0; i < 4; i++)
                for (int k = 0; k < 3; k++) {
                    const double c = p[k] + ((i & 1) ? hx : -hx) * fx[k] + ((i & 2) ? hy : -hy) * fy[k];
                    lo[k] = fmin(lo[k], c);
                    hi[k] = fmax(hi[k], c);
                }
        }
        const double r = L->radius > 0.0f ? (double)L->radius : 0.0;
        for (int k = 0; k < 3; k++) {
            lo[k] -= r;
            hi[k] += r;
        }
        const int flat = lo[0] == hi[0] && lo[1] == hi[1] && lo[2] == hi[2];
        n_pts = flat ? 1 : 8;
        for (int i = 0; i < n_pts; i++)
            for (int k = 0; k < 3; k++) pts[i][k] = ((i >> k) & 1) ? hi[k] : lo[k];
    }
    for (int i = 0; i < n_pts; i++)
        for (int k = 0; k < 3; k++)
            if (!isfinite(pts[i][k])) return 0;

    return block_with(occ, (const double(*)[3])pts, n_pts, sun, planes);
}
