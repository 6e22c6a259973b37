/* rsm_light_tree.h: a binary tree over many point, spot and area lights, for choosing one of
 * them per sample in proportion to what it may give a receiver (stochastic light selection,
 * as Cycles' light tree: Conty Estevez and Kulla 2018). Each node bounds its lights' positions
 * by a box and sums their power. A receiver at p with normal n takes a cut of the tree (the
 * nodes that hold its lights, single lights near it, large nodes far from it), and within each
 * node walks down, taking each child with probability proportional to its importance
 *     power x cos_bound / max(d^2, r^2)
 * (d: the distance to the box's centre, r: its half diagonal, cos_bound: the largest cosine
 * between n and a direction into the box's bounding sphere; 0 when the box lies wholly below
 * the receiver's horizon), and between two single lights by their exact unshadowed
 * irradiance. Every light that can light the receiver keeps a probability above zero, so the
 * estimate sum E_l(p) vis_l / pdf_l is unbiased. Internal to the core. */
#ifndef RSM_LIGHT_TREE_H
#define RSM_LIGHT_TREE_H

#include "rsm_context.h"
#include "rsm_light.h"

typedef struct rsm_light_tree_node {
    v3 lo, hi;    /* the box of its lights (an area light's corners) */
    float power;  /* the sum of its lights' power, luminance-weighted, W */
    int first;    /* a leaf: its light's slot; an inner node: its second child (the first
                     child follows it) */
    int leaf;
    int rep;      /* the render's index of its representative light (Lightcuts): one of its
                     lights, chosen in proportion to their power */
} rsm_light_tree_node;

typedef struct rsm_light_tree {
    const rsm_light *lights; /* the render's lights (not owned) */
    int n;                   /* lights in the tree */
    int *light;              /* n: the render's index of each slot's light */
    rsm_light_tree_node *node; /* 2 n - 1, the root first */
} rsm_light_tree;

/* Builds the tree over lights[index[0..n-1]] (n >= 1; points, spots and area lights with power
   > 0 and finite positions), splitting each node's lights at the median of the box's longest
   side (ties by index: the same tree for any thread count). Free with rsm_light_tree_free. */
rsm_status rsm_light_tree_build(rsm_ctx *ctx, const rsm_light *lights, const int *index, int n,
                                rsm_light_tree *tree);
void rsm_light_tree_free(rsm_ctx *ctx, rsm_light_tree *tree);

/* The light cut for a receiver at p (normal n) (Lightcuts, Walter et al. 2005): at most
   `max` (<= RSM_LIGHT_TREE_MAX_CUT) nodes that hold, between them, every light that can reach
   the receiver's upper side, each once, and est[j]: what node cut[j]'s lights give it,
   unshadowed (a single light's irradiance, exact; a larger node's, its representative's
   scaled to its power). From the root, the node whose lights' estimate may be the most wrong
   (its error bound: the most any of them can give, times their number) gives way to its
   children, until that bound is under `rel_error` of the whole estimate or the cut is full.
   Near the receiver the cut reaches single lights, far from it it keeps large nodes.
   weight[j]: how often to choose node j, the luminance of est[j], but for a node of several
   lights never below a quarter of its importance (its representative may light p little where
   others of it do), so that every light that can light p keeps a fair chance. Returns the
   number of nodes. */
enum { RSM_LIGHT_TREE_MAX_CUT = 64 };
int rsm_light_tree_cut(const rsm_light_tree *tree, v3 p, v3 n, int max, float rel_error, int *cut,
                       v3 *est, float *weight);

/* Picks a light of inner node `node`'s subtree for a receiver at p (normal n) with u in
   [0, 1), down from it by the children's importance: returns the render's index of the light,
   its probability within the node in *pdf and its unshadowed irradiance at p in *E, or -1 when
   none of them can light the receiver (or `node` is a single light: the cut's est is its
   irradiance). */
int rsm_light_tree_sample_from(const rsm_light_tree *tree, int node, v3 p, v3 n, float u, float *pdf,
                               v3 *E);

/* Bytes the tree takes for n lights. */
double rsm_light_tree_memory(size_t n);

#endif
