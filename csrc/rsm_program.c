/* rsm_program.c: the material program's evaluator. Each opcode computes what Cycles' SVM node
 * of the same name computes (kernel/svm/: mix.h and color_util.h for Mix, hsv.h, ramp.h for
 * ColorRamp and RGB Curves, math_util.h for Math and Vector Math, mapping_util.h, checker.h,
 * gradient.h, gamma.h, brightness.h, invert.h, util/color.h for the colour models), with the
 * same guards against division by zero and domain errors. */
#include "rsm_program.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

#include "rsm_texture.h"
#include "rsm_validate.h"

#define RSM_X_DEFINE(array, ...) const char *const array[] = {__VA_ARGS__, NULL};
RSM_PROGRAM_ENUMS(RSM_X_DEFINE)
#undef RSM_X_DEFINE

const rsm_program_op_info rsm_program_ops[RSM_OP_COUNT] = {
#define RSM_X_INFO(name, sig, enums) {#name, sig, enums},
    RSM_PROGRAM_OPS(RSM_X_INFO)
#undef RSM_X_INFO
};

/* Words of each instruction: its opcode and one word a signature letter, but a table
   (RSM_PROGRAM_TABLE RGBA floats) for the 'T' of RAMP and CURVES. */
#define RSM_X_WORDS(name, sig, enums)                                                          \
    (int)sizeof(sig) +                                                                         \
        (RSM_OP_##name == RSM_OP_RAMP || RSM_OP_##name == RSM_OP_CURVES ? 4 * RSM_PROGRAM_TABLE - 1 : 0),
static const int op_words[RSM_OP_COUNT] = {RSM_PROGRAM_OPS(RSM_X_WORDS)};
#undef RSM_X_WORDS

int rsm_program_instruction_words(int op) { return op_words[op]; }

int rsm_program_enum_count(const char *const *enums)
{
    int n = 0;
    while (enums && enums[n]) n++;
    return n;
}

static float word_float(int32_t w)
{
    float f;
    memcpy(&f, &w, sizeof f);
    return f;
}

static v3 reg3(const float *r, int32_t i) { return v3_make(r[i], r[i + 1], r[i + 2]); }
static void put3(float *r, int32_t i, v3 v) { r[i] = v.x; r[i + 1] = v.y; r[i + 2] = v.z; }
static v3 lerp3(v3 a, v3 b, float t) { return v3_add(v3_mul(a, 1.0f - t), v3_mul(b, t)); }
static float saturatef(float x) { return x > 0.0f ? (x < 1.0f ? x : 1.0f) : 0.0f; }
static v3 saturate3(v3 a) { return v3_make(saturatef(a.x), saturatef(a.y), saturatef(a.z)); }
static float fractf(float x) { return x - floorf(x); }
static float safe_divide(float a, float b) { return b != 0.0f ? a / b : 0.0f; }
static float safe_modulo(float a, float b) { return b != 0.0f ? fmodf(a, b) : 0.0f; }
static v3 safe_divide3(v3 a, v3 b)
{
    return v3_make(safe_divide(a.x, b.x), safe_divide(a.y, b.y), safe_divide(a.z, b.z));
}
static v3 safe_normalize3(v3 a)
{
    const float l = v3_len(a);
    return l != 0.0f ? v3_mul(a, 1.0f / l) : a;
}
static float wrapf(float value, float hi, float lo)
{
    const float range = hi - lo;
    return range != 0.0f ? value - range * floorf((value - lo) / range) : lo;
}

/* ------------------------------------------------------------------ colour models */

static v3 rgb_to_hsv(v3 rgb)
{
    const float cmax = fmaxf(rgb.x, fmaxf(rgb.y, rgb.z));
    const float cmin = fminf(rgb.x, fminf(rgb.y, rgb.z));
    const float cdelta = cmax - cmin;
    float h = 0.0f, s = cmax != 0.0f ? cdelta / cmax : 0.0f;
    if (s != 0.0f) {
        const v3 c = v3_mul(v3_sub(v3_make(cmax, cmax, cmax), rgb), 1.0f / cdelta);
        if (rgb.x == cmax) h = c.z - c.y;
        else if (rgb.y == cmax) h = 2.0f + c.x - c.z;
        else h = 4.0f + c.y - c.x;
        h /= 6.0f;
        if (h < 0.0f) h += 1.0f;
    }
    return v3_make(h, s, cmax);
}

static v3 hsv_to_rgb(v3 hsv)
{
    float h = hsv.x;
    const float s = hsv.y, v = hsv.z;
    if (s == 0.0f) return v3_make(v, v, v);
    if (h == 1.0f) h = 0.0f;
    h *= 6.0f;
    const float i = floorf(h), f = h - i;
    const float p = v * (1.0f - s), q = v * (1.0f - s * f), t = v * (1.0f - s * (1.0f - f));
    if (i == 0.0f) return v3_make(v, t, p);
    if (i == 1.0f) return v3_make(q, v, p);
    if (i == 2.0f) return v3_make(p, v, t);
    if (i == 3.0f) return v3_make(p, q, v);
    if (i == 4.0f) return v3_make(t, p, v);
    return v3_make(v, p, q);
}

static v3 rgb_to_hsl(v3 rgb)
{
    const float cmax = fmaxf(rgb.x, fmaxf(rgb.y, rgb.z));
    const float cmin = fminf(rgb.x, fminf(rgb.y, rgb.z));
    const float l = fminf(1.0f, (cmax + cmin) / 2.0f);
    if (cmax == cmin) return v3_make(0.0f, 0.0f, l);
    const float d = cmax - cmin;
    const float s = l > 0.5f ? d / (2.0f - cmax - cmin) : d / (cmax + cmin);
    float h;
    if (cmax == rgb.x) h = (rgb.y - rgb.z) / d + (rgb.y < rgb.z ? 6.0f : 0.0f);
    else if (cmax == rgb.y) h = (rgb.z - rgb.x) / d + 2.0f;
    else h = (rgb.x - rgb.y) / d + 4.0f;
    return v3_make(h / 6.0f, s, l);
}

static v3 hsl_to_rgb(v3 hsl)
{
    const float h = hsl.x, s = hsl.y, l = hsl.z;
    if (s == 0.0f) return v3_make(l, l, l);
    const float nr = saturatef(fabsf(h * 6.0f - 3.0f) - 1.0f);
    const float ng = saturatef(2.0f - fabsf(h * 6.0f - 2.0f));
    const float nb = saturatef(2.0f - fabsf(h * 6.0f - 4.0f));
    const float chroma = (1.0f - fabsf(2.0f * l - 1.0f)) * s;
    return v3_make((nr - 0.5f) * chroma + l, (ng - 0.5f) * chroma + l, (nb - 0.5f) * chroma + l);
}

/* ------------------------------------------------------------------ Mix */

static float overlay1(float a, float b, float t)
{
    const float tm = 1.0f - t;
    return a < 0.5f ? a * (tm + 2.0f * t * b) : 1.0f - (tm + 2.0f * t * (1.0f - b)) * (1.0f - a);
}

static float dodge1(float a, float b, float t)
{
    if (a == 0.0f) return a;
    const float tmp = 1.0f - t * b;
    if (tmp <= 0.0f) return 1.0f;
    const float q = a / tmp;
    return q > 1.0f ? 1.0f : q;
}

static float burn1(float a, float b, float t)
{
    const float tmp = 1.0f - t + t * b;
    if (tmp <= 0.0f) return 0.0f;
    const float q = 1.0f - (1.0f - a) / tmp;
    return q < 0.0f ? 0.0f : (q > 1.0f ? 1.0f : q);
}

static float div1(float a, float b, float t) { return b != 0.0f ? (1.0f - t) * a + t * a / b : a; }

/* The colour blend `blend` (rsm_program_mix_blends' order) of a and b by t. */
static v3 mix_color(int blend, float t, v3 a, v3 b)
{
    const v3 one = v3_make(1, 1, 1);
    switch (blend) {
    case 0: return lerp3(a, b, t);                                             /* MIX */
    case 1: return lerp3(a, v3_make(fminf(a.x, b.x), fminf(a.y, b.y), fminf(a.z, b.z)), t);
    case 2: return lerp3(a, v3_hadamard(a, b), t);                             /* MULTIPLY */
    case 3: return v3_make(burn1(a.x, b.x, t), burn1(a.y, b.y, t), burn1(a.z, b.z, t));
    case 4: return lerp3(a, v3_make(fmaxf(a.x, b.x), fmaxf(a.y, b.y), fmaxf(a.z, b.z)), t);
    case 5: {                                                                  /* SCREEN */
        const float tm = 1.0f - t;
        return v3_sub(one, v3_hadamard(v3_add(v3_make(tm, tm, tm), v3_mul(v3_sub(one, b), t)),
                                       v3_sub(one, a)));
    }
    case 6: return v3_make(dodge1(a.x, b.x, t), dodge1(a.y, b.y, t), dodge1(a.z, b.z, t));
    case 7: return lerp3(a, v3_add(a, b), t);                                  /* ADD */
    case 8: return v3_make(overlay1(a.x, b.x, t), overlay1(a.y, b.y, t), overlay1(a.z, b.z, t));
    case 9: {                                                                  /* SOFT_LIGHT */
        const v3 scr = v3_sub(one, v3_hadamard(v3_sub(one, b), v3_sub(one, a)));
        const v3 lit = v3_add(v3_hadamard(v3_hadamard(v3_sub(one, a), b), a), v3_hadamard(a, scr));
        return v3_add(v3_mul(a, 1.0f - t), v3_mul(lit, t));
    }
    case 10: return v3_add(a, v3_mul(v3_sub(v3_mul(b, 2.0f), one), t));       /* LINEAR_LIGHT */
    case 11: return lerp3(a, v3_make(fabsf(a.x - b.x), fabsf(a.y - b.y), fabsf(a.z - b.z)), t);
    case 12: {                                                                 /* EXCLUSION */
        const v3 e = lerp3(a, v3_sub(v3_add(a, b), v3_mul(v3_hadamard(a, b), 2.0f)), t);
        return v3_make(fmaxf(e.x, 0.0f), fmaxf(e.y, 0.0f), fmaxf(e.z, 0.0f));
    }
    case 13: return lerp3(a, v3_sub(a, b), t);                                 /* SUBTRACT */
    case 14: return v3_make(div1(a.x, b.x, t), div1(a.y, b.y, t), div1(a.z, b.z, t));
    case 15: {                                                                 /* HUE */
        const v3 hsv2 = rgb_to_hsv(b);
        if (hsv2.y == 0.0f) return a;
        v3 hsv = rgb_to_hsv(a);
        hsv.x = hsv2.x;
        return lerp3(a, hsv_to_rgb(hsv), t);
    }
    case 16: {                                                                 /* SATURATION */
        v3 hsv = rgb_to_hsv(a);
        if (hsv.y == 0.0f) return a;
        hsv.y = (1.0f - t) * hsv.y + t * rgb_to_hsv(b).y;
        return hsv_to_rgb(hsv);
    }
    case 17: {                                                                 /* COLOR */
        const v3 hsv2 = rgb_to_hsv(b);
        if (hsv2.y == 0.0f) return a;
        v3 hsv = rgb_to_hsv(a);
        hsv.x = hsv2.x;
        hsv.y = hsv2.y;
        return lerp3(a, hsv_to_rgb(hsv), t);
    }
    default: {                                                                 /* VALUE */
        v3 hsv = rgb_to_hsv(a);
        hsv.z = (1.0f - t) * hsv.z + t * rgb_to_hsv(b).z;
        return hsv_to_rgb(hsv);
    }
    }
}

/* ------------------------------------------------------------------ Math */

static float smoothminf(float a, float b, float k)
{
    if (k == 0.0f) return fminf(a, b);
    const float h = fmaxf(k - fabsf(a - b), 0.0f) / k;
    return fminf(a, b) - h * h * h * k * (1.0f / 6.0f);
}

/* Cycles' safe_powf: 0 for a negative base and a fractional exponent. */
static float safe_powf(float a, float b) { return (a < 0.0f && b != floorf(b)) ? 0.0f : powf(a, b); }
static float signf(float a) { return a == 0.0f ? 0.0f : (a > 0.0f ? 1.0f : -1.0f); }

static float math_op(int op, float a, float b, float c)
{
    switch (op) {
    case 0: return a + b;
    case 1: return a - b;
    case 2: return a * b;
    case 3: return safe_divide(a, b);
    case 4: return a * b + c;
    case 5: return safe_powf(a, b);
    case 6: return (a <= 0.0f || b <= 0.0f) ? 0.0f : safe_divide(logf(a), logf(b));
    case 7: return a > 0.0f ? sqrtf(a) : 0.0f;
    case 8: return a > 0.0f ? 1.0f / sqrtf(a) : 0.0f;
    case 9: return fabsf(a);
    case 10: return expf(a);
    case 11: return fminf(a, b);
    case 12: return fmaxf(a, b);
    case 13: return a < b ? 1.0f : 0.0f;
    case 14: return a > b ? 1.0f : 0.0f;
    case 15: return signf(a);
    case 16: return (a == b || fabsf(a - b) <= fmaxf(c, FLT_EPSILON)) ? 1.0f : 0.0f;
    case 17: return smoothminf(a, b, c);
    case 18: return -smoothminf(-a, -b, c);
    case 19: return floorf(a + 0.5f);
    case 20: return floorf(a);
    case 21: return ceilf(a);
    case 22: return a >= 0.0f ? floorf(a) : ceilf(a);
    case 23: return a - floorf(a);
    case 24: return safe_modulo(a, b);
    case 25: return b != 0.0f ? a - floorf(a / b) * b : 0.0f;
    case 26: return wrapf(a, b, c);
    case 27: return floorf(safe_divide(a, b)) * b;
    case 28: return b != 0.0f ? fabsf(fractf((a - b) / (b * 2.0f)) * b * 2.0f - b) : 0.0f;
    case 29: return sinf(a);
    case 30: return cosf(a);
    case 31: return tanf(a);
    case 32: return asinf(clampf(a, -1.0f, 1.0f));
    case 33: return acosf(clampf(a, -1.0f, 1.0f));
    case 34: return atanf(a);
    case 35: return atan2f(a, b);
    case 36: return sinhf(a);
    case 37: return coshf(a);
    case 38: return tanhf(a);
    case 39: return a * (RSM_PI / 180.0f);
    default: return a * (180.0f / RSM_PI);
    }
}

/* Vector Math operation op (rsm_program_vector_math_ops' order): the vector result into *vec
   or the float one into *val (the other stays 0). */
static void vector_math(int op, v3 a, v3 b, v3 c, float scale, v3 *vec, float *val)
{
    *vec = v3_make(0, 0, 0);
    *val = 0.0f;
    switch (op) {
    case 0: *vec = v3_add(a, b); break;
    case 1: *vec = v3_sub(a, b); break;
    case 2: *vec = v3_hadamard(a, b); break;
    case 3: *vec = safe_divide3(a, b); break;
    case 4: *vec = v3_add(v3_hadamard(a, b), c); break;
    case 5: *vec = v3_cross(a, b); break;
    case 6: { /* PROJECT a onto b */
        const float l2 = v3_dot(b, b);
        *vec = l2 != 0.0f ? v3_mul(b, v3_dot(a, b) / l2) : v3_make(0, 0, 0);
        break;
    }
    case 7: { /* REFLECT a about b's plane */
        const v3 n = safe_normalize3(b);
        *vec = v3_sub(a, v3_mul(n, 2.0f * v3_dot(a, n)));
        break;
    }
    case 8: { /* REFRACT a through b's plane, index ratio `scale` */
        const v3 n = safe_normalize3(b);
        const float d = v3_dot(n, a), k = 1.0f - scale * scale * (1.0f - d * d);
        *vec = k < 0.0f ? v3_make(0, 0, 0)
                        : v3_sub(v3_mul(a, scale), v3_mul(n, scale * d + sqrtf(k)));
        break;
    }
    case 9: *vec = v3_dot(c, b) < 0.0f ? a : v3_neg(a); break;
    case 10: *val = v3_dot(a, b); break;
    case 11: *val = v3_len(v3_sub(a, b)); break;
    case 12: *val = v3_len(a); break;
    case 13: *vec = v3_mul(a, scale); break;
    case 14: *vec = safe_normalize3(a); break;
    case 15: *vec = v3_make(fabsf(a.x), fabsf(a.y), fabsf(a.z)); break;
    case 16: *vec = v3_make(fminf(a.x, b.x), fminf(a.y, b.y), fminf(a.z, b.z)); break;
    case 17: *vec = v3_make(fmaxf(a.x, b.x), fmaxf(a.y, b.y), fmaxf(a.z, b.z)); break;
    case 18: *vec = v3_make(floorf(a.x), floorf(a.y), floorf(a.z)); break;
    case 19: *vec = v3_make(ceilf(a.x), ceilf(a.y), ceilf(a.z)); break;
    case 20: *vec = v3_make(a.x - floorf(a.x), a.y - floorf(a.y), a.z - floorf(a.z)); break;
    case 21: *vec = v3_make(safe_modulo(a.x, b.x), safe_modulo(a.y, b.y), safe_modulo(a.z, b.z)); break;
    case 22: *vec = v3_make(wrapf(a.x, b.x, c.x), wrapf(a.y, b.y, c.y), wrapf(a.z, b.z, c.z)); break;
    case 23: {
        const v3 q = safe_divide3(a, b);
        *vec = v3_hadamard(v3_make(floorf(q.x), floorf(q.y), floorf(q.z)), b);
        break;
    }
    case 24: *vec = v3_make(sinf(a.x), sinf(a.y), sinf(a.z)); break;
    case 25: *vec = v3_make(cosf(a.x), cosf(a.y), cosf(a.z)); break;
    case 26: *vec = v3_make(tanf(a.x), tanf(a.y), tanf(a.z)); break;
    case 27: *vec = v3_make(safe_powf(a.x, b.x), safe_powf(a.y, b.y), safe_powf(a.z, b.z)); break;
    default: *vec = v3_make(signf(a.x), signf(a.y), signf(a.z)); break;
    }
}

/* ------------------------------------------------------------------ Mapping, textures */

/* Rows of the rotation of XYZ Euler angles e (Blender's: R = Rz Ry Rx). */
static void euler_rows(v3 e, v3 rows[3])
{
    const float cx = cosf(e.x), cy = cosf(e.y), cz = cosf(e.z);
    const float sx = sinf(e.x), sy = sinf(e.y), sz = sinf(e.z);
    rows[0] = v3_make(cy * cz, sy * sx * cz - cx * sz, sy * cx * cz + sx * sz);
    rows[1] = v3_make(cy * sz, sy * sx * sz + cx * cz, sy * cx * sz - sx * cz);
    rows[2] = v3_make(-sy, cy * sx, cy * cx);
}

static v3 rotate(const v3 r[3], v3 v) { return v3_make(v3_dot(r[0], v), v3_dot(r[1], v), v3_dot(r[2], v)); }
static v3 rotate_back(const v3 r[3], v3 v)
{
    return v3_add(v3_add(v3_mul(r[0], v.x), v3_mul(r[1], v.y)), v3_mul(r[2], v.z));
}

static v3 mapping(int type, v3 v, v3 loc, v3 rot, v3 scale)
{
    v3 r[3];
    if (rot.x == 0.0f && rot.y == 0.0f && rot.z == 0.0f) { /* no rotation: skip the trigonometry */
        r[0] = v3_make(1, 0, 0);
        r[1] = v3_make(0, 1, 0);
        r[2] = v3_make(0, 0, 1);
    } else {
        euler_rows(rot, r);
    }
    switch (type) {
    case 0: return v3_add(rotate(r, v3_hadamard(v, scale)), loc);          /* POINT */
    case 1: return safe_divide3(rotate_back(r, v3_sub(v, loc)), scale);    /* TEXTURE */
    case 2: return rotate(r, v3_hadamard(v, scale));                       /* VECTOR */
    default: return safe_normalize3(rotate(r, safe_divide3(v, scale)));    /* NORMAL */
    }
}

/* floor(x) as an int kept where an int holds it (a huge coordinate is one cell anyway; NaN
   is cell 0). */
static int cell_index(float x)
{
    const float f = floorf(x);
    return f >= -1e9f ? (f <= 1e9f ? (int)f : 1000000000) : (f < -1e9f ? -1000000000 : 0);
}

static float checker(v3 p)
{
    p = v3_mul(v3_add(p, v3_make(1e-6f, 1e-6f, 1e-6f)), 0.999999f);
    const int xi = abs(cell_index(p.x)), yi = abs(cell_index(p.y)), zi = abs(cell_index(p.z));
    return ((xi % 2 == yi % 2) == (zi % 2)) ? 1.0f : 0.0f;
}

static float gradient(int type, v3 p)
{
    switch (type) {
    case 0: return p.x;
    case 1: { const float r = fmaxf(p.x, 0.0f); return r * r; }
    case 2: {
        const float r = fminf(fmaxf(p.x, 0.0f), 1.0f), t = r * r;
        return 3.0f * t - 2.0f * t * r;
    }
    case 3: return (p.x + p.y) * 0.5f;
    case 4: return fmaxf(0.999999f - v3_len(p), 0.0f);
    case 5: { const float r = fmaxf(0.999999f - v3_len(p), 0.0f); return r * r; }
    default: return atan2f(p.y, p.x) / (2.0f * RSM_PI) + 0.5f;
    }
}

/* Entry f of a ramp table (RGBA rows), as Cycles' rgb_ramp_lookup: f in [0, 1] spans the
   table (linearly between entries where `interpolate`); outside it, the end entries, or with
   `extrapolate` the end segments' lines continued. */
static void table_lookup(const int32_t *table, float f, int interpolate, int extrapolate, float out[4])
{
    const int n = RSM_PROGRAM_TABLE;
    if (extrapolate && (f < 0.0f || f > 1.0f)) {
        const int end = f < 0.0f ? 0 : n - 1, next = f < 0.0f ? 1 : n - 2;
        const float d = f < 0.0f ? -f : f - 1.0f;
        for (int k = 0; k < 4; k++) {
            const float t0 = word_float(table[4 * end + k]);
            out[k] = t0 + (t0 - word_float(table[4 * next + k])) * d * (float)(n - 1);
        }
        return;
    }
    f = (f >= 0.0f ? (f <= 1.0f ? f : 1.0f) : 0.0f) * (float)(n - 1); /* NaN reads entry 0 */
    const int i = clampi((int)f, 0, n - 1);
    const float t = f - (float)i;
    for (int k = 0; k < 4; k++) {
        out[k] = word_float(table[4 * i + k]);
        if (interpolate && t > 0.0f) out[k] = (1.0f - t) * out[k] + t * word_float(table[4 * (i + 1) + k]);
    }
}

/* The per-vertex value of `data` (rows of `width` floats) at the point. */
static v3 interpolate(const rsm_scene *sc, const float *data, int width, const rsm_point_inputs *in)
{
    const uint32_t *vi = sc->triangles + 3 * (size_t)in->tri;
    const float b0 = 1.0f - in->b1 - in->b2, w[3] = {b0, in->b1, in->b2};
    float acc[3] = {0, 0, 0};
    for (int c = 0; c < 3; c++) {
        const float *row = data + (size_t)width * vi[c];
        for (int k = 0; k < width; k++) acc[k] += row[k] * w[c];
    }
    return v3_make(acc[0], acc[1], acc[2]);
}

/* ------------------------------------------------------------------ the interpreter */

void rsm_program_run(const rsm_scene *sc, const int32_t *code, size_t n_code, float *r,
                     const rsm_point_inputs *in)
{
    size_t pc = 0;
    while (pc < n_code) {
        const int32_t *w = code + pc;
        const int op = w[0];
        switch (op) {
        case RSM_OP_UV: {
            const float *uv = sc->prog_uvs + 2 * (size_t)w[2] * sc->n_vertices;
            const v3 t = interpolate(sc, uv, 2, in);
            put3(r, w[1], v3_make(t.x, t.y, 0.0f));
            break;
        }
        case RSM_OP_GENERATED: put3(r, w[1], interpolate(sc, sc->prog_generated, 3, in)); break;
        case RSM_OP_OBJECT: put3(r, w[1], interpolate(sc, sc->prog_object, 3, in)); break;
        case RSM_OP_ATTRIBUTE: {
            const v3 c = interpolate(sc, sc->colors, 3, in);
            put3(r, w[1], v3_make(clampf(c.x, 0, 1), clampf(c.y, 0, 1), clampf(c.z, 0, 1)));
            break;
        }
        case RSM_OP_IMAGE: {
            const v3 p = reg3(r, w[4]);
            put3(r, w[1], rsm_texture_sample(sc, w[3], p.x, p.y));
            /* The texture's alpha plane where the add-on gave it one (it does for the textures
               whose alpha a program reads), else opaque. */
            r[w[2]] = sc->tex_alpha_offset && sc->tex_alpha_offset[w[3]] >= 0
                          ? rsm_texture_alpha(sc, w[3], p.x, p.y) : 1.0f;
            break;
        }
        case RSM_OP_MAPPING:
            put3(r, w[1], mapping(w[2], reg3(r, w[3]), reg3(r, w[4]), reg3(r, w[5]), reg3(r, w[6])));
            break;
        case RSM_OP_MIX_COLOR: {
            float t = r[w[5]];
            if (w[3]) t = saturatef(t);
            v3 c = mix_color(w[2], t, reg3(r, w[6]), reg3(r, w[7]));
            put3(r, w[1], w[4] ? saturate3(c) : c);
            break;
        }
        case RSM_OP_MIX_FLOAT: {
            const float t = w[2] ? saturatef(r[w[3]]) : r[w[3]];
            r[w[1]] = r[w[4]] * (1.0f - t) + r[w[5]] * t;
            break;
        }
        case RSM_OP_MIX_VECTOR: {
            const float t = w[2] ? saturatef(r[w[3]]) : r[w[3]];
            put3(r, w[1], lerp3(reg3(r, w[4]), reg3(r, w[5]), t));
            break;
        }
        case RSM_OP_MIX_VECTOR_NU: {
            v3 t = reg3(r, w[3]);
            if (w[2]) t = saturate3(t);
            const v3 a = reg3(r, w[4]), b = reg3(r, w[5]);
            put3(r, w[1], v3_make(a.x * (1.0f - t.x) + b.x * t.x, a.y * (1.0f - t.y) + b.y * t.y,
                                  a.z * (1.0f - t.z) + b.z * t.z));
            break;
        }
        case RSM_OP_HSV: {
            const v3 c0 = reg3(r, w[6]);
            const float fac = r[w[5]];
            v3 hsv = rgb_to_hsv(c0);
            hsv.x = fractf(hsv.x + r[w[2]] + 0.5f);
            hsv.y = saturatef(hsv.y * r[w[3]]);
            hsv.z *= r[w[4]];
            const v3 c = lerp3(c0, hsv_to_rgb(hsv), fac);
            put3(r, w[1], v3_make(fmaxf(c.x, 0.0f), fmaxf(c.y, 0.0f), fmaxf(c.z, 0.0f)));
            break;
        }
        case RSM_OP_RAMP: {
            float c[4];
            table_lookup(w + 5, r[w[3]], w[4], 0, c);
            put3(r, w[1], v3_make(c[0], c[1], c[2]));
            r[w[2]] = c[3];
            break;
        }
        case RSM_OP_CURVES: {
            /* Each channel through its curve (the combined curve baked in), over [min, max]. */
            const v3 c0 = reg3(r, w[3]);
            const float lo = word_float(w[4]), range = word_float(w[5]) - lo;
            const float inv = range != 0.0f ? 1.0f / range : 0.0f;
            float x[4], y[4], z[4];
            table_lookup(w + 7, (c0.x - lo) * inv, 1, w[6], x);
            table_lookup(w + 7, (c0.y - lo) * inv, 1, w[6], y);
            table_lookup(w + 7, (c0.z - lo) * inv, 1, w[6], z);
            put3(r, w[1], lerp3(c0, v3_make(x[0], y[1], z[2]), r[w[2]]));
            break;
        }
        case RSM_OP_INVERT: {
            const v3 c = reg3(r, w[3]);
            put3(r, w[1], lerp3(c, v3_sub(v3_make(1, 1, 1), c), r[w[2]]));
            break;
        }
        case RSM_OP_GAMMA: {
            v3 c = reg3(r, w[2]);
            const float g = r[w[3]];
            if (g == 0.0f) c = v3_make(1, 1, 1);
            else {
                if (c.x > 0.0f) c.x = powf(c.x, g);
                if (c.y > 0.0f) c.y = powf(c.y, g);
                if (c.z > 0.0f) c.z = powf(c.z, g);
            }
            put3(r, w[1], c);
            break;
        }
        case RSM_OP_BRIGHT_CONTRAST: {
            const v3 c = reg3(r, w[2]);
            const float contrast = r[w[4]], a = 1.0f + contrast, b = r[w[3]] - contrast * 0.5f;
            put3(r, w[1], v3_make(fmaxf(a * c.x + b, 0.0f), fmaxf(a * c.y + b, 0.0f),
                                  fmaxf(a * c.z + b, 0.0f)));
            break;
        }
        case RSM_OP_MATH: {
            const float v = math_op(w[2], r[w[4]], r[w[5]], r[w[6]]);
            r[w[1]] = w[3] ? saturatef(v) : v;
            break;
        }
        case RSM_OP_VECTOR_MATH: {
            v3 vec;
            float val;
            vector_math(w[3], reg3(r, w[4]), reg3(r, w[5]), reg3(r, w[6]), r[w[7]], &vec, &val);
            put3(r, w[1], vec);
            r[w[2]] = val;
            break;
        }
        case RSM_OP_COMBINE: put3(r, w[1], v3_make(r[w[2]], r[w[3]], r[w[4]])); break;
        case RSM_OP_CONVERT: {
            const v3 c = reg3(r, w[3]);
            put3(r, w[1], w[2] == 0 ? hsv_to_rgb(c) : w[2] == 1 ? hsl_to_rgb(c)
                                    : w[2] == 2 ? rgb_to_hsv(c) : rgb_to_hsl(c));
            break;
        }
        case RSM_OP_CHECKER: {
            const float f = checker(v3_mul(reg3(r, w[3]), r[w[6]]));
            put3(r, w[1], f == 1.0f ? reg3(r, w[4]) : reg3(r, w[5]));
            r[w[2]] = f;
            break;
        }
        case RSM_OP_GRADIENT: r[w[1]] = saturatef(gradient(w[2], reg3(r, w[3]))); break;
        case RSM_OP_LUMA: {
            const v3 c = reg3(r, w[2]);
            r[w[1]] = 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z;
            break;
        }
        case RSM_OP_AVERAGE: {
            const v3 c = reg3(r, w[2]);
            r[w[1]] = (c.x + c.y + c.z) * (1.0f / 3.0f);
            break;
        }
        default: /* RSM_OP_SPLAT */
            put3(r, w[1], v3_make(r[w[2]], r[w[2]], r[w[2]]));
            break;
        }
        pc += (size_t)op_words[op];
    }
}

void rsm_program_eval(const rsm_scene *sc, size_t m, const rsm_point_inputs *in, rsm_program_out *out)
{
    const int32_t *p = sc->program + sc->mat_program[m];
    const int32_t n_consts = p[1], n_code = p[2];
    float regs[RSM_PROGRAM_MAX_REGS]; /* not cleared: validated, each is set before it is read */
    const int32_t *consts = p + RSM_PROGRAM_HEADER;
    for (int32_t i = 0; i < n_consts; i++) regs[consts[2 * i]] = word_float(consts[2 * i + 1]);
    rsm_program_run(sc, consts + 2 * n_consts, (size_t)n_code, regs, in);
    out->has_color = p[3] >= 0;
    out->has_alpha = p[4] >= 0;
    out->has_normal = p[5] >= 0;
    out->color = out->has_color ? saturate3(reg3(regs, p[3])) : v3_make(1, 1, 1);
    out->alpha = out->has_alpha ? saturatef(regs[p[4]]) : 1.0f;
    out->normal_color = out->has_normal ? reg3(regs, p[5]) : v3_make(0.5f, 0.5f, 1.0f);
}

rsm_status rsm_program_fold(const int32_t *code, size_t n_code, float *regs, size_t n_regs,
                            char *error)
{
    if (n_regs > RSM_PROGRAM_MAX_REGS) n_regs = RSM_PROGRAM_MAX_REGS;
    const rsm_status st = rsm_program_check_code(NULL, code, n_code, (int32_t)n_regs, NULL, "folded code",
                                                   error);
    if (st != RSM_OK) return st;
    rsm_program_run(NULL, code, n_code, regs, NULL);
    return RSM_OK;
}
