/* test_texture.c: texture sampling (texel centres, wrap, clamp, clip, far and non-finite UVs,
 * sRGB decoding), vertex colours, a textured floor rendered on 1 and 3 threads, and the
 * validation of every new array. */
#include "test_util.h"

#include "rsm_texture.h"

/* A 3 x 2 texture whose texels all differ (rows from the bottom). */
static const float TEX[6 * 3] = {
    0.9f, 0.2f, 0.1f,  0.1f, 0.8f, 0.3f,  0.2f, 0.3f, 0.9f,
    1.0f, 1.0f, 0.2f,  0.5f, 0.5f, 0.5f,  0.05f, 0.6f, 0.8f,
};

static rsm_scene texture_scene(int32_t *row, int extension, int interpolation, int srgb)
{
    row[RSM_T_offset] = 0;
    row[RSM_T_width] = 3;
    row[RSM_T_height] = 2;
    row[RSM_T_extension] = extension;
    row[RSM_T_interpolation] = interpolation;
    row[RSM_T_srgb] = srgb;
    rsm_scene sc;
    memset(&sc, 0, sizeof sc);
    sc.textures = row;
    sc.n_textures = 1;
    sc.tex_pixels = TEX;
    sc.n_texels = 6;
    return sc;
}

static void check_texel(v3 c, int i, int j, const char *what)
{
    const float *t = TEX + 3 * (j * 3 + i);
    CHECK_MSG(c.x == t[0] && c.y == t[1] && c.z == t[2], "%s: (%g, %g, %g) is not texel (%d, %d)",
              what, c.x, c.y, c.z, i, j);
}

static void test_closest(void)
{
    int32_t row[RSM_TEXTURE_STRIDE];
    rsm_scene sc = texture_scene(row, RSM_TEX_REPEAT, RSM_TEX_CLOSEST, 0);
    for (int j = 0; j < 2; j++)
        for (int i = 0; i < 3; i++) {
            check_texel(rsm_texture_sample(&sc, 0, (i + 0.5f) / 3, (j + 0.5f) / 2), i, j, "centre");
            check_texel(rsm_texture_sample(&sc, 0, (i + 0.9f) / 3 - 2.0f, (j + 0.1f) / 2 + 5.0f),
                        i, j, "repeat");
        }
    row[RSM_T_extension] = RSM_TEX_EXTEND;
    check_texel(rsm_texture_sample(&sc, 0, 7.0f, -3.0f), 2, 0, "extend");
    check_texel(rsm_texture_sample(&sc, 0, 1.0f, 1.0f), 2, 1, "u = v = 1");
    row[RSM_T_extension] = RSM_TEX_CLIP;
    v3 c = rsm_texture_sample(&sc, 0, 1.01f, 0.5f);
    CHECK(c.x == 0.0f && c.y == 0.0f && c.z == 0.0f);
    check_texel(rsm_texture_sample(&sc, 0, 0.99f, 0.99f), 2, 1, "clip inside");
}

static void test_linear(void)
{
    int32_t row[RSM_TEXTURE_STRIDE];
    rsm_scene sc = texture_scene(row, RSM_TEX_REPEAT, RSM_TEX_LINEAR, 0);
    /* At a texel centre: the texel; halfway between two: their mean. */
    check_texel(rsm_texture_sample(&sc, 0, 1.5f / 3, 0.25f), 1, 0, "linear centre");
    v3 m = rsm_texture_sample(&sc, 0, 1.0f / 3, 0.25f);
    CHECK_NEAR(m.x, 0.5f * (TEX[0] + TEX[3]), 1e-6);
    CHECK_NEAR(m.z, 0.5f * (TEX[2] + TEX[5]), 1e-6);
    /* REPEAT blends across the seam: u = 0 is halfway between the last and the first column. */
    v3 seam = rsm_texture_sample(&sc, 0, 0.0f, 0.25f);
    CHECK_NEAR(seam.x, 0.5f * (TEX[0] + TEX[6]), 1e-6);
    row[RSM_T_extension] = RSM_TEX_EXTEND;
    v3 edge = rsm_texture_sample(&sc, 0, 0.0f, 0.25f);
    CHECK_NEAR(edge.x, TEX[0], 1e-6);
    row[RSM_T_extension] = RSM_TEX_CLIP;
    v3 clip = rsm_texture_sample(&sc, 0, 0.0f, 0.25f);
    CHECK_NEAR(clip.x, 0.5f * TEX[0], 1e-6); /* blends with black beyond the edge */
    /* sRGB: blended as stored, then decoded. */
    row[RSM_T_extension] = RSM_TEX_REPEAT;
    row[RSM_T_srgb] = 1;
    v3 d = rsm_texture_sample(&sc, 0, 1.0f / 3, 0.25f);
    const float e = 0.5f * (TEX[0] + TEX[3]);
    CHECK_NEAR(d.x, powf((e + 0.055f) / 1.055f, 2.4f), 1e-6);
}

static void test_far_and_nonfinite_uvs(void)
{
    int32_t row[RSM_TEXTURE_STRIDE];
    const float uvs[] = {1e30f, -1e30f, 3e9f, -7e8f, NAN, 0.5f, INFINITY, 0.5f, 1e-40f, 0.999999f};
    for (int ext = 0; ext < 3; ext++)
        for (int interp = 0; interp < 2; interp++) {
            rsm_scene sc = texture_scene(row, ext, interp, 0);
            for (int k = 0; k < 5; k++) {
                v3 c = rsm_texture_sample(&sc, 0, uvs[2 * k], uvs[2 * k + 1]);
                CHECK_MSG(c.x >= 0.0f && c.x <= 1.0f && c.y >= 0.0f && c.y <= 1.0f && c.z >= 0.0f &&
                          c.z <= 1.0f, "ext %d interp %d uv %d: (%g, %g, %g)", ext, interp, k, c.x,
                          c.y, c.z);
            }
        }
}

/* A 2 m floor with UVs 0..1 and the 3 x 2 texture (Closest), a sun of 3 W/m^2 straight down,
   an orthographic camera above it: 30 x 20 pixels, 10 x 10 per texel. */
static void textured_floor(tu_scene *s, float *uvs, int32_t *mat_texture, int32_t *row)
{
    tu_scene_init(s);
    int m = tu_material(s, 1.0f, 1.0f, 1.0f, 0, 0, 0);
    const float c[3] = {-1.5f, -1.0f, 0}, u[3] = {3, 0, 0}, v[3] = {0, 2, 0};
    tu_quad(s, c, u, v, m);
    const float st[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
    memcpy(uvs, st, sizeof st);
    mat_texture[0] = 0;
    texture_scene(row, RSM_TEX_REPEAT, RSM_TEX_CLOSEST, 0);
    tu_light(s, RSM_LIGHT_SUN, 3.0f);
    const float eye[3] = {0, 0, 5}, target[3] = {0, 0, 0}, up[3] = {0, 1, 0};
    tu_camera_look_at(&s->camera, 1, eye, target, up);
    s->camera.plane[0] = -1.5f;
    s->camera.plane[1] = 1.5f;
    s->camera.plane[2] = -1.0f;
    s->camera.plane[3] = 1.0f;
    s->camera.clip_start = 0.1f;
    s->camera.clip_end = 10.0f;
}

static rsm_scene textured_view(const tu_scene *s, const float *uvs, const int32_t *mat_texture,
                               const int32_t *row)
{
    rsm_scene sc = tu_scene_view(s);
    sc.uvs = uvs;
    sc.mat_texture = mat_texture;
    sc.textures = row;
    sc.n_textures = 1;
    sc.tex_pixels = TEX;
    sc.n_texels = 6;
    return sc;
}

static void test_textured_floor_any_threads(void)
{
    tu_scene s;
    float uvs[8];
    int32_t mat_texture[1], row[RSM_TEXTURE_STRIDE];
    textured_floor(&s, uvs, mat_texture, row);
    rsm_scene sc = textured_view(&s, uvs, mat_texture, row);
    rsm_settings set;
    tu_settings(&set, 30, 20);
    set.aa_samples = 4;
    set.samples = 16;
    set.map_size = 32;
    set.shadow_map_size = 64;
    tu_image a, b;
    tu_image_alloc(&a, 30, 20);
    tu_image_alloc(&b, 30, 20);
    set.threads = 1;
    char error[RSM_ERROR_LEN];
    CHECK_INT_EQ(rsm_render(&sc, &set, &a.out, NULL, NULL, error), RSM_OK);
    set.threads = 3;
    CHECK_INT_EQ(rsm_render(&sc, &set, &b.out, NULL, NULL, error), RSM_OK);
    for (int p = 0; p < TU_N_PLANES; p++)
        CHECK_MSG(memcmp(a.plane[p], b.plane[p], tu_plane_len(&a, p) * sizeof(float)) == 0,
                  "plane %d differs between 1 and 3 threads", p);
    /* The centre pixel of each texel: texel / pi x 3 (every sample inside the texel). */
    for (int j = 0; j < 2; j++)
        for (int i = 0; i < 3; i++)
            for (int c = 0; c < 3; c++)
                CHECK_NEAR(tu_px(&a, 0, 10 * i + 5, 10 * j + 5, c),
                           TEX[3 * (3 * j + i) + c] * 3.0f / 3.14159265f, 1e-5);
    tu_image_free(&a);
    tu_image_free(&b);
}

static void expect_bad(const rsm_scene *sc, const char *field)
{
    rsm_settings set;
    tu_settings(&set, 8, 8);
    tu_image im;
    tu_image_alloc(&im, 8, 8);
    char error[RSM_ERROR_LEN] = "";
    rsm_status st = rsm_render(sc, &set, &im.out, NULL, NULL, error);
    CHECK_MSG(st == RSM_ERR_INVALID && strstr(error, field), "%s: status %d, error \"%s\"", field,
              (int)st, error);
    tu_image_free(&im);
}

static void test_validation(void)
{
    tu_scene s;
    float uvs[8], colors[12];
    int32_t mat_texture[1], row[RSM_TEXTURE_STRIDE], flags[1] = {0};
    float pixels[18];
#define FRESH()                                                                               \
    textured_floor(&s, uvs, mat_texture, row);                                               \
    memcpy(pixels, TEX, sizeof pixels);                                                       \
    sc = textured_view(&s, uvs, mat_texture, row);                                           \
    sc.tex_pixels = pixels
    rsm_scene sc;
    FRESH();
    mat_texture[0] = 1;
    expect_bad(&sc, "mat_texture[0] = 1");
    FRESH();
    mat_texture[0] = -2;
    expect_bad(&sc, "mat_texture[0] = -2");
    FRESH();
    sc.uvs = NULL;
    expect_bad(&sc, "no uvs");
    FRESH();
    uvs[3] = NAN;
    expect_bad(&sc, "uvs[1]");
    FRESH();
    row[RSM_T_width] = 4;
    expect_bad(&sc, "reaches past");
    FRESH();
    row[RSM_T_offset] = 2147483647;
    expect_bad(&sc, "reaches past");
    FRESH();
    row[RSM_T_height] = 0;
    expect_bad(&sc, "3 x 0 texels");
    FRESH();
    row[RSM_T_extension] = 3;
    expect_bad(&sc, "extension = 3");
    FRESH();
    row[RSM_T_interpolation] = -1;
    expect_bad(&sc, "interpolation = -1");
    FRESH();
    row[RSM_T_srgb] = 2;
    expect_bad(&sc, "srgb = 2");
    FRESH();
    pixels[4] = 1.5f;
    expect_bad(&sc, "tex_pixels[1][1] = 1.5");
    FRESH();
    pixels[0] = NAN;
    expect_bad(&sc, "tex_pixels[0][0]");
    FRESH();
    sc.tex_pixels = NULL;
    expect_bad(&sc, "missing");
    FRESH();
    flags[0] = RSM_MAT_VERTEX_COLOR;
    sc.mat_flags = flags;
    expect_bad(&sc, "no colors");
    for (int i = 0; i < 12; i++) colors[i] = 0.5f;
    colors[7] = -0.5f;
    sc.colors = colors;
    expect_bad(&sc, "colors[2][1] = -0.5");
    flags[0] = 16;
    expect_bad(&sc, "mat_flags[0] = 16");
#undef FRESH
}

/* The sRGB decode (a table, interpolated) against the formula in double, over every encoded
   value a float can hold in steps of 2^-20 of [0, 1]: within 1e-7 absolute and 3e-5 relative,
   the bounds rsm_texture.c derives; 0 and 1 exact. */
static void test_srgb_decode_table(void)
{
    float texel[3];
    int32_t row[RSM_TEXTURE_STRIDE];
    rsm_scene sc = texture_scene(row, RSM_TEX_REPEAT, RSM_TEX_CLOSEST, 1);
    row[RSM_T_width] = row[RSM_T_height] = 1;
    sc.tex_pixels = texel;
    sc.n_texels = 1;
    double worst_abs = 0.0, worst_rel = 0.0;
    for (int i = 0; i <= 1 << 20; i++) {
        const float c = (float)i / (float)(1 << 20);
        texel[0] = texel[1] = texel[2] = c;
        const v3 d = rsm_texture_sample(&sc, 0, 0.5f, 0.5f);
        const double want = c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
        const double err = fabs((double)d.x - want);
        if (err > worst_abs) worst_abs = err;
        if (want > 0.0 && err / want > worst_rel) worst_rel = err / want;
        CHECK_MSG(d.x == d.y && d.y == d.z, "channels differ at %g", (double)c);
    }
    CHECK_MSG(worst_abs <= 1e-7, "worst absolute error %g", worst_abs);
    CHECK_MSG(worst_rel <= 3e-5, "worst relative error %g", worst_rel);
    texel[0] = texel[1] = texel[2] = 1.0f;
    CHECK(rsm_texture_sample(&sc, 0, 0.5f, 0.5f).x == 1.0f);
    texel[0] = texel[1] = texel[2] = 0.0f;
    CHECK(rsm_texture_sample(&sc, 0, 0.5f, 0.5f).x == 0.0f);
}

int main(void)
{
    RUN(test_closest);
    RUN(test_linear);
    RUN(test_srgb_decode_table);
    RUN(test_far_and_nonfinite_uvs);
    RUN(test_textured_floor_any_threads);
    RUN(test_validation);
    TEST_FINISH();
}
