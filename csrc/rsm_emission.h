/* rsm_emission.h: emissive triangles as lights. A material whose emission is not black makes
 * each of its triangles an area light of radiance L_e, emitting from both sides (as Cycles'
 * mesh lights do); a receiver at p with normal n gets
 *     E = sum over emitters of integral L_e max(0, n.w) |n_y.w| / d^2 dA_y,
 * shadowed by the scene. The integral is sampled by power: a triangle in proportion to the
 * luminance of L_e times its area, then a direction uniform in the solid angle it fills seen
 * from p (so that a receiver close to an emitter is not lit by 1/d^2 spikes), or, for a
 * triangle too small to see as a spherical triangle, a point uniform on its area; the samples
 * stratified by a rotated Fibonacci lattice. Evaluated at every pixel (rsm_render.c says why). */
#ifndef RSM_EMISSION_H
#define RSM_EMISSION_H

#include "rsm_rays.h"

typedef struct rsm_emitters {
    const rsm_scene *scene;
    const rsm_rays *rays;  /* the scene's ray tracer (set before evaluating) */
    int samples;           /* points per evaluation */
    size_t n;              /* emissive triangles */
    uint32_t *tri;         /* n: their indices */
    float *cdf;            /* n + 1: cumulative share of the power */
    double power;          /* sum of luminance(L_e) x area over them, W/sr (one side) */
    float radiance_max;    /* the brightest channel of any emitter's radiance */
} rsm_emitters;

/* Finds the emissive triangles of the scene (those of zero area are left out) and their power
   distribution; em->n == 0 when none emits. Free with rsm_emitters_free. */
rsm_status rsm_emitters_build(rsm_ctx *ctx, const rsm_scene *scene, int samples, rsm_emitters *em);
void rsm_emitters_free(rsm_ctx *ctx, rsm_emitters *em);

/* Irradiance, W/m^2, from the emitters at surface point p (shading normal n, geometric ng, on
   the side being lit) of triangle `self` (its own light is not counted: a flat triangle does
   not light itself). `hash` rotates the points; *rays grows by the rays traced. */
v3 rsm_emitters_irradiance(const rsm_emitters *em, v3 p, v3 n, v3 ng, int32_t self, uint32_t hash,
                           int64_t *rays);

#endif
