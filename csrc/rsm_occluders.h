/* rsm_occluders.h: the render plan's proof that closed surfaces stand between a light and
 * everything the camera sees (a lamp above a closed ceiling, in another room, a sun over a
 * roof), made from the scene's triangles before any map is rendered.
 *
 * The planes that hold triangles and have the whole box of visible points V on one side (their
 * "inner" side, the camera's too where V touches them) bound a convex region R that holds V;
 * only planes within V's diagonal of V are taken (any subset bounds such a region). A segment
 * from a point of the light outside R to a point of V enters R through a face of R whose plane
 * has that light point on its outer side; so when some plane has all of the light outside it,
 * none has the light on both sides, and on each plane the light is outside of, the part of R's
 * face that such segments can cross (the plane's section of the hull of the light and V, clipped
 * to R) is covered by that plane's triangles, every such segment is blocked: the light reaches
 * nothing the camera sees. "Covered" is decided exactly on the triangles' edges: an edge two of
 * the plane's triangles share in opposite directions is inside the union, and the union covers
 * the convex section when one of its points is covered and no other edge crosses it (a hole's
 * rim, a gap between triangles, an overlap or a T-junction all leave such an edge, and the light
 * is then not skipped). The triangles wound one way round the plane's normal and those wound
 * the other are tried apart (a floor, and the bottom of a box standing on it). When the faces of R on every plane are covered and R is bounded, R is
 * sealed: no light from outside it enters at all, after any number of bounces. Planes whose
 * face (for a light: section) is not covered, a box's side in the room that cuts R short, are
 * dropped from R until the rest are covered or none is left.
 *
 * Tolerance: heights under tol = 1e-6 of the scene's largest coordinate count as on a plane,
 * the region's planes are grown by tol, and an edge must come 2 tol inside a section to open
 * it: gaps narrower than that (some twenty float steps of the coordinates) count as closed. Internal to the core. */
#ifndef RSM_OCCLUDERS_H
#define RSM_OCCLUDERS_H

#include "rsm_light.h"

/* The most planes the proof considers: the nearest to V when more qualify. */
enum { RSM_OCCLUDER_PLANES = 128 };

typedef struct rsm_occluder_plane {
    double n[3], d;       /* unit normal toward the outer side, and n . p on the plane */
    double u[3], v[3];    /* its 2-D basis */
    /* Per layer (its triangles wound one way round n, or the other): the triangles in
       rsm_occluders.tri, 6 doubles each (2-D, counter-clockwise), and the open edges in
       rsm_occluders.edge, 4 doubles each (2-D). */
    int first_tri[2], n_tri[2];
    int first_edge[2], n_edge[2];
    double gap;           /* V's distance from the plane (0 where V touches it) */
    int first_cand, n_cand; /* its triangles among the build's candidates */
    double lo[2], hi[2];  /* the box of its triangles in its basis */
    int ready;            /* its triangles and open edges are made */
} rsm_occluder_plane;

typedef struct rsm_occluders {
    int n;                         /* planes */
    rsm_occluder_plane *plane;
    double *tri, *edge;
    double box[8][3];              /* the corners of V */
    double tol;                    /* heights under this count as on a plane, m */
    double extent;                 /* half the side of a square that holds any face of R */
    unsigned char in[RSM_OCCLUDER_PLANES]; /* the planes of the region that closes */
    int seal_done, sealed;         /* rsm_occluders_seal ran; its answer */
    /* Room for the planes' triangles and edges, made when a proof first needs them. */
    const rsm_scene *scene;
    void *cand;                    /* the qualifying triangles, grouped by plane */
    uint64_t *table_slot;
    void *table_edge;
    double *other;
} rsm_occluders;

/* The planes of the scene's triangles that bound V (`visible`, not empty); `cam` decides which
   side of a plane V's points on it are seen from. `world` bounds the scene. Cost: one pass over
   the triangles, a sort of the qualifying ones and the boxes of each plane's; a plane's open
   edges (a pass over its triangles) are found when a proof first needs them. Not thread-safe:
   the proofs below fill them in. */
rsm_status rsm_occluders_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_view *cam,
                               rsm_bounds visible, rsm_bounds world, rsm_occluders *occ);

/* 1 when the proof holds for every point of the light (its radius, an area light's extent, a
   sun's cone of directions): no segment from it reaches V. *planes gets how many covered faces
   the proof used. Cost: the planes' clipping, and the open edges of those the light lies
   outside of and whose box holds their section. */
int rsm_occluders_block(rsm_occluders *occ, const rsm_light *light, int *planes);

/* 1 when the region around V closes (rsm_occluders.h): made once, on first call (every plane's
   open edges). */
int rsm_occluders_seal(rsm_occluders *occ);

/* 0 when the proof cannot hold for the light whatever the scene: no power, or its centre inside
   V's box (so inside R); the plan makes the occluders only when some light passes this. */
int rsm_occluders_may_block(const rsm_light *light, rsm_bounds visible);

void rsm_occluders_free(rsm_ctx *ctx, rsm_occluders *occ);

#endif
