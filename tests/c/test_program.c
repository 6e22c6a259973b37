/* test_program.c: material programs' outputs beyond the colour (the alpha and the Normal Map
 * colour of rsm_program_eval), a program without a colour output leaving the albedo constant,
 * and random words: every program the validation accepts runs without a fault (this test
 * runs under ASan in tests/c/run_sanitized.sh), and most are refused with a message. */
#include "test_util.h"

#include "rsm_program.h"
#include "rsm_texture.h"
#include "rsm_validate.h"

static const float POS[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
static const float NRM[9] = {0, 0, 1, 0, 0, 1, 0, 0, 1};
static const uint32_t TRI[3] = {0, 1, 2};
static const int32_t TRI_MAT[1] = {0};
static const float ALBEDO[3] = {0.5f, 0.25f, 1.0f};
static const float EMISSION[3] = {0, 0, 0};
static const float UVS[6] = {0, 0, 1, 0, 0, 1}; /* UV = the position's (x, y) */
static const float TEXEL[3] = {0.2f, 0.4f, 0.6f};
static const int32_t TEXTURE[RSM_TEXTURE_STRIDE] = {0, 1, 1, RSM_TEX_REPEAT, RSM_TEX_LINEAR, 0};

static int32_t fbits(float f)
{
    int32_t w;
    memcpy(&w, &f, sizeof w);
    return w;
}

static rsm_scene program_scene(const int32_t *program, size_t n_words, const int32_t *mat_program)
{
    rsm_scene sc;
    memset(&sc, 0, sizeof sc);
    sc.positions = POS;
    sc.normals = NRM;
    sc.n_vertices = 3;
    sc.triangles = TRI;
    sc.tri_material = TRI_MAT;
    sc.n_triangles = 1;
    sc.mat_albedo = ALBEDO;
    sc.mat_emission = EMISSION;
    sc.n_materials = 1;
    sc.textures = TEXTURE;
    sc.n_textures = 1;
    sc.tex_pixels = TEXEL;
    sc.n_texels = 1;
    sc.mat_program = mat_program;
    sc.program = program;
    sc.n_program_words = n_words;
    sc.prog_uvs = UVS;
    sc.n_uv_maps = 1;
    static const float IDENTITY[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 5, 0, 0, 0, 1};
    memcpy(sc.camera.to_world, IDENTITY, sizeof IDENTITY);
    sc.camera.plane[0] = sc.camera.plane[2] = -1.0f;
    sc.camera.plane[1] = sc.camera.plane[3] = 1.0f;
    sc.camera.clip_start = 0.1f;
    sc.camera.clip_end = 10.0f;
    return sc;
}

/* uv = UV 0; color, alpha' = IMAGE(uv); alpha = u (clamped by the output); normal colour =
   (u, v, 2) (as the nodes make it, not clamped). */
static void test_alpha_and_normal_outputs(void)
{
    enum { UV = 0, COL = 3, TALPHA = 6, TWO = 7, NORMAL = 8, N_REGS = 11 };
    const int32_t program[] = {
        N_REGS, 1, 13, COL, UV, NORMAL, /* header: alpha is register UV (its u) */
        TWO, fbits(2.0f),
        RSM_OP_UV, UV, 0,
        RSM_OP_IMAGE, COL, TALPHA, 0, UV,
        RSM_OP_COMBINE, NORMAL, UV, UV + 1, TWO,
    };
    const int32_t mat_program[1] = {0};
    rsm_scene sc = program_scene(program, sizeof program / sizeof program[0], mat_program);
    char error[RSM_ERROR_LEN] = "";
    CHECK_MSG(rsm_validate_scene(&sc, error) == RSM_OK, "%s", error);
    const rsm_point_inputs in = {0, 0.25f, 0.5f}; /* (x, y) = (0.25, 0.5) */
    rsm_program_out out;
    rsm_program_eval(&sc, 0, &in, &out);
    CHECK(out.has_color && out.has_alpha && out.has_normal);
    CHECK(fabsf(out.color.x - 0.2f) < 1e-6f && fabsf(out.color.z - 0.6f) < 1e-6f);
    CHECK_MSG(fabsf(out.alpha - 0.25f) < 1e-6f, "alpha %g", out.alpha);
    CHECK_MSG(fabsf(out.normal_color.x - 0.25f) < 1e-6f && fabsf(out.normal_color.y - 0.5f) < 1e-6f &&
              out.normal_color.z == 2.0f, "normal colour (%g, %g, %g)", out.normal_color.x,
              out.normal_color.y, out.normal_color.z);
    const v3 rho = rsm_albedo_at(&sc, 0, 0.25f, 0.5f);
    CHECK(fabsf(rho.x - 0.5f * 0.2f) < 1e-6f && fabsf(rho.y - 0.25f * 0.4f) < 1e-6f);
}

/* A program of an alpha only: the colour stays the material's albedo. */
static void test_no_colour_output(void)
{
    const int32_t program[] = {3, 0, 3, -1, 0, -1, RSM_OP_UV, 0, 0};
    const int32_t mat_program[1] = {0};
    rsm_scene sc = program_scene(program, sizeof program / sizeof program[0], mat_program);
    char error[RSM_ERROR_LEN] = "";
    CHECK_MSG(rsm_validate_scene(&sc, error) == RSM_OK, "%s", error);
    const v3 rho = rsm_albedo_at(&sc, 0, 0.3f, 0.3f);
    CHECK(rho.x == ALBEDO[0] && rho.y == ALBEDO[1] && rho.z == ALBEDO[2]);
    rsm_program_out out;
    const rsm_point_inputs in = {0, 0.3f, 0.3f};
    rsm_program_eval(&sc, 0, &in, &out);
    CHECK(!out.has_color && out.has_alpha && !out.has_normal);
    CHECK(out.normal_color.x == 0.5f && out.normal_color.y == 0.5f && out.normal_color.z == 1.0f);
}

/* One random operand of signature letter c: mostly in range, now and then not. */
static int32_t random_operand(char c, int n_regs, uint32_t h)
{
    const int wild = h % 61 == 0;
    switch (c) {
    case 'F': case 'f': case 'V': case 'v': return (int32_t)((h >> 8) % (uint32_t)(n_regs - 2 + 2 * wild));
    case 'e': return (int32_t)((h >> 8) % (wild ? 64 : 4));
    case 'b': return (int32_t)((h >> 8) % (wild ? 3 : 2));
    case 't': case 'u': return wild ? 1 : 0;
    default: return fbits(wild ? NAN : (float)((int)((h >> 8) % 2001) - 1000) * 0.01f);
    }
}

/* Random programs of random instructions over registers that all start as constants (a few
   operands out of range): each is refused with a message naming the program or runs,
   whatever NaN or infinity its arithmetic makes, to an albedo in [0, mat_albedo]. */
static void test_random_programs(void)
{
    uint32_t seed = 12345;
    int accepted = 0, refused = 0;
    enum { WORDS = RSM_PROGRAM_HEADER + 2 * 32 + 6 * (8 + 4 * RSM_PROGRAM_TABLE) };
    static int32_t program[WORDS];
    const int32_t mat_program[1] = {0};
    for (int trial = 0; trial < 4000; trial++) {
        const int n_regs = 8 + (int)(rsm_hash(seed++) % 24);
        /* Every register a constant (from -10 to 10), so that any read finds it set. */
        const int code = RSM_PROGRAM_HEADER + 2 * n_regs;
        for (int r = 0; r < n_regs; r++) {
            program[RSM_PROGRAM_HEADER + 2 * r] = r;
            program[RSM_PROGRAM_HEADER + 2 * r + 1] = fbits((float)((int)(rsm_hash(seed++) % 2001) - 1000) * 0.01f);
        }
        int at = code;
        const int n_ops = 1 + (int)(rsm_hash(seed++) % 6);
        for (int i = 0; i < n_ops; i++) {
            const int op = (int)(rsm_hash(seed++) % RSM_OP_COUNT);
            program[at++] = op;
            for (const char *c = rsm_program_ops[op].signature; *c; c++)
                for (int k = 0; k < rsm_program_operand_words(*c); k++)
                    program[at++] = random_operand(*c, n_regs, rsm_hash(seed++));
        }
        program[0] = n_regs;
        program[1] = n_regs;
        program[2] = at - code;
        program[3] = (int32_t)(rsm_hash(seed++) % (uint32_t)(n_regs - 2));
        program[4] = (int32_t)(rsm_hash(seed++) % (uint32_t)n_regs) - 1;
        program[5] = -1;
        rsm_scene sc = program_scene(program, (size_t)at, mat_program);
        static const float COLORS[9] = {0.1f, 0.2f, 0.3f, 0.9f, 0.8f, 0.7f, 0.5f, 0.5f, 0.0f};
        sc.colors = COLORS; /* what an ATTRIBUTE reads */
        float gen[9];
        for (int k = 0; k < 9; k++) gen[k] = 0.1f * (float)k;
        sc.prog_generated = gen;
        sc.prog_object = POS;
        char error[RSM_ERROR_LEN] = "";
        if (rsm_validate_scene(&sc, error) != RSM_OK) {
            CHECK_MSG(strstr(error, "program") != NULL, "trial %d: %s", trial, error);
            refused++;
            continue;
        }
        accepted++;
        for (int k = 0; k < 4; k++) {
            const float b1 = rsm_u01(rsm_hash(seed++)), b2 = (1.0f - b1) * rsm_u01(rsm_hash(seed++));
            const v3 rho = rsm_albedo_at(&sc, 0, b1, b2);
            CHECK_MSG(rho.x >= 0.0f && rho.x <= ALBEDO[0] && rho.y >= 0.0f && rho.y <= ALBEDO[1] &&
                      rho.z >= 0.0f && rho.z <= ALBEDO[2], "trial %d: albedo (%g, %g, %g)", trial,
                      rho.x, rho.y, rho.z);
        }
    }
    fprintf(stderr, "    %d random programs accepted and run, %d refused\n", accepted, refused);
    CHECK_MSG(accepted > 500 && refused > 200, "accepted %d, refused %d", accepted, refused);
}

/* The evaluator's instruction lengths are its signatures' (which the validation walks). */
static void test_instruction_words(void)
{
    for (int op = 0; op < RSM_OP_COUNT; op++) {
        int words = 1;
        for (const char *c = rsm_program_ops[op].signature; *c; c++) words += rsm_program_operand_words(*c);
        CHECK_MSG(rsm_program_instruction_words(op) == words, "%s: %d words, its signature %d",
                  rsm_program_ops[op].name, rsm_program_instruction_words(op), words);
    }
}

int main(void)
{
    RUN(test_instruction_words);
    RUN(test_alpha_and_normal_outputs);
    RUN(test_no_colour_output);
    RUN(test_random_programs);
    TEST_FINISH();
}
