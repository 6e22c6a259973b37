/* rsm_program.h: material programs, the shader nodes of a material compiled by the add-on
 * (addon/rsm_render/shader_program.py) into a flat list of instructions over a register file
 * of floats, in the spirit of Cycles' SVM, and run per shading point.
 *
 * A program starts at word mat_program[m] of the scene's `program` array:
 *   [0] n_regs      registers (floats) of its register file, in [1, RSM_PROGRAM_MAX_REGS]
 *   [1] n_consts    constants loaded before the code runs
 *   [2] n_code      words of code
 *   [3] out_color   first of three registers holding the colour (-1: none, the material's
 *                   albedo is then constant)
 *   [4] out_alpha   register of the alpha (-1: none)
 *   [5] out_normal  first of three registers of the Normal Map node's Color input (-1: none)
 *   then n_consts pairs (register, float bits), then n_code words of instructions. A
 *   register must be a constant or written by an earlier instruction before an instruction or
 *   an output reads it (the validation checks it; registers are not cleared). An instruction is its opcode followed by its operands, as its
 *   signature below spells them, one word each:
 *     F / V  register written: a float / the first of three (a colour or vector)
 *     f / v  register read:    a float / the first of three
 *     e      an enum in [0, the opcode's enum count)     b  a flag, 0 or 1
 *     t      a texture index                              u  a UV map index (prog_uvs)
 *     k      a float constant (its bits), finite          T  a table of RSM_PROGRAM_TABLE
 *                                                            RGBA entries (4 x that floats)
 * Each opcode's formula is Cycles' node of the same name (rsm_program.c says which). */
#ifndef RSM_PROGRAM_H
#define RSM_PROGRAM_H

#include "rsm.h"
#include "rsm_math.h"

#define RSM_PROGRAM_MAX_REGS 1024
#define RSM_PROGRAM_HEADER 6
#define RSM_PROGRAM_TABLE 256 /* Cycles' RAMP_TABLE_SIZE: ColorRamp and RGB Curves tables */

/* X(name, signature, enum names (a static array, or NULL)) */
#define RSM_PROGRAM_OPS(X)                                                                     \
    X(UV, "Vu", NULL)                /* the UV map's (u, v, 0) */                              \
    X(GENERATED, "V", NULL)          /* Texture Coordinate > Generated */                      \
    X(OBJECT, "V", NULL)             /* Texture Coordinate > Object */                         \
    X(ATTRIBUTE, "V", NULL)          /* the material's colour attribute (scene colors) */      \
    X(IMAGE, "VFtv", NULL)           /* Image Texture: Color, Alpha of texture t at v.xy */    \
    X(MAPPING, "Vevvvv", rsm_program_mapping_types) /* vector, location, rotation, scale */    \
    X(MIX_COLOR, "Vebbfvv", rsm_program_mix_blends) /* clamp factor, clamp result, fac, a, b */\
    X(MIX_FLOAT, "Fbfff", NULL)      /* clamp factor, factor, a, b */                          \
    X(MIX_VECTOR, "Vbfvv", NULL)     /* clamp factor, factor, a, b */                          \
    X(MIX_VECTOR_NU, "Vbvvv", NULL)  /* clamp factor, per-axis factor, a, b */                 \
    X(HSV, "Vffffv", NULL)           /* hue, saturation, value, factor, colour */              \
    X(RAMP, "VFfbT", NULL)           /* ColorRamp: Color, Alpha; factor, interpolate, table */ \
    X(CURVES, "VfvkkbT", NULL)       /* RGB Curves: factor, colour, min x, max x, extrapolate */\
    X(INVERT, "Vfv", NULL)           /* factor, colour */                                      \
    X(GAMMA, "Vvf", NULL)            /* colour, gamma */                                       \
    X(BRIGHT_CONTRAST, "Vvff", NULL) /* colour, bright, contrast */                            \
    X(MATH, "Febfff", rsm_program_math_ops) /* clamp, a, b, c */                              \
    X(VECTOR_MATH, "VFevvvf", rsm_program_vector_math_ops) /* a, b, c, scale */                \
    X(COMBINE, "Vfff", NULL)         /* three floats into a vector */                          \
    X(CONVERT, "Vev", rsm_program_conversions) /* a colour model change */                     \
    X(CHECKER, "VFvvvf", NULL)       /* Color, Fac; vector, colour 1, colour 2, scale */       \
    X(GRADIENT, "Fev", rsm_program_gradient_types) /* Fac of the gradient at the vector */     \
    X(LUMA, "Fv", NULL)              /* colour -> float (Rec. 709 luminance, as Cycles) */     \
    X(AVERAGE, "Fv", NULL)           /* vector -> float (the mean of its components) */        \
    X(SPLAT, "Vf", NULL)             /* float -> colour or vector */

enum rsm_program_op {
#define RSM_X_ENUM(name, sig, enums) RSM_OP_##name,
    RSM_PROGRAM_OPS(RSM_X_ENUM)
#undef RSM_X_ENUM
    RSM_OP_COUNT
};

/* The enums, in Blender's identifiers (the add-on maps a node's setting to its index here). */
#define RSM_PROGRAM_ENUMS(X)                                                                   \
    X(rsm_program_mapping_types, "POINT", "TEXTURE", "VECTOR", "NORMAL")                        \
    X(rsm_program_mix_blends, "MIX", "DARKEN", "MULTIPLY", "BURN", "LIGHTEN", "SCREEN",         \
      "DODGE", "ADD", "OVERLAY", "SOFT_LIGHT", "LINEAR_LIGHT", "DIFFERENCE", "EXCLUSION",        \
      "SUBTRACT", "DIVIDE", "HUE", "SATURATION", "COLOR", "VALUE")                              \
    X(rsm_program_math_ops, "ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "MULTIPLY_ADD", "POWER",   \
      "LOGARITHM", "SQRT", "INVERSE_SQRT", "ABSOLUTE", "EXPONENT", "MINIMUM", "MAXIMUM",         \
      "LESS_THAN", "GREATER_THAN", "SIGN", "COMPARE", "SMOOTH_MIN", "SMOOTH_MAX", "ROUND",       \
      "FLOOR", "CEIL", "TRUNC", "FRACT", "MODULO", "FLOORED_MODULO", "WRAP", "SNAP",             \
      "PINGPONG", "SINE", "COSINE", "TANGENT", "ARCSINE", "ARCCOSINE", "ARCTANGENT", "ARCTAN2",  \
      "SINH", "COSH", "TANH", "RADIANS", "DEGREES")                                             \
    X(rsm_program_vector_math_ops, "ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "MULTIPLY_ADD",     \
      "CROSS_PRODUCT", "PROJECT", "REFLECT", "REFRACT", "FACEFORWARD", "DOT_PRODUCT",            \
      "DISTANCE", "LENGTH", "SCALE", "NORMALIZE", "ABSOLUTE", "MINIMUM", "MAXIMUM", "FLOOR",     \
      "CEIL", "FRACTION", "MODULO", "WRAP", "SNAP", "SINE", "COSINE", "TANGENT", "POWER", "SIGN") \
    X(rsm_program_conversions, "HSV_TO_RGB", "HSL_TO_RGB", "RGB_TO_HSV", "RGB_TO_HSL")         \
    X(rsm_program_gradient_types, "LINEAR", "QUADRATIC", "EASING", "DIAGONAL", "SPHERICAL",     \
      "QUADRATIC_SPHERE", "RADIAL")

#define RSM_X_DECLARE(array, ...) extern const char *const array[];
RSM_PROGRAM_ENUMS(RSM_X_DECLARE)
#undef RSM_X_DECLARE

typedef struct rsm_program_op_info {
    const char *name, *signature;
    const char *const *enums; /* NULL-terminated, or NULL for an opcode without an 'e' */
} rsm_program_op_info;
extern const rsm_program_op_info rsm_program_ops[RSM_OP_COUNT];

/* Number of names of a NULL-terminated enum array. */
int rsm_program_enum_count(const char *const *enums);

/* Words of an instruction of opcode op (its signature's operands and the opcode). */
int rsm_program_instruction_words(int op);

/* Words an operand of signature letter c takes (T: the whole table). */
static inline int rsm_program_operand_words(char c)
{
    return c == 'T' ? 4 * RSM_PROGRAM_TABLE : 1;
}

/* Where a point is: triangle `tri` at barycentric weights (b1, b2) of its 2nd and 3rd vertex. */
typedef struct rsm_point_inputs {
    int32_t tri;
    float b1, b2;
} rsm_point_inputs;

/* What a program gives a point; each has_* says whether the program computes it (else the
   value is the material's own: colour 1, alpha 1, normal colour (0.5, 0.5, 1)). The colour is
   clamped to [0, 1] (the albedo multiplies it), the alpha too; the normal colour is as the
   nodes make it. */
typedef struct rsm_program_out {
    v3 color;
    float alpha;
    v3 normal_color;
    int has_color, has_alpha, has_normal;
} rsm_program_out;

/* Whether material m has a program. */
static inline int rsm_material_has_program(const rsm_scene *sc, size_t m)
{
    return sc->mat_program && sc->mat_program[m] >= 0;
}

/* Whether material m has a program that computes its colour (a program may compute only its
   alpha or its normal, rsm_surface.h). */
static inline int rsm_material_has_program_color(const rsm_scene *sc, size_t m)
{
    return rsm_material_has_program(sc, m) && sc->program[sc->mat_program[m] + 3] >= 0;
}

/* Runs material m's program (it must have one, validated) at a point. Thread-safe: the
   register file is on the stack. */
void rsm_program_eval(const rsm_scene *sc, size_t material, const rsm_point_inputs *in,
                      rsm_program_out *out);

/* Runs n_code words of validated code over regs (the caller's register file). sc gives the
   textures and the per-vertex inputs, in the point; both may be NULL for code that reads
   neither (the add-on folds constant nodes this way). */
void rsm_program_run(const rsm_scene *sc, const int32_t *code, size_t n_code, float *regs,
                     const rsm_point_inputs *in);

/* Checks code that reads no texture or per-vertex input against a register file of n_regs
   and runs it over regs (the add-on folds constant nodes with it). */
rsm_status rsm_program_fold(const int32_t *code, size_t n_code, float *regs, size_t n_regs,
                            char *error);

#endif
