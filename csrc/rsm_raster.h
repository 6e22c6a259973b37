/* rsm_raster.h: triangle rasterization into a visibility buffer, for the camera and light views. */
#ifndef RSM_RASTER_H
#define RSM_RASTER_H

#include "rsm.h"
#include "rsm_context.h"
#include "rsm_math.h"
#include "rsm_surface.h"

/* A pinhole (or orthographic) view: view space = frame_to_local(world), looking down -Z. */
typedef struct rsm_view {
    frame3 frame;
    int ortho;
    float l, r, b, t;    /* image plane bounds at distance 1 (perspective) or metres (ortho) */
    float znear, zfar;   /* depth range along -Z, m */
    int width, height;   /* pixels */
    int spp;             /* samples per pixel */
    uint32_t seed;       /* varies the sample jitter when spp > 1 */
    int32_t skip_flags;  /* triangles whose material has any of these RSM_MAT_* bits are not
                            drawn (the camera skips RSM_MAT_CAMERA_HIDDEN); 0 for light views */
} rsm_view;

/* One entry per sample, at index (y * width + x) * spp + k, row 0 at the bottom. */
typedef struct rsm_vbuffer {
    int32_t *tri;   /* triangle index, -1 where nothing was hit */
    float *b1, *b2; /* barycentric weights of the triangle's 2nd and 3rd vertex, undefined
                       where tri is -1 (the raster does not clear them); both NULL
                       for a one-sample view that keeps none (a shadow map: its raster computes
                       them only where an alpha test needs them) */
    float *depth;   /* distance along the view axis, m; NULL when not kept (rsm_view_depth of
                       the position gives it) */
} rsm_vbuffer;

/* The surface at one visibility-buffer entry, normals facing `toward` (a direction). */
typedef struct rsm_surface {
    v3 p;      /* world position */
    v3 n;      /* shading normal */
    v3 ng;     /* geometric normal */
    int material;
} rsm_surface;

/* keep_depth 0: no depth plane (the raster tests depth in scratch of its own, a quarter less
   memory: 133 MB of the camera's 530 MB at 1920 x 1080 x 16). */
rsm_status rsm_vbuffer_alloc(rsm_ctx *ctx, rsm_vbuffer *vb, int64_t n_samples, int keep_depth);
void rsm_vbuffer_free(rsm_ctx *ctx, rsm_vbuffer *vb);

/* Sample k of pixel (x, y): its offset in [0, 1)^2 within the pixel. */
void rsm_view_sample_offset(const rsm_view *view, int x, int y, int k, float *ox, float *oy);
/* The same in two steps, for loops over a pixel's samples: the pixel's shift, then sample k.
   A rank-1 lattice (stratified in x, golden-ratio steps in y), shifted per pixel by a hash
   (Cranley-Patterson rotation): well spread for any sample count, and replayable. */
static inline void rsm_view_pixel_shift(const rsm_view *view, int x, int y, float *u1, float *u2)
{
    uint32_t h = rsm_hash3((uint32_t)x, (uint32_t)y, view->seed * 0x9E3779B9u + 0x5bd1e995u);
    *u1 = rsm_u01(h);
    *u2 = rsm_u01(rsm_hash(h));
}

static inline void rsm_view_shifted_offset(const rsm_view *view, int k, float u1, float u2,
                                           float *ox, float *oy)
{
    if (view->spp <= 1) {
        *ox = *oy = 0.5f;
        return;
    }
    /* Both are positive: truncation is floor (and it vectorizes without SSE4.1). */
    const float fx = ((float)k + u1) * (1.0f / (float)view->spp);
    const float fy = (float)k * 0.61803398875f + u2;
    *ox = fx - (float)(int32_t)fx;
    *oy = fy - (float)(int32_t)fy;
}

/* Distance of world point p along the view axis, in the view's [znear, zfar] as the depth the
   raster tests: a position made from the barycentric weights of a huge triangle can stray
   outside that range by rounding (the fuzzer found one at -3.8 m). */
static inline float rsm_view_depth(const rsm_view *view, v3 p)
{
    return clampf(-frame_to_local(&view->frame, p).z, view->znear, view->zfar);
}

/* World point -> continuous pixel coordinates and depth; returns 0 when behind the near plane.
   Inline: the shadow map's thin-triangle test projects every corner of the scene with it. */
static inline int rsm_view_project(const rsm_view *view, v3 p_world, float *px, float *py,
                                   float *depth)
{
    v3 q = frame_to_local(&view->frame, p_world);
    float d = -q.z, u = q.x, v = q.y;
    if (!view->ortho) {
        if (!(d > 1e-12f)) return 0;
        u /= d;
        v /= d;
    }
    *px = (u - view->l) / (view->r - view->l) * (float)view->width;
    *py = (v - view->b) / (view->t - view->b) * (float)view->height;
    *depth = d;
    return 1;
}

/* Direction (world, unit) from the view's eye through continuous pixel (px, py); for an
   orthographic view the eye moves with the pixel and `origin` says where it is. */
v3 rsm_view_ray(const rsm_view *view, float px, float py, v3 *origin);

/* Draws every triangle of the scene into `vb` (width * height * spp entries). The nearest
   surface wins; ties go to the lower triangle index, so the result does not depend on threads. */
rsm_status rsm_raster_view(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *view,
                           rsm_vbuffer *vb, int64_t *triangles_drawn);

/* The same, setting up only the triangles t with mask[t] & bit (the others must cover no sample
   of the view: rsm_raster_classify says which may). The image is the one rsm_raster_view
   draws. */
rsm_status rsm_raster_view_masked(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *view,
                                  rsm_vbuffer *vb, int64_t *triangles_drawn, const uint8_t *mask,
                                  uint8_t bit);

/* For the n_views (at most 8) views of one light, bit v of mask[t] (n_triangles bytes) is set
   unless triangle t lies wholly outside one plane of view v's frustum. Each vertex is
   transformed once per view, not once per triangle and view; a cube face then sets up only
   the triangles that may fall in it, instead of every triangle of the scene. A light of one
   view (a sun's, a spot's) gets every bit set without a test: its one raster's setup
   transforms each triangle's corners once either way (an exported scene has a vertex per
   corner) and culls those off the view itself, and the outcodes would cost as much again. */
rsm_status rsm_raster_classify(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *views,
                               int n_views, uint8_t *mask);

/* A triangle's three corners (world positions), loaded once for the many points of it that
   a pixel's samples or a row's runs of samples hold. */
typedef struct rsm_corners { v3 p0, p1, p2; } rsm_corners;

static inline rsm_corners rsm_triangle_corners(const rsm_scene *scene, int32_t tri)
{
    const uint32_t *vi = scene->triangles + 3 * (size_t)tri;
    return (rsm_corners){v3_load(scene->positions + 3 * (size_t)vi[0]),
                         v3_load(scene->positions + 3 * (size_t)vi[1]),
                         v3_load(scene->positions + 3 * (size_t)vi[2])};
}

/* The point (b1, b2) of the triangle of corners c (what rsm_surface_position computes). */
static inline v3 rsm_corners_point(const rsm_corners *c, float b1, float b2)
{
    const float b0 = 1.0f - b1 - b2;
    return v3_add(v3_mul(c->p0, b0), v3_add(v3_mul(c->p1, b1), v3_mul(c->p2, b2)));
}

/* World position of the point (b1, b2) of triangle tri. Inline, as rsm_surface_at: every
   stage calls them once per camera sample. */
static inline v3 rsm_surface_position(const rsm_scene *scene, int32_t tri, float b1, float b2)
{
    const rsm_corners c = rsm_triangle_corners(scene, tri);
    return rsm_corners_point(&c, b1, b2);
}

/* rsm_surface_at without the surface detail: the interpolated normals (both flipped, as Cycles
   does, when the geometric normal faces away from the eye; a zero or non-finite shading
   normal falls back to the geometric one). */
static inline rsm_surface rsm_surface_plain(const rsm_scene *scene, const rsm_view *view,
                                            int32_t tri, float b1, float b2)
{
    rsm_surface s;
    const uint32_t *vi = scene->triangles + 3 * (size_t)tri;
    const v3 p0 = v3_load(scene->positions + 3 * (size_t)vi[0]);
    const v3 p1 = v3_load(scene->positions + 3 * (size_t)vi[1]);
    const v3 p2 = v3_load(scene->positions + 3 * (size_t)vi[2]);
    const float b0 = 1.0f - b1 - b2;
    s.p = v3_add(v3_mul(p0, b0), v3_add(v3_mul(p1, b1), v3_mul(p2, b2)));
    s.ng = v3_normalize_or(v3_cross(v3_sub(p1, p0), v3_sub(p2, p0)), v3_make(0, 0, 1));
    const v3 n0 = v3_load(scene->normals + 3 * (size_t)vi[0]);
    const v3 n1 = v3_load(scene->normals + 3 * (size_t)vi[1]);
    const v3 n2 = v3_load(scene->normals + 3 * (size_t)vi[2]);
    s.n = v3_normalize_or(v3_add(v3_mul(n0, b0), v3_add(v3_mul(n1, b1), v3_mul(n2, b2))), s.ng);
    const v3 toward = view->ortho ? view->frame.z : v3_sub(view->frame.origin, s.p);
    if (v3_dot(s.ng, toward) < 0.0f) { /* seen from behind: shade the side that is seen */
        s.ng = v3_neg(s.ng);
        s.n = v3_neg(s.n);
    }
    s.material = scene->tri_material[tri];
    return s;
}

/* rsm_surface_plain with a material's Normal Map or Bump applied (rsm_surface_detail). Out of
   line, so that scenes without mat_detail pay one test in rsm_surface_at and nothing more. */
rsm_surface rsm_surface_detailed(const rsm_scene *scene, const rsm_view *view, int32_t tri,
                                 float b1, float b2);

/* Interpolates position and normals of triangle `tri` at (b1, b2), as seen from `view`: both
   normals are flipped, as Cycles does, when the geometric normal faces away from the eye.
   A zero or non-finite shading normal falls back to the geometric one; a material's Normal
   Map or Bump perturbs it (rsm_shading_normal_at). */
static inline rsm_surface rsm_surface_at(const rsm_scene *scene, const rsm_view *view, int32_t tri,
                                         float b1, float b2)
{
    if (__builtin_expect(scene->mat_detail != NULL, 0))
        return rsm_surface_detailed(scene, view, tri, b1, b2);
    return rsm_surface_plain(scene, view, tri, b1, b2);
}

#endif
