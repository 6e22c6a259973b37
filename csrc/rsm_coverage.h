/* rsm_coverage.h: the share of a pixel each of its fragments covers, measured finer than its
 * camera samples, where those are too few for the contrast they straddle: the edge of an
 * emitter in view, tens of times brighter than what is beside it, whose pixels would
 * otherwise take its brightness in steps of 1 / aa_samples (the Cornell box's ceiling lamp
 * at 16 camera samples: 5.4 % relative RMSE against Cycles, 1.8 % with its edges covered
 * this way; tests/test_core_coverage.py).
 *
 * The finer samples are RSM_COVERAGE_POINTS points of a Fibonacci lattice over the pixel (no
 * two in a row or column, so a straight edge along either is not counted in steps); each takes the
 * nearest triangle its camera ray meets among the candidates: the pixel's fragments' and
 * those its neighbours' camera samples hit (a mesh's next triangle that no sample of this
 * pixel hit), each of those counted for the pixel's fragment of its material. A point no
 * candidate of a fragment covers is the background's (or a holdout's) in a pixel where
 * camera samples hit no fragment, and otherwise shared among the fragments as their camera
 * samples fell. */
#ifndef RSM_COVERAGE_H
#define RSM_COVERAGE_H

#include "rsm_raster.h"

/* Which pixels may hold an emitter's edge: class[y * W + x] of each pixel of the camera's
   visibility buffer vb (cam->spp samples a pixel) gets RSM_EDGE_EMITS when a sample hits an
   emitting surface, RSM_EDGE_OTHER when one hits a surface that does not emit, a holdout or
   nothing, and RSM_EDGE_MIXED when its samples hit emitters of two materials; `classes`
   holds W x H bytes. */
enum { RSM_EDGE_EMITS = 1, RSM_EDGE_OTHER = 2, RSM_EDGE_MIXED = 4 };
rsm_status rsm_coverage_classes(rsm_ctx *ctx, const rsm_scene *sc, const rsm_view *cam,
                                const rsm_vbuffer *vb, unsigned char *classes);

/* Whether pixel (x, y) may hold an emitter's edge: its own and its eight neighbours' classes
   show an emitter beside something else. (A pixel all of whose samples hit the emitter may
   still hold its edge, which its neighbours' samples then show.) */
int rsm_coverage_at_edge(const unsigned char *classes, int W, int H, int x, int y);

/* Points a pixel; most candidate triangles. */
enum { RSM_COVERAGE_POINTS = 256, RSM_COVERAGE_MAX = 64 };

/* Pixel (x, y) of view `cam` whose n fragments (n <= RSM_MAX_AA) took count[i] of its spp
   camera samples each (the rest, spp - sum, hit nothing or a holdout): candidate triangles
   tri[0..n_tri) (n_tri <= RSM_COVERAGE_MAX), of fragment of[k] each (-1: none of them);
   writes to share[i] each fragment's share of the pixel in camera samples, and to
   *rest_share that of the rest; they sum to spp. */
void rsm_pixel_coverage(const rsm_scene *sc, const rsm_view *cam, int x, int y,
                        const int32_t *tri, const int *of, int n_tri, const int *count, int n,
                        int spp, float *share, float *rest_share);

#endif
