/* rsm_reflective.h: Reflective Shadow Maps: per texel the world position, normal and reflected
 * flux of the surface the light reaches, stored as separate planes (structure of arrays). */
#ifndef RSM_REFLECTIVE_H
#define RSM_REFLECTIVE_H

#include "rsm_bsdf.h"
#include "rsm_light.h"

/* One texel, 32 bytes: the gather reads texels at scattered places, so each is one aligned
   half cache line rather than ten planes (ten cache misses). The normal is octahedron-encoded
   in two 16-bit numbers (error below 1e-4 rad). */
typedef struct rsm_texel {
    float px, py, pz;      /* world position x_p, m */
    float r2;              /* (texel surface area)/pi, m^2: the radius^2 of a disk of equal area */
    float fr, fg, fb;      /* reflected flux Phi_p = albedo x flux reaching the texel, W */
    uint32_t n_oct;        /* normal n_p, facing the light (rsm_oct_encode) */
} rsm_texel;

/* The same texel as the sampled gather reads it, 16 bytes (four to a cache line, so a map of
   512^2 is 4 MiB rather than 8): the position as its depth along the ray through the texel's
   centre (rsm_compact_view; the record's point, rasterized at the texel centre, lies within
   0.6 % of a texel radius of that ray, measured on the C tests' 32^2 maps, 0.07 % on 512^2),
   the normal as in rsm_texel, and the flux and radius in half precision (IEEE binary16,
   relative rounding error at most 2^-11), each scaled per map so that no value overflows
   (rsm_compact_view). */
typedef struct rsm_ctexel {
    float depth;           /* dot(O - x_p, z) of the view's frame: x_p = rsm_compact_view's P */
    uint32_t n_oct;        /* as rsm_texel's */
    uint32_t frg;          /* Phi_p / flux_scale, half: red in the low 16 bits, green above */
    uint32_t fbr;          /* blue likewise, and above it r2 / (r2_base (ortho ? 1 : depth^2)) */
} rsm_ctexel;

/* What turns a compact texel back into world units. Texel (tx, ty) at depth t lies at
   P = c0 + tx c1 + ty c2 + t (d0 + tx d1 + ty d2) (c1, c2 zero for a perspective map, d1, d2
   for an orthographic one; the half-texel offset to its centre is folded into c0 and d0);
   its flux is flux_scale times the stored, and r2 = r2_base * stored * (ortho ? 1 : t^2).
   flux_scale is the map's largest flux over 2^15 (rsm_reflective.c: compact_constants). */
typedef struct rsm_compact_view {
    float c0[3], c1[3], c2[3], d0[3], d1[3], d2[3];
    float flux_scale, r2_base;
    int ortho;
} rsm_compact_view;

typedef struct rsm_rsm_view {
    int size;              /* texels per side */
    rsm_texel *texel;      /* size x size, 32-byte aligned */
    rsm_ctexel *ctexel;    /* the same texels, compact (64-byte aligned), for the sampled gather */
    rsm_compact_view cv;
    void *block;           /* the allocation texel and ctexel point into */
} rsm_rsm_view;

/* IEEE binary16 from a finite, non-negative float, rounded to nearest even; values above the
   largest half (65504) give 65504, NaN gives 0. */
uint16_t rsm_half_from_float(float f);

/* The float a binary16 number of sign 0 holds (normal or subnormal; never Inf or NaN here).
   Branch-free, so that loops over it vectorize. */
static inline __attribute__((always_inline)) float rsm_half_to_float(uint32_t h)
{
    const uint32_t mag = h & 0x7fffu;
    union { uint32_t u; float f; } n;
    n.u = (mag << 13) + 0x38000000u;                   /* rebias the exponent 15 -> 127 */
    const float sub = (float)(mag & 0x3ffu) * 5.9604644775390625e-8f; /* m 2^-24 */
    return (mag & 0x7c00u) ? n.f : sub;
}

static inline int16_t rsm_oct_quantize(float v)
{
    v = clampf(v, -1.0f, 1.0f) * 32767.0f;
    return (int16_t)(v >= 0.0f ? v + 0.5f : v - 0.5f);
}

/* Unit vector -> two signed 16-bit numbers (octahedral map; Cigolle et al. 2014). */
static inline uint32_t rsm_oct_encode(v3 n)
{
    const float l1 = fabsf(n.x) + fabsf(n.y) + fabsf(n.z);
    float u = l1 > 0.0f ? n.x / l1 : 0.0f, v = l1 > 0.0f ? n.y / l1 : 0.0f;
    if (n.z < 0.0f) {
        const float fu = (1.0f - fabsf(v)) * (u >= 0.0f ? 1.0f : -1.0f);
        const float fv = (1.0f - fabsf(u)) * (v >= 0.0f ? 1.0f : -1.0f);
        u = fu;
        v = fv;
    }
    return (uint32_t)(uint16_t)rsm_oct_quantize(u) | ((uint32_t)(uint16_t)rsm_oct_quantize(v) << 16);
}

/* The octahedral point of e folded onto the sphere's octant (a direction of length between
   1/sqrt(3) and 1), before it is made unit length. Written without branches, so that the
   gather's loop over texels still vectorizes. */
static inline __attribute__((always_inline)) v3 rsm_oct_unnormalized(uint32_t e)
{
    float u = (float)(int16_t)(uint16_t)(e & 0xffffu) * (1.0f / 32767.0f);
    float v = (float)(int16_t)(uint16_t)(e >> 16) * (1.0f / 32767.0f);
    const float au = fabsf(u), av = fabsf(v), z = 1.0f - au - av;
    const float fu = copysignf(1.0f - av, u), fv = copysignf(1.0f - au, v);
    u = z < 0.0f ? fu : u;
    v = z < 0.0f ? fv : v;
    return v3_make(u, v, z);
}

/* The unit normal encoded in e. */
static inline __attribute__((always_inline)) v3 rsm_oct_decode(uint32_t e)
{
    const v3 u = rsm_oct_unnormalized(e);
    const float inv = 1.0f / sqrtf(u.x * u.x + u.y * u.y + u.z * u.z);
    return v3_make(u.x * inv, u.y * inv, u.z * inv);
}

typedef struct rsm_rsm {
    rsm_light_views views;
    rsm_rsm_view map[RSM_MAX_VIEWS];
    double flux[3];        /* sum of Phi_p over every texel, W */
    int light_index;       /* the light's row in the scene: seeds its gather pattern, so that
                              skipping another light changes nothing about this one */
} rsm_rsm;

/* Renders the light's RSM faces at `size` texels (with `cull`, only faces that see some of the
   scene). A sun's map covers what the camera sees grown by `grow` of its extent (the region
   whose bounce can reach the view), clipped to the scene. `lobes`: the materials' lobes
   (rsm_lobes_prepare), NULL for Lambert's everywhere. */
rsm_status rsm_rsm_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_lobe *lobes,
                         const rsm_light *light, int size,
                         rsm_bounds scene_bounds, rsm_bounds visible, float grow, int cull,
                         rsm_rsm *rsm);

/* The plan's bound, known before any map is rendered, of the radiance a light's bounce can add
   to a visible pixel (at most `albedo_max` albedo anywhere, `visible` the box of what the camera
   sees). Every RSM texel is a disk of radius r_p and exitance M_p = Phi_p / (pi r_p^2), and the
   gather converges to
       L(x) = rho_x/pi * sum_p M_p G_p(x),   G_p = r_p^2 cos_p cos_x / (d_p^2 (d_p^2 + r_p^2)),
   G_p <= 1 being texel p's form factor from x (on-axis exact). Two bounds follow:
     near: M_p <= albedo_max E_max, the brightest irradiance the light gives any surface it
           reaches (I_max / d_min^2 at the nearest triangle for a point or spot, E for a sun, pi
           times the radiance for an area light), and sum_p G_p <= RSM_BOUNCE_LAYERS, the form
           factor of lit surfaces that a visible point sees each at most that many times over
           (1 for a convex room; 2 allows a lit table over a lit floor);
     far:  G_p M_p <= Phi_p / (pi d_p^2) and sum_p Phi_p <= albedo_max Phi_in, the power the
           light sends out, with d_p >= D, the distance from `visible` to the box of the
           triangles the light's faces can see.
   L <= albedo_max/pi * min(near, far). The far bound is rigorous; the near one holds as long as
   lit surfaces overlap no more than RSM_BOUNCE_LAYERS deep as seen from a visible point. */
#define RSM_BOUNCE_LAYERS 2.0
/* `groups`: the boxes of the scene's triangles in runs of RSM_GROUP_TRIANGLES taken in `order`
   (rsm_triangle_group_bounds), or NULL. A run that no face can see, or one that can change
   neither the box of what is reached nor the nearest distance, is passed over whole: the bound
   is the same, found in a fraction of the per-triangle work. */
enum { RSM_GROUP_TRIANGLES = 64 };
/* It polls ctx (rsm_poll, as the task on `thread`) between runs and returns 0 once the render
   is cancelled: a scene whose runs cannot be passed over costs a pass over every triangle. */
double rsm_rsm_bounce_bound(rsm_ctx *ctx, int thread, const rsm_scene *scene,
                            const rsm_bounds *groups, const uint32_t *order, const rsm_light *light,
                            rsm_bounds scene_bounds, rsm_bounds visible, float grow,
                            float albedo_max);
/* The box of the triangles order[g RSM_GROUP_TRIANGLES .. (g + 1) RSM_GROUP_TRIANGLES)
   (clipped to the scene's count; order NULL: the triangles in index order). */
rsm_bounds rsm_triangle_group_bounds(const rsm_scene *scene, const uint32_t *order, size_t g);
/* order (n_triangles): the triangles along a Morton curve of their centroids in `world`, so that
   consecutive ones lie close together whatever order the mesh lists them in. */
rsm_status rsm_triangle_spatial_order(rsm_ctx *ctx, const rsm_scene *scene, rsm_bounds world,
                                      uint32_t *order);
void rsm_rsm_free(rsm_ctx *ctx, rsm_rsm *rsm);

#endif
