/* rsm_plan.c: the render plan (rsm_plan.h). Per light, in order: nothing without power or
 * size, or when the camera sees no surface; direct light and a shadow map when it reaches what
 * the camera sees (its faces' frusta) and no closed surface hides it (rsm_occluders.h); an RSM
 * and its gather when its bounce can add the display step to a pixel (rsm_rsm_bounce_bound) and
 * can get into the closed region around the view. */
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

#include "rsm_plan.h"

/* Appends a sentence to a plan's reason (cap chars), after "; " when it holds one already. */
static void append_reason(char *r, size_t cap, const char *fmt, va_list ap)
{
    size_t used = strlen(r);
    if (used > 0 && used + 2 < cap) {
        memcpy(r + used, "; ", 3);
        used += 2;
    }
    if (used + 1 >= cap) return;
    vsnprintf(r + used, cap - used, fmt, ap);
}

rsm_light_plan *rsm_plan_entry(rsm_stats *stats, int l)
{
    if (!stats || l < 0) return NULL;
    if (stats->plan_all) return l < stats->plan_all_capacity ? &stats->plan_all[l] : NULL;
    return l < RSM_MAX_LIGHTS_PLAN ? &stats->plan[l] : NULL;
}

void rsm_plan_reason(rsm_stats *stats, int l, const char *fmt, ...)
{
    rsm_light_plan *plan = rsm_plan_entry(stats, l);
    if (!plan) return;
    va_list ap;
    va_start(ap, fmt);
    append_reason(plan->reason, sizeof plan->reason, fmt, ap);
    va_end(ap);
}

void rsm_stage_reason(char *reason, const char *fmt, ...)
{
    if (!reason) return;
    va_list ap;
    va_start(ap, fmt);
    append_reason(reason, sizeof ((rsm_stats *)0)->world_reason, fmt, ap);
    va_end(ap);
}
_Static_assert(sizeof ((rsm_stats *)0)->world_reason == sizeof ((rsm_stats *)0)->emit_reason,
               "rsm_stage_reason writes either");

/* Runs of triangle groups one task boxes (rsm_triangle_group_bounds). */
enum { GROUP_TASK = 256 };

static rsm_status group_bounds_task(void *user, int64_t i, int thread)
{
    (void)thread;
    render_state *rs = (render_state *)user;
    const size_t g0 = (size_t)i * GROUP_TASK;
    const size_t g1 = g0 + GROUP_TASK < rs->n_groups ? g0 + GROUP_TASK : rs->n_groups;
    for (size_t g = g0; g < g1; g++)
        rs->groups[g] = rsm_triangle_group_bounds(rs->scene, rs->order, g);
    return RSM_OK;
}

/* The plan of light l: what it gets and why. A task per light, writing only light l's entries
   (its bound over every triangle is its one cost that grows with the scene; the occluders'
   proof costs it the planes' clipping and their open edges). */
static rsm_status plan_light_task(void *user, int64_t index, int thread)
{
    render_state *rs = (render_state *)user;
    const rsm_scene *scene = rs->scene;
    const rsm_settings *set = rs->set;
    rsm_stats *stats = rs->stats;
    const int l = (int)index, force = set->force_all;
    rsm_light *L = &rs->lights[l];
    rsm_light_load(scene->lights + (size_t)RSM_LIGHT_STRIDE * l, L);
    rs->n_parts[l] = rsm_light_parts(L, &rs->part[l * RSM_MAX_PARTS]);
    rsm_light_plan *plan = rsm_plan_entry(stats, l);
    if (!(v3_max3(L->power) > 0.0f)) {
        rsm_plan_reason(stats, l, "no power (colour or energy is zero): nothing rendered");
        return RSM_OK;
    }
    if (L->type == RSM_LIGHT_AREA && !(L->area > 0.0f)) {
        rsm_plan_reason(stats, l, "area light of zero size emits nothing: nothing rendered");
        return RSM_OK;
    }
    if (rs->visible.empty && !force) {
        rsm_plan_reason(stats, l, "the camera sees no surface: nothing rendered");
        return RSM_OK;
    }
    const int reaches = force || rsm_light_reaches(L, rs->world, rs->visible);
    /* Closed surfaces between it and every visible point (proved before the tasks): its light
       reaches none of them, so leaving it out changes no pixel. */
    const int planes = rs->light_hidden ? rs->light_hidden[l] : 0, hidden = planes > 0;
    if (reaches && hidden) {
        rsm_plan_reason(stats, l,
                        "hidden by closed surfaces (%d plane%s): no direct light, no shadow map",
                        planes, planes == 1 ? "" : "s");
    } else if (reaches) {
        rs->light_direct[l] = 1;
        if (plan) plan->direct = 1;
        if (L->use_shadow)
            rs->light_shadow[l] = 1;
        else
            rsm_plan_reason(stats, l, "shadows off for this light: no shadow map");
    } else {
        rsm_plan_reason(stats, l, "reaches nothing the camera sees: no direct light, no shadow map");
    }
    if (!set->indirect) {
        rsm_plan_reason(stats, l, "indirect light off: no RSM");
        return RSM_OK;
    }
    if (!L->use_rsm) {
        rsm_plan_reason(stats, l, "RSM off for this light");
        return RSM_OK;
    }
    if (hidden) {
        /* What it lights lies outside the closed region around what the camera sees; its
           bounce, of any order, gets in only through a face of that region. */
        if (set->visibility == 0) {
            rsm_plan_reason(stats, l, "bounce visibility off (it leaks through walls): RSM kept");
        } else if (rs->occluders_sealed) {
            rsm_plan_reason(stats, l, "the view's closed room keeps out its bounce: no RSM, no gather");
            return RSM_OK;
        } else {
            rsm_plan_reason(stats, l, "the view's room is not closed on every side: RSM kept");
        }
    }
    const double bound = rsm_rsm_bounce_bound(rs->ctx, thread, scene, rs->groups, rs->order, L,
                                              rs->world, rs->visible, RSM_SUN_RSM_GROW, rs->albedo_max);
    if (rsm_poll(rs->ctx, thread)) return RSM_ERR_CANCELLED;
    rs->light_bound[l] = bound;
    if (plan) {
        plan->map_size = L->map_size > 0 ? L->map_size : set->map_size;
        plan->bounce_bound = bound;
    }
    if (!force && !(bound >= (double)set->prune_radiance)) {
        rsm_plan_reason(stats, l, "its bounce adds at most %.3g to a pixel, below %.3g: no RSM",
                        bound, (double)set->prune_radiance);
        return RSM_OK;
    }
    rs->light_rsm[l] = 1;
    if (plan) plan->gather = 1;
    return RSM_OK;
}

/* rs->light_hidden: per light, the planes of the proof that closed surfaces hide it from the
   view (rsm_occluders.h), 0 when not proved; and rs->occluders_sealed, when a hidden light's
   bounce could be asked about. Made one light after another (the proofs fill in the planes'
   edges as they need them). Not for a light with shadows off, whose light passes through
   surfaces (Blender's Cast Shadow off), nor with force_all. */
static rsm_status hidden_lights(render_state *rs)
{
    const rsm_settings *set = rs->set;
    rs->light_hidden = rsm_calloc(rs->ctx, (size_t)rs->n_lights, sizeof(int));
    if (!rs->light_hidden) return RSM_ERR_NOMEM;
    int any = 0;
    for (int l = 0; l < rs->n_lights; l++) {
        if (rsm_poll(rs->ctx, 0)) return rsm_fail(rs->ctx, RSM_ERR_CANCELLED, "cancelled");
        rsm_light L;
        rsm_light_load(rs->scene->lights + (size_t)RSM_LIGHT_STRIDE * l, &L);
        if (!L.use_shadow || !rsm_occluders_may_block(&L, rs->visible)) continue;
        int planes = 0;
        if (rsm_occluders_block(&rs->occluders, &L, &planes)) {
            rs->light_hidden[l] = planes;
            any |= L.use_rsm;
        }
    }
    if (any && set->indirect && set->visibility != 0)
        rs->occluders_sealed = rsm_occluders_seal(&rs->occluders);
    return RSM_OK;
}

static float luminance(v3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

/* What light l may light in view, for the ranking: its power over the squared distance from
   what the camera sees (at least the half diagonal of its box: inside it, any light may be
   next to a visible surface). */
static double view_share(const render_state *rs, const rsm_light *L)
{
    const v3 centre = v3_mul(v3_add(rs->visible.lo, rs->visible.hi), 0.5f);
    const double r2 = 0.25 * (double)v3_len2(v3_sub(rs->visible.hi, rs->visible.lo));
    const double d2 = (double)v3_len2(v3_sub(L->pos, centre));
    return (double)fmaxf(luminance(L->power), 0.0f) / fmax(fmax(d2, r2), 1e-12);
}

typedef struct ranked { double score; int light; } ranked;

static int ranked_cmp(const void *a, const void *b)
{
    const ranked *x = (const ranked *)a, *y = (const ranked *)b;
    if (x->score > y->score) return -1;
    if (x->score < y->score) return 1;
    return (x->light > y->light) - (x->light < y->light);
}

/* Many lights (rsm_many_lights.h): with more than RSM_MANY_MIN, the point, spot and area
   lights the plan kept are ranked by view_share; the first, while each holds RSM_MANY_SHARE of
   the sum (at most RSM_MANY_MAPPED), keep their maps, the others are by ray (their maps and
   per-fragment light dropped). Then the list of the lights shaded per fragment, and the
   stats' grouped line. */
static rsm_status many_lights_plan(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    rsm_stats *stats = rs->stats;
    const int n = rs->n_lights;
    rs->direct_list = rsm_alloc(ctx, (size_t)(n > 0 ? n : 1), sizeof(int));
    rs->many_index = rsm_alloc(ctx, (size_t)(n > 0 ? n : 1), sizeof(int));
    if (!rs->direct_list || !rs->many_index) return RSM_ERR_NOMEM;
    if (n > RSM_MANY_MIN && !rs->set->force_all) {
        ranked *r = rsm_alloc(ctx, (size_t)n, sizeof *r);
        if (!r) return RSM_ERR_NOMEM;
        int m = 0;
        double total = 0.0;
        for (int l = 0; l < n; l++) {
            const rsm_light *L = &rs->lights[l];
            if (L->type == RSM_LIGHT_SUN || !(rs->light_direct[l] || rs->light_rsm[l])) continue;
            r[m].score = view_share(rs, L);
            r[m].light = l;
            total += r[m++].score;
        }
        qsort(r, (size_t)m, sizeof *r, ranked_cmp);
        int mapped = 0;
        while (mapped < m && mapped < RSM_MANY_MAPPED && r[mapped].score >= RSM_MANY_SHARE * total) mapped++;
        /* The lights by ray in the order of the scene (the tree sorts them itself). */
        unsigned char *by_ray = rsm_calloc(ctx, (size_t)n, 1);
        if (!by_ray) {
            rsm_free(ctx, r);
            return RSM_ERR_NOMEM;
        }
        for (int i = mapped; i < m; i++) by_ray[r[i].light] = 1;
        for (int l = 0; l < n; l++) {
            if (!by_ray[l]) continue;
            rs->many_index[rs->n_many++] = l;
            rs->many_direct_on |= rs->light_direct[l];
            if (rs->set->indirect && rs->lights[l].use_rsm) rs->many_bounce_bound += rs->light_bound[l];
            rsm_light_plan *plan = rsm_plan_entry(stats, l);
            if (plan) {
                plan->by_ray = 1;
                plan->gather = 0;
            }
            rsm_plan_reason(stats, l, "one of %d lights by ray (its share of the view %.2g %%): "
                            "no maps, its bounce by the bounce points", m - mapped,
                            total > 0.0 ? 100.0 * view_share(rs, &rs->lights[l]) / total : 0.0);
            rs->light_direct[l] = rs->light_shadow[l] = rs->light_rsm[l] = 0;
        }
        rsm_free(ctx, by_ray);
        rsm_free(ctx, r);
    }
    for (int l = 0; l < n; l++)
        if (rs->light_direct[l]) rs->direct_list[rs->n_direct++] = l;
    if (!stats) return RSM_OK;
    /* The grouped line: the lights by type, then what they got. */
    static const char *const type_name[4] = {"point", "spot", "sun", "area"};
    int count[4] = {0, 0, 0, 0}, mapped = 0;
    for (int l = 0; l < n; l++) {
        const int t = rs->lights[l].type;
        if (t >= 0 && t < 4) count[t]++;
        mapped += rs->light_direct[l] || rs->light_shadow[l] || rs->light_rsm[l];
    }
    char *line = stats->lights_summary;
    const size_t cap = sizeof stats->lights_summary;
    size_t used = 0;
    for (int t = 0, shown = 0; t < 4; t++) {
        if (!count[t] || used >= cap) continue;
        used += (size_t)snprintf(line + used, cap - used, "%s%d %s", shown++ ? ", " : "", count[t],
                                 type_name[t]);
    }
    if (used < cap)
        used += (size_t)snprintf(line + used, cap - used, "%s light%s: %d mapped, %d by ray",
                                 n == 0 ? "no" : "", n == 1 ? "" : "s", mapped, rs->n_many);
    if (used < cap && n - mapped - rs->n_many > 0)
        snprintf(line + used, cap - used, ", %d skipped", n - mapped - rs->n_many);
    stats->lights_mapped = mapped;
    stats->lights_by_ray = rs->n_many;
    return RSM_OK;
}

int rsm_plan_grid_step(const rsm_settings *set)
{
    const int64_t side = set->width > set->height ? set->width : set->height;
    const int64_t step = set->interp_step;
    if (!set->interpolation) return 1;
    if (step <= 1 || side <= RSM_GRID_REFERENCE_SIDE) return set->interp_step;
    return (int)((step * side + RSM_GRID_REFERENCE_SIDE / 2) / RSM_GRID_REFERENCE_SIDE);
}

rsm_status rsm_plan_render(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const rsm_scene *scene = rs->scene;
    rs->grid_step = rsm_plan_grid_step(rs->set);
    rs->n_groups = (scene->n_triangles + RSM_GROUP_TRIANGLES - 1) / RSM_GROUP_TRIANGLES;
    rs->groups = rsm_alloc(ctx, rs->n_groups, sizeof(rsm_bounds));
    rs->order = rsm_alloc(ctx, scene->n_triangles, sizeof(uint32_t));
    if (!rs->groups || !rs->order) return RSM_ERR_NOMEM;
    /* Runs of triangles near each other in space, whatever order the mesh lists them in. */
    rsm_status st = rsm_triangle_spatial_order(ctx, scene, rs->world, rs->order);
    if (st != RSM_OK) return st;
    st = rsm_parallel_for(ctx, ((int64_t)rs->n_groups + GROUP_TASK - 1) / GROUP_TASK,
                          group_bounds_task, rs);
    if (st != RSM_OK) return st;
    /* The closed surfaces around what the camera sees, when a light could be hidden by them
       (a light inside the box of what it sees never is). */
    int may_hide = 0;
    for (int l = 0; l < rs->n_lights && !rs->set->force_all && !may_hide; l++) {
        rsm_light L;
        rsm_light_load(scene->lights + (size_t)RSM_LIGHT_STRIDE * l, &L);
        may_hide = rsm_occluders_may_block(&L, rs->visible);
    }
    if (may_hide) {
        st = rsm_occluders_build(ctx, scene, &rs->cam, rs->visible, rs->world, &rs->occluders);
        if (st != RSM_OK) return st;
        st = hidden_lights(rs);
        if (st != RSM_OK) return st;
    }
    st = rsm_parallel_for(ctx, rs->n_lights, plan_light_task, rs);
    /* The proof's planes are not needed after the plan. */
    rsm_occluders_free(ctx, &rs->occluders);
    rsm_free(ctx, rs->light_hidden);
    rs->light_hidden = NULL;
    if (st != RSM_OK) return st;
    st = many_lights_plan(rs);
    if (st != RSM_OK) return st;
    st = rsm_world_plan(rs);
    if (st != RSM_OK) return st;
    return rsm_emitters_plan(rs);
}
