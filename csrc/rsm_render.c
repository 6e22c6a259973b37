/* rsm_render.c: the pipeline. Validate, rasterize the camera view, make the render plan (what
 * each light and the world get and why), render the planned shadow maps and RSMs, build the
 * ray tracer, add the world's light (rsm_world.c) and the emitters', carry the bounces on
 * points over the scene (the lamps' after the first, every one of the world's and the
 * emitters'), gather on the coarse grid, add the indirect light per pixel, then shade each
 * pixel's fragments (its camera samples grouped by triangle, shadows tested per sample) and
 * resolve the pixels (box filter). Each stage is a parallel loop whose tasks own their output
 * rows. */
#include <float.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "rsm_pipeline.h"
#include "rsm_albedo_cache.h"
#include "rsm_coverage.h"
#include "rsm_plan.h"
#include "rsm_texture.h"
#include "rsm_validate.h"

/* rsm_bounds_add of the n points (xs, ys, zs), in order. */
static inline void bounds_add_points(rsm_bounds *b, int n, const float *xs, const float *ys,
                                     const float *zs)
{
    int k = 0;
    if (b->empty && n > 0) {
        b->lo = b->hi = v3_make(xs[0], ys[0], zs[0]);
        b->empty = 0;
        k = 1;
    }
    v3 lo = b->lo, hi = b->hi;
    for (; k < n; k++) {
        lo = v3_make(minf(lo.x, xs[k]), minf(lo.y, ys[k]), minf(lo.z, zs[k]));
        hi = v3_make(maxf(hi.x, xs[k]), maxf(hi.y, ys[k]), maxf(hi.z, zs[k]));
    }
    b->lo = lo;
    b->hi = hi;
}

/* The bounds of row y's camera samples' positions. A pixel inside one triangle (most) has its
   positions made in one loop over its samples, with that triangle's corners loaded once:
   rsm_corners_point's arithmetic per coordinate, vectorized across the samples. */
RSM_AVX2_CLONES
static rsm_status visible_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    render_state *rs = (render_state *)user;
    rsm_bounds b;
    memset(&b, 0, sizeof b);
    b.empty = 1;
    const int W = rs->cam.width, spp = rs->cam.spp;
    float xs[RSM_MAX_AA], ys[RSM_MAX_AA], zs[RSM_MAX_AA];
    for (int x = 0; x < W; x++) {
        const int64_t e0 = ((int64_t)y * W + x) * spp;
        const int32_t *tri = rs->vb.tri + e0;
        const float *b1 = rs->vb.b1 + e0, *b2 = rs->vb.b2 + e0;
        int same = 1;
        for (int k = 1; k < spp; k++) same &= tri[k] == tri[0];
        if (same && tri[0] >= 0 && spp == 16) { /* the default anti-aliasing: 16, unrolled */
            const rsm_corners c = rsm_triangle_corners(rs->scene, tri[0]);
            for (int k = 0; k < 16; k++) {
                const float w0 = 1.0f - b1[k] - b2[k];
                xs[k] = c.p0.x * w0 + (c.p1.x * b1[k] + c.p2.x * b2[k]);
                ys[k] = c.p0.y * w0 + (c.p1.y * b1[k] + c.p2.y * b2[k]);
                zs[k] = c.p0.z * w0 + (c.p1.z * b1[k] + c.p2.z * b2[k]);
            }
            bounds_add_points(&b, 16, xs, ys, zs);
            continue;
        }
        int32_t last = -1;
        rsm_corners c = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
        for (int k = 0; k < spp; k++) {
            if (tri[k] < 0) continue;
            if (tri[k] != last) {
                c = rsm_triangle_corners(rs->scene, tri[k]);
                last = tri[k];
            }
            rsm_bounds_add(&b, rsm_corners_point(&c, b1[k], b2[k]));
        }
    }
    rs->row_bounds[y] = b;
    return RSM_OK;
}

static void camera_view(const rsm_scene *sc, const rsm_settings *set, rsm_view *v)
{
    const float *m = sc->camera.to_world;
    v3 X = v3_make(m[0], m[4], m[8]), Y = v3_make(m[1], m[5], m[9]), Z = v3_make(m[2], m[6], m[10]);
    memset(v, 0, sizeof *v);
    /* Orthonormalise: a camera's matrix may carry scale (Blender ignores it for the view). */
    v->frame.z = v3_normalize_or(Z, v3_make(0, 0, 1));
    v->frame.x = v3_normalize_or(v3_sub(X, v3_mul(v->frame.z, v3_dot(X, v->frame.z))),
                                 frame_looking(v3_make(0, 0, 0), v3_neg(v->frame.z), Y).x);
    v->frame.y = v3_cross(v->frame.z, v->frame.x);
    if (v3_dot(v->frame.y, Y) < 0.0f) v->frame.y = v3_neg(v->frame.y);
    v->frame.origin = v3_make(m[3], m[7], m[11]);
    v->ortho = sc->camera.ortho;
    v->l = sc->camera.plane[0];
    v->r = sc->camera.plane[1];
    v->b = sc->camera.plane[2];
    v->t = sc->camera.plane[3];
    v->znear = sc->camera.clip_start;
    v->zfar = sc->camera.clip_end;
    v->width = set->width;
    v->height = set->height;
    v->spp = set->aa_samples;
    v->seed = (uint32_t)set->seed;
    v->skip_flags = RSM_MAT_CAMERA_HIDDEN;
}

static void add3(float *dst, v3 a) { dst[0] += a.x; dst[1] += a.y; dst[2] += a.z; }

/* A holdout surface is a hole in the image: no colour, no alpha, nothing in any pass. */
static int is_holdout(const rsm_scene *sc, int32_t tri)
{
    return sc->mat_flags && (sc->mat_flags[sc->tri_material[tri]] & RSM_MAT_HOLDOUT);
}

/* The unit direction from a surface point toward the camera (what a lobe's V is). */
static v3 toward_camera(const rsm_view *cam, v3 p)
{
    return cam->ortho ? cam->frame.z : v3_normalize_or(v3_sub(cam->frame.origin, p), cam->frame.z);
}

/* What the diffuse of the surface s seen by the camera makes of light arriving from every
   direction alike (rsm_lobe_diffuse_view; 1 for Lambert's). */
static float camera_lobe_albedo(const render_state *rs, const rsm_surface *s)
{
    if (!rs->lobes) return 1.0f;
    return rsm_lobe_diffuse_view(&rs->lobes[s->material], v3_dot(s->n, toward_camera(&rs->cam, s->p)));
}

/* rsm_pixel_fragments for spp samples a pixel (the camera's; a constant where the caller can,
   so that the loops over a pixel's samples have a known length). */
static inline __attribute__((always_inline)) int pixel_fragments_of(const render_state *rs,
                                                                    int64_t e0, fragment *f,
                                                                    int16_t *of, const int spp)
{
    const int32_t *tri = rs->vb.tri + e0;
    const float *b1s = rs->vb.b1 + e0, *b2s = rs->vb.b2 + e0;
    /* Most pixels lie inside one triangle: their sums are plain loops (vectorized). */
    int same = 1;
    for (int k = 1; k < spp; k++) same &= tri[k] == tri[0];
    if (same && tri[0] >= 0 && !is_holdout(rs->scene, tri[0])) {
        float b1 = 0.0f, b2 = 0.0f;
        for (int k = 0; k < spp; k++) {
            b1 += b1s[k];
            b2 += b2s[k];
        }
        for (int k = 0; k < spp; k++) of[k] = 0;
        const float inv = 1.0f / (float)spp;
        f[0].tri = tri[0];
        f[0].n = spp;
        f[0].first = 0;
        f[0].b1 = b1 * inv;
        f[0].b2 = b2 * inv;
        return 1;
    }
    int n = 0;
    /* A sample on the triangle of the one before it joins what that one joined (a fragment,
       or the holdout): the test and the search are made once per run of samples. */
    int32_t last_tri = -1;
    int last_of = SAMPLE_BACKGROUND;
    for (int k = 0; k < spp; k++) {
        const int32_t t = tri[k];
        if (t < 0) { of[k] = SAMPLE_BACKGROUND; continue; }
        if (t != last_tri) {
            last_tri = t;
            if (is_holdout(rs->scene, t)) {
                last_of = SAMPLE_HOLDOUT;
            } else {
                int i = 0;
                while (i < n && f[i].tri != t) i++;
                if (i == n) {
                    f[n].tri = t;
                    f[n].n = 0;
                    f[n].first = k;
                    f[n].b1 = f[n].b2 = 0.0f;
                    n++;
                }
                last_of = i;
            }
        }
        of[k] = (int16_t)last_of;
        if (last_of < 0) continue; /* the holdout */
        f[last_of].n++;
        f[last_of].b1 += b1s[k];
        f[last_of].b2 += b2s[k];
    }
    for (int i = 0; i < n; i++) {
        const float inv = 1.0f / (float)f[i].n;
        f[i].b1 *= inv;
        f[i].b2 *= inv;
    }
    return n;
}

int rsm_pixel_fragments(const render_state *rs, int64_t e0, fragment *f, int16_t *of)
{
    /* The default anti-aliasing's count as a constant: its loops unrolled. */
    if (rs->cam.spp == 16) return pixel_fragments_of(rs, e0, f, of, 16);
    return pixel_fragments_of(rs, e0, f, of, rs->cam.spp);
}

/* Sum over the samples of fragment i of their albedo: per sample where the material has a
   texture, vertex colours or a program (from the albedo stage's sums where it keeps them:
   rsm_albedo_cache.h), else the material's albedo times their number. */
static v3 fragment_albedo_sum(const render_state *rs, const fragment *f, int i, const int16_t *of,
                              int64_t e0)
{
    const rsm_scene *sc = rs->scene;
    const size_t m = (size_t)sc->tri_material[f[i].tri];
    if (!rsm_material_has_varying_albedo(sc, m))
        return v3_mul(v3_load(sc->mat_albedo + 3 * m), (float)f[i].n);
    if (rs->albedo_sum)
        return v3_load(rs->albedo_sum + 3 * ((size_t)rs->albedo_first[e0 / rs->cam.spp] + (size_t)i));
    return rsm_fragment_albedo_eval(rs, f, i, of, e0);
}

/* A light that the render evaluates per camera surface as irradiance E (W/m^2) and hands the
   pixels as rho a(V) E / pi (a(V), the lobe's response to light from every direction alike,
   rsm_bsdf.h): the RSMs' bounce, and the world's light. Each is read from a coarse
   grid where the surfaces agree, and evaluated in full (`full`) where they do not. */
typedef struct irradiance_pass {
    render_state *rs;
    const rsm_coarse *grid;     /* NULL: every surface in full */
    int min_agree;              /* nodes that must agree with a surface to read it from the grid */
    rsm_lazy_grid *fine;        /* NULL, or the finer grid read where `grid` is not */
    uint32_t fine_purpose;      /* of the hash of fine's nodes */
    rsm_pass_fn full;
    uint32_t purpose;           /* of the pixel hash for `full` */
    float *plane;               /* 3 per pixel: the mean of rho E / pi over its samples */
    int add;                    /* 1: the mean is added to what plane holds */
    int64_t *row_evals, *row_interp, *row_surface, *row_rays; /* per camera row */
} irradiance_pass;

static v3 bounce_full(const render_state *rs, const rsm_surface *s, int32_t tri, uint32_t hash,
                      int thread, int64_t *evals, int64_t *rays)
{
    (void)tri;
    return rsm_gather(rs->rsm_list, rs->n_rsm, &rs->gather, s->p, s->n, hash,
                      rs->scratch ? &rs->scratch[thread] : NULL, evals, rays, NULL);
}

static v3 further_full(const render_state *rs, const rsm_surface *s, int32_t tri, uint32_t hash,
                       int thread, int64_t *evals, int64_t *rays)
{
    (void)tri;
    return rsm_gather(NULL, 0, &rs->further, s->p, s->n, hash,
                      rs->scratch ? &rs->scratch[thread] : NULL, evals, rays, NULL);
}


/* Pass 0 of the bounce points (rsm_bounces.h): the world's light (its sky and its sun) and the
   emitters', shadowed, at a point on either side of a surface (whose normal is its geometric
   one); the hashes are the points', apart from the pixels'. */
static v3 seed_irradiance(const void *user, v3 p, v3 n, int32_t tri, uint32_t hash, int64_t *rays)
{
    const render_state *rs = (const render_state *)user;
    v3 E = v3_make(0, 0, 0);
    if (rs->seed_world)
        E = v3_add(rsm_world_irradiance(&rs->world_light, p, n, n, hash, rays),
                   rsm_world_sun_irradiance(&rs->world_light, p, n, n, hash, rays));
    if (rs->seed_emitters)
        E = v3_add(E, rsm_emitters_irradiance(&rs->emitters, p, n, n, tri, hash, rays));
    if (rs->seed_many)
        E = v3_add(E, rsm_many_irradiance(&rs->many, p, n, n, hash, RSM_MANY_SEED_SAMPLES, 1, rays));
    return E;
}

/* A node of a pass's fine grid (rsm_node_fn, user: the pass): the pass's light at the surface
   of pixel (x, y)'s first camera sample, evaluated in full, as a coarse grid's node takes it. */
static int fine_node(void *user, int x, int y, int thread, v3 *p, v3 *n, v3 *E, int64_t *evals,
                     int64_t *rays)
{
    const irradiance_pass *pass = (const irradiance_pass *)user;
    const render_state *rs = pass->rs;
    const int64_t e = ((int64_t)y * rs->cam.width + x) * rs->cam.spp;
    const int32_t tri = rs->vb.tri[e];
    if (tri < 0) return 0;
    const rsm_surface s = rsm_surface_at(rs->scene, &rs->cam, tri, rs->vb.b1[e], rs->vb.b2[e]);
    *p = s.p;
    *n = s.n;
    *E = pass->full(rs, &s, tri, rsm_pixel_hash((uint32_t)rs->set->seed, x, y, 0, pass->fine_purpose),
                    thread, evals, rays);
    return 1;
}

/* The passes one sweep over the pixels makes (at most two: the maps' bounce and the further
   bounces'), in order: a pixel's fragments, their surfaces, albedo and lobe are made once for
   all of them, and each pass adds its light to its plane after those before it. */
enum { MAX_SWEEP_PASSES = 2 };
typedef struct irradiance_sweep {
    const irradiance_pass *pass[MAX_SWEEP_PASSES];
    int n;
} irradiance_sweep;

/* One row of a sweep's irradiance passes: per pixel and pass, the mean over its camera samples
   of rho a E / pi, interpolated from the pass's grid where the surfaces agree, else from its
   fine grid (the further bounces' have one) where as many of its nodes do, and evaluated in
   full where none does. The fine grid is for dense geometry (the 250k-triangle hall's fluted
   columns): there normals turn by more than the test allows from one coarse node to the next,
   and each pixel would be evaluated in full; nodes FINE_STEP pixels apart, evaluated only where
   read, continue those surfaces (along a column's facets) and stand for the pixels between
   them. The maps' bounce has none: fine nodes of its sampled light, unfiltered and untested
   for contrast, took the test rooms' bounce (the sun room's) farther from Cycles than the
   pixels' own gathers. Each fragment's irradiance is looked up once per pass; a fragment that
   continues the surface of an earlier one (normals within ~11 degrees, on its plane within a
   pixel) shares its irradiance: it varies over far more than a pixel, and the anti-aliasing
   samples are there for edges, not for this light. */
static rsm_status irradiance_row_task(void *user, int64_t y, int thread)
{
    const irradiance_sweep *sweep = (const irradiance_sweep *)user;
    render_state *rs = sweep->pass[0]->rs;
    const rsm_scene *sc = rs->scene;
    const rsm_view *cam = &rs->cam;
    const int W = cam->width, spp = cam->spp, n_pass = sweep->n;
    const float scale = RSM_INV_PI / (float)spp;
    int64_t evals[MAX_SWEEP_PASSES] = {0}, interp[MAX_SWEEP_PASSES] = {0};
    int64_t rays[MAX_SWEEP_PASSES] = {0}, surfaces = 0;
    fragment frag[RSM_MAX_AA];
    int16_t of[RSM_MAX_AA];
    v3 rep_p[MAX_SWEEP_PASSES][RSM_MAX_AA], rep_n[MAX_SWEEP_PASSES][RSM_MAX_AA];
    v3 rep_E[MAX_SWEEP_PASSES][RSM_MAX_AA];
    int rep_interp[MAX_SWEEP_PASSES][RSM_MAX_AA];
    for (int x = 0; x < W; x++) {
        if (rsm_poll(rs->ctx, thread)) return RSM_ERR_CANCELLED;
        const int64_t e0 = ((int64_t)y * W + x) * spp;
        const int n_frag = rsm_pixel_fragments(rs, e0, frag, of);
        float sum[MAX_SWEEP_PASSES][3] = {{0, 0, 0}, {0, 0, 0}};
        int n_rep[MAX_SWEEP_PASSES] = {0, 0};
        for (int i = 0; i < n_frag; i++) {
            const fragment *f = &frag[i];
            surfaces += f->n;
            const rsm_surface s = rsm_surface_at(sc, cam, f->tri, f->b1, f->b2);
            const float depth = rsm_view_depth(cam, s.p);
            const float tol = rsm_pixel_world(cam, depth);
            const v3 rho = fragment_albedo_sum(rs, frag, i, of, e0);
            const float lobe = camera_lobe_albedo(rs, &s);
            /* Where the fragment's mean position lies in the image (inside the pixel), made
               when a pass first needs it. */
            int projected = 0;
            float px = 0.0f, py = 0.0f;
            for (int q = 0; q < n_pass; q++) {
                const irradiance_pass *pass = sweep->pass[q];
                v3 E;
                int r = 0;
                while (r < n_rep[q] &&
                       !rsm_surfaces_agree(rep_p[q][r], rep_n[q][r], s.p, s.n, 0.98f, tol))
                    r++;
                if (r < n_rep[q]) {
                    E = rep_E[q][r];
                    interp[q] += rep_interp[q][r] * f->n;
                } else {
                    int interpolated = 0;
                    if (!projected) {
                        float d;
                        if (!rsm_view_project(cam, s.p, &px, &py, &d)) {
                            px = (float)x + 0.5f;
                            py = (float)y + 0.5f;
                        }
                        projected = 1;
                    }
                    if (pass->grid && rsm_coarse_lookup(pass->grid, cam, px, py, s.p, s.n, depth,
                                                        pass->min_agree, &E)) {
                        interpolated = 1;
                    } else if (pass->fine &&
                               rsm_lazy_lookup(pass->fine, cam, px, py, s.p, s.n, depth,
                                               pass->min_agree, fine_node, (void *)pass, thread,
                                               &evals[q], &rays[q], &E)) {
                        interpolated = 1;
                    } else {
                        E = pass->full(rs, &s, f->tri,
                                       rsm_pixel_hash((uint32_t)rs->set->seed, x, (int)y, f->first,
                                                      pass->purpose),
                                       thread, &evals[q], &rays[q]);
                    }
                    interp[q] += interpolated * f->n;
                    rep_interp[q][n_rep[q]] = interpolated;
                    rep_p[q][n_rep[q]] = s.p;
                    rep_n[q][n_rep[q]] = s.n;
                    rep_E[q][n_rep[q]] = E;
                    n_rep[q]++;
                }
                const v3 rho_E = v3_hadamard(rho, E);
                add3(sum[q], lobe == 1.0f ? rho_E : v3_mul(rho_E, lobe));
            }
        }
        for (int q = 0; q < n_pass; q++) {
            float *dst = sweep->pass[q]->plane + 3 * ((size_t)y * W + x);
            if (sweep->pass[q]->add)
                for (int c = 0; c < 3; c++) dst[c] += sum[q][c] * scale;
            else
                for (int c = 0; c < 3; c++) dst[c] = sum[q][c] * scale;
        }
    }
    for (int q = 0; q < n_pass; q++) {
        const irradiance_pass *pass = sweep->pass[q];
        pass->row_evals[y] = evals[q];
        pass->row_rays[y] = rays[q];
        pass->row_interp[y] = interp[q];
        pass->row_surface[y] = surfaces;
    }
    return RSM_OK;
}

/* What the camera sees of a world map through the centre of pixel (x, y): its background
   multiplier times the map (one direction per pixel: the map is smooth across a pixel). */
static v3 pixel_background(const render_state *rs, int x, int y)
{
    const rsm_view *cam = &rs->cam;
    v3 dir;
    if (cam->ortho) {
        dir = v3_neg(cam->frame.z);
    } else {
        const float lx = cam->l + (cam->r - cam->l) * ((float)x + 0.5f) / (float)cam->width;
        const float ly = cam->b + (cam->t - cam->b) * ((float)y + 0.5f) / (float)cam->height;
        dir = v3_normalize_or(v3_add(v3_add(v3_mul(cam->frame.x, lx), v3_mul(cam->frame.y, ly)),
                                     v3_neg(cam->frame.z)),
                              v3_neg(cam->frame.z));
    }
    return v3_hadamard(v3_load(rs->scene->background), rsm_world_map_at(rs->scene, dir));
}

/* A highlight narrower than the camera samples' spacing is integrated over the pixel on a
   denser grid: G x G points, G from the lobe's width (alpha, in normal angle) against how
   much the normal turns across a pixel (the triangle's corner normals' largest difference
   over its size on screen), so that about 20 points fall across one alpha of it (measured on
   a roughness-0.2 metal sphere 70 pixels wide: the 16 camera samples alone leave 31 % relative
   RMSE against Cycles, 256 leave 3 %, the grid at 16 samples 2 %). Each point belongs to the fragment whose triangle holds it
   (or, between the fragments' triangles, comes nearest to holding it: a triangle no sample hit
   is continued by its neighbours' normals), and the pixel's covered samples are shared among
   the fragments by their points: a highlight across a triangle's edge is split by area, and a
   fragment that owns no point adds no specular (its area went to the owners). */
enum { DENSE_MAX = 16 };

typedef struct dense_tri {
    float px[3], py[3], w[3], area; /* its corners on screen, perspective weights, signed area */
    int ok;                         /* it projects (all corners before the camera) */
} dense_tri;

static void dense_project(const render_state *rs, int32_t tri, dense_tri *t)
{
    const rsm_scene *sc = rs->scene;
    const uint32_t *vi = sc->triangles + 3 * (size_t)tri;
    t->ok = 0;
    for (int i = 0; i < 3; i++) {
        float d;
        if (!rsm_view_project(&rs->cam, v3_load(sc->positions + 3 * (size_t)vi[i]), &t->px[i],
                              &t->py[i], &d) || !(d > 0.0f))
            return;
        t->w[i] = rs->cam.ortho ? 1.0f : 1.0f / d;
    }
    t->area = (t->px[1] - t->px[0]) * (t->py[2] - t->py[0]) - (t->px[2] - t->px[0]) * (t->py[1] - t->py[0]);
    t->ok = fabsf(t->area) > 1e-12f;
}

/* Screen-space barycentric weights of (qx, qy); returns the least of them (>= 0: inside). */
static float dense_weights(const dense_tri *t, float qx, float qy, float l[3])
{
    l[1] = ((qx - t->px[0]) * (t->py[2] - t->py[0]) - (t->px[2] - t->px[0]) * (qy - t->py[0])) / t->area;
    l[2] = ((t->px[1] - t->px[0]) * (qy - t->py[0]) - (qx - t->px[0]) * (t->py[1] - t->py[0])) / t->area;
    l[0] = 1.0f - l[1] - l[2];
    return fminf(l[0], fminf(l[1], l[2]));
}

/* G for a fragment of a specular lobe on triangle tri (0: its samples suffice). */
static int dense_size(const render_state *rs, const rsm_lobe *lobe, int32_t tri, const dense_tri *t)
{
    if (!t->ok) return 0;
    const rsm_surface c0 = rsm_surface_at(rs->scene, &rs->cam, tri, 0.0f, 0.0f);
    const rsm_surface c1 = rsm_surface_at(rs->scene, &rs->cam, tri, 1.0f, 0.0f);
    const rsm_surface c2 = rsm_surface_at(rs->scene, &rs->cam, tri, 0.0f, 1.0f);
    const float turn = fmaxf(v3_len(v3_sub(c0.n, c1.n)),
                             fmaxf(v3_len(v3_sub(c1.n, c2.n)), v3_len(v3_sub(c2.n, c0.n))));
    const float gf = ceilf(20.0f * turn / sqrtf(fabsf(t->area)) / sqrtf(lobe->alpha2));
    if (!(gf > 4.0f)) return 0;
    return gf >= (float)DENSE_MAX ? DENSE_MAX : (int)gf;
}

static v3 dense_point(int x, int y, int g, int q)
{
    return v3_make((float)x + ((float)(q % g) + 0.5f) / (float)g,
                   (float)y + ((float)(q / g) + 0.5f) / (float)g, 0.0f);
}

/* The fragments' shares of pixel (x, y) measured finer (rsm_coverage.h), its candidate
   triangles those of its camera samples and its eight neighbours'. */
static void edge_coverage(const render_state *rs, int x, int y, const fragment *frag, int n_frag,
                          float *weight, float *rest_weight)
{
    const rsm_scene *sc = rs->scene;
    const int W = rs->cam.width, H = rs->cam.height, spp = rs->cam.spp;
    int32_t tri[RSM_COVERAGE_MAX];
    int of[RSM_COVERAGE_MAX], count[RSM_MAX_AA], n_tri = 0;
    for (int i = 0; i < n_frag; i++) {
        tri[n_tri] = frag[i].tri;
        of[n_tri++] = i;
        count[i] = frag[i].n;
    }
    for (int dy = -1; dy <= 1; dy++)
        for (int dx = -1; dx <= 1; dx++) {
            const int px = x + dx, py = y + dy;
            if ((dx == 0 && dy == 0) || px < 0 || py < 0 || px >= W || py >= H) continue;
            const int32_t *t = rs->vb.tri + ((int64_t)py * W + px) * spp;
            for (int k = 0; k < spp && n_tri < RSM_COVERAGE_MAX; k++) {
                if (t[k] < 0 || is_holdout(sc, t[k])) continue;
                int seen = 0;
                for (int j = 0; j < n_tri && !seen; j++) seen = tri[j] == t[k];
                if (seen) continue;
                /* Counted for the pixel's fragment of the same material, if it has one. */
                int to = -1;
                for (int i = 0; i < n_frag && to < 0; i++)
                    if (sc->tri_material[frag[i].tri] == sc->tri_material[t[k]]) to = i;
                tri[n_tri] = t[k];
                of[n_tri++] = to;
            }
        }
    rsm_pixel_coverage(sc, &rs->cam, x, y, tri, of, n_tri, count, n_frag, spp, weight, rest_weight);
}

/* Direct light and emission of one row, and every output plane (the indirect light of each
   pixel comes from indirect_row_task, or is zero when nothing is gathered). Per fragment the
   unshadowed irradiance of each light part is computed once; the shadow test is made for each
   of its samples, from the sample's own point toward the light, so that a shadow's edge is
   anti-aliased as the silhouettes are. */
static rsm_status shade_row_task(void *user, int64_t y, int thread)
{
    render_state *rs = (render_state *)user;
    const rsm_scene *sc = rs->scene;
    const rsm_view *cam = &rs->cam;
    rsm_output *out = rs->out;
    const int W = cam->width, spp = cam->spp;
    const float inv_spp = 1.0f / (float)spp;
    const v3 background = v3_load(sc->background);
    fragment frag[RSM_MAX_AA];
    int16_t of[RSM_MAX_AA];
    /* Of each sample of a fragment: irradiance (shadows included), position, and for the
       light being shadow-tested its hash and visibility. */
    v3 E_sample[RSM_MAX_AA], p_sample[RSM_MAX_AA];
    v3 S_sample[RSM_MAX_AA], Es_sample[RSM_MAX_AA], n_sample[RSM_MAX_AA], V_sample[RSM_MAX_AA];
    v3 n_dense_pt[DENSE_MAX * DENSE_MAX], V_dense_pt[DENSE_MAX * DENSE_MAX], P_dense_pt[DENSE_MAX * DENSE_MAX];
    int16_t dense_owner[DENSE_MAX * DENSE_MAX];
    dense_tri dtri[RSM_MAX_AA];
    float vis[RSM_MAX_AA];
    uint32_t h_sample[RSM_MAX_AA];

    for (int x = 0; x < W; x++) {
        if (rsm_poll(rs->ctx, thread)) return RSM_ERR_CANCELLED;
        const int64_t e0 = ((int64_t)y * W + x) * spp;
        const int n_frag = rsm_pixel_fragments(rs, e0, frag, of);
        /* Each fragment's weight in camera samples, and the rest's (the background's): their
           counts, or at an emitter's edge their shares of the pixel measured finer. */
        float weight[RSM_MAX_AA], rest_weight = (float)spp, rest_scale = 1.0f;
        for (int i = 0; i < n_frag; i++) {
            weight[i] = (float)frag[i].n;
            rest_weight -= weight[i];
        }
        if (rs->edge_classes && rsm_coverage_at_edge(rs->edge_classes, W, cam->height, x, (int)y)) {
            const float rest_count = rest_weight;
            edge_coverage(rs, x, (int)y, frag, n_frag, weight, &rest_weight);
            rest_scale = rest_count > 0.0f ? rest_weight / rest_count : 0.0f;
        }
        float combined[4] = {0, 0, 0, 0}, direct[3] = {0, 0, 0};
        float emission[3] = {0, 0, 0}, albedo_sum[3] = {0, 0, 0}, normal[3] = {0, 0, 0};
        float glossy[3] = {0, 0, 0}, glossy_color[3] = {0, 0, 0};
        if (!rs->set->film_transparent) {
            v3 seen = background;
            if (sc->world_map && rs->has_background)
                for (int k = 0; k < spp; k++)
                    if (of[k] == SAMPLE_BACKGROUND) {
                        seen = pixel_background(rs, x, (int)y);
                        break;
                    }
            for (int k = 0; k < spp; k++) {
                if (of[k] != SAMPLE_BACKGROUND) continue;
                if (rs->has_background) add3(combined, v3_mul(seen, rest_scale));
                combined[3] += rest_scale;
            }
        }
        /* Z as Cycles writes it: the depth of the pixel's first camera sample (a jittered
           point in the pixel), never a blend of two surfaces at an edge. */
        float depth = FLT_MAX;
        if (of[0] >= 0)
            depth = rsm_view_depth(cam, rsm_surface_position(sc, rs->vb.tri[e0], rs->vb.b1[e0],
                                                             rs->vb.b2[e0]));
        double lit = 0.0, unshadowed = 0.0;
        /* The dense grid of the pixel's specular fragments (dense_size): its size, each
           point's fragment, each fragment's points, and the samples they share. */
        int g_dense = 0, dense_in[RSM_MAX_AA], dense_total = 0, dense_samples = 0;
        if (rs->has_specular) {
            for (int i = 0; i < n_frag; i++) {
                dense_project(rs, frag[i].tri, &dtri[i]);
                const rsm_lobe *lb = &rs->lobes[sc->tri_material[frag[i].tri]];
                if (lb->spec != RSM_SPEC_NONE) {
                    const int gi = dense_size(rs, lb, frag[i].tri, &dtri[i]);
                    if (gi > g_dense) g_dense = gi;
                }
            }
            for (int i = 0; i < n_frag; i++) dense_in[i] = 0;
            for (int q = 0; q < g_dense * g_dense; q++) {
                const v3 pq = dense_point(x, (int)y, g_dense, q);
                int best = -1;
                float best_l = -0.25f; /* farther outside every triangle: no one's */
                for (int i = 0; i < n_frag; i++) {
                    float l[3];
                    if (!dtri[i].ok) continue;
                    const float lm = dense_weights(&dtri[i], pq.x, pq.y, l);
                    if (lm > best_l) best_l = lm, best = i;
                }
                dense_owner[q] = (int16_t)best;
                if (best >= 0) {
                    dense_in[best]++;
                    dense_total++;
                }
            }
            for (int i = 0; i < n_frag; i++) dense_samples += frag[i].n;
        }
        for (int i = 0; i < n_frag; i++) {
            const fragment *f = &frag[i];
            const float n = (float)f->n;
            const rsm_surface s = rsm_surface_at(sc, cam, f->tri, f->b1, f->b2);
            /* The fragment's samples, in order: sample[j] is the pixel's sample index. */
            int sample[RSM_MAX_AA], n_s = 0;
            if (f->n == spp) { /* the whole pixel (most) */
                for (n_s = 0; n_s < spp; n_s++) sample[n_s] = n_s;
            } else {
                for (int k = f->first; k < spp; k++)
                    if (of[k] == i) sample[n_s++] = k;
            }
            const rsm_corners corners = rsm_triangle_corners(sc, f->tri);
            for (int j = 0; j < n_s; j++) {
                E_sample[j] = v3_make(0, 0, 0);
                p_sample[j] = rsm_corners_point(&corners, rs->vb.b1[e0 + sample[j]],
                                                rs->vb.b2[e0 + sample[j]]);
            }
            /* A lobe other than Lambert's weighs each light by what it reflects of it toward
               the camera (rsm_bsdf.h); a specular lobe adds its own, per sample as shadowed
               (at the base colour of the fragment's mean point). The shadow pass's fractions
               stay those of the irradiance. */
            const size_t m = (size_t)s.material;
            const rsm_lobe *lobe = rs->lobes ? &rs->lobes[m] : NULL;
            const int specular = lobe && lobe->spec != RSM_SPEC_NONE;
            const int detail_normal = rsm_material_has_normal_detail(sc, m);
            const v3 V = toward_camera(cam, s.p);
            const float cos_v = v3_dot(s.n, V);
            const v3 base = specular ? rsm_albedo_at(sc, f->tri, f->b1, f->b2) : v3_make(0, 0, 0);
            /* A highlight can be narrower than a pixel: the specular lobe is evaluated at
               each sample's own normal and view direction. */
            if (specular)
                for (int j = 0; j < n_s; j++) {
                    const int k = sample[j];
                    const rsm_surface sk = rsm_surface_at(sc, cam, f->tri, rs->vb.b1[e0 + k],
                                                          rs->vb.b2[e0 + k]);
                    S_sample[j] = v3_make(0, 0, 0);
                    n_sample[j] = sk.n;
                    V_sample[j] = toward_camera(cam, sk.p);
                }
            int n_dense = 0;
            if (specular && g_dense && dense_in[i]) /* this fragment's points of the grid */
                for (int q = 0; q < g_dense * g_dense; q++) {
                    if (dense_owner[q] != i) continue;
                    const v3 pq = dense_point(x, (int)y, g_dense, q);
                    float l[3];
                    dense_weights(&dtri[i], pq.x, pq.y, l);
                    const float *w = dtri[i].w;
                    const float s0 = l[0] * w[0], s1 = l[1] * w[1], s2 = l[2] * w[2];
                    const float sum = s0 + s1 + s2;
                    const rsm_surface sq = rsm_surface_at(sc, cam, f->tri, s1 / sum, s2 / sum);
                    n_dense_pt[n_dense] = sq.n;
                    V_dense_pt[n_dense] = toward_camera(cam, sq.p);
                    P_dense_pt[n_dense] = sq.p;
                    n_dense++;
                }
            for (int d = 0; d < rs->n_direct; d++) { /* the lights the plan shades here */
                const int l = rs->direct_list[d];
                for (int q = 0; q < rs->n_parts[l]; q++) {
                    const int pi = l * RSM_MAX_PARTS + q;
                    const rsm_light *part = &rs->part[pi];
                    v3 wi;
                    float dist;
                    const v3 E_in = rsm_light_irradiance(part, s.p, s.n, &wi, &dist);
                    if (E_in.x == 0.0f && E_in.y == 0.0f && E_in.z == 0.0f) continue;
                    const double lum = (double)E_in.x + E_in.y + E_in.z;
                    v3 E = !lobe ? E_in
                                 : v3_mul(E_in, rsm_lobe_diffuse(lobe, v3_dot(s.n, wi), cos_v,
                                                                 v3_dot(wi, V)));
                    /* A perturbed normal's diffuse light, dimmed near the terminator as
                       Cycles dims it (rsm_surface.h). */
                    if (detail_normal)
                        E = v3_mul(E, rsm_bump_shadowing(sc, f->tri, f->b1, f->b2, s.ng, s.n, wi));
                    if (n_dense) { /* the dense grid's mean, the same at every sample */
                        v3 fsum = v3_make(0, 0, 0);
                        /* A point or spot light's direction from each point (a sun's, an
                           area part's is the fragment's). */
                        const int local = part->type == RSM_LIGHT_POINT || part->type == RSM_LIGHT_SPOT;
                        for (int q = 0; q < n_dense; q++) {
                            const v3 wq = local ? v3_normalize_or(v3_sub(part->pos, P_dense_pt[q]), wi) : wi;
                            fsum = v3_add(fsum, rsm_lobe_specular(lobe, base, n_dense_pt[q], wq, V_dense_pt[q]));
                        }
                        const float share = (float)dense_samples / (float)(dense_total * n_s);
                        const v3 Es = v3_hadamard(E_in, v3_mul(fsum, share));
                        for (int j = 0; j < n_s; j++) Es_sample[j] = Es;
                    } else if (specular && g_dense) { /* its share went to the points' owners */
                        for (int j = 0; j < n_s; j++) Es_sample[j] = v3_make(0, 0, 0);
                    } else if (specular) { /* unshadowed for now; the shadow test's weights follow */
                        for (int j = 0; j < n_s; j++)
                            Es_sample[j] = v3_hadamard(E_in, rsm_lobe_specular(lobe, base, n_sample[j],
                                                                               wi, V_sample[j]));
                    }
                    unshadowed += lum * n;
                    if (rs->shadow[pi].views.n == 0) {
                        for (int j = 0; j < n_s; j++) E_sample[j] = v3_add(E_sample[j], E);
                        if (specular)
                            for (int j = 0; j < n_s; j++) S_sample[j] = v3_add(S_sample[j], Es_sample[j]);
                        lit += lum * n;
                        continue;
                    }
                    if (part->radius > 0.0f) /* a soft shadow's filter is rotated per sample */
                        for (int j = 0; j < n_s; j++)
                            h_sample[j] = rsm_pixel_hash((uint32_t)rs->set->seed, x, (int)y,
                                                         sample[j],
                                                         PURPOSE_SHADOW + 8u * (uint32_t)pi);
                    rsm_shadow_visibility_n(&rs->shadow[pi], part, n_s, p_sample, s.ng, f->tri,
                                            part->radius > 0.0f ? h_sample : NULL, vis);
                    for (int j = 0; j < n_s; j++) {
                        E_sample[j] = v3_add(E_sample[j], v3_mul(E, vis[j]));
                        lit += lum * vis[j];
                    }
                    if (specular)
                        for (int j = 0; j < n_s; j++)
                            S_sample[j] = v3_add(S_sample[j], v3_mul(Es_sample[j], vis[j]));
                }
            }
            v3 L_direct = v3_make(0, 0, 0), rho_sum;
            int uniform = rs->albedo_sum != NULL; /* every sample of it lit alike */
            for (int j = 1; j < n_s && uniform; j++)
                uniform = E_sample[j].x == E_sample[0].x && E_sample[j].y == E_sample[0].y &&
                          E_sample[j].z == E_sample[0].z;
            if (rsm_material_has_varying_albedo(sc, m) && uniform) {
                /* The samples' albedo summed once, by the albedo stage: the sum times the light
                   (the same up to the rounding of the product's order). */
                rho_sum = fragment_albedo_sum(rs, frag, i, of, e0);
                L_direct = v3_hadamard(rho_sum, E_sample[0]);
            } else if (rsm_material_has_varying_albedo(sc, m)) {
                /* A shadow's edge across the fragment: each sample's albedo by its light. */
                rho_sum = v3_make(0, 0, 0);
                for (int j = 0; j < n_s; j++) {
                    const int k = sample[j];
                    const v3 rho = rsm_albedo_at(sc, f->tri, rs->vb.b1[e0 + k], rs->vb.b2[e0 + k]);
                    rho_sum = v3_add(rho_sum, rho);
                    L_direct = v3_add(L_direct, v3_hadamard(rho, E_sample[j]));
                }
            } else {
                rho_sum = v3_mul(v3_load(sc->mat_albedo + 3 * m), n);
                v3 E_sum = v3_make(0, 0, 0);
                for (int j = 0; j < n_s; j++) E_sum = v3_add(E_sum, E_sample[j]);
                L_direct = v3_hadamard(v3_load(sc->mat_albedo + 3 * m), E_sum);
            }
            /* Sums over the fragment's samples, to its weight. */
            const float share = weight[i], scale = share / n;
            L_direct = v3_mul(L_direct, RSM_INV_PI * scale);
            rho_sum = v3_mul(rho_sum, scale);
            const v3 Le = rs->has_emission ? v3_mul(v3_load(sc->mat_emission + 3 * m), share)
                                           : v3_make(0, 0, 0);
            add3(combined, v3_add(L_direct, Le));
            combined[3] += share;
            add3(direct, L_direct);
            add3(emission, Le);
            if (lobe) rho_sum = v3_mul(rho_sum, rsm_lobe_diffuse_color(lobe, cos_v));
            add3(albedo_sum, rho_sum);
            if (specular) {
                v3 L_gloss = v3_make(0, 0, 0);
                for (int j = 0; j < n_s; j++) L_gloss = v3_add(L_gloss, S_sample[j]);
                L_gloss = v3_mul(L_gloss, scale);
                add3(combined, L_gloss);
                add3(glossy, L_gloss);
                add3(glossy_color, v3_mul(rsm_lobe_glossy_color(lobe, base, cos_v), share));
            }
            add3(normal, v3_mul(s.n, share));
        }
        const size_t p = (size_t)y * W + x;
        const float *indirect = rs->indirect ? rs->indirect + 3 * p : NULL;
        /* The world's and the emitters' light, shadowed: direct light. */
        float world_sum[3] = {0, 0, 0};
        const float *world = NULL;
        if (rs->world_direct || rs->emit_direct) {
            for (int c = 0; c < 3; c++)
                world_sum[c] = (rs->world_direct ? rs->world_direct[3 * p + c] : 0.0f) +
                               (rs->world_sun ? rs->world_sun[3 * p + c] : 0.0f) +
                               (rs->emit_direct ? rs->emit_direct[3 * p + c] : 0.0f);
            world = world_sum;
        }
        if (rs->many_direct) { /* the lights by ray (rsm_many_lights.h): direct light too */
            for (int c = 0; c < 3; c++) world_sum[c] += rs->many_direct[3 * p + c];
            world = world_sum;
        }
        if (out->combined) {
            for (int c = 0; c < 4; c++) out->combined[4 * p + c] = combined[c] * inv_spp;
            if (indirect)
                for (int c = 0; c < 3; c++) out->combined[4 * p + c] += indirect[c];
            if (world)
                for (int c = 0; c < 3; c++) out->combined[4 * p + c] += world[c];
        }
        for (int c = 0; c < 3; c++) {
            if (out->direct) out->direct[3 * p + c] = direct[c] * inv_spp + (world ? world[c] : 0.0f);
            if (out->indirect && out->indirect != rs->indirect)
                out->indirect[3 * p + c] = indirect ? indirect[c] : 0.0f;
            if (out->emission) out->emission[3 * p + c] = emission[c] * inv_spp;
            if (out->albedo) out->albedo[3 * p + c] = albedo_sum[c] * inv_spp;
            if (out->normal) out->normal[3 * p + c] = normal[c] * inv_spp;
            if (out->glossy_direct) out->glossy_direct[3 * p + c] = glossy[c] * inv_spp;
            if (out->glossy_color) out->glossy_color[3 * p + c] = glossy_color[c] * inv_spp;
        }
        /* Blender's Z pass holds 1e10 where nothing was hit. */
        if (out->depth) out->depth[p] = depth == FLT_MAX ? 1e10f : depth;
        if (out->shadow) out->shadow[p] = unshadowed > 0.0 ? (float)(lit / unshadowed) : 1.0f;
    }
    return RSM_OK;
}

static void free_state(rsm_ctx *ctx, render_state *rs)
{
    rsm_vbuffer_free(ctx, &rs->vb);
    for (int l = 0; l < rs->n_lights; l++) {
        if (rs->shadow)
            for (int q = 0; q < RSM_MAX_PARTS; q++) rsm_shadow_free(ctx, &rs->shadow[l * RSM_MAX_PARTS + q]);
        if (rs->rsm) rsm_rsm_free(ctx, &rs->rsm[l]);
    }
    rsm_free(ctx, rs->lights);
    rsm_free(ctx, rs->lobes);
    rsm_free(ctx, rs->light_direct);
    rsm_free(ctx, rs->light_shadow);
    rsm_free(ctx, rs->light_rsm);
    rsm_free(ctx, rs->light_bound);
    rsm_bounces_free(ctx, &rs->bounces);
    rsm_free(ctx, rs->n_parts);
    rsm_free(ctx, rs->part);
    rsm_free(ctx, rs->shadow);
    rsm_free(ctx, rs->rsm);
    rsm_free(ctx, (void *)rs->rsm_list);
    rsm_coarse_free(ctx, &rs->coarse);
    rsm_coarse_free(ctx, &rs->further_grid);
    rsm_lazy_grid_free(ctx, &rs->further_fine);
    rsm_free(ctx, rs->further_rows);
    rsm_gather_scratch_free(ctx, rs->scratch);
    rsm_free(ctx, rs->scratch);
    rsm_rays_free(&rs->rays);
    rsm_free(ctx, rs->directions);
    rsm_free(ctx, rs->tri_plane);
    rsm_free(ctx, rs->groups);
    rsm_free(ctx, rs->order);
    rsm_occluders_free(ctx, &rs->occluders);
    rsm_free(ctx, rs->light_hidden);
    rsm_free(ctx, rs->row_bounds);
    rsm_free(ctx, rs->row_evals);
    rsm_free(ctx, rs->row_interp);
    rsm_free(ctx, rs->row_surface);
    rsm_free(ctx, rs->row_rays);
    if (rs->own_indirect) rsm_free(ctx, rs->indirect);
    rsm_coarse_free(ctx, &rs->world_grid);
    rsm_world_free(ctx, &rs->world_light);
    rsm_free(ctx, rs->world_direct);
    rsm_free(ctx, rs->world_sun);
    rsm_emitters_free(ctx, &rs->emitters);
    rsm_free(ctx, rs->emit_direct);
    rsm_free(ctx, rs->emit_rows);
    rsm_free(ctx, rs->edge_classes);
    rsm_free(ctx, rs->world_rows);
    rsm_free(ctx, rs->direct_list);
    rsm_free(ctx, rs->many_index);
    rsm_light_tree_free(ctx, &rs->many.tree);
    rsm_free(ctx, rs->many_direct);
    rsm_free(ctx, rs->many_rows);
    rsm_free(ctx, rs->albedo_first);
    rsm_free(ctx, rs->albedo_sum);
}

rsm_status rsm_pipeline_pass(render_state *rs, const rsm_coarse *grid, int min_agree,
                             rsm_pass_fn full, uint32_t purpose, float **plane, int64_t **rows,
                             int64_t *rays_stat)
{
    const int W = rs->set->width, H = rs->set->height;
    *plane = rsm_alloc(rs->ctx, (size_t)W * H, 3 * sizeof(float));
    if (!*rows) *rows = rsm_alloc(rs->ctx, (size_t)H * 4, sizeof(int64_t));
    if (!*plane || !*rows) return RSM_ERR_NOMEM;
    int64_t *r = *rows;
    memset(r, 0, (size_t)H * 4 * sizeof(int64_t));
    irradiance_pass pass = {rs, grid, min_agree, NULL, 0, full, purpose, *plane, 0,
                            r, r + H, r + 2 * H, r + 3 * H};
    irradiance_sweep sweep = {{&pass, NULL}, 1};
    rsm_status st = rsm_parallel_for(rs->ctx, H, irradiance_row_task, &sweep);
    if (st != RSM_OK) return st;
    if (rays_stat)
        for (int y = 0; y < H; y++) *rays_stat += pass.row_rays[y];
    return RSM_OK;
}

/* The further bounces' grids (rsm_bounces.h); their pass (the points' light, added to the
   indirect plane) is made in indirect_stage's sweep, after the maps' bounce. It is a pass of
   its own, apart from the maps' bounce, because it is smoother: a thousand
   points over the whole scene, each a surface's worth of light, where a map's texels carry the
   sharp edges of a light's pool. So its grid is coarser, and a pixel reads it where one of its
   nodes continues its surface (the maps' bounce needs three): every pixel then costs a lookup
   but the grid's nodes and the few pixels no node agrees with, and not the points' sum that
   the maps' gather would add at each pixel it gathers in full (the corners, the silhouettes).
   Its nodes carry no sampling noise (the points are summed), so the grid has no filter.
   Where no node agrees with a pixel, the pixel reads a fine grid of its own
   (irradiance_row_task). */
static rsm_status further_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const rsm_settings *set = rs->set;
    rs->further = rs->gather;
    rs->further.points = &rs->bounces.points;
    if (rs->grid_step > 1) {
        /* The points' light changes over their spacing, sqrt(area each), at the fastest (their
           squares' exact near field): nodes at most half that apart, as the camera sees the
           middle of what it sees, and never closer than the maps' grid's. */
        const float spacing = sqrtf(RSM_PI * rs->bounces.points.r2);
        const v3 mid = v3_mul(v3_add(rs->visible.lo, rs->visible.hi), 0.5f);
        const float depth = rsm_view_depth(&rs->cam, mid);
        const float most = (float)(FURTHER_STEP_SCALE * rs->grid_step);
        const float fit = fminf(0.5f * spacing / rsm_pixel_world(&rs->cam, depth), most);
        const int step = fit >= (float)rs->grid_step ? (int)fit : rs->grid_step; /* NaN too */
        rsm_camera_surfaces cs = {rs->scene, &rs->cam, &rs->vb};
        rsm_status st = rsm_coarse_build(ctx, &cs, NULL, 0, &rs->further, step,
                                         (uint32_t)set->seed, rs->scratch, &rs->further_grid);
        if (st != RSM_OK) return st;
        /* No contrast test either: that is for the maps' sampled light (rsm_coarse_lookup). */
        rsm_free(ctx, rs->further_grid.var);
        rs->further_grid.var = NULL;
        if (step > FINE_STEP) {
            st = rsm_lazy_grid_alloc(ctx, set->width, set->height, FINE_STEP,
                                     &rs->further_fine);
            if (st != RSM_OK) return st;
        }
    }
    return RSM_OK;
}

/* Checks the scene and the settings, and that the render fits in memory: every light's faces
   (a point light has six; an area light five for its RSM and five for each part's shadow map;
   a spot one or, wider than 120 degrees, up to six) at the largest RSM any light asks for
   with its own map_size. */
static rsm_status check_inputs(const rsm_scene *scene, const rsm_settings *set, char *error)
{
    rsm_status st = rsm_validate_scene(scene, error);
    if (st != RSM_OK) return st;
    rsm_settings sized = *set;
    size_t faces = 0;
    /* With many lights, at most RSM_MANY_MAPPED besides the suns keep maps (rsm_many_lights.h):
       those with the most faces are counted, and the rest by their records alone. */
    const int many = scene->n_lights > RSM_MANY_MIN && !set->force_all;
    size_t most[RSM_MANY_MAPPED] = {0};
    for (size_t l = 0; l < scene->n_lights; l++) {
        rsm_light L;
        rsm_light_load(scene->lights + (size_t)RSM_LIGHT_STRIDE * l, &L);
        if (L.map_size > sized.map_size) sized.map_size = L.map_size;
        size_t f = (size_t)rsm_light_max_faces(&L) * (L.type == RSM_LIGHT_AREA ? 1 + RSM_MAX_PARTS : 1);
        if (!many || L.type == RSM_LIGHT_SUN) {
            faces += f;
            continue;
        }
        for (int k = 0; k < RSM_MANY_MAPPED; k++) /* keeps the largest, in descending order */
            if (f > most[k]) {
                const size_t t = most[k];
                most[k] = f;
                f = t;
            }
    }
    for (int k = 0; k < RSM_MANY_MAPPED; k++) faces += most[k];
    /* A world map's texels count twice: the map, and its sampling distribution beside it. */
    const size_t world_texels =
        scene->world_map ? 2 * (size_t)scene->world_map_width * (size_t)scene->world_map_height : 0;
    /* The materials' lobes (rsm_bsdf.h), counted as the 12-byte texels they would fill. */
    const size_t lobe_texels =
        scene->mat_bsdf ? (scene->n_materials * sizeof(rsm_lobe) + 11) / 12 : 0;
    /* Each light's records (rsm_many_lights_memory), likewise. */
    const size_t light_texels = (size_t)(rsm_many_lights_memory(scene->n_lights) / 12.0) + 1;
    /* The albedo stage's sums (rsm_albedo_cache.h), where any material's albedo varies. */
    const size_t albedo_texels =
        set->albedo_cache && rsm_scene_has_varying_albedo(scene)
            ? (size_t)(rsm_albedo_cache_memory(set->width, set->height, set->aa_samples) / 12.0) + 1
            : 0;
    return rsm_validate_settings(&sized, scene->n_vertices, scene->n_triangles,
                                 scene->n_texels + world_texels + lobe_texels + light_texels + albedo_texels,
                                 faces, error);
}

/* The state's per-row counters and per-light arrays. */
static rsm_status state_alloc(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const size_t H = (size_t)rs->set->height, n = (size_t)rs->n_lights;
    rs->row_bounds = rsm_alloc(ctx, H, sizeof(rsm_bounds));
    rs->row_evals = rsm_calloc(ctx, H, sizeof(int64_t));
    rs->row_interp = rsm_calloc(ctx, H, sizeof(int64_t));
    rs->row_surface = rsm_calloc(ctx, H, sizeof(int64_t));
    rs->row_rays = rsm_calloc(ctx, H, sizeof(int64_t));
    rs->lights = rsm_calloc(ctx, n, sizeof(rsm_light));
    rs->light_direct = rsm_calloc(ctx, n, sizeof(int));
    rs->light_shadow = rsm_calloc(ctx, n, sizeof(int));
    rs->light_rsm = rsm_calloc(ctx, n, sizeof(int));
    rs->light_bound = rsm_calloc(ctx, n, sizeof(double));
    rs->n_parts = rsm_calloc(ctx, n, sizeof(int));
    rs->part = rsm_calloc(ctx, n * RSM_MAX_PARTS, sizeof(rsm_light));
    rs->shadow = rsm_calloc(ctx, n * RSM_MAX_PARTS, sizeof(rsm_shadow_map));
    rs->rsm = rsm_calloc(ctx, n, sizeof(rsm_rsm));
    rs->rsm_list = rsm_calloc(ctx, n, sizeof(rsm_rsm *));
    return rs->row_bounds && rs->row_evals && rs->row_interp && rs->row_surface && rs->row_rays &&
                   rs->lights && rs->light_direct && rs->light_shadow && rs->light_rsm &&
                   rs->light_bound && rs->n_parts && rs->part && rs->shadow && rs->rsm && rs->rsm_list
               ? RSM_OK
               : RSM_ERR_NOMEM;
}

/* 1. The camera's visibility buffer, the bounds of what it sees and of the whole scene, and
   what the materials can show: the brightest albedo anywhere (times the most its lobe
   reflects of light from every direction) bounds how much of a bounce any receiver reflects;
   whether any surface emits decides whether emission is added at all. */
static rsm_status camera_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const rsm_scene *scene = rs->scene;
    const rsm_settings *set = rs->set;
    const int H = set->height;
    rsm_status st = rsm_vbuffer_alloc(ctx, &rs->vb, (int64_t)set->width * H * set->aa_samples, 0);
    if (st != RSM_OK) return st;
    int64_t drawn = 0;
    st = rsm_raster_view(ctx, scene, &rs->cam, &rs->vb, &drawn);
    if (st != RSM_OK) return st;
    st = rsm_parallel_for(ctx, H, visible_row_task, rs);
    if (st != RSM_OK) return st;
    rsm_bounds visible, world;
    memset(&visible, 0, sizeof visible);
    memset(&world, 0, sizeof world);
    visible.empty = world.empty = 1;
    for (int y = 0; y < H; y++) {
        if (rs->row_bounds[y].empty) continue;
        rsm_bounds_add(&visible, rs->row_bounds[y].lo);
        rsm_bounds_add(&visible, rs->row_bounds[y].hi);
    }
    for (size_t i = 0; i < scene->n_vertices; i++) rsm_bounds_add(&world, v3_load(scene->positions + 3 * i));
    rs->visible = visible;
    rs->world = world;
    st = rsm_lobes_prepare(ctx, scene, &rs->lobes);
    if (st != RSM_OK) return st;
    float albedo_max = 0.0f;
    for (size_t m = 0; m < scene->n_materials; m++) {
        albedo_max = fmaxf(albedo_max, rsm_material_albedo_max(scene, m) *
                                           (rs->lobes ? rsm_lobe_diffuse_max(&rs->lobes[m]) : 1.0f));
        if (rs->lobes && rs->lobes[m].spec != RSM_SPEC_NONE) rs->has_specular++;
        if (v3_max3(v3_load(scene->mat_emission + 3 * m)) > 0.0f) rs->has_emission = 1;
    }
    rs->albedo_max = albedo_max;
    rs->has_background = v3_max3(v3_load(scene->background)) > 0.0f && !set->film_transparent;
    if (rs->stats) rs->stats->triangles_drawn = drawn;
    return RSM_OK;
}

/* 1b. Each camera sample's albedo, once, summed per fragment (rsm_albedo_cache.h): every
   irradiance pass and the shade stage read the sums (nothing where no material's albedo
   varies). */
static rsm_status albedo_stage(render_state *rs)
{
    return rs->set->albedo_cache ? rsm_albedo_stage(rs) : RSM_OK;
}

/* 3. The planned shadow maps and RSMs (a face that cannot hold a visible receiver is left out
   as its map is made), each light's taking its share of the stage's progress. */
static rsm_status maps_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const rsm_scene *scene = rs->scene;
    const rsm_settings *set = rs->set;
    rsm_stats *stats = rs->stats;
    const int force = set->force_all;
    const double t0 = rsm_now();
    double t_rsm = 0.0;
    for (int l = 0; l < rs->n_lights; l++) {
        const rsm_light *L = &rs->lights[l];
        rsm_progress_stage(ctx, 0.12f + 0.18f * (float)l / (float)rs->n_lights,
                           0.18f / (float)rs->n_lights);
        rsm_light_plan *plan = rsm_plan_entry(stats, l);
        if (rs->light_shadow[l]) {
            if (!rs->tri_plane) {
                rs->tri_plane = rsm_alloc(ctx, scene->n_triangles, 4 * sizeof(float));
                if (!rs->tri_plane) return RSM_ERR_NOMEM;
                rsm_triangle_planes(scene, rs->tri_plane);
            }
            int faces = 0, cube_faces = 0;
            for (int q = 0; q < rs->n_parts[l]; q++) {
                rsm_shadow_map *sm = &rs->shadow[l * RSM_MAX_PARTS + q];
                rsm_status st = rsm_shadow_build(ctx, scene, &rs->part[l * RSM_MAX_PARTS + q],
                                                 set->shadow_map_size, rs->world, rs->visible, !force,
                                                 rs->tri_plane, sm);
                if (st != RSM_OK) return st;
                faces += sm->views.n;
                if (sm->views.cube) cube_faces += L->type == RSM_LIGHT_AREA ? 5 : 6;
            }
            if (plan) plan->shadow_views = faces;
            if (stats) stats->faces_rendered += faces;
            if (faces < cube_faces)
                rsm_plan_reason(stats, l, "%d of %d shadow faces see nothing visible: not rendered",
                                cube_faces - faces, cube_faces);
        }
        if (rs->light_rsm[l]) {
            const double tr = rsm_now();
            const int size = L->map_size > 0 ? L->map_size : set->map_size;
            rsm_status st = rsm_rsm_build(ctx, scene, rs->lobes, L, size, rs->world, rs->visible,
                                          RSM_SUN_RSM_GROW, !force, &rs->rsm[l]);
            t_rsm += rsm_now() - tr;
            if (st != RSM_OK) return st;
            if (stats) stats->faces_rendered += rs->rsm[l].views.n;
            rs->rsm[l].light_index = l;
            if (plan) {
                plan->rsm_views = rs->rsm[l].views.n;
                for (int c = 0; c < 3; c++) plan->rsm_flux[c] = rs->rsm[l].flux[c];
            }
            rs->rsm_list[rs->n_rsm++] = &rs->rsm[l];
        }
    }
    if (stats) {
        stats->time_rsm = t_rsm;
        stats->time_shadow = rsm_now() - t0 - t_rsm;
        const int room = stats->plan_all ? stats->plan_all_capacity : RSM_MAX_LIGHTS_PLAN;
        stats->n_plan = rs->n_lights < room ? rs->n_lights : room;
    }
    return RSM_OK;
}

/* 4. The ray tracer, where the plan needs it: for the visibility of a gathered bounce, for hard
   shadows where a shadow map cannot see a thin occluder, and for the shadows of the world's
   and the emitters' light. */
static rsm_status rays_stage(render_state *rs)
{
    const rsm_settings *set = rs->set;
    int64_t n_thin = 0;
    for (int i = 0; i < rs->n_lights * RSM_MAX_PARTS; i++) n_thin += rs->shadow[i].n_thin;
    if (!((set->visibility > 0 && rs->n_rsm > 0) || n_thin > 0 || rs->use_world || rs->use_emitters ||
          rs->n_many > 0))
        return RSM_OK;
    const double t0 = rsm_now();
    rsm_status st = rsm_rays_build(rs->ctx, rs->scene, (int64_t)set->width * set->height, &rs->rays);
    if (st != RSM_OK) return st;
    for (int i = 0; i < rs->n_lights * RSM_MAX_PARTS; i++) rs->shadow[i].rays = &rs->rays;
    if (rs->stats) rs->stats->time_rays = rsm_now() - t0;
    return RSM_OK;
}

/* 5. The world's light: at the grid's nodes, then per pixel from them (in full off them).
   Before the bounces: a closed room's world is left out here, and bounces nothing. */
static rsm_status world_stage(render_state *rs)
{
    return rs->use_world ? rsm_world_stage(rs) : RSM_OK;
}

/* 6. The emitters' light, at every pixel. */
static rsm_status emitters_stage(render_state *rs)
{
    return rs->use_emitters ? rsm_emitters_stage(rs) : RSM_OK;
}

/* 7. The gather's pattern, what seeds the bounce points (the world's and the emitters' light,
   pass 0, rsm_bounces.h, left out where the plan's bound says its bounce cannot change a
   pixel), and each thread's room for its samples with visibility. */
static rsm_status gather_setup_stage(render_state *rs)
{
    rsm_ctx *ctx = rs->ctx;
    const rsm_settings *set = rs->set;
    const int force = set->force_all;
    rs->gather.samples = set->samples;
    rs->gather.radius = set->radius;
    rs->gather.weighting = set->weighting;
    rs->gather.brute_force = set->brute_force;
    rs->directions = rsm_alloc(ctx, (size_t)set->samples * 2, sizeof(float));
    if (!rs->directions) return RSM_ERR_NOMEM;
    rsm_gather_directions(rs->directions, set->samples);
    rs->gather.directions = rs->directions;
    rs->seed_world = set->indirect && rs->use_world;
    rs->seed_emitters = set->indirect && rs->use_emitters;
    /* The lights by ray: their bounces' bounds (the plan's, which already hold albedo_max x
       RSM_BOUNCE_LAYERS), as the direct bound the seed's is taken for. */
    rs->seed_many = set->indirect && rs->n_many > 0 && rs->many_bounce_bound > 0.0 &&
                    (force || rs->many_bounce_bound >= (double)set->prune_radiance);
    const double many_bound = rs->seed_many && rs->albedo_max > 0.0f
                                  ? rs->many_bounce_bound / ((double)rs->albedo_max * RSM_BOUNCE_LAYERS)
                                  : 0.0;
    const rsm_bounce_seed seed = {
        rs->seed_world || rs->seed_emitters || rs->seed_many ? seed_irradiance : NULL, rs,
        force ? INFINITY
              : (rs->seed_world ? rs->world_bound : 0.0) + (rs->seed_emitters ? rs->emit_bound : 0.0) +
                    many_bound,
        rs->seed_many ? (rs->seed_world || rs->seed_emitters ? "the many lights' and the world's or the emitters'"
                                                             : "the many lights'")
        : rs->seed_world && rs->seed_emitters ? "the world's and the emitters'"
                                              : rs->seed_world ? "the world's" : "the emitters'"};
    rs->seed = seed;
    rs->seeded = seed.irradiance != NULL && set->bounce_points > 0;
    rs->bounce_on = (rs->n_rsm > 0 && set->bounces > 1) || rs->seeded;
    if (!(rs->rays.scene && set->visibility > 0)) return RSM_OK;
    rs->gather.rays = &rs->rays;
    rs->gather.vis_rays = set->visibility == 1 ? set->visibility_rays : 0;
    rs->scratch = rsm_calloc(ctx, (size_t)ctx->threads, sizeof(rsm_gather_scratch));
    if (!rs->scratch) return RSM_ERR_NOMEM;
    /* The further bounces' points, both sides of each, may all carry light. */
    const size_t points = rs->bounce_on ? 2 * (size_t)set->bounce_points : 0;
    return rsm_gather_scratch_alloc(ctx, ctx->threads,
                                    rsm_gather_capacity(rs->rsm_list, rs->n_rsm, &rs->gather) + points,
                                    rs->scratch);
}

/* 8. The further bounces: points over the scene carry the lamps' light bounced twice and more,
   and every bounce of the world's and the emitters'. */
static rsm_status bounces_stage(render_state *rs)
{
    const rsm_settings *set = rs->set;
    const int force = set->force_all;
    double first_bound = 0.0;
    for (int l = 0; l < rs->n_lights; l++)
        if (rs->light_rsm[l]) first_bound += rs->light_bound[l];
    rsm_status st = rsm_bounces_build(rs->ctx, rs->scene, rs->lobes, rs->rsm_list, rs->n_rsm, &rs->gather,
                                      rs->scratch, rs->seeded ? &rs->seed : NULL,
                                      rs->bounce_on ? set->bounces : 1, set->bounce_points,
                                      (uint32_t)set->seed, rs->albedo_max, force ? INFINITY : first_bound,
                                      force ? 0.0 : (double)set->prune_radiance, &rs->bounces);
    if (st != RSM_OK) return st;
    rsm_stats *stats = rs->stats;
    if (stats) {
        stats->bounces = rs->bounces.ran;
        stats->bounce_points = rs->bounces.n;
        stats->bounce_lights = rs->n_rsm;
        stats->bounce_world = rs->bounces.seeded && rs->seed_world;
        stats->bounce_emitters = rs->bounces.seeded && rs->seed_emitters;
        stats->bounce_rays = rs->bounces.rays;
        snprintf(stats->bounce_reason, sizeof stats->bounce_reason, "%s", rs->bounces.why);
    }
    return RSM_OK;
}

/* 9. The maps' gather on the coarse grid. */
static rsm_status coarse_stage(render_state *rs)
{
    const rsm_settings *set = rs->set;
    rs->use_coarse = rs->n_rsm > 0 && rs->grid_step > 1;
    if (!rs->use_coarse) return RSM_OK;
    rsm_camera_surfaces cs = {rs->scene, &rs->cam, &rs->vb};
    return rsm_coarse_build(rs->ctx, &cs, rs->rsm_list, rs->n_rsm, &rs->gather, rs->grid_step,
                            (uint32_t)set->seed, rs->scratch, &rs->coarse);
}

/* 9b. The further bounces' grids (their light: the points', the lamps' bounces after the
   first, every bounce of the world's and the emitters' light). */
static rsm_status further_grid_stage(render_state *rs)
{
    return rs->bounces.n > 0 ? further_stage(rs) : RSM_OK;
}

/* 10. The indirect light per pixel, in one sweep over the pixels: the maps' bounce,
   interpolated from the grid or gathered where it cannot be, then the further bounces' added
   from theirs. */
static rsm_status indirect_stage(render_state *rs)
{
    const rsm_settings *set = rs->set;
    const size_t px = (size_t)set->width * (size_t)set->height;
    if (rs->n_rsm > 0 || rs->bounces.n > 0) {
        if (rs->out->indirect) {
            rs->indirect = rs->out->indirect;
        } else {
            rs->indirect = rsm_alloc(rs->ctx, px, 3 * sizeof(float));
            if (!rs->indirect) return RSM_ERR_NOMEM;
            rs->own_indirect = 1;
        }
        if (rs->n_rsm == 0) /* the points' light alone (the world's, the emitters'): from zero */
            memset(rs->indirect, 0, px * 3 * sizeof(float));
    }
    irradiance_sweep sweep = {{NULL, NULL}, 0};
    const irradiance_pass bounce = {rs, rs->use_coarse ? &rs->coarse : NULL, NODES_AGREE, NULL, 0,
                                    bounce_full, PURPOSE_SHADE_GATHER, rs->indirect, 0, rs->row_evals,
                                    rs->row_interp, rs->row_surface, rs->row_rays};
    if (rs->n_rsm > 0) sweep.pass[sweep.n++] = &bounce;
    irradiance_pass further;
    if (rs->bounces.n > 0) { /* added to the maps' bounce, or to zero */
        const int H = set->height;
        rs->further_rows = rsm_calloc(rs->ctx, (size_t)H * 4, sizeof(int64_t));
        if (!rs->further_rows) return RSM_ERR_NOMEM;
        int64_t *r = rs->further_rows;
        const int fine = rs->further_fine.state != NULL;
        further = (irradiance_pass){rs, rs->grid_step > 1 ? &rs->further_grid : NULL,
                                    FURTHER_NODES_AGREE, fine ? &rs->further_fine : NULL,
                                    PURPOSE_FURTHER_FINE, further_full, PURPOSE_FURTHER_PIXEL,
                                    rs->indirect, 1, r, r + H, r + 2 * H, r + 3 * H};
        sweep.pass[sweep.n++] = &further;
    }
    if (sweep.n == 0) return RSM_OK;
    return rsm_parallel_for(rs->ctx, set->height, irradiance_row_task, &sweep);
}

/* 11. Direct light, emission and the pixels of every plane (at an emitter's edge in view, each
   surface's share of the pixel measured finer: rsm_coverage.h). */
static rsm_status shade_stage(render_state *rs)
{
    const rsm_settings *set = rs->set;
    if (rs->has_emission) {
        rs->edge_classes = rsm_alloc(rs->ctx, (size_t)set->width * set->height, 1);
        if (!rs->edge_classes) return RSM_ERR_NOMEM;
        rsm_status st = rsm_coverage_classes(rs->ctx, rs->scene, &rs->cam, &rs->vb, rs->edge_classes);
        if (st != RSM_OK) return st;
    }
    return rsm_parallel_for(rs->ctx, set->height, shade_row_task, rs);
}

/* The render's counters, summed over its rows and grids, and what the plan chose. */
static void finish_stats(const render_state *rs, rsm_stats *stats)
{
    const int H = rs->set->height;
    int64_t evals = rs->use_coarse ? rsm_coarse_evals(&rs->coarse) : 0, interp = 0, surf = 0;
    int64_t rays = rs->use_coarse ? rsm_coarse_rays(&rs->coarse) : 0;
    for (int y = 0; y < H; y++) {
        evals += rs->row_evals[y];
        rays += rs->row_rays[y];
        interp += rs->row_interp[y];
        surf += rs->row_surface[y];
    }
    if (rs->further_rows) { /* the further bounces' pass (its counters: rows of 4, see run_pass) */
        evals += rsm_coarse_evals(&rs->further_grid); /* 0 without a grid (no rows) */
        rays += rsm_coarse_rays(&rs->further_grid);
        for (int y = 0; y < H; y++) {
            evals += rs->further_rows[y];
            rays += rs->further_rows[3 * H + y];
        }
    }
    stats->gather_samples = evals;
    stats->visibility_rays = rays;
    stats->interpolated_share = surf > 0 && rs->n_rsm > 0 ? (double)interp / (double)surf : 0.0;
    stats->threads = rs->ctx->threads;
    stats->plan_emission = rs->has_emission;
    stats->plan_background = rs->has_background;
    stats->plan_interpolation = rs->use_coarse;
    stats->plan_grid_step = rs->grid_step;
    stats->plan_world = rs->use_world;
    stats->plan_emitters = rs->use_emitters;
    stats->plan_specular = rs->has_specular;
}

/* The pipeline, in order. Each stage's wall time goes to its stats field (`time`, an offset
   into rsm_stats; NO_TIME: the stage times its own parts), and its progress is the share
   [progress, progress + span) of the render's (progress < 0: the stage reports its own). */
#define NO_TIME ((size_t)-1)
typedef struct pipeline_stage {
    rsm_status (*run)(render_state *rs);
    float progress, span;
    size_t time;
} pipeline_stage;

static const pipeline_stage PIPELINE[] = {
    {camera_stage, 0.0f, 0.1f, offsetof(rsm_stats, time_raster)},
    {albedo_stage, 0.1f, 0.0f, offsetof(rsm_stats, time_shade)}, /* 1b. the samples' albedo */
    {rsm_plan_render, 0.1f, 0.02f, offsetof(rsm_stats, time_plan)}, /* 2. the render plan */
    {maps_stage, -1.0f, 0.0f, NO_TIME},
    {rays_stage, -1.0f, 0.0f, NO_TIME},
    {world_stage, 0.3f, 0.05f, offsetof(rsm_stats, time_world)},
    {emitters_stage, 0.35f, 0.05f, offsetof(rsm_stats, time_emitters)},
    {rsm_many_lights_stage, 0.38f, 0.02f, offsetof(rsm_stats, time_many)}, /* 6b. lights by ray */
    {gather_setup_stage, -1.0f, 0.0f, NO_TIME},
    {bounces_stage, 0.4f, 0.1f, offsetof(rsm_stats, time_bounces)},
    {coarse_stage, 0.5f, 0.15f, offsetof(rsm_stats, time_gather)},
    {further_grid_stage, -1.0f, 0.0f, offsetof(rsm_stats, time_bounces)},
    {indirect_stage, 0.65f, 0.2f, offsetof(rsm_stats, time_interp)},
    {shade_stage, 0.85f, 0.15f, offsetof(rsm_stats, time_shade)},
};

rsm_status rsm_render(const rsm_scene *scene, const rsm_settings *set, rsm_output *out,
                      rsm_stats *stats, const rsm_callbacks *callbacks, char *error)
{
    if (error) error[0] = '\0';
    if (!scene || !set || !out) {
        if (error) snprintf(error, RSM_ERROR_LEN, "rsm_render needs a scene, settings and outputs");
        return RSM_ERR_INVALID;
    }
    if (stats) {
        memset(stats, 0, sizeof *stats);
        if (out->light_plan && out->light_plan_capacity > 0) { /* the plan goes there */
            memset(out->light_plan, 0, (size_t)out->light_plan_capacity * sizeof *out->light_plan);
            stats->plan_all = out->light_plan;
            stats->plan_all_capacity = out->light_plan_capacity;
        }
    }
    rsm_status st = check_inputs(scene, set, error);
    if (st != RSM_OK) return st;

    const double t_start = rsm_now();
    rsm_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.cb = callbacks;
    ctx.threads = set->threads > 0 ? set->threads : rsm_cpu_count();
    atomic_init(&ctx.cancelled, 0);
    ctx.error = error;
    ctx.last_progress_time = t_start;

    render_state rs;
    memset(&rs, 0, sizeof rs);
    rs.ctx = &ctx;
    rs.scene = scene;
    rs.set = set;
    rs.out = out;
    rs.stats = stats;
    rs.n_lights = (int)scene->n_lights;
    camera_view(scene, set, &rs.cam);
    st = state_alloc(&rs);
    for (size_t i = 0; st == RSM_OK && i < sizeof PIPELINE / sizeof PIPELINE[0]; i++) {
        const pipeline_stage *stage = &PIPELINE[i];
        const double t0 = rsm_now();
        if (stage->progress >= 0.0f) rsm_progress_stage(&ctx, stage->progress, stage->span);
        st = stage->run(&rs);
        if (st == RSM_OK && stats && stage->time != NO_TIME)
            *(double *)((char *)stats + stage->time) += rsm_now() - t0;
    }
    if (st == RSM_OK) {
        if (stats) {
            finish_stats(&rs, stats);
            stats->time_total = rsm_now() - t_start;
        }
        if (callbacks && callbacks->progress) callbacks->progress(callbacks->progress_user, 1.0f);
    }
    free_state(&ctx, &rs);
    /* Every stage that sees the cancel stops with RSM_ERR_CANCELLED; the message is said once
       here, whichever of them saw it first (a task's early return carries none). */
    if (st == RSM_ERR_CANCELLED) rsm_fail(&ctx, st, "cancelled");
    return st;
}
