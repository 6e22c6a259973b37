/* rsm_rays.h: ray queries on the scene's triangles ("is this segment free?"), behind which the
 * ray tracer (Embree 3, the CPU ray tracer Cycles uses) stays hidden: no other file of the
 * core includes Embree's headers.
 *
 * Every triangle of the scene occludes, whatever its material (holdout and camera-hidden
 * surfaces still cast shadows and block bounce light, as in Cycles). An occlusion answer
 * depends only on the triangles, not on how the hierarchy was built, so the answers are the
 * same for any thread count. */
#ifndef RSM_RAYS_H
#define RSM_RAYS_H

#include "rsm_context.h"
#include "rsm_math.h"

typedef struct rsm_rays {
    void *device;      /* RTCDevice */
    void *scene;       /* RTCScene, committed */
    float offset_abs;  /* m: the smallest offset of a segment's ends off their surfaces */
} rsm_rays;

/* Builds the hierarchy over all triangles of the scene (cancel is asked while it builds).
   Returns RSM_ERR_NOMEM when the ray tracer cannot allocate, RSM_ERR_CANCELLED when asked to
   stop; ctx->error then names the reason. `rays` is zeroed first, so rsm_rays_free is always
   safe on it. pixels: the camera's, for which hierarchy to build: where the triangles outnumber
   them, the queries (which grow with the pixels) cost less than the build, and a quicker build
   of a somewhat slower hierarchy pays; elsewhere the slower build does. */
rsm_status rsm_rays_build(rsm_ctx *ctx, const rsm_scene *scene, int64_t pixels, rsm_rays *rays);
void rsm_rays_free(rsm_rays *rays);

/* How far the ends of a segment are moved off their surfaces (along the normal, toward the
   other end) so that neither end's own triangle, nor its coplanar neighbours, blocks it: a
   fixed share of the scene's size plus a share of the coordinates' magnitude (float keeps 24
   bits of them). */
static inline float rsm_rays_offset(const rsm_rays *rays, v3 p)
{
    const float m = rsm_fmaxf(fabsf(p.x), rsm_fmaxf(fabsf(p.y), fabsf(p.z)));
    return rays->offset_abs + 8e-6f * m;
}

/* One segment to test: from `org` along unit `dir`, over t in [0, tfar]. */
typedef struct rsm_segment {
    v3 org, dir;
    float tfar;
} rsm_segment;

/* The segment from a (normal na, unit, on a's side toward b) to b (normal nb, toward a), each
   end moved off its surface; na or nb may be zero (a point not on a surface). Returns 0 and
   leaves *seg untouched when the two ends are too close to hold an occluder between them. */
int rsm_rays_segment(const rsm_rays *rays, v3 a, v3 na, v3 b, v3 nb, rsm_segment *seg);

/* End a of rsm_rays_segment moved off its surface: what rsm_rays_segment_from takes, for many
   segments from one point. */
static inline v3 rsm_rays_lift(const rsm_rays *rays, v3 a, v3 na)
{
    return v3_madd(a, na, rsm_rays_offset(rays, a));
}

/* rsm_rays_segment from a_off = rsm_rays_lift(rays, a, na). */
int rsm_rays_segment_from(const rsm_rays *rays, v3 a_off, v3 b, v3 nb, rsm_segment *seg);

/* The segment from a (normal na) toward a direction `dir` (unit) up to distance `dist`
   (FLT_MAX: to infinity, a sun), its start moved off its surface. */
rsm_segment rsm_rays_toward(const rsm_rays *rays, v3 a, v3 na, v3 dir, float dist);

/* occluded[i] = 1 where segment i is blocked by some triangle, else 0; `coherent` when the
   segments start close together and run alike (a pixel's shadow rays), 0 when they scatter
   (a gather's). */
void rsm_rays_occluded(const rsm_rays *rays, int n, const rsm_segment *seg, int coherent,
                       unsigned char *occluded);

/* Makes sample i of a sum over rays: its segment and its weight; returns 0 when the sample
   adds nothing (no ray is traced for it). */
typedef int (*rsm_ray_sample_fn)(const void *user, int i, rsm_segment *seg, v3 *weight);

/* The sum of the weights of the samples i in [0, n) whose segment is free, in the samples'
   order; *traced grows by the segments traced and *n_free (may be NULL) is set to how many
   were free. The segments are traced in runs of a fixed size, as scattered rays. */
v3 rsm_rays_free_sum(const rsm_rays *rays, int n, rsm_ray_sample_fn sample, const void *user,
                     int64_t *traced, int *n_free);

/* Bytes the ray tracer takes for n triangles (its hierarchy and its copy of the vertices). */
double rsm_rays_memory(size_t n_vertices, size_t n_triangles);

#endif
