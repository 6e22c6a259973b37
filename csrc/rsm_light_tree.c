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
    return build(t, items + half, n - half, second, slot + half);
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
        items[i].power = fmaxf(luminance(L->power), 0.0f);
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
static float importance(const rsm_light_tree *t, const rsm_light_tree_node *nd, v3 p, v3 n)
{
    if (nd->leaf) {
        v3 wi;
        float dist;
        const v3 E = rsm_light_irradiance(&t->lights[t->light[nd->first]], p, n, &wi, &dist);
        const float e = luminance(E);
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
        const float cos_t = fminf(fmaxf(d_n * inv_d, -1.0f), 1.0f);
        const float sin_s = sqrtf(r2) * inv_d, cos_s = sqrtf(fmaxf(1.0f - sin_s * sin_s, 0.0f));
        if (cos_t < cos_s) {
            const float sin_t = sqrtf(fmaxf(1.0f - cos_t * cos_t, 0.0f));
            cos_bound = cos_t * cos_s + sin_t * sin_s;
        }
        /* Kept above zero: the corner test said some of it is above the horizon. */
        cos_bound = fmaxf(cos_bound, 1e-4f);
    }
    return nd->power * cos_bound / fmaxf(fmaxf(d2, r2), RSM_MIN_DIST2);
}

int rsm_light_tree_sample(const rsm_light_tree *t, v3 p, v3 n, float u, float *pdf)
{
    *pdf = 0.0f;
    if (t->n < 1) return -1;
    float prob = 1.0f;
    int at = 0;
    if (t->node[0].leaf) {
        if (!(importance(t, &t->node[0], p, n) > 0.0f)) return -1;
        *pdf = 1.0f;
        return t->light[t->node[0].first];
    }
    while (!t->node[at].leaf) {
        const int a = at + 1, b = t->node[at].first;
        const float ia = importance(t, &t->node[a], p, n), ib = importance(t, &t->node[b], p, n);
        const float sum = ia + ib;
        if (!(sum > 0.0f) || !(sum < FLT_MAX)) return -1;
        const float pa = ia / sum;
        if (u < pa) {
            u = u / pa;
            prob *= pa;
            at = a;
        } else {
            u = (u - pa) / (1.0f - pa);
            prob *= 1.0f - pa;
            at = b;
        }
        u = fminf(fmaxf(u, 0.0f), 0.99999994f);
    }
    if (!(prob > 0.0f)) return -1;
    *pdf = prob;
    return t->light[t->node[at].first];
}
