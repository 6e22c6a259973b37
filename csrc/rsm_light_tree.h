/* rsm_light_tree.h: a binary tree over many point, spot and area lights, for choosing one of
 * them per sample in proportion to what it may give a receiver (stochastic light selection,
 * as Cycles' light tree: Conty Estevez and Kulla 2018). Each node bounds its lights' positions
 * by a box and sums their power; a receiver at p with normal n walks down from the root,
 * taking each child with probability proportional to its importance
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

/* Picks a light for a receiver at p (normal n) with u in [0, 1): returns the render's index of
   the light and its probability in *pdf, or -1 when no light of the tree can reach the
   receiver's upper side. */
int rsm_light_tree_sample(const rsm_light_tree *tree, v3 p, v3 n, float u, float *pdf);

/* Bytes the tree takes for n lights. */
double rsm_light_tree_memory(size_t n);

#endif
