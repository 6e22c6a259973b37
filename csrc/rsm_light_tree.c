/* rsm_light_tree.c: the light tree (rsm_light_tree.h). */
#include "rsm_light_tree.h"

#include <stdlib.h>
#include <string.h>

static float luminance(v3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

/* The box of a light: its position, or an area light's corners. */
static void light_box(const rsm_light *L, v3 *lo, v3 *hi)
{
    rsm_bounds b;
    memset(&b, 0, sizeof b);
    b.empty = 1;
    if (L->type == RSM_LIGHT_AREA) {
        const v3 hx = v3_mul(L->frame.x, 0.5f * L->size_x), hy = v3_mul(L->frame.y, 0.5f * L->size_y);
        for (int k = 0; k < 4; k++)
            rsm_bounds_add(&b, v3_add(L->pos, v3_add(v3_mul(hx, k & 1 ? 1.0f : -1.0f),
                                                     v3_mul(hy, k & 2 ? 1.0f : -1.0f))));
    } else {
        rsm_bounds_add(&b, L->pos);
    }
    *lo = b.lo;
    *hi = b.hi;
}

typedef struct build_item {
    v3 lo, hi, c;
    float power;
    float key;  /* its centre along the axis being split */
    int light;
} build_item;

static int item_cmp(const void *a, const void *b)
{
    const build_item *x = (const build_item *)a, *y = (const build_item *)b;
    if (x->key < y->key) return -1;
    if (x->key > y->key) return 1;
    return (x->light > y->light) - (x->light < y->light);
}

/* Builds the subtree of items[0..n-1] at node `at` (its nodes take 2 n - 1 slots from there);
   slots[] gets the leaves' lights in order, from `slot`. Returns the next free node. */
static int build(rsm_light_tree *t, build_item *items, int n, int at, int slot)
{
    rsm_light_tree_node *nd = &t->node[at];
    nd->lo = items[0].lo;
    nd->hi = items[0].hi;
    nd->power = 0.0f;
    for (int i = 0; i < n; i++) {
        nd->lo = v3_make(minf(nd->lo.x, items[i].lo.x), minf(nd->lo.y, items[i].lo.y), minf(nd->lo.z, items[i].lo.z));
        nd->hi = v3_make(maxf(nd->hi.x, items[i].hi.x), maxf(nd->hi.y, items[i].hi.y), maxf(nd->hi.z, items[i].hi.z));
        nd->power += items[i].power;
    }
    if (n == 1) {
        nd->leaf = 1;
        nd->first = slot;
        nd->rep = items[0].light;
        t->light[slot] = items[0].light;
        return at + 1;
    }
    const v3 ext = v3_sub(nd->hi, nd->lo);
    const int axis = ext.x >= ext.y && ext.x >= ext.z ? 0 : ext.y >= ext.z ? 1 : 2;
    for (int i = 0; i < n; i++)
        items[i].key = axis == 0 ? items[i].c.x : axis == 1 ? items[i].c.y : items[i].c.z;
    qsort(items, (size_t)n, sizeof *items, item_cmp);
    const int half = n / 2;
    nd->leaf = 0;
    const int second = build(t, items, half, at + 1, slot);
    t->node[at].first = second;
    const int next = build(t, items + half, n - half, second, slot + half);
    /* Its representative: one of its children's, in proportion to their power (hashed by the
       node: the same tree every time). */
    const rsm_light_tree_node *a = &t->node[at + 1], *b = &t->node[second];
    const float share = a->power + b->power > 0.0f ? a->power / (a->power + b->power) : 0.5f;
    t->node[at].rep = rsm_u01(rsm_hash((uint32_t)at * 0x9E3779B9u + 0x632be5abu)) < share ? a->rep : b->rep;
    return next;
}

rsm_status rsm_light_tree_build(rsm_ctx *ctx, const rsm_light *lights, const int *index, int n,
                                rsm_light_tree *t)
{
    memset(t, 0, sizeof *t);
    t->lights = lights;
    if (n < 1) return RSM_OK;
    build_item *items = rsm_alloc(ctx, (size_t)n, sizeof *items);
    t->light = rsm_alloc(ctx, (size_t)n, sizeof(int));
    t->node = rsm_alloc(ctx, 2 * (size_t)n - 1, sizeof(rsm_light_tree_node));
    if (!items || !t->light || !t->node) {
        rsm_free(ctx, items);
        rsm_light_tree_free(ctx, t);
        return RSM_ERR_NOMEM;
    }
    for (int i = 0; i < n; i++) {
        const rsm_light *L = &lights[index[i]];
        light_box(L, &items[i].lo, &items[i].hi);
        items[i].c = v3_mul(v3_add(items[i].lo, items[i].hi), 0.5f);
        items[i].power = maxf(luminance(L->power), 0.0f);
        items[i].light = index[i];
    }
    t->n = n;
    build(t, items, n, 0, 0);
    rsm_free(ctx, items);
    return RSM_OK;
}

void rsm_light_tree_free(rsm_ctx *ctx, rsm_light_tree *t)
{
    rsm_free(ctx, t->light);
    rsm_free(ctx, t->node);
    t->light = NULL;
    t->node = NULL;
    t->n = 0;
}

double rsm_light_tree_memory(size_t n)
{
    return (double)n * (sizeof(int) + 2.0 * sizeof(rsm_light_tree_node) + sizeof(build_item));
}

/* What node nd may give a receiver at p with normal n (the header's importance); a single
   light's is its unshadowed irradiance. */
static float importance(const rsm_light_tree *t, const rsm_light_tree_node *nd, v3 p, v3 n,
                        v3 *E_leaf)
{
    if (nd->leaf) { /* *E_leaf: that irradiance */
        v3 wi;
        float dist;
        *E_leaf = rsm_light_irradiance(&t->lights[t->light[nd->first]], p, n, &wi, &dist);
        const float e = luminance(*E_leaf);
        return e > 0.0f && e < FLT_MAX ? e : 0.0f;
    }
    const v3 centre = v3_mul(v3_add(nd->lo, nd->hi), 0.5f), half = v3_mul(v3_sub(nd->hi, nd->lo), 0.5f);
    const v3 d = v3_sub(centre, p);
    /* Wholly below the horizon (its highest corner over the receiver's plane is not above
       it): none of its lights reaches the receiver's upper side. */
    const float d_n = v3_dot(d, n);
    if (!(d_n + fabsf(n.x) * half.x + fabsf(n.y) * half.y + fabsf(n.z) * half.z > 0.0f)) return 0.0f;
    const float r2 = v3_len2(half), d2 = v3_len2(d);
    float cos_bound = 1.0f;
    if (d2 > r2) {
        /* cos(theta - theta_s): theta the angle from n to the centre, theta_s the half angle
           the bounding sphere subtends (1 when the sphere holds the normal's direction). */
        const float inv_d = 1.0f / sqrtf(d2);
        const float cos_t = clampf(d_n * inv_d, -1.0f, 1.0f);
        const float sin_s = sqrtf(r2) * inv_d, cos_s = sqrtf(maxf(1.0f - sin_s * sin_s, 0.0f));
        if (cos_t < cos_s) {
            const float sin_t = sqrtf(maxf(1.0f - cos_t * cos_t, 0.0f));
            cos_bound = cos_t * cos_s + sin_t * sin_s;
        }
        /* Kept above zero: the corner test said some of it is above the horizon. */
        cos_bound = maxf(cos_bound, 1e-4f);
    }
    /* The mean of the node's importance from its centre and from its nearest point (Cycles
       too averages the two), the latter no nearer than a tenth of its radius: the node
       holding the lights nearest a receiver gets its share, without starving its sibling. */
    const v3 q = v3_make(clampf(p.x, nd->lo.x, nd->hi.x), clampf(p.y, nd->lo.y, nd->hi.y),
                         clampf(p.z, nd->lo.z, nd->hi.z));
    const float dmin2 = v3_len2(v3_sub(q, p));
    /* In the leaves' units: a point light's irradiance, P cos / (4 pi d^2). */
    return 0.5f * (0.25f * RSM_INV_PI) * nd->power * cos_bound *
           (1.0f / maxf(maxf(d2, r2), RSM_MIN_DIST2) + 1.0f / maxf(maxf(dmin2, 0.01f * r2), RSM_MIN_DIST2));
}

/* What node nd's lights give the receiver, unshadowed, W/m^2: a single light's irradiance;
   an inner node's, its representative's scaled to the node's power (Lightcuts). */
static v3 estimate_of(const rsm_light_tree *t, const rsm_light_tree_node *nd, v3 p, v3 n)
{
    v3 wi;
    float dist;
    const rsm_light *L = &t->lights[nd->rep];
    const v3 E = rsm_light_irradiance(L, p, n, &wi, &dist);
    if (nd->leaf) return E;
    const float lum = luminance(L->power);
    return lum > 0.0f ? v3_mul(E, nd->power / lum) : v3_make(0, 0, 0);
}

/* The most luminance of irradiance node nd's lights can give the receiver (0 for a single
   light, whose estimate is exact): any of them, of power P at distance d, gives at most
   P / (4 d^2) (an area light seen face on; a point light P / (4 pi d^2)), d the distance
   to the nearest point of its box;
   unbounded (FLT_MAX) from inside its box. For a node that can light the receiver at all
   (importance > 0). */
static float error_of(const rsm_light_tree_node *nd, v3 p)
{
    if (nd->leaf) return 0.0f;
    const v3 q = v3_make(clampf(p.x, nd->lo.x, nd->hi.x), clampf(p.y, nd->lo.y, nd->hi.y),
                         clampf(p.z, nd->lo.z, nd->hi.z));
    const float d2 = v3_len2(v3_sub(q, p));
    return d2 > RSM_MIN_DIST2 ? 0.25f * nd->power / d2 : FLT_MAX;
}

/* The cut's heap of the nodes still to be refined: their errors, the largest first, and each
   one's slot in the arrays of their estimates. */
typedef struct cut_heap {
    int n;
    int at[RSM_LIGHT_TREE_MAX_CUT], slot[RSM_LIGHT_TREE_MAX_CUT];
    float err[RSM_LIGHT_TREE_MAX_CUT];
} cut_heap;

/* Whether entry (e1, a1) comes before (e2, a2): the larger error, and between equal errors the
   lower node (the same cut however it was reached). */
static int heap_before(float e1, int a1, float e2, int a2) { return e1 > e2 || (e1 == e2 && a1 < a2); }

static void heap_push(cut_heap *h, int at, float err, int slot)
{
    int i = h->n++;
    while (i > 0) {
        const int parent = (i - 1) / 2;
        if (!heap_before(err, at, h->err[parent], h->at[parent])) break;
        h->at[i] = h->at[parent];
        h->err[i] = h->err[parent];
        h->slot[i] = h->slot[parent];
        i = parent;
    }
    h->at[i] = at;
    h->err[i] = err;
    h->slot[i] = slot;
}

static void heap_pop(cut_heap *h)
{
    const int last = --h->n;
    const int at = h->at[last], slot = h->slot[last];
    const float err = h->err[last];
    int i = 0;
    for (;;) {
        int c = 2 * i + 1;
        if (c >= h->n) break;
        if (c + 1 < h->n && heap_before(h->err[c + 1], h->at[c + 1], h->err[c], h->at[c])) c++;
        if (!heap_before(h->err[c], h->at[c], err, at)) break;
        h->at[i] = h->at[c];
        h->err[i] = h->err[c];
        h->slot[i] = h->slot[c];
        i = c;
    }
    if (h->n > 0) {
        h->at[i] = at;
        h->err[i] = err;
        h->slot[i] = slot;
    }
}

int rsm_light_tree_cut(const rsm_light_tree *t, v3 p, v3 n, int max, float rel_error, int *cut,
                       v3 *est, float *weight)
{
    if (t->n < 1 || max < 1) return 0;
    if (max > RSM_LIGHT_TREE_MAX_CUT) max = RSM_LIGHT_TREE_MAX_CUT;
    /* The inner nodes still to be refined (the heap; by slot: their node, estimate and
       importance, node -1 for a free slot), the final ones so far (cut[0..k-1]: single
       lights), and the luminance of the estimate over all of them. A child takes its
       parent's slot first, so there are never more slots than nodes in the cut. */
    cut_heap h;
    h.n = 0;
    int k = 0, n_slots = 0;
    int slot_node[RSM_LIGHT_TREE_MAX_CUT];
    v3 slot_est[RSM_LIGHT_TREE_MAX_CUT];
    float slot_imp[RSM_LIGHT_TREE_MAX_CUT];
    float total = 0.0f;
    /* Node `at` into the cut (as a final single light, or into the heap in `slot`, -1: a new
       one); returns 1 when it can light the receiver at all. */
#define CUT_ADD(at_, slot_)                                                                   \
    do {                                                                                      \
        const rsm_light_tree_node *nd_ = &t->node[at_];                                       \
        v3 e_;                                                                                \
        const float imp_ = importance(t, nd_, p, n, &e_);                                     \
        if (!(imp_ > 0.0f)) break; /* below the horizon, or a light that gives nothing */    \
        if (!nd_->leaf) e_ = estimate_of(t, nd_, p, n);                                       \
        total += luminance(e_);                                                               \
        if (nd_->leaf) {                                                                      \
            cut[k] = at_;                                                                     \
            est[k] = e_;                                                                      \
            weight[k++] = imp_;                                                               \
            break;                                                                            \
        }                                                                                     \
        const int s_ = (slot_) >= 0 ? (slot_) : n_slots++;                                   \
        slot_node[s_] = at_;                                                                  \
        slot_est[s_] = e_;                                                                    \
        slot_imp[s_] = imp_;                                                                  \
        heap_push(&h, at_, error_of(nd_, p), s_);                                             \
        reused_ = (slot_) >= 0;                                                               \
    } while (0)
    int reused_ = 0;
    CUT_ADD(0, -1);
    while (h.n > 0) {
        const int at = h.at[0], slot = h.slot[0];
        /* Refined enough (its error a small share of the whole), or no room for its two
           children: it and the rest stay in the cut as they are. */
        if (!(h.err[0] > rel_error * total) || k + h.n + 1 > max) break;
        heap_pop(&h);
        total -= luminance(slot_est[slot]);
        slot_node[slot] = -1;
        reused_ = 0;
        CUT_ADD(at + 1, slot);
        CUT_ADD(t->node[at].first, reused_ ? -1 : slot);
    }
#undef CUT_ADD
    for (int s = 0; s < n_slots; s++) {
        if (slot_node[s] < 0) continue;
        cut[k] = slot_node[s];
        est[k] = slot_est[s];
        /* Chosen by its estimate, but never below a quarter of its importance: its
           representative may light p little or not at all where others of it do. */
        weight[k++] = maxf(maxf(luminance(slot_est[s]), 0.0f), 0.25f * slot_imp[s]);
    }
    return k;
}

int rsm_light_tree_sample_from(const rsm_light_tree *t, int node, v3 p, v3 n, float u, float *pdf,
                               v3 *E)
{
    *pdf = 0.0f;
    if (t->n < 1 || t->node[node].leaf) return -1;
    float prob = 1.0f, chosen = 0.0f;
    int at = node;
    while (!t->node[at].leaf) {
        const int a = at + 1, b = t->node[at].first;
        v3 Ea = v3_make(0, 0, 0), Eb = v3_make(0, 0, 0);
        const float ia = importance(t, &t->node[a], p, n, &Ea), ib = importance(t, &t->node[b], p, n, &Eb);
        const float sum = ia + ib;
        if (!(sum > 0.0f) || !(sum < FLT_MAX)) return -1;
        const float pa = ia / sum;
        if (u < pa) {
            u = u / pa;
            prob *= pa;
            at = a;
            chosen = ia;
            *E = Ea;
        } else {
            u = (u - pa) / (1.0f - pa);
            prob *= 1.0f - pa;
            at = b;
            chosen = ib;
            *E = Eb;
        }
        u = clampf(u, 0.0f, 0.99999994f);
    }
    if (!(prob > 0.0f) || !(chosen > 0.0f)) return -1;
    *pdf = prob;
    return t->light[t->node[at].first];
}
