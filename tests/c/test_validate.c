/* test_validate.c: every check of rsm_validate.c is hit by a bad value, returns RSM_ERR_INVALID
 * and names the field; memory that cannot fit is refused up front; an empty scene renders. */
#include "test_util.h"

#include <float.h>
#include <stddef.h>
#include <sys/stat.h>
#include <unistd.h>

#include "rsm_context.h"
#include "rsm_validate.h"

/* A small valid scene: a floor quad, a lit box side, one light of each type. */
static void build_good(tu_scene *s)
{
    tu_scene_init(s);
    int m0 = tu_material(s, 0.8f, 0.8f, 0.8f, 0, 0, 0);
    int m1 = tu_material(s, 0.2f, 0.5f, 0.9f, 0.1f, 0, 0);
    const float c0[3] = {-2, -2, 0}, u0[3] = {4, 0, 0}, v0[3] = {0, 4, 0};
    tu_quad(s, c0, u0, v0, m0);
    const float c1[3] = {-1, 1, 0}, u1[3] = {2, 0, 0}, v1[3] = {0, 0, 1.5f};
    tu_quad(s, c1, u1, v1, m1);
    for (size_t i = 0; i < s->nv; i++) s->normals[3 * i + 2] = i < 4 ? 1.0f : 0.0f;
    float *l = tu_light(s, RSM_LIGHT_POINT, 100.0f);
    tu_light_pos(l, 0.5f, -0.5f, 2.0f);
    l = tu_light(s, RSM_LIGHT_SPOT, 200.0f);
    tu_light_pos(l, -0.5f, -1.0f, 2.5f);
    l = tu_light(s, RSM_LIGHT_SUN, 2.0f);
    tu_light_dir(l, 0.3f, 0.2f, -1.0f);
    l = tu_light(s, RSM_LIGHT_AREA, 50.0f);
    tu_light_pos(l, 0.0f, 0.0f, 2.0f);
    const float eye[3] = {0, -5, 3}, target[3] = {0, 0, 0.5f}, up[3] = {0, 0, 1};
    tu_camera_look_at(&s->camera, 0, eye, target, up);
    s->camera.plane[0] = -0.5f;
    s->camera.plane[1] = 0.5f;
    s->camera.plane[2] = -0.4f;
    s->camera.plane[3] = 0.4f;
    s->camera.clip_start = 0.1f;
    s->camera.clip_end = 100.0f;
    s->background[0] = 0.05f;
    s->background[1] = 0.1f;
    s->background[2] = 0.2f;
}

static void good_settings(rsm_settings *set)
{
    tu_settings(set, 24, 20);
    set->samples = 16;
    set->map_size = 16;
    set->shadow_map_size = 64;
}

/* Renders and expects `want`, with `field` in the error sentence. Settings that are meant to
   be refused may ask for any size: then no plane is passed, so that a check that wrongly
   lets them through cannot write past a buffer. */
static void expect(const tu_scene *s, const rsm_settings *set, rsm_status want, const char *field,
                   const char *what)
{
    rsm_scene sc = tu_scene_view(s);
    const int small = set->width >= 1 && set->width <= 64 && set->height >= 1 && set->height <= 64;
    tu_image im;
    tu_image_alloc(&im, small ? set->width : 1, small ? set->height : 1);
    rsm_output none;
    memset(&none, 0, sizeof none);
    char error[RSM_ERROR_LEN];
    memset(error, 'x', sizeof error);
    rsm_status st = rsm_render(&sc, set, small ? &im.out : &none, NULL, NULL, error);
    if (st != want) {
        TU_FAIL_AT("%s: status %s, expected %s (error: \"%.*s\")", what, tu_status_name(st),
                   tu_status_name(want), RSM_ERROR_LEN - 1, error);
    } else if (want != RSM_OK) {
        CHECK_MSG(memchr(error, '\0', sizeof error) != NULL, "%s: the error is not terminated", what);
        if (memchr(error, '\0', sizeof error) && !strstr(error, field))
            TU_FAIL_AT("%s: the error \"%s\" does not name \"%s\"", what, error, field);
    }
    tu_image_free(&im);
}

#define EXPECT_BAD(s, set, field, what) expect((s), (set), RSM_ERR_INVALID, (field), (what))

static void test_good_scene_renders(void)
{
    tu_scene s;
    build_good(&s);
    rsm_settings set;
    good_settings(&set);
    expect(&s, &set, RSM_OK, "", "the good scene");
}

static void test_positions_and_normals(void)
{
    const float bad[] = {NAN, INFINITY, -INFINITY};
    for (int b = 0; b < 3; b++)
        for (int c = 0; c < 3; c++) {
            tu_scene s;
            build_good(&s);
            rsm_settings set;
            good_settings(&set);
            s.positions[3 * 5 + c] = bad[b];
            EXPECT_BAD(&s, &set, "positions[5]", "non-finite position");
            build_good(&s);
            s.normals[3 * 6 + c] = bad[b];
            EXPECT_BAD(&s, &set, "normals[6]", "non-finite normal");
        }
    tu_scene s;
    build_good(&s);
    rsm_settings set;
    good_settings(&set);
    s.positions[3 * 2 + 1] = -2e8f;
    EXPECT_BAD(&s, &set, "positions[2]", "position beyond 1e8 m");
    /* Exactly at the limit is fine. */
    build_good(&s);
    s.positions[3 * 7] = RSM_MAX_COORD;
    expect(&s, &set, RSM_OK, "", "position at the limit");
}

static void test_triangles_and_materials(void)
{
    tu_scene s;
    rsm_settings set;
    good_settings(&set);

    build_good(&s);
    s.triangles[3 * 2 + 1] = (uint32_t)s.nv;
    EXPECT_BAD(&s, &set, "triangles[2][1]", "vertex index = n_vertices");
    build_good(&s);
    s.triangles[3 * 3 + 2] = 0xFFFFFFFFu;
    EXPECT_BAD(&s, &set, "triangles[3][2]", "vertex index 2^32 - 1");

    build_good(&s);
    s.tri_material[1] = (int32_t)s.nm;
    EXPECT_BAD(&s, &set, "tri_material[1]", "material index = n_materials");
    build_good(&s);
    s.tri_material[3] = -1;
    EXPECT_BAD(&s, &set, "tri_material[3]", "negative material index");
    build_good(&s);
    s.tri_material[0] = INT32_MIN;
    EXPECT_BAD(&s, &set, "tri_material[0]", "material index INT32_MIN");
    build_good(&s);
    s.nm = 0;
    EXPECT_BAD(&s, &set, "materials", "triangles without materials");

    const float bad_albedo[] = {1.0001f, -0.001f, NAN, INFINITY};
    for (int b = 0; b < 4; b++)
        for (int c = 0; c < 3; c++) {
            build_good(&s);
            s.albedo[3 * 1 + c] = bad_albedo[b];
            char field[32];
            snprintf(field, sizeof field, "mat_albedo[1][%d]", c);
            EXPECT_BAD(&s, &set, field, "albedo out of [0, 1]");
        }
    const float bad_emission[] = {-1e-6f, NAN, INFINITY, 1e21f};
    for (int b = 0; b < 4; b++)
        for (int c = 0; c < 3; c++) {
            build_good(&s);
            s.emission[3 * 0 + c] = bad_emission[b];
            char field[32];
            snprintf(field, sizeof field, "mat_emission[0][%d]", c);
            EXPECT_BAD(&s, &set, field, "bad emission");
        }
}

static void test_null_arrays_and_counts(void)
{
    tu_scene s;
    build_good(&s);
    rsm_settings set;
    good_settings(&set);
    rsm_scene sc = tu_scene_view(&s);
    tu_image im;
    tu_image_alloc(&im, set.width, set.height);
    char error[RSM_ERROR_LEN];
    const char *names[] = {"positions", "normals", "triangles", "tri_material", "mat_albedo",
                           "mat_emission", "lights"};
    for (int i = 0; i < 7; i++) {
        rsm_scene bad = sc;
        const void **field[] = {(const void **)&bad.positions, (const void **)&bad.normals,
                                (const void **)&bad.triangles, (const void **)&bad.tri_material,
                                (const void **)&bad.mat_albedo, (const void **)&bad.mat_emission,
                                (const void **)&bad.lights};
        *field[i] = NULL;
        rsm_status st = rsm_render(&bad, &set, &im.out, NULL, NULL, error);
        CHECK_STATUS(st, RSM_ERR_INVALID, error);
        if (st == RSM_ERR_INVALID && !strstr(error, "NULL"))
            TU_FAIL_AT("NULL %s: the error \"%s\" says nothing of NULL", names[i], error);
    }
    /* Counts over the limits are refused before any array is read. */
    rsm_scene big = sc;
    big.n_vertices = (size_t)RSM_MAX_ELEMENTS + 1;
    CHECK_STATUS(rsm_render(&big, &set, &im.out, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK_HAS(error, "vertices");
    big = sc;
    big.n_triangles = SIZE_MAX;
    CHECK_STATUS(rsm_render(&big, &set, &im.out, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK_HAS(error, "triangles");
    big = sc;
    big.n_materials = (size_t)RSM_MAX_ELEMENTS + 1;
    CHECK_STATUS(rsm_render(&big, &set, &im.out, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK_HAS(error, "materials");
    big = sc;
    big.n_lights = 65537;
    CHECK_STATUS(rsm_render(&big, &set, &im.out, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK_HAS(error, "lights");
    /* Missing arguments. */
    CHECK_STATUS(rsm_render(NULL, &set, &im.out, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK_STATUS(rsm_render(&sc, NULL, &im.out, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK_STATUS(rsm_render(&sc, &set, NULL, NULL, NULL, error), RSM_ERR_INVALID, error);
    CHECK(error[0] != '\0');
    /* A NULL error buffer is allowed. */
    CHECK_INT_EQ(rsm_render(NULL, &set, &im.out, NULL, NULL, NULL), RSM_ERR_INVALID);
    tu_image_free(&im);
}

/* The light columns by name, from the header's own list. */
static const char *const COLUMN[] = {
#define X_NAME(name) #name,
    RSM_LIGHT_COLUMNS(X_NAME)
#undef X_NAME
};

static void bad_light(int type, int column, float value, const char *field, const char *what)
{
    tu_scene s;
    build_good(&s);
    rsm_settings set;
    good_settings(&set);
    /* The light under test is light 2, of the given type. */
    float *row = s.lights + 2 * RSM_LIGHT_STRIDE;
    row[RSM_L_type] = (float)type;
    row[column] = value;
    char where[96];
    snprintf(where, sizeof where, "lights[2].%s", field);
    char label[160];
    snprintf(label, sizeof label, "%s (type %d, %s = %g)", what, type, COLUMN[column], value);
    EXPECT_BAD(&s, &set, field[0] ? where : "lights[2]", label);
}

static void test_light_columns(void)
{
    /* Every column refuses NaN and both infinities, naming the column. */
    for (int c = 0; c < RSM_LIGHT_STRIDE; c++) {
        bad_light(RSM_LIGHT_SPOT, c, NAN, COLUMN[c], "NaN column");
        bad_light(RSM_LIGHT_POINT, c, INFINITY, COLUMN[c], "Inf column");
        bad_light(RSM_LIGHT_AREA, c, -INFINITY, COLUMN[c], "-Inf column");
    }
    const float bad_types[] = {-1.0f, 4.0f, 0.5f, 2.0001f, 1e9f};
    for (int i = 0; i < 5; i++) bad_light(RSM_LIGHT_POINT, RSM_L_type, bad_types[i], "type", "bad type");
    for (int c = 0; c < 3; c++) {
        bad_light(RSM_LIGHT_POINT, RSM_L_power_r + c, -1.0f, COLUMN[RSM_L_power_r + c], "negative power");
        bad_light(RSM_LIGHT_SUN, RSM_L_power_r + c, -1e-6f, COLUMN[RSM_L_power_r + c], "negative power");
        bad_light(RSM_LIGHT_SPOT, RSM_L_power_r + c, 1e21f, COLUMN[RSM_L_power_r + c], "huge power");
        bad_light(RSM_LIGHT_AREA, RSM_L_pos_x + c, 1.5e8f, COLUMN[RSM_L_pos_x + c], "far position");
    }
    /* A zero or tiny direction (squared length <= 1e-12): the message names the direction. */
    for (int type = 0; type < 4; type++) {
        tu_scene s;
        build_good(&s);
        rsm_settings set;
        good_settings(&set);
        float *row = s.lights + 2 * RSM_LIGHT_STRIDE;
        row[RSM_L_type] = (float)type;
        tu_light_dir(row, 0.0f, 0.0f, 0.0f);
        EXPECT_BAD(&s, &set, "direction", "zero direction");
        tu_light_dir(row, 1e-7f, 0.0f, -1e-7f);
        EXPECT_BAD(&s, &set, "direction", "tiny direction");
    }
    bad_light(RSM_LIGHT_POINT, RSM_L_radius, -0.1f, "radius", "negative radius");
    bad_light(RSM_LIGHT_AREA, RSM_L_radius, 2e6f, "radius", "huge radius");
    bad_light(RSM_LIGHT_SUN, RSM_L_radius, 3.2f, "radius", "sun angle over pi");
    bad_light(RSM_LIGHT_SPOT, RSM_L_spot_size, 0.0f, "spot_size", "spot size 0");
    bad_light(RSM_LIGHT_SPOT, RSM_L_spot_size, -0.5f, "spot_size", "negative spot size");
    bad_light(RSM_LIGHT_SPOT, RSM_L_spot_size, 3.15f, "spot_size", "spot size over pi");
    bad_light(RSM_LIGHT_SPOT, RSM_L_spot_blend, 1.01f, "spot_blend", "blend over 1");
    bad_light(RSM_LIGHT_POINT, RSM_L_spot_blend, -0.01f, "spot_blend", "negative blend");
    /* The size message names both extents at once: "lights[2] size (x, y)". */
    bad_light(RSM_LIGHT_AREA, RSM_L_size_x, -1.0f, "", "negative size_x");
    bad_light(RSM_LIGHT_AREA, RSM_L_size_y, -1.0f, "", "negative size_y");
    bad_light(RSM_LIGHT_AREA, RSM_L_size_y, 2e6f, "", "huge size_y");
    bad_light(RSM_LIGHT_AREA, RSM_L_shape, 2.0f, "shape", "bad shape");
    bad_light(RSM_LIGHT_AREA, RSM_L_shape, 0.5f, "shape", "fractional shape");
    bad_light(RSM_LIGHT_AREA, RSM_L_shape, -1.0f, "shape", "negative shape");
    bad_light(RSM_LIGHT_POINT, RSM_L_use_shadow, 2.0f, "use_shadow", "use_shadow 2");
    bad_light(RSM_LIGHT_SUN, RSM_L_use_shadow, 0.5f, "use_shadow", "use_shadow 0.5");
    bad_light(RSM_LIGHT_SPOT, RSM_L_spot_cos, 2.0f, "spot_cos", "spot_cos 2");
    bad_light(RSM_LIGHT_SPOT, RSM_L_spot_cos, 0.5f, "spot_cos", "spot_cos 0.5");
    bad_light(RSM_LIGHT_SPOT, RSM_L_use_rsm, 2.0f, "use_rsm", "use_rsm 2");
    bad_light(RSM_LIGHT_SPOT, RSM_L_use_rsm, -1.0f, "use_rsm", "use_rsm -1");
    bad_light(RSM_LIGHT_POINT, RSM_L_map_size, 3.5f, "map_size", "map_size 3.5");
    bad_light(RSM_LIGHT_POINT, RSM_L_map_size, -1.0f, "map_size", "map_size -1");
    bad_light(RSM_LIGHT_POINT, RSM_L_map_size, 0.5f, "map_size", "map_size 0.5");
    bad_light(RSM_LIGHT_POINT, RSM_L_map_size, (float)RSM_MAX_MAP_SIZE + 1.0f, "map_size",
              "map_size over the limit");

    /* The size check reports both extents; a check that it names the light. */
    tu_scene s;
    build_good(&s);
    rsm_settings set;
    good_settings(&set);
    s.lights[2 * RSM_LIGHT_STRIDE + RSM_L_size_x] = -3.0f;
    EXPECT_BAD(&s, &set, "size", "negative size names size");
    /* Values at the edges of their ranges are accepted. */
    build_good(&s);
    float *row = s.lights + 1 * RSM_LIGHT_STRIDE; /* the spot */
    row[RSM_L_spot_size] = 3.1415927f;
    row[RSM_L_spot_blend] = 1.0f;
    row[RSM_L_map_size] = 8.0f;
    s.lights[2 * RSM_LIGHT_STRIDE + RSM_L_radius] = 3.1415927f; /* the sun */
    s.lights[3 * RSM_LIGHT_STRIDE + RSM_L_size_x] = 0.0f;      /* the area light: no size */
    s.lights[3 * RSM_LIGHT_STRIDE + RSM_L_shape] = 1.0f;
    s.lights[0 * RSM_LIGHT_STRIDE + RSM_L_power_g] = 0.0f;
    expect(&s, &set, RSM_OK, "", "values at the edges of their ranges");
}

static void test_camera(void)
{
    tu_scene s;
    rsm_settings set;
    good_settings(&set);
    const float bad[] = {NAN, INFINITY, -INFINITY};
    for (int i = 0; i < 16; i++) {
        build_good(&s);
        s.camera.to_world[i] = bad[i % 3];
        char field[32];
        snprintf(field, sizeof field, "camera.to_world[%d]", i);
        EXPECT_BAD(&s, &set, field, "non-finite camera matrix");
    }
    /* Singular rotations: all zero, two equal columns, a zero column. */
    build_good(&s);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) s.camera.to_world[4 * r + c] = 0.0f;
    EXPECT_BAD(&s, &set, "singular", "zero camera rotation");
    build_good(&s);
    for (int r = 0; r < 3; r++) s.camera.to_world[4 * r + 1] = s.camera.to_world[4 * r + 0];
    EXPECT_BAD(&s, &set, "camera.to_world", "rank-2 camera rotation");
    build_good(&s);
    for (int r = 0; r < 3; r++) s.camera.to_world[4 * r + 2] = 0.0f;
    EXPECT_BAD(&s, &set, "camera.to_world", "camera without a Z axis");

    build_good(&s);
    s.camera.ortho = 2;
    EXPECT_BAD(&s, &set, "camera.ortho", "ortho 2");
    build_good(&s);
    s.camera.ortho = -1;
    EXPECT_BAD(&s, &set, "camera.ortho", "ortho -1");
    for (int i = 0; i < 4; i++) {
        build_good(&s);
        s.camera.plane[i] = bad[i % 3];
        char field[32];
        snprintf(field, sizeof field, "camera.plane[%d]", i);
        EXPECT_BAD(&s, &set, field, "non-finite image plane");
    }
    build_good(&s);
    s.camera.plane[0] = s.camera.plane[1];
    EXPECT_BAD(&s, &set, "camera.plane", "left == right");
    build_good(&s);
    s.camera.plane[0] = 1.0f;
    s.camera.plane[1] = -1.0f;
    EXPECT_BAD(&s, &set, "camera.plane", "left > right");
    build_good(&s);
    s.camera.plane[3] = s.camera.plane[2];
    EXPECT_BAD(&s, &set, "camera.plane", "bottom == top");
    build_good(&s);
    s.camera.plane[2] = 0.5f;
    s.camera.plane[3] = 0.4f;
    EXPECT_BAD(&s, &set, "camera.plane", "bottom > top");

    /* Clip range: start 0 is only allowed for an orthographic camera. */
    build_good(&s);
    s.camera.clip_start = 0.0f;
    EXPECT_BAD(&s, &set, "clip", "perspective clip start 0");
    build_good(&s);
    s.camera.clip_start = -0.1f;
    EXPECT_BAD(&s, &set, "clip", "perspective clip start < 0");
    build_good(&s);
    s.camera.ortho = 1;
    s.camera.clip_start = -0.1f;
    EXPECT_BAD(&s, &set, "clip", "ortho clip start < 0");
    build_good(&s);
    s.camera.clip_end = s.camera.clip_start;
    EXPECT_BAD(&s, &set, "clip", "clip end == start");
    build_good(&s);
    s.camera.clip_start = NAN;
    EXPECT_BAD(&s, &set, "clip", "clip start NaN");
    build_good(&s);
    s.camera.clip_end = INFINITY;
    EXPECT_BAD(&s, &set, "clip", "clip end Inf");
    build_good(&s);
    s.camera.ortho = 1;
    s.camera.clip_start = 0.0f;
    s.camera.plane[0] = -3.0f;
    s.camera.plane[1] = 3.0f;
    s.camera.plane[2] = -2.0f;
    s.camera.plane[3] = 2.0f;
    expect(&s, &set, RSM_OK, "", "orthographic camera with clip start 0");

    const float bad_bg[] = {NAN, -0.01f, INFINITY, 1e21f};
    for (int b = 0; b < 4; b++)
        for (int c = 0; c < 3; c++) {
            build_good(&s);
            s.background[c] = bad_bg[b];
            char field[32];
            snprintf(field, sizeof field, "background[%d]", c);
            EXPECT_BAD(&s, &set, field, "bad background");
            build_good(&s);
            s.world[c] = bad_bg[b];
            snprintf(field, sizeof field, "world[%d]", c);
            EXPECT_BAD(&s, &set, field, "bad world");
        }
}

/* Bad values for each setting, by name: every field of RSM_SETTINGS must have a case and every
   case a field (the fields are reached through the header's own list, so a case for a field
   that is added or removed is a failure to update this table, never a compile error). */
typedef struct setting_case {
    const char *name;
    double bad[4];
    int n_bad;
} setting_case;

#define CASE(f, ...) {#f, {__VA_ARGS__}, sizeof((double[]){__VA_ARGS__}) / sizeof(double)}

static const setting_case SETTING_CASES[] = {
    CASE(width, 0, -1, 65537, -2147483647.0 - 1.0),
    CASE(height, 0, -5, 65537, 2147483647.0),
    CASE(aa_samples, 0, -1, 257),
    CASE(threads, -1, 257),
    CASE(indirect, -1, 2),
    CASE(samples, 0, -1, 65537),
    CASE(radius, 0.0, -1.0, 4.5, NAN),
    CASE(map_size, 0, -1, 8193),
    CASE(shadow_map_size, 0, -1, 8193),
    CASE(interpolation, -1, 2),
    CASE(interp_step, 0, -1, 65),
    CASE(weighting, -1, 3),
    CASE(brute_force, -1, 2),
    CASE(visibility, -1, 3),
    CASE(visibility_rays, 0, 4097),
    CASE(world_samples, 0, -1, 4097),
    CASE(bounces, 0, -1, 17),
    CASE(bounce_points, 0, -1, (1 << 20) + 1),
    CASE(emitter_samples, 0, -1, 4097),
    CASE(film_transparent, -1, 2),
    CASE(prune_radiance, -1e-9, NAN, INFINITY, 1e31),
    CASE(force_all, -1, 2),
    CASE(albedo_cache, -1, 2),
    CASE(memory_limit, -1.0, NAN, INFINITY, -INFINITY),
};
enum { N_SETTING_CASES = sizeof SETTING_CASES / sizeof SETTING_CASES[0] };

/* Sets the field called `name`; 0 if there is none. Int fields only get values in int range. */
static int set_value(rsm_settings *s, const char *name, double v)
{
#define X_SET(type, field, def)                                                              \
    if (strcmp(name, #field) == 0) {                                                         \
        s->field = (type)v;                                                                  \
        return 1;                                                                            \
    }
    RSM_SETTINGS(X_SET)
#undef X_SET
    return 0;
}

static void test_settings(void)
{
    /* Every setting of the header has a case here (seed takes any value), and back. */
    static const char *const FIELDS[] = {
#define X_FIELD(type, name, def) #name,
        RSM_SETTINGS(X_FIELD)
#undef X_FIELD
    };
    for (size_t f = 0; f < sizeof FIELDS / sizeof FIELDS[0]; f++) {
        int found = strcmp(FIELDS[f], "seed") == 0;
        for (int c = 0; c < N_SETTING_CASES; c++) found |= strcmp(FIELDS[f], SETTING_CASES[c].name) == 0;
        CHECK_MSG(found, "setting %s has no bad-value case in this test", FIELDS[f]);
    }
    for (int c = 0; c < N_SETTING_CASES; c++) {
        rsm_settings probe;
        rsm_settings_default(&probe);
        CHECK_MSG(set_value(&probe, SETTING_CASES[c].name, 0.0),
                  "this test has a case for setting %s, which rsm.h does not have", SETTING_CASES[c].name);
    }
    tu_scene s;
    build_good(&s);
    for (int c = 0; c < N_SETTING_CASES; c++)
        for (int b = 0; b < SETTING_CASES[c].n_bad; b++) {
            rsm_settings set;
            good_settings(&set);
            if (!set_value(&set, SETTING_CASES[c].name, SETTING_CASES[c].bad[b])) continue;
            char field[64], what[96];
            /* "setting map_size =" is not a part of "setting shadow_map_size =". */
            snprintf(field, sizeof field, "setting %s =", SETTING_CASES[c].name);
            snprintf(what, sizeof what, "setting %s = %g", SETTING_CASES[c].name, SETTING_CASES[c].bad[b]);
            EXPECT_BAD(&s, &set, field, what);
            /* rsm_check_settings says the same before the planes exist. */
            char error[RSM_ERROR_LEN];
            CHECK_STATUS(rsm_check_settings(&set, 0, 0, error), RSM_ERR_INVALID, error);
            CHECK_HAS(error, SETTING_CASES[c].name);
        }
    /* The extremes of each range are accepted by rsm_check_settings. */
    rsm_settings set;
    good_settings(&set);
    set.width = 65536;
    set.height = 1;
    set.aa_samples = 1;
    set.threads = 256;
    set.samples = 65536;
    set.radius = 4.0f;
    set.interp_step = 64;
    set.memory_limit = 0.0;
    char error[RSM_ERROR_LEN];
    CHECK_STATUS(rsm_check_settings(&set, 10, 2, error), RSM_OK, error);
    /* The defaults are valid and a default render fits in memory. */
    rsm_settings_default(&set);
    CHECK_STATUS(rsm_check_settings(&set, 1000, 4, error), RSM_OK, error);
    /* More than 2^31 camera samples is refused, even with unlimited memory. */
    good_settings(&set);
    set.width = 65536;
    set.height = 65536;
    set.aa_samples = 2;
    set.memory_limit = 1e30;
    CHECK_STATUS(rsm_check_settings(&set, 0, 0, error), RSM_ERR_INVALID, error);
    CHECK_HAS(error, "samples");
}

/* A render too large for memory is refused before anything is allocated: quickly, with
   RSM_ERR_NOMEM and a sentence, however it got too large. Should the check let it through, the
   allocator below refuses anything over 64 MiB and the progress callback cancels, so that the
   test fails instead of filling the machine's memory. */
typedef struct guard { int allocs; } guard;
static void *guard_alloc(void *user, size_t size)
{
    ((guard *)user)->allocs++;
    return size > ((size_t)64 << 20) ? NULL : malloc(size);
}
static void guard_free(void *user, void *p) { (void)user; free(p); }
static int cancel_now(void *user, float f) { (void)user; (void)f; return 1; }

static void expect_nomem(const rsm_settings *set, const tu_scene *s, const char *what)
{
    rsm_scene sc = tu_scene_view(s);
    rsm_output none; /* no planes: nothing is written even if the render went ahead */
    memset(&none, 0, sizeof none);
    guard g = {0};
    rsm_callbacks cb = {cancel_now, NULL, guard_alloc, guard_free, &g};
    char error[RSM_ERROR_LEN];
    double t0 = tu_now();
    rsm_status st = rsm_render(&sc, set, &none, NULL, &cb, error);
    double dt = tu_now() - t0;
    if (st != RSM_ERR_NOMEM)
        TU_FAIL_AT("%s: status %s, expected RSM_ERR_NOMEM (error: \"%s\")", what, tu_status_name(st),
                   st == RSM_OK ? "" : error);
    else
        CHECK_HAS(error, "GiB");
    CHECK_MSG(g.allocs == 0, "%s: %d allocations before the render was refused", what, g.allocs);
    CHECK_MSG(dt < 0.1, "%s: took %.3f s to refuse", what, dt);
}

static void test_too_large_for_memory(void)
{
    tu_scene s;
    build_good(&s);
    rsm_settings set;
    good_settings(&set);
    /* The camera's buffers. */
    set.width = 20000;
    set.height = 20000;
    set.memory_limit = 1024.0 * 1024.0 * 1024.0;
    expect_nomem(&set, &s, "20000 x 20000 in 1 GiB");
    /* The default limit, what the machine can still give (at most its physical memory):
       46000^2 pixels need over 150 GiB. */
    if (rsm_physical_memory() < 150.0 * 1073741824.0) {
        set.width = set.height = 46000;
        set.memory_limit = 0.0;
        expect_nomem(&set, &s, "46000 x 46000 with the default limit");
    }
    /* The shadow maps: 4 lights x 6 faces x 8192^2 x 4 bytes. */
    good_settings(&set);
    set.shadow_map_size = 8192;
    set.memory_limit = 1024.0 * 1024.0 * 1024.0;
    expect_nomem(&set, &s, "8192^2 shadow maps in 1 GiB");
    /* The RSMs from the scene setting. */
    good_settings(&set);
    set.map_size = 8192;
    set.memory_limit = 1024.0 * 1024.0 * 1024.0;
    expect_nomem(&set, &s, "8192^2 RSMs in 1 GiB");
    /* The RSM of one light whose own map_size column asks for 8192^2 texels (6 faces of a
       point light, ~16 GiB), while the scene setting is small. */
    good_settings(&set);
    set.memory_limit = 256.0 * 1024.0 * 1024.0;
    s.lights[0 * RSM_LIGHT_STRIDE + RSM_L_map_size] = 8192.0f;
    expect_nomem(&set, &s, "a point light with map_size 8192 in 256 MiB");

    /* rsm_check_settings refuses the same, and the estimate grows with what it counts. */
    char error[RSM_ERROR_LEN];
    good_settings(&set);
    set.width = set.height = 20000;
    CHECK_STATUS(rsm_check_settings(&set, 0, 0, error), RSM_ERR_NOMEM, error);
    good_settings(&set);
    double e0 = rsm_memory_estimate(&set, 100, 100, 1);
    CHECK(rsm_memory_estimate(&set, 100, 100, 2) > e0);
    CHECK(rsm_memory_estimate(&set, 100, 100000, 1) > e0);
    set.width *= 2;
    CHECK(rsm_memory_estimate(&set, 100, 100, 1) > e0);
}

/* The default limit is what the machine can still give: some memory, less than it has. */
static void test_available_memory(void)
{
    const double available = rsm_available_memory(), physical = rsm_physical_memory();
    CHECK_MSG(available > 0.0, "available memory unknown (%g)", available);
    CHECK_MSG(available < physical, "%g bytes available of %g", available, physical);
}

/* Writes text to root/path, making its directories. */
static void put_file(const char *root, const char *path, const char *text)
{
    char full[1024];
    snprintf(full, sizeof full, "%s%s", root, path);
    for (char *c = full + 1; *c; c++)
        if (*c == '/') {
            *c = '\0';
            mkdir(full, 0700);
            *c = '/';
        }
    FILE *f = fopen(full, "w");
    CHECK_MSG(f != NULL, "cannot write %s", full);
    if (f) {
        fputs(text, f);
        fclose(f);
    }
}

/* The cgroup limits over MemAvailable, in made-up /proc and cgroup trees: v2 with a parent
   tighter than the process's own cgroup, v1 mounted at a container's own part of the
   hierarchy, no limit, and nothing to read. */
static void test_available_memory_in_cgroups(void)
{
    const double MiB = 1048576.0;
    const char *meminfo = "MemTotal: 16777216 kB\nMemFree: 1000 kB\nMemAvailable: 8388608 kB\n";
    char root[] = "/tmp/rsm-memtest-XXXXXX";
    CHECK(mkdtemp(root) != NULL);
    char v2[64], v1[64], none[64], empty[64];
    snprintf(v2, sizeof v2, "%s/v2", root);
    snprintf(v1, sizeof v1, "%s/v1", root);
    snprintf(none, sizeof none, "%s/none", root);
    snprintf(empty, sizeof empty, "%s/empty", root);

    put_file(v2, "/proc/meminfo", meminfo);
    put_file(v2, "/proc/self/cgroup", "0::/user.slice/app.scope\n");
    put_file(v2, "/proc/self/mountinfo",
             "25 1 0:22 / / rw - ext4 /dev/root rw\n"
             "30 25 0:26 / /sys/fs/cgroup rw,nosuid - cgroup2 cgroup2 rw,nsdelegate\n");
    put_file(v2, "/sys/fs/cgroup/user.slice/app.scope/memory.max", "2147483648\n");
    put_file(v2, "/sys/fs/cgroup/user.slice/app.scope/memory.current", "536870912\n");
    put_file(v2, "/sys/fs/cgroup/user.slice/memory.max", "3221225472\n");
    put_file(v2, "/sys/fs/cgroup/user.slice/memory.current", "2147483648\n");
    /* min(8 GiB, 1.5 GiB, 1 GiB) less max(256 MiB, 1/8). */
    CHECK_NEAR(rsm_available_memory_at(v2) / MiB, 1024.0 - 256.0, 1e-6);
    put_file(v2, "/sys/fs/cgroup/user.slice/memory.max", "max\n");
    CHECK_NEAR(rsm_available_memory_at(v2) / MiB, 1536.0 - 256.0, 1e-6);

    put_file(v1, "/proc/meminfo", meminfo);
    put_file(v1, "/proc/self/cgroup", "5:cpu,cpuacct:/docker/abc\n4:memory:/docker/abc\n");
    put_file(v1, "/proc/self/mountinfo",
             "35 32 0:32 /docker/abc /sys/fs/cgroup/cpu rw - cgroup cgroup rw,cpu,cpuacct\n"
             "36 32 0:33 /docker/abc /sys/fs/cgroup/memory rw - cgroup cgroup rw,memory\n");
    put_file(v1, "/sys/fs/cgroup/memory/memory.limit_in_bytes", "4294967296\n");
    put_file(v1, "/sys/fs/cgroup/memory/memory.usage_in_bytes", "1073741824\n");
    CHECK_NEAR(rsm_available_memory_at(v1) / MiB, 3072.0 - 384.0, 1e-6);

    put_file(none, "/proc/meminfo", meminfo);
    put_file(none, "/proc/self/cgroup", "4:memory:/\n");
    put_file(none, "/proc/self/mountinfo", "36 32 0:33 / /sys/fs/cgroup/memory rw - cgroup cgroup rw,memory\n");
    put_file(none, "/sys/fs/cgroup/memory/memory.limit_in_bytes", "9223372036854771712\n");
    put_file(none, "/sys/fs/cgroup/memory/memory.usage_in_bytes", "1073741824\n");
    CHECK_NEAR(rsm_available_memory_at(none) / MiB, 8192.0 - 1024.0, 1e-6);

    CHECK_NEAR(rsm_available_memory_at(empty), 0.0, 0.0);
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", root);
    CHECK(system(cmd) == 0);
}

/* With no triangles every pixel is the background (alpha 1, or 0 with film_transparent). */
static void test_empty_scene(void)
{
    for (int transparent = 0; transparent < 2; transparent++)
        for (int with_lights = 0; with_lights < 2; with_lights++) {
            tu_scene s;
            build_good(&s);
            s.nt = 0;
            s.nm = 0;
            if (!with_lights) s.nl = 0;
            if (!transparent) s.nv = 0; /* vertices without triangles are fine too */
            rsm_settings set;
            good_settings(&set);
            set.film_transparent = transparent;
            set.aa_samples = 3;
            rsm_scene sc = tu_scene_view(&s);
            tu_image im;
            tu_image_alloc(&im, set.width, set.height);
            char error[RSM_ERROR_LEN];
            rsm_stats stats;
            rsm_status st = rsm_render(&sc, &set, &im.out, &stats, NULL, error);
            CHECK_STATUS(st, RSM_OK, error);
            if (st != RSM_OK) { tu_image_free(&im); continue; }
            int64_t wrong = 0;
            for (int y = 0; y < set.height; y++)
                for (int x = 0; x < set.width; x++) {
                    /* The background is averaged over the samples: exact up to rounding. */
                    for (int c = 0; c < 3; c++)
                        wrong += !(fabsf(tu_px(&im, 0, x, y, c) - (transparent ? 0.0f : s.background[c])) <=
                                   1e-6f * s.background[c]);
                    wrong += tu_px(&im, 0, x, y, 3) != (transparent ? 0.0f : 1.0f);
                    for (int p = 1; p <= 5; p++)
                        for (int c = 0; c < 3; c++) wrong += tu_px(&im, p, x, y, c) != 0.0f;
                    wrong += tu_px(&im, 6, x, y, 0) != 1e10f;
                    wrong += tu_px(&im, 7, x, y, 0) != 1.0f;
                }
            CHECK_MSG(wrong == 0, "empty scene (transparent %d, lights %d): %lld wrong values",
                      transparent, with_lights, (long long)wrong);
            CHECK_INT_EQ(stats.triangles_drawn, 0);
            CHECK_INT_EQ(stats.n_plan, (int)s.nl);
            for (int l = 0; l < stats.n_plan; l++) {
                CHECK_INT_EQ(stats.plan[l].direct, 0);
                CHECK(stats.plan[l].reason[0] != '\0');
            }
            tu_image_free(&im);
        }
}

int main(void)
{
    RUN(test_good_scene_renders);
    RUN(test_positions_and_normals);
    RUN(test_triangles_and_materials);
    RUN(test_null_arrays_and_counts);
    RUN(test_light_columns);
    RUN(test_camera);
    RUN(test_settings);
    RUN(test_too_large_for_memory);
    RUN(test_available_memory);
    RUN(test_available_memory_in_cgroups);
    RUN(test_empty_scene);
    TEST_FINISH();
}
