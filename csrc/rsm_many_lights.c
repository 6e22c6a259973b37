/* rsm_many_lights.c: the lights by ray (rsm_many_lights.h): their irradiance at a point, and
 * their stage of the pipeline (rsm_pipeline.h): the light tree, then their direct light at
 * every pixel. */
#include "rsm_many_lights.h"

#include <string.h>

#include "rsm_pipeline.h"

/* The point of light L a shadow ray from p aims at: an area light's, uniform on its shape; a
   point or spot light's with a radius, uniform on the disc of that radius facing p (Cycles'
   sphere light seen from p). (u1, u2) in [0, 1)^2. */
static v3 light_target(const rsm_light *L, v3 p, float u1, float u2)
{
    if (L->type == RSM_LIGHT_AREA) {
        float a = u1 - 0.5f, b = u2 - 0.5f;
        if (L->shape == RSM_AREA_ELLIPSE) {
            const float r = 0.5f * sqrtf(u1), phi = 2.0f * RSM_PI * u2;
            a = r * cosf(phi);
            b = r * sinf(phi);
        }
        return v3_add(L->pos, v3_add(v3_mul(L->frame.x, a * L->size_x), v3_mul(L->frame.y, b * L->size_y)));
    }
    if (!(L->radius > 0.0f)) return L->pos;
    const frame3 f = frame_looking(L->pos, v3_normalize_or(v3_sub(p, L->pos), L->dir), L->frame.y);
    const float r = L->radius * sqrtf(u1), phi = 2.0f * RSM_PI * u2;
    return v3_add(L->pos, v3_add(v3_mul(f.x, r * cosf(phi)), v3_mul(f.y, r * sinf(phi))));
}

v3 rsm_many_irradiance(const rsm_many_lights *m, v3 p, v3 n, v3 ng, uint32_t hash, int samples,
                       int bounce_only, int64_t *rays)
{
    if (samples > RSM_MANY_MAX_SAMPLES) samples = RSM_MANY_MAX_SAMPLES;
    rsm_segment seg[RSM_MANY_MAX_SAMPLES];
    v3 weight[RSM_MANY_MAX_SAMPLES];
    unsigned char occluded[RSM_MANY_MAX_SAMPLES];
    v3 sum = v3_make(0, 0, 0);
    int k = 0;
    /* The light cut: what each of its nodes gives p unshadowed; the samples choose among them
       by their weights (stratified, rotated per point), then a light within the chosen one
       by the tree, weighed by its own irradiance over its probability. */
    int cut[RSM_LIGHT_TREE_MAX_CUT];
    v3 est[RSM_LIGHT_TREE_MAX_CUT];
    float w[RSM_LIGHT_TREE_MAX_CUT], cdf[RSM_LIGHT_TREE_MAX_CUT + 1];
    const int n_cut = rsm_light_tree_cut(&m->tree, p, n, RSM_MANY_CUT, RSM_MANY_CUT_ERROR, cut, est, w);
    cdf[0] = 0.0f;
    for (int j = 0; j < n_cut; j++) cdf[j + 1] = cdf[j] + w[j];
    const float total = cdf[n_cut];
    if (!(total > 0.0f) || !(total < FLT_MAX)) return sum;
    const float shift = rsm_u01(rsm_hash(hash ^ 0x3c6ef372u));
    int j = 0;
    for (int i = 0; i < samples; i++) {
        const float u = ((float)i + shift) / (float)samples * total;
        while (j + 1 < n_cut && !(u < cdf[j + 1])) j++;
        const float share = (cdf[j + 1] - cdf[j]) / total;
        if (!(share > 0.0f)) continue;
        const uint32_t h = rsm_hash(hash + 0x9E3779B9u * (uint32_t)(i + 1));
        /* The light's own irradiance over its probability: unbiased, whatever the node's
           estimate was (that only chose the node). A single light of the cut is its own. */
        float pdf = 1.0f;
        v3 E = est[j];
        const rsm_light_tree_node *nd = &m->tree.node[cut[j]];
        const int l = nd->leaf ? m->tree.light[nd->first]
                               : rsm_light_tree_sample_from(&m->tree, cut[j], p, n, rsm_u01(h), &pdf, &E);
        if (l < 0) continue;
        const rsm_light *L = &m->tree.lights[l];
        if (bounce_only && !L->use_rsm) continue;
        const v3 Ew = v3_mul(E, 1.0f / (pdf * share * (float)samples));
        if (!(v3_max3(Ew) < FLT_MAX)) continue;
        if (!L->use_shadow) {
            sum = v3_add(sum, Ew);
            continue;
        }
        const uint32_t h2 = rsm_hash(h ^ 0x85ebca6bu);
        const v3 y = light_target(L, p, rsm_u01(h2), rsm_u01(rsm_hash(h2 ^ 0xc2b2ae35u)));
        /* Geometrically behind its own surface (a shading normal that leans past it): dark,
           as the emitters' light is there. */
        if (!(v3_dot(ng, v3_sub(y, p)) > 0.0f)) continue;
        if (!rsm_rays_segment(m->rays, p, ng, y, v3_make(0, 0, 0), &seg[k])) {
            sum = v3_add(sum, Ew); /* too close for anything to lie between */
            continue;
        }
        weight[k++] = Ew;
    }
    if (k > 0) {
        rsm_rays_occluded(m->rays, k, seg, 0, occluded);
        *rays += k;
        for (int i = 0; i < k; i++)
            if (!occluded[i]) sum = v3_add(sum, weight[i]);
    }
    return sum;
}

double rsm_many_lights_memory(size_t n_lights)
{
    /* render_state's per light arrays (rsm_render.c's state_alloc), its plan's entry and its
       bound, and the tree. */
    const double per = (1.0 + RSM_MAX_PARTS) * sizeof(rsm_light) + RSM_MAX_PARTS * sizeof(rsm_shadow_map) +
                       sizeof(rsm_rsm) + sizeof(rsm_rsm *) + 8.0 * sizeof(int) + sizeof(double) +
                       sizeof(rsm_light_plan);
    return (double)n_lights * per + rsm_light_tree_memory(n_lights);
}

static v3 many_full(const render_state *rs, const rsm_surface *s, int32_t tri, uint32_t hash,
                    int thread, int64_t *evals, int64_t *rays)
{
    (void)tri;
    (void)thread;
    (void)evals;
    return rsm_many_irradiance(&rs->many, s->p, s->n, s->ng, hash, RSM_MANY_SAMPLES, 0, rays);
}

/* The stage: the tree over the lights by ray, then their direct light at every pixel's
   surfaces (not from a grid: their shadows are as sharp as the lamps'). */
rsm_status rsm_many_lights_stage(render_state *rs)
{
    if (rs->n_many == 0) return RSM_OK;
    rsm_status st = rsm_light_tree_build(rs->ctx, rs->lights, rs->many_index, rs->n_many, &rs->many.tree);
    if (st != RSM_OK) return st;
    rs->many.rays = &rs->rays;
    if (!rs->many_direct_on) return RSM_OK;
    return rsm_pipeline_pass(rs, NULL, NODES_AGREE, many_full, PURPOSE_MANY_PIXEL, &rs->many_direct,
                             &rs->many_rows, rs->stats ? &rs->stats->many_rays : NULL);
}
