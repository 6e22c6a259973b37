/* rsm.h: the public interface of the rsm-render core (pure C11, no Python).
 *
 * One call, rsm_render(), turns a scene held in caller-owned flat arrays into caller-owned
 * image planes: direct light from point, spot, sun and area lights in Cycles' units, with
 * shadow maps, and from the world and from emissive surfaces, shadowed by traced rays; plus diffuse
 * indirect light: the lights' first bounce gathered from their Reflective Shadow Maps
 * (Dachsbacher and Stamminger 2005; see shared/reference/rsm.md), and further bounces, and
 * every bounce of the world's and the emitters' light, carried by points over the scene
 * (rsm_bounces.h).
 *
 * Units and spaces
 *   - World space in metres, right-handed, Z up. A camera or light looks down its local -Z.
 *   - Colours are linear RGB. Light power is colour x energy: W for point, spot and area lights
 *     (point and spot intensity P/(4 pi) W/sr, area radiance P/(4 A)), W/m^2 of irradiance
 *     facing the light for a sun. Emission is radiance, W/(m^2 sr).
 *   - Images: row 0 is the BOTTOM row (Blender's order), pixels are row-major, channels
 *     interleaved. Every output plane is width x height x channels floats.
 *
 * Ownership: the core reads the scene arrays, writes the output planes the caller passed
 * (any may be NULL) and keeps nothing after it returns. All scratch memory comes from the
 * allocator in rsm_callbacks (malloc when NULL) and is freed on every path.
 *
 * Errors: every entry point returns an rsm_status; on failure `error` holds a sentence that
 * names the field and the value that was refused. Nothing is printed, nothing aborts.
 */
#ifndef RSM_H
#define RSM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum rsm_status {
    RSM_OK = 0,
    RSM_ERR_INVALID = 1,   /* a scene array or setting is out of range */
    RSM_ERR_NOMEM = 2,     /* too large for memory (refused up front) or allocation failed */
    RSM_ERR_CANCELLED = 3, /* the progress callback asked to stop */
} rsm_status;

enum rsm_light_type { RSM_LIGHT_POINT = 0, RSM_LIGHT_SPOT = 1, RSM_LIGHT_SUN = 2, RSM_LIGHT_AREA = 3 };
enum rsm_area_shape { RSM_AREA_RECTANGLE = 0, RSM_AREA_ELLIPSE = 1 };

/* Columns of one light row (floats). X(name) lists them once for the header and the binding. */
#define RSM_LIGHT_COLUMNS(X)                                                                 \
    X(type)                          /* enum rsm_light_type */                              \
    X(power_r) X(power_g) X(power_b) /* colour x energy: W, or W/m^2 for a sun */           \
    X(pos_x) X(pos_y) X(pos_z)       /* world position, m */                                \
    X(dir_x) X(dir_y) X(dir_z)       /* where it points: the light's -Z axis */             \
    X(axis_x_x) X(axis_x_y) X(axis_x_z) /* the light's +X axis (area width) */              \
    X(axis_y_x) X(axis_y_y) X(axis_y_z) /* the light's +Y axis (area height) */             \
    X(radius)                        /* m; for a sun the angular diameter, rad */           \
    X(spot_size)                     /* full cone angle, rad, (0, pi] */                    \
    X(spot_blend)                    /* [0, 1] */                                           \
    X(size_x) X(size_y)              /* area light extent, m */                             \
    X(shape)                         /* enum rsm_area_shape */                              \
    X(use_shadow)                    /* 0 or 1 */                                           \
    X(use_rsm)                       /* 0 or 1: may this light's bounce be gathered */      \
    X(map_size)                      /* RSM texels per side, 0 = the scene setting */       \
    X(spot_cos)                      /* 1: spot intensity x cos(angle to its axis), as     \
                                        Cycles before Blender 4.0 */

enum rsm_light_column {
#define RSM_X_ENUM(name) RSM_L_##name,
    RSM_LIGHT_COLUMNS(RSM_X_ENUM)
#undef RSM_X_ENUM
    RSM_LIGHT_STRIDE
};

/* Columns of one texture row (int32): where its texels start in tex_pixels (in texels, i.e.
   RGB triplets), its size, how it extends beyond [0, 1], how it interpolates, and srgb: 1 when
   the texels are sRGB-encoded (an 8-bit sRGB image), decoded to linear after interpolating,
   as Cycles does for 8-bit images. */
#define RSM_TEXTURE_COLUMNS(X) X(offset) X(width) X(height) X(extension) X(interpolation) X(srgb)

enum rsm_texture_column {
#define RSM_X_ENUM(name) RSM_T_##name,
    RSM_TEXTURE_COLUMNS(RSM_X_ENUM)
#undef RSM_X_ENUM
    RSM_TEXTURE_STRIDE
};

/* Image Texture node settings, as Cycles reads them. */
enum rsm_texture_extension { RSM_TEX_REPEAT = 0, RSM_TEX_EXTEND = 1, RSM_TEX_CLIP = 2 };
enum rsm_texture_interpolation { RSM_TEX_LINEAR = 0, RSM_TEX_CLOSEST = 1 };

/* Bits of mat_flags. */
enum rsm_material_flag {
    RSM_MAT_VERTEX_COLOR = 1, /* the albedo is multiplied by the interpolated vertex colour */
    RSM_MAT_HOLDOUT = 2,      /* seen by the camera as a hole: colour 0, alpha 0 (Cycles'
                                 holdout); it still shadows and bounces light */
    RSM_MAT_CAMERA_HIDDEN = 4,/* not seen by the camera (ray visibility); it still shadows and
                                 bounces light */
};
#define RSM_MAT_ALL_FLAGS 7

/* Columns of one mat_bsdf row (floats): what a material reflects besides its diffuse colour,
   each in the terms of the Blender version whose shader it comes from (rsm_bsdf.h gives the
   formulas). mat_albedo is its diffuse colour (the Principled BSDF's Base Color, which is
   also the metal's colour); the specular lobe reflects the lights' light (not the other
   surfaces', nor the bounce: see README).
     model         enum rsm_diffuse_model: the diffuse lobe
     roughness     [0, 1]: the Principled BSDF's or Glossy BSDF's Roughness (Burley's too)
     spec_model    enum rsm_spec_model: the specular lobe, none for a diffuse-only material
     spec_weight   [0, 1]: its share of the material (a Mix shader's factor)
     metallic      [0, 1]: Principled's Metallic (its diffuse is x (1 - metallic))
     specular      [0, 1]: Principled's Specular (3.x) or Specular IOR Level (4.x)
     ior           [1, 100]: Principled's IOR (4.x; 3.x derives it from Specular)
     tint_r/g/b    [0, 1]: Principled's Specular Tint (4.x: a colour; 3.x: a factor, in all
                   three), or the Glossy BSDF's Color
     multiscatter  0 or 1: the Multiscatter GGX distribution (4.x: Cycles' energy
                   compensation; 3.x's stochastic one gets the same compensation) */
#define RSM_BSDF_COLUMNS(X)                                                                    \
    X(model) X(roughness) X(spec_model) X(spec_weight) X(metallic) X(specular) X(ior)          \
    X(tint_r) X(tint_g) X(tint_b) X(multiscatter)

enum rsm_bsdf_column {
#define RSM_X_ENUM(name) RSM_B_##name,
    RSM_BSDF_COLUMNS(RSM_X_ENUM)
#undef RSM_X_ENUM
    RSM_BSDF_STRIDE
};

/* Diffuse lobes: Lambert's (the Diffuse BSDF, Blender 4.x's Principled BSDF), and Burley's, as
   Blender 3.x's Principled BSDF has it (brighter at grazing angles as the roughness grows). */
enum rsm_diffuse_model { RSM_DIFFUSE_LAMBERT = 0, RSM_DIFFUSE_BURLEY = 1 };

/* Specular lobes, GGX microfacets as Cycles of each version evaluates them. */
enum rsm_spec_model {
    RSM_SPEC_NONE = 0,
    RSM_SPEC_PRINCIPLED_3 = 1, /* Blender 3.x's Principled BSDF */
    RSM_SPEC_PRINCIPLED_4 = 2, /* Blender 4.x's: metal and dielectric layer over the diffuse */
    RSM_SPEC_GLOSSY_3 = 3,     /* the Glossy BSDF, 3.x */
    RSM_SPEC_GLOSSY_4 = 4,     /* the Glossy BSDF, 4.x */
};
#define RSM_SPEC_LAST 4

/* Columns of one mat_detail row (floats): a material's shading normal and alpha
   (rsm_surface.h), each read from a texture (a row of `textures`, sampled at the point's UV)
   or a constant.
     normal_space     enum rsm_normal_space: what perturbs the shading normal
     normal_texture   -1 or a texture index: the Normal Map's Color, or the Bump's Height (the
                      luminance of its colour); -1: the constant below (a constant height has
                      no slope: no Bump); RSM_DETAIL_PROGRAM: the material's program's normal
                      output (rsm_program.h): the Normal Map's Color, or the Bump's Height in
                      its first component
     normal_strength  >= 0: the node's Strength
     normal_r/g/b     [0, 1]: the Normal Map's constant Color
     strength_mix     0: the strength blends the mapped normal with the surface's (Blender 3.x,
                      and object and world space in 4.x); 1: it scales the tangent-space
                      colour's x and y (Blender 4.x's tangent space)
     bump_distance    finite: the Bump's Distance, negative when inverted
     bump_step        [0, 100]: 0, the height's slope from the texture's own differences; > 0,
                      Cycles' differences this many pixels of the view along its x and y (a
                      whole pixel in Blender 3.x, the Bump's Filter Width in 4.x)
     terminator       enum rsm_terminator: how Cycles of the material's Blender treats a
                      perturbed normal near the shadow terminator (rsm_surface.h)
     obj_00 .. obj_22 row-major 3 x 3: an object-space normal's transform to world space (the
                      object's inverse transpose, any scale; object space only)
     alpha            [0, 1]: the constant alpha (x the texture's)
     alpha_texture    -1 or a texture index with an alpha plane (tex_alpha_offset): its alpha
                      at the point's UV; RSM_DETAIL_PROGRAM: the material's program's alpha
                      output */
#define RSM_DETAIL_COLUMNS(X)                                                                  \
    X(normal_space) X(normal_texture) X(normal_strength) X(normal_r) X(normal_g) X(normal_b)   \
    X(strength_mix) X(bump_distance) X(bump_step) X(terminator) X(obj_00) X(obj_01) X(obj_02) X(obj_10) X(obj_11)        \
    X(obj_12) X(obj_20) X(obj_21) X(obj_22) X(alpha) X(alpha_texture)

/* normal_texture and alpha_texture: the value is the material program's output, not a
   texture's (the material must have a program with that output). */
#define RSM_DETAIL_PROGRAM (-2)

enum rsm_detail_column {
#define RSM_X_ENUM(name) RSM_D_##name,
    RSM_DETAIL_COLUMNS(RSM_X_ENUM)
#undef RSM_X_ENUM
    RSM_DETAIL_STRIDE
};

/* Normal Map spaces and the Bump node. */
enum rsm_normal_space {
    RSM_NORMAL_NONE = 0,
    RSM_NORMAL_TANGENT = 1, /* in the UV map's tangent space: needs the scene's tangents */
    RSM_NORMAL_OBJECT = 2,
    RSM_NORMAL_WORLD = 3,
    RSM_NORMAL_BUMP = 4,    /* the Bump node over the height texture */
};
#define RSM_NORMAL_LAST 4

/* Cycles' treatment of a perturbed normal: Blender 3.x raises it where it would mirror the
   view below the surface and dims the light by Chiang et al.'s bump shadowing term; 4.x dims
   the diffuse light by the microfacet shadowing of Conty Estevez et al. */
enum rsm_terminator { RSM_TERMINATOR_NONE = 0, RSM_TERMINATOR_3X = 1, RSM_TERMINATOR_4X = 2 };

typedef struct rsm_camera {
    float to_world[16]; /* camera-to-world, row-major 4x4; its rotation part may carry scale */
    int ortho;          /* 0 perspective, 1 orthographic */
    float plane[4];     /* left, right, bottom, top of the image plane: at distance 1 for a
                           perspective camera (shift and sensor fit included), metres if ortho */
    float clip_start, clip_end; /* m */
} rsm_camera;

typedef struct rsm_scene {
    const float *positions;       /* n_vertices x 3, world space */
    const float *normals;         /* n_vertices x 3, shading normals (zero: use the face's) */
    size_t n_vertices;
    const uint32_t *triangles;    /* n_triangles x 3 vertex indices */
    const int32_t *tri_material;  /* n_triangles material indices */
    size_t n_triangles;
    const float *mat_albedo;      /* n_materials x 3, diffuse albedo in [0, 1] */
    const float *mat_emission;    /* n_materials x 3, radiance >= 0 */
    size_t n_materials;
    /* Optional (NULL: none); when given, one entry per vertex or material like the above. */
    const float *uvs;             /* n_vertices x 2, texture coordinates, finite */
    const float *colors;          /* n_vertices x 3, linear RGB vertex colours in [0, 1] */
    const int32_t *mat_texture;   /* n_materials texture indices, -1 for none: the albedo is
                                     mat_albedo x the texture at the point's UV */
    const int32_t *mat_flags;     /* n_materials RSM_MAT_* bits */
    const float *mat_bsdf;        /* n_materials x RSM_BSDF_STRIDE: what each material
                                     reflects besides its diffuse colour (RSM_BSDF_COLUMNS;
                                     NULL: Lambert's diffuse everywhere, no specular) */
    const int32_t *textures;      /* n_textures x RSM_TEXTURE_STRIDE */
    size_t n_textures;
    const float *tex_pixels;      /* n_texels x 3 RGB in [0, 1] of all textures (linear, or
                                     sRGB-encoded where the texture says so), each row-major
                                     with row 0 at the bottom (Blender's order) */
    size_t n_texels;
    /* Optional (NULL: none): material programs (rsm_program.h), compiled by the add-on from a
       material's shader nodes, and the per-vertex inputs they read. */
    const int32_t *mat_program;   /* n_materials offsets into program, -1 for none: the albedo
                                     is mat_albedo x the program's colour (read only where the
                                     material has no texture and no RSM_MAT_VERTEX_COLOR) */
    const int32_t *program;       /* n_program_words words of all programs */
    size_t n_program_words;
    const float *prog_uvs;        /* n_uv_maps x n_vertices x 2: the UV maps programs read */
    size_t n_uv_maps;
    const float *prog_generated;  /* n_vertices x 3: Generated texture coordinates */
    const float *prog_object;     /* n_vertices x 3: Object texture coordinates */
    /* Optional surface detail (NULL: none; rsm_surface.h): shading normals and alpha. */
    const float *mat_detail;      /* n_materials x RSM_DETAIL_STRIDE */
    const float *tangents;        /* n_vertices x 4: unit world tangent of the normal map's UV
                                     map (Blender's, MikkTSpace) and the bitangent sign (+-1,
                                     the object's mirroring included); required when a material
                                     has a tangent-space normal map, zero elsewhere */
    const int32_t *tex_alpha_offset; /* n_textures: where texture t's alpha plane starts in
                                     tex_alpha (texels), -1 for none */
    const float *tex_alpha;       /* n_alpha_texels alphas in [0, 1], laid out as tex_pixels */
    size_t n_alpha_texels;
    const float *lights;          /* n_lights x RSM_LIGHT_STRIDE */
    size_t n_lights;
    rsm_camera camera;
    float background[3];          /* radiance seen where no geometry is */
    float world[3];               /* radiance the world lights surfaces with, W/(m^2 sr), the
                                     same from every direction (a constant world colour x its
                                     strength; 0 where the world lights nothing): shadowed by
                                     the scene, it goes to the direct light. With a world map,
                                     the map's multiplier instead */
    /* Optional (NULL: none): an equirectangular world map, as Blender's Environment Texture
       maps it: a direction d (after world_map_rotation) looks up u = 0.5 - atan2(d.y, d.x) /
       (2 pi), v = 0.5 + asin(d.z) / pi, row 0 at the bottom (v = 0, straight down); linear
       interpolation, repeating in u. The camera sees background[c] x map(d) where there is no
       geometry, and surfaces are lit by world[c] x map(d). */
    const float *world_map;       /* world_map_width x world_map_height x 3 RGB, >= 0, linear */
    int world_map_width, world_map_height;
    float world_map_rotation[9];  /* row-major 3 x 3: the lookup direction is this x the
                                     world direction (the Mapping node); finite */
} rsm_scene;

/* Settings with their defaults in one place (rsm_settings_default). X(type, name, default).
   aa_samples, map_size and samples are chosen by measurement against the tests' Cycles
   references at 256 x 256 (the "sweeps" of tests/figures.json, re-measured with
   `python tools/figures.py sweep`). 16 camera samples: the direct light's remaining error is
   at edges and falls with each doubling, and a pixel's samples on one surface share their
   bounce, so more cost only the raster and the direct shading. 256 texels and 400 gather
   samples: smaller maps and fewer samples lose clearly on the sun room, while four times the
   samples gains little on either scene for four times the gather's cost. */
#define RSM_SETTINGS(X)                                                                      \
    X(int, width, 256)            /* pixels */                                              \
    X(int, height, 256)                                                                     \
    X(int, aa_samples, 16)        /* camera samples per pixel (rank-1 lattice, box filter) */ \
    X(int, threads, 0)            /* 0 = all cores */                                       \
    X(int, indirect, 1)           /* gather one bounce from the RSMs */                     \
    X(int, samples, 400)          /* gather samples per pixel and light */                  \
    X(float, radius, 1.0f)        /* gather radius as a fraction of the map side */         \
    X(int, map_size, 256)         /* RSM texels per side */                                 \
    X(int, shadow_map_size, 1024) /* shadow map texels per side */                          \
    X(int, interpolation, 1)      /* screen-space interpolation of indirect light */        \
    X(int, interp_step, 4)        /* coarse grid spacing, pixels (grown past 960 wide) */   \
    X(int, weighting, 2)          /* 0 consistent (uniform in distance, weight ~ xi1), 1 the \
                                     paper's xi1^2, 2 half uniform and half log-uniform in   \
                                     distance, weighted as one mixture */                    \
    X(int, brute_force, 0)        /* gather every texel (exact for the RSM, slow) */        \
    X(int, visibility, 1)         /* the bounce's visibility: 0 none (the paper: light      \
                                     leaks through walls), 1 traced for visibility_rays of   \
                                     the gather's samples, chosen by their contribution, 2   \
                                     traced for every sample (the reference) */              \
    X(int, visibility_rays, 32)   /* rays per gather with visibility 1 */                   \
    X(int, bounces, 1)            /* diffuse bounces at most (1: the RSMs' only); the plan   \
                                     stops sooner where the next cannot change a pixel     \
                                     (rsm_bounces.h); the add-on asks for 4, as Cycles     */ \
    X(int, bounce_points, 1024)   /* points over the scene that carry bounces 2 and on      */ \
    X(int, world_samples, 128)    /* rays toward the world per grid node (and per pixel where \
                                     the grid cannot be used) */                              \
    X(int, emitter_samples, 16)   /* points on emissive surfaces per pixel (per surface in  \
                                     it), for their light on other surfaces and its shadows */ \
    X(int, film_transparent, 0)   /* background alpha 0 */                                  \
    X(int, seed, 0)               /* varies the per-pixel hash */                           \
    X(float, prune_radiance, 3e-5f) /* skip a bounce that cannot add this much radiance: a    \
                                       tenth of the first 8-bit sRGB step above black (3e-4,  \
                                       linear) at exposure 0 */                                \
    X(int, force_all, 0)          /* 1: skip nothing the plan could skip (for comparison) */ \
    X(int, albedo_cache, 1)       /* 1: each camera sample's albedo is evaluated once and  \
                                     summed per fragment for every pass (rsm_albedo_cache.h: \
                                     the same pixels up to a float's rounding); 0: each pass \
                                     evaluates it again (for comparison) */                  \
    X(double, memory_limit, 0.0)  /* bytes the render may use, the scene arrays included;  \
                                     0 = rsm_available_memory() (3/4 of physical memory   \
                                     where that is unknown) */

/* Most camera samples per pixel (the range of aa_samples). */
enum { RSM_MAX_AA = 256 };

typedef struct rsm_settings {
#define RSM_X_FIELD(type, name, def) type name;
    RSM_SETTINGS(RSM_X_FIELD)
#undef RSM_X_FIELD
} rsm_settings;

void rsm_settings_default(rsm_settings *s);

/* Output planes, each width x height x channels floats, row 0 at the bottom; NULL = not wanted. */
typedef struct rsm_output {
    float *combined;  /* 4: RGBA, direct + indirect + emission (+ background) */
    float *direct;    /* 3: diffuse direct light, radiance */
    float *indirect;  /* 3: diffuse indirect light, radiance */
    float *emission;  /* 3: emitted radiance */
    float *albedo;    /* 3: diffuse colour (textures and vertex colours included) */
    float *normal;    /* 3: world-space shading normal */
    float *depth;     /* 1: distance along the camera axis, m, of the pixel's first camera
                         sample, as Cycles' Z; 1e10 where that sample sees nothing */
    float *shadow;    /* 1: fraction of unshadowed direct light (1 where nothing is lit) */
    float *glossy_direct; /* 3: specular light from the lights, radiance (its colour included,
                             as direct's is) */
    float *glossy_color;  /* 3: the specular lobe's colour at the view direction, as Cycles'
                             Glossy Color (what its reflectance is toward the camera) */
    /* Room for every light's plan (NULL: only the first RSM_MAX_LIGHTS_PLAN, in rsm_stats'
       plan): light_plan_capacity entries, filled in the lights' order when stats are asked
       for (rsm_stats' n_plan says how many). */
    struct rsm_light_plan *light_plan;
    int light_plan_capacity;
} rsm_output;

enum { RSM_MAX_LIGHTS_PLAN = 64 };

/* What the render did for one light, and why (readable by tests and shown in the stats). */
typedef struct rsm_light_plan {
    int direct;        /* direct light evaluated */
    int shadow_views;  /* shadow map faces rendered (0: no shadow map) */
    int rsm_views;     /* RSM faces rendered (0: no RSM) */
    int gather;        /* its RSM was gathered */
    int map_size;      /* RSM texels per side */
    double rsm_flux[3];/* sum of the reflected flux of all RSM texels, W */
    double bounce_bound; /* upper bound of the radiance its bounce adds to a visible pixel */
    int by_ray;        /* one of many lights: sampled from the light tree, shadowed by rays, its
                          bounce carried by the bounce points (no maps) */
    char reason[160];  /* what was skipped and why, empty when nothing was */
} rsm_light_plan;

typedef struct rsm_stats {
    /* Wall time of each stage, s: the camera raster, the render plan, the ray tracer's
       hierarchy, shadow maps, RSMs, the
       gather on the coarse grid, the indirect light per pixel (interpolated, or gathered where
       it cannot be), direct shading with every output plane, and the whole call. */
    double time_raster, time_plan, time_rays, time_shadow, time_rsm, time_gather, time_interp,
        time_shade, time_total;  /* time_rays: building the ray tracer's hierarchy */
    double time_world;          /* the world's light: its grid and the pixels off the grid */
    double time_emitters;       /* the emissive surfaces' light on others, likewise */
    double time_many;           /* the lights by ray: their tree and their direct light, s */
    double interpolated_share;  /* fraction of camera samples whose indirect was interpolated */
    int64_t gather_samples;     /* texel evaluations made by the gather */
    int64_t visibility_rays;    /* segments traced for the bounce's visibility */
    double time_bounces;        /* the points of the further bounces and their grids, s (their
                                   light per pixel is in time_interp, made in one sweep with the
                                   maps' bounce) */
    int bounces;                /* diffuse bounces in the image (0 without any bounce) */
    int bounce_points;          /* point sides that carry the further bounces' light */
    char bounce_reason[160];    /* how many bounces ran, why no more, and whose light bounced */
    int bounce_lights;          /* lights whose light bounced (their RSMs were gathered) */
    int bounce_world;           /* the world's light bounced (it seeded the bounce points) */
    int bounce_emitters;        /* the emitters' light bounced, likewise */
    int64_t bounce_rays;        /* rays traced for the world's and the emitters' light at the
                                   bounce points */
    int64_t world_rays;         /* rays traced toward the world */
    int world_guided;           /* half the world's rays followed the pilot's guide (rsm_world.h) */
    float world_free_share;     /* the share of the pilot's rays that reached the world */
    int64_t emitter_rays;       /* rays traced toward emissive surfaces */
    int64_t triangles_drawn;    /* camera-view triangles that reached the rasterizer */
    int threads;
    int plan_emission;          /* some material emits: emission is added */
    int plan_background;        /* the camera sees the non-black world somewhere */
    int plan_interpolation;     /* the coarse grid was gathered */
    int plan_grid_step;         /* the coarse grids' spacing, pixels: interp_step, grown with an
                                   image larger than 960 pixels on its longer side (1: no grid,
                                   interpolation off) */
    int plan_world;             /* the world's light was evaluated */
    char world_reason[160];     /* why it was not, or what of it was left out; empty if none */
    int plan_emitters;          /* emissive surfaces lit the others */
    int plan_specular;          /* materials whose specular lobe the lights were shaded with
                                   (0: no specular work; rough-1, specular-0 and diffuse-only
                                   materials have none) */
    char emit_reason[160];      /* why they did not; empty if they did */
    int faces_rendered;         /* light-view faces rasterized (shadow maps and RSMs) */
    int n_plan;                 /* entries in plan (min(n_lights, RSM_MAX_LIGHTS_PLAN)), or in
                                   plan_all when given (min(n_lights, plan_all_capacity)) */
    rsm_light_plan plan[RSM_MAX_LIGHTS_PLAN];
    /* Many lights (more than 16: the plan keeps maps for the few that matter alone, and
       samples the rest from a light tree, shadowed by rays). */
    int lights_mapped;          /* lights rendered with their own maps or direct light */
    int lights_by_ray;          /* lights sampled from the light tree */
    int64_t many_rays;          /* shadow rays traced toward them at the pixels */
    char lights_summary[160];   /* every light, grouped: "400 point lights: 3 mapped, 397 by ray" */
    /* Where the plan went instead of `plan`: rsm_output's light_plan when given (NULL: in
       `plan`), and its room. Written by rsm_render, not read. */
    rsm_light_plan *plan_all;
    int plan_all_capacity;
} rsm_stats;

typedef struct rsm_callbacks {
    /* Called from the calling thread between pieces of work, a few times a second;
       return nonzero to cancel. NULL: never cancelled. */
    int (*progress)(void *user, float fraction);
    void *progress_user;
    /* Allocator; NULL alloc means malloc/free. */
    void *(*alloc)(void *user, size_t size);
    void (*free)(void *user, void *ptr);
    void *alloc_user;
} rsm_callbacks;

enum { RSM_ERROR_LEN = 256 };

/* Checks the scene and settings, renders, fills the planes of `out` and `stats`.
   `stats` may be NULL. `error` (RSM_ERROR_LEN chars, may be NULL) gets the reason of a failure. */
rsm_status rsm_render(const rsm_scene *scene, const rsm_settings *settings, rsm_output *out,
                      rsm_stats *stats, const rsm_callbacks *callbacks, char *error);

/* Checks only the settings' ranges and that a render of this size fits in memory, before anyone
   allocates the output planes (`n_triangles` and `n_light_faces`, the shadow map and RSM faces
   of all lights, may be 0 when not yet known). */
rsm_status rsm_check_settings(const rsm_settings *settings, size_t n_triangles, size_t n_light_faces,
                              char *error);

/* What this process can still allocate, bytes: the least of MemAvailable (/proc/meminfo) and
   the room (limit - usage) of its memory cgroups, v2 and v1, less an eighth of that and at
   least 256 MiB for what others allocate meanwhile. 0 when unknown. memory_limit 0 means this,
   read when the render starts. */
double rsm_available_memory(void);

/* Bytes the core will allocate for a render of this size (the output planes not included). */
double rsm_memory_estimate(const rsm_settings *settings, size_t n_vertices, size_t n_triangles,
                           size_t n_light_faces);

/* The Sky Texture node's Nishita sky (Cycles' model, as in Blender 3.4 and 4.5) as an
   equirectangular world map for rsm_scene.world_map (identity world_map_rotation): what Cycles
   shows in each direction, sky and sun disc, linear RGB, before the Background's strength.
   Angles in radians, as the node's properties. The disc is far smaller than a texel: a texel
   near it holds its mean radiance over the texel, which keeps the sun's power (rsm_sky.c). */
typedef struct rsm_sky {
    float sun_elevation;  /* any finite angle, as Cycles wraps it */
    float sun_rotation;   /* the node's: the sun turned about +z from +y toward +x */
    float sun_size;       /* angular diameter, [0, pi/2] (Cycles draws at least 0.0005) */
    float sun_intensity;  /* the disc's multiplier, >= 0 */
    int sun_disc;         /* 0: no disc */
    float altitude;       /* m, clamped to [1, 59999] as Cycles */
    float air_density, dust_density, ozone_density; /* [0, 1000], 1 = Earth's */
} rsm_sky;

/* What rsm_sky_map says of the sun: its direction (unit, world) and the irradiance its disc
   gives a surface facing it, W/m^2 (0 without a disc), before the Background's strength. */
typedef struct rsm_sky_sun {
    float direction[3];
    float irradiance[3];
} rsm_sky_sun;

enum { RSM_SKY_MAX_WIDTH = 16384 };

/* Fills rgb (height x width x 3 floats, row 0 at the bottom) with the sky; width in
   [2, RSM_SKY_MAX_WIDTH], height in [1, RSM_SKY_MAX_WIDTH / 2]; threads 0 = all cores. `sun`
   may be NULL. Refuses non-finite or out-of-range parameters (RSM_ERR_INVALID, `error` names
   the field). */
rsm_status rsm_sky_map(const rsm_sky *sky, int width, int height, int threads, float *rgb,
                       rsm_sky_sun *sun, char *error);

/* The Sky Texture node's Preetham sky, likewise (no sun disc): the sun toward sun_direction
   (the node's, finite, any length but 0), turbidity finite in [0, 1000]. */
rsm_status rsm_sky_preetham_map(const float sun_direction[3], float turbidity, int width,
                                int height, int threads, float *rgb, char *error);

#ifdef __cplusplus
}
#endif
#endif
