/* rsm_pipeline.h: what the pipeline's stages share (rsm_render.c runs them): the render's
 * state, the per-pixel irradiance pass that the bounce, the world and the emitters hand the
 * pixels through, and the plan's reasons. Internal to the core. */
#ifndef RSM_PIPELINE_H
#define RSM_PIPELINE_H

#include "rsm_bounces.h"
#include "rsm_bsdf.h"
#include "rsm_emission.h"
#include "rsm_interp.h"
#include "rsm_many_lights.h"
#include "rsm_occluders.h"
#include "rsm_shadow.h"
#include "rsm_world.h"

/* Purposes of the pixel hash; a shadow's are 1 + 8 x its part (never 5 or 6 mod 8). */
enum { PURPOSE_SHADOW = 1, PURPOSE_SHADE_GATHER = 2, PURPOSE_WORLD_PIXEL = 6, PURPOSE_WORLD_SUN = 7,
       PURPOSE_EMIT_PIXEL = 12, PURPOSE_FURTHER_PIXEL = 13, PURPOSE_FURTHER_FINE = 15,
       PURPOSE_MANY_PIXEL = 20 };

/* The maps' bounce and the world's light are read from the grid where 3 of a pixel's 4 nodes
   agree with its surface; the further bounces' light, where one does (see further_stage), from
   its grid or its fine grid (FINE_STEP). */
enum { NODES_AGREE = 3, FURTHER_NODES_AGREE = 1 };
/* The further bounces' grid has nodes up to this many times farther apart than the maps'. */
enum { FURTHER_STEP_SCALE = 2 };
/* Pixels between the nodes of the fine grid (rsm_lazy_grid) that the further bounces' light
   falls back to where its grid cannot be read (irradiance_row_task). */
enum { FINE_STEP = 2 };

typedef struct render_state {
    rsm_ctx *ctx;
    const rsm_scene *scene;
    const rsm_settings *set;
    rsm_output *out;
    rsm_view cam;
    rsm_vbuffer vb;
    int n_lights;
    rsm_light *lights;
    int *light_direct, *light_shadow, *light_rsm; /* the plan: per light, what it gets */
    double *light_bound;        /* per light: the plan's bound on the radiance its bounce adds */
    int *n_parts;               /* per light: the parts of its direct light (rsm_light_parts) */
    rsm_light *part;            /* RSM_MAX_PARTS per light */
    rsm_shadow_map *shadow;     /* RSM_MAX_PARTS per light, one per part; views.n == 0: none */
    rsm_rsm *rsm;               /* one per light */
    const rsm_rsm **rsm_list;   /* the lights that are gathered */
    int n_rsm;
    rsm_gather_params gather;
    float *directions;          /* the gather pattern's directions, 2 x samples */
    float *tri_plane;           /* per triangle plane, for the shadow test (made on first use) */
    rsm_rays rays;              /* the ray tracer over the scene (built when the plan needs it) */
    rsm_gather_scratch *scratch;/* one per thread, for gathers with visibility */
    rsm_bounces bounces;        /* the points that carry bounces 2 and on */
    rsm_gather_params further;  /* their gather: the points alone, no map */
    rsm_coarse further_grid;    /* its irradiance at nodes FURTHER_STEP_SCALE x the grid's step apart */
    rsm_lazy_grid further_fine; /* its finer grid, nodes evaluated where read (or state NULL) */
    int64_t *further_rows;      /* 4 per camera row: their pass's counters */
    rsm_coarse coarse;
    int grid_step;              /* the plan: the coarse grids' spacing, pixels (rsm_plan_grid_step) */
    int use_coarse;
    int has_emission, has_background;
    rsm_bounds *row_bounds;     /* visible bounds per camera row */
    int64_t *row_evals, *row_interp, *row_surface, *row_rays;
    float *indirect;            /* 3 per pixel: indirect radiance (the output plane, or scratch) */
    int own_indirect;           /* indirect is scratch of ours */
    int use_world;              /* the plan: the world's light is evaluated */
    rsm_world_light world_light;
    rsm_coarse world_grid;      /* its irradiance at the grid's nodes */
    float *world_direct;        /* 3 per pixel: its diffuse radiance (shadowed), or NULL */
    float *world_sun;           /* 3 per pixel: that of a world map's sun, or NULL */
    int64_t *world_rows;        /* 4 per camera row: the world passes' counters */
    int use_emitters;           /* the plan: emissive surfaces light the scene */
    rsm_emitters emitters;
    float *emit_direct;         /* 3 per pixel: their diffuse radiance (shadowed), or NULL */
    unsigned char *edge_classes; /* per pixel, with an emitter: rsm_coverage_classes; or NULL */
    int64_t *emit_rows;         /* 4 per camera row: the emitters' pass's counters */
    double world_bound, emit_bound; /* the plan: the most radiance the world's, the emitters'
                                   light adds to a pixel directly (albedo_max x their brightest
                                   radiance) */
    int seed_world, seed_emitters; /* their light bounces: it seeds the bounce points */
    rsm_bounce_seed seed;       /* what seeds the bounce points (pass 0), when `seeded` */
    int seeded, bounce_on;      /* pass 0 runs; bounces after the maps' first run */
    rsm_bounds world, visible;  /* boxes of the scene and of what the camera sees */
    float albedo_max;           /* the brightest albedo anywhere (x the most its lobe reflects) */
    rsm_lobe *lobes;            /* per material its lobes (rsm_bsdf.h), NULL: Lambert's all */
    int has_specular;           /* materials with a specular lobe the lights can show */
    rsm_bounds *groups;         /* boxes of runs of triangles, for the plan's bounds */
    uint32_t *order;            /* the triangles in the runs' order (along a Morton curve) */
    size_t n_groups;
    rsm_occluders occluders;    /* the plan's proof that closed surfaces hide a light */
    int *light_hidden;          /* the plan: per light, the planes that prove it hidden, or 0 */
    int occluders_sealed;       /* the plan: the region around the view closes */
    rsm_stats *stats;           /* may be NULL */
    /* Many lights (rsm_many_lights.h): the plan's lists, the tree, their light. */
    int *direct_list, n_direct; /* the lights shaded per fragment (light_direct), in order */
    int *many_index, n_many;    /* the lights by ray, in order */
    int many_direct_on;         /* some of them light what the camera sees */
    double many_bounce_bound;   /* the sum of their bounces' bounds (the plan's) */
    rsm_many_lights many;
    float *many_direct;         /* 3 per pixel: their diffuse radiance (shadowed), or NULL */
    int64_t *many_rows;         /* 4 per camera row: their pass's counters */
    int seed_many;              /* their light bounces: it seeds the bounce points */
    /* The albedo stage's sums (rsm_albedo_cache.h): per pixel the index of its first
       fragment's, and per fragment the sum of its samples' albedo (3 floats); NULL: no
       material's albedo varies, or there is no cache (every pass evaluates rsm_albedo_at). */
    int64_t *albedo_first;
    float *albedo_sum;
} render_state;

/* The camera samples of one pixel grouped by the triangle they hit: the pixel's fragments, as
   in multisample anti-aliasing. What is smooth across a pixel (the surface's normal, the
   unshadowed irradiance, the bounce, emission, a constant albedo) is evaluated once per
   fragment, at the mean of its samples' barycentric weights, which is their mean position
   (position is affine in them); what can change inside a pixel (coverage, a shadow's edge, a
   texture) stays per sample. */
typedef struct fragment {
    int32_t tri;
    int n;          /* samples */
    int first;      /* its first sample's index in the pixel */
    float b1, b2;   /* mean barycentric weights */
} fragment;

enum { SAMPLE_BACKGROUND = -1, SAMPLE_HOLDOUT = -2 };

/* Groups the samples of the pixel whose first entry is e0 (rsm_render.c): the fragments in
   order of their first sample, of[k] = sample k's fragment (or SAMPLE_BACKGROUND /
   SAMPLE_HOLDOUT). Returns the number of fragments. */
int rsm_pixel_fragments(const render_state *rs, int64_t e0, fragment *f, int16_t *of);

/* A light's irradiance, W/m^2, at camera surface s of triangle tri, evaluated in full (not
   read from a grid); `hash` seeds it; *evals and *rays grow by the gather's evaluations and the
   rays it traced. */
typedef v3 (*rsm_pass_fn)(const render_state *rs, const rsm_surface *s, int32_t tri,
                          uint32_t hash, int thread, int64_t *evals, int64_t *rays);

/* An irradiance pass over every pixel into a plane of its own (*plane, 3 floats per pixel, made
   here): rho E / pi, read from `grid` where `min_agree` of a pixel's 4 nodes agree with its
   surface (NULL: no grid) and
   from `full` where they do not; with the per-row counters *rows (4 per row, made on first use,
   reset here); the rays it traced are added to *rays_stat (may be NULL). */
rsm_status rsm_pipeline_pass(render_state *rs, const rsm_coarse *grid, int min_agree,
                             rsm_pass_fn full, uint32_t purpose, float **plane, int64_t **rows,
                             int64_t *rays_stat);

/* Adds a sentence to the world's or the emitters' reason (NULL: no stats), after "; " when it
   holds one already. */
void rsm_stage_reason(char *reason, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* The world's stage (rsm_world_stage.c): its plan (left out for a black world, when the camera
   sees no surface, and when it cannot change a pixel, directly or by its bounce), and its light
   on the pixels (rs->world_direct, rs->world_sun), leaving it out of the render when no node of
   the grid sees the world. */
rsm_status rsm_world_plan(render_state *rs);
rsm_status rsm_world_stage(render_state *rs);

/* The emitters' stage (rsm_emission_stage.c): its plan, and their light on the pixels
   (rs->emit_direct). */
rsm_status rsm_emitters_plan(render_state *rs);
rsm_status rsm_emitters_stage(render_state *rs);

/* The lights by ray (rsm_many_lights.c): the light tree and their direct light on the pixels
   (rs->many_direct); nothing without any. */
rsm_status rsm_many_lights_stage(render_state *rs);

#endif
