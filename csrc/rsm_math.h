/* rsm_math.h: all vector maths of the core in one header (float3, hashing, small helpers). */
#ifndef RSM_MATH_H
#define RSM_MATH_H

#include <math.h>
#include <stdint.h>

#define RSM_PI 3.14159265358979323846f
#define RSM_INV_PI 0.31830988618379067154f
#define RSM_TINY 1e-20f /* a length floor that only keeps degenerate scenes finite */
#define RSM_MIN_DIST2 1e-12f /* m^2: squared distances below this count as this (1 um) */

typedef struct v3 { float x, y, z; } v3;

static inline v3 v3_make(float x, float y, float z) { v3 r = {x, y, z}; return r; }
static inline v3 v3_load(const float *p) { return v3_make(p[0], p[1], p[2]); }
static inline v3 v3_add(v3 a, v3 b) { return v3_make(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline v3 v3_sub(v3 a, v3 b) { return v3_make(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline v3 v3_mul(v3 a, float s) { return v3_make(a.x * s, a.y * s, a.z * s); }
static inline v3 v3_hadamard(v3 a, v3 b) { return v3_make(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline v3 v3_madd(v3 a, v3 b, float s) { return v3_make(a.x + b.x * s, a.y + b.y * s, a.z + b.z * s); }
static inline v3 v3_neg(v3 a) { return v3_make(-a.x, -a.y, -a.z); }
static inline float v3_dot(v3 a, v3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline float v3_len2(v3 a) { return v3_dot(a, a); }
static inline float v3_len(v3 a) { return sqrtf(v3_dot(a, a)); }
static inline v3 v3_cross(v3 a, v3 b)
{
    return v3_make(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
/* Unit vector, or `fallback` where `a` has no usable length. */
static inline v3 v3_normalize_or(v3 a, v3 fallback)
{
    const float l2 = a.x * a.x + a.y * a.y + a.z * a.z;
    if (l2 > 1e-30f && l2 < 1e30f) return v3_mul(a, 1.0f / sqrtf(l2)); /* the usual case */
    /* Scale by the largest component first: a direction of length 1e30 or 1e-30 must not
       overflow or underflow its squared length. */
    float m = fmaxf(fabsf(a.x), fmaxf(fabsf(a.y), fabsf(a.z)));
    if (!(m > 1e-35f) || !isfinite(m)) return fallback;
    a = v3_mul(a, 1.0f / m);
    return v3_mul(a, 1.0f / sqrtf(v3_dot(a, a)));
}
static inline float v3_max3(v3 a) { return fmaxf(a.x, fmaxf(a.y, a.z)); }

/* min and max of numbers known not to be NaN: inlined, where fminf and fmaxf are libm calls. */
static inline float minf(float a, float b) { return a < b ? a : b; }
static inline float maxf(float a, float b) { return a > b ? a : b; }
/* fminf and fmaxf as glibc's x86-64 code computes them (one NaN argument gives the other, two
   give their sum, a tie of signed zeros gives the second), inlined: without
   -ffinite-math-only gcc calls libm's for each. */
static inline float rsm_fminf(float a, float b)
{
    if (b != b) return a != a ? a + b : a;
    return a != a ? b : (a < b ? a : b);
}
static inline float rsm_fmaxf(float a, float b)
{
    if (b != b) return a != a ? a + b : a;
    return a != a ? b : (a > b ? a : b);
}
static inline double mind(double a, double b) { return a < b ? a : b; }
static inline double maxd(double a, double b) { return a > b ? a : b; }
static inline float clampf(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }
static inline int clampi(int x, int lo, int hi) { return x < lo ? lo : (x > hi ? hi : x); }
static inline float smoothstepf(float x)
{
    if (x <= 0.0f) return 0.0f;
    if (x >= 1.0f) return 1.0f;
    return x * x * (3.0f - 2.0f * x);
}

/* An orthonormal frame (rows of a rotation) plus origin: view = R * (p - origin). */
typedef struct frame3 { v3 x, y, z, origin; } frame3;

static inline v3 frame_to_local(const frame3 *f, v3 p)
{
    v3 d = v3_sub(p, f->origin);
    return v3_make(v3_dot(f->x, d), v3_dot(f->y, d), v3_dot(f->z, d));
}
static inline v3 frame_dir_to_local(const frame3 *f, v3 d)
{
    return v3_make(v3_dot(f->x, d), v3_dot(f->y, d), v3_dot(f->z, d));
}
static inline v3 frame_to_world(const frame3 *f, v3 l)
{
    return v3_add(f->origin, v3_add(v3_mul(f->x, l.x), v3_add(v3_mul(f->y, l.y), v3_mul(f->z, l.z))));
}
/* A right-handed frame whose -Z is `forward`, built around a hint for +Y. */
static inline frame3 frame_looking(v3 origin, v3 forward, v3 up_hint)
{
    frame3 f;
    f.z = v3_normalize_or(v3_neg(forward), v3_make(0, 0, 1));
    if (fabsf(v3_dot(f.z, v3_normalize_or(up_hint, v3_make(0, 0, 1)))) > 0.999f)
        up_hint = fabsf(f.z.x) < 0.9f ? v3_make(1, 0, 0) : v3_make(0, 1, 0);
    f.x = v3_normalize_or(v3_cross(up_hint, f.z), v3_make(1, 0, 0));
    f.y = v3_cross(f.z, f.x);
    f.origin = origin;
    return f;
}

/* Integer hash (lowbias32, Chris Wellons): per-pixel randomness that any pixel can replay. */
static inline uint32_t rsm_hash(uint32_t x)
{
    x ^= x >> 16; x *= 0x7feb352dU;
    x ^= x >> 15; x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}
static inline uint32_t rsm_hash3(uint32_t a, uint32_t b, uint32_t c)
{
    return rsm_hash(a ^ rsm_hash(b ^ rsm_hash(c)));
}
/* Uniform float in [0, 1) from the top 24 bits. */
static inline float rsm_u01(uint32_t h) { return (float)(h >> 8) * (1.0f / 16777216.0f); }

/* Point i of n of a Fibonacci lattice on [0, 1)^2, shifted by (shift_a, shift_b) (a rotation
   per point, from its hash): consecutive points fall in the largest gap (the golden ratio). */
static inline void rsm_lattice(int i, int n, float shift_a, float shift_b, float *a, float *b)
{
    *a = ((float)i + shift_a) / (float)n;
    const float t = (float)i * 0.61803398874989485f + shift_b;
    *b = t - floorf(t);
}

#endif
