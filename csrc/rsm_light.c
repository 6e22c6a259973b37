/* rsm_light.c: point, spot, sun and area lights as Cycles defines them, and their map views. */
#include "rsm_light.h"

#include <float.h>
#include <string.h>

void rsm_light_load(const float *row, rsm_light *L)
{
    memset(L, 0, sizeof *L);
    L->type = (int)row[RSM_L_type];
    L->power = v3_load(row + RSM_L_power_r);
    L->pos = v3_load(row + RSM_L_pos_x);
    L->dir = v3_normalize_or(v3_load(row + RSM_L_dir_x), v3_make(0, 0, -1));
    /* Re-orthonormalise the axes: a light's matrix may carry shear or scale. */
    v3 ax = v3_load(row + RSM_L_axis_x_x);
    v3 z = v3_neg(L->dir);
    ax = v3_normalize_or(v3_sub(ax, v3_mul(z, v3_dot(ax, z))), v3_make(0, 0, 0));
    if (v3_len2(ax) == 0.0f) ax = frame_looking(L->pos, L->dir, v3_make(0, 0, 1)).x;
    L->frame.x = ax;
    L->frame.z = z;
    L->frame.y = v3_cross(z, ax);
    /* Keep the handedness of the given +Y (a mirrored light keeps its area orientation). */
    if (v3_dot(L->frame.y, v3_load(row + RSM_L_axis_y_x)) < 0.0f) L->frame.y = v3_neg(L->frame.y);
    L->frame.origin = L->pos;
    L->radius = row[RSM_L_radius];
    float half = 0.5f * row[RSM_L_spot_size];
    L->cos_half_spot = cosf(half);
    float blend = row[RSM_L_spot_blend];
    float smooth = (1.0f - L->cos_half_spot) * blend;
    L->spot_smooth_inv = smooth > 0.0f ? 1.0f / smooth : 0.0f;
    L->size_x = row[RSM_L_size_x];
    L->size_y = row[RSM_L_size_y];
    L->shape = (int)row[RSM_L_shape];
    L->area = L->shape == RSM_AREA_ELLIPSE ? 0.25f * RSM_PI * L->size_x * L->size_y
                                           : L->size_x * L->size_y;
    /* An area light's shadows soften over its extent: PCSS takes half the radius of a disk of
       its area (the radius column is a point or spot light's). Half, because it matched Cycles
       best: rel RMSE 5.7 % on the Cornell box against 6.5 % with the full radius. */
    if (L->type == RSM_LIGHT_AREA) L->radius = 0.5f * sqrtf(L->area * RSM_INV_PI);
    L->use_shadow = row[RSM_L_use_shadow] != 0.0f;
    L->use_rsm = row[RSM_L_use_rsm] != 0.0f;
    L->map_size = (int)row[RSM_L_map_size];
    L->spot_cos = row[RSM_L_spot_cos] != 0.0f;
}

int rsm_light_parts(const rsm_light *L, rsm_light *parts)
{
    parts[0] = *L;
    if (L->type != RSM_LIGHT_AREA || L->shape != RSM_AREA_RECTANGLE) return 1;
    for (int k = 0; k < 4; k++) {
        rsm_light *q = &parts[k];
        *q = *L;
        const float sx = k & 1 ? 0.25f : -0.25f, sy = k & 2 ? 0.25f : -0.25f;
        q->pos = v3_add(L->pos, v3_add(v3_mul(L->frame.x, sx * L->size_x),
                                       v3_mul(L->frame.y, sy * L->size_y)));
        q->frame.origin = q->pos;
        q->size_x = 0.5f * L->size_x;
        q->size_y = 0.5f * L->size_y;
        q->area = 0.25f * L->area;
        q->power = v3_mul(L->power, 0.25f); /* the same radiance P/(4A) */
        q->radius = 0.5f * sqrtf(q->area * RSM_INV_PI);
    }
    return 4;
}

/* The spot's mask (and before 4.0 its cosine) at cos cw to its axis. */
static float spot_mask_cos(const rsm_light *L, float cw)
{
    if (cw <= L->cos_half_spot) return 0.0f;
    const float m = L->spot_smooth_inv == 0.0f ? 1.0f : smoothstepf((cw - L->cos_half_spot) * L->spot_smooth_inv);
    return L->spot_cos ? m * cw : m;
}

static float spot_mask(const rsm_light *L, v3 w) { return spot_mask_cos(L, v3_dot(w, L->dir)); }

/* A spot with a radius masks each ray from a point of its sphere by the ray's own direction
   (Cycles samples the sphere and evaluates the cone per sample, in 3.x and 4.x alike): seen
   from distance dist, the mask is averaged over the cap of directions, half-angle asin(radius /
   dist), toward the sphere, which widens the blend by about that angle. Where the whole cap
   lies on one side of the blend the centre's mask stands for it. Elsewhere the cap is taken
   in CAP_RINGS rings (midpoints in the cosine of the angle to its centre: uniform in solid
   angle); on a ring the cosine to the axis is A + B cos(phi), so the azimuths wholly inside
   the blend's inner edge, and those beyond its outer one, are found exactly (acos), and only
   the azimuths within the blend are summed, at CAP_SPOKES midpoints: a hard cone's edge (no
   blend) is then exact on each ring. */
enum { CAP_RINGS = 8, CAP_SPOKES = 8 };

static float spot_mask_from(const rsm_light *L, v3 w, float dist)
{
    if (!(L->radius > 0.0f) || !(dist > L->radius)) return spot_mask(L, w);
    const float c = clampf(v3_dot(w, L->dir), -1.0f, 1.0f);
    const float sin_a = L->radius / dist, cos_a = sqrtf(1.0f - sin_a * sin_a);
    const float s = sqrtf(fmaxf(1.0f - c * c, 0.0f));
    const float ch = L->cos_half_spot;
    const float cin = L->spot_smooth_inv > 0.0f ? ch + 1.0f / L->spot_smooth_inv : ch;
    if (c * cos_a + s * sin_a <= ch) return 0.0f;        /* the cap wholly outside the cone */
    if (c * cos_a - s * sin_a >= cin) return spot_mask(L, w); /* wholly within the blend's inner edge */
    float sum = 0.0f;
    for (int i = 0; i < CAP_RINGS; i++) {
        const float cb = 1.0f - (1.0f - cos_a) * ((float)i + 0.5f) / (float)CAP_RINGS;
        const float A = cb * c, B = sqrtf(fmaxf(1.0f - cb * cb, 0.0f)) * s;
        if (!(B > 1e-7f)) {
            sum += spot_mask_cos(L, A);
            continue;
        }
        /* cos phi0 = (ch - A) / B: the ring leaves the cone at phi0, the blend's inner edge at
           phi1 <= phi0; on [0, phi1] the mask is 1 (times the cosine before 4.0). */
        const float phi0 = acosf(clampf((ch - A) / B, -1.0f, 1.0f));
        const float phi1 = acosf(clampf((cin - A) / B, -1.0f, 1.0f));
        float ring = L->spot_cos ? A * phi1 + B * sinf(phi1) : phi1;
        if (phi0 > phi1) {
            const float step = (phi0 - phi1) / (float)CAP_SPOKES;
            for (int j = 0; j < CAP_SPOKES; j++)
                ring += step * spot_mask_cos(L, A + B * cosf(phi1 + step * ((float)j + 0.5f)));
        }
        sum += ring * RSM_INV_PI;
    }
    return sum / (float)CAP_RINGS;
}

v3 rsm_light_intensity_from(const rsm_light *L, v3 w, float dist)
{
    if (L->type == RSM_LIGHT_SPOT)
        return v3_mul(L->power, 0.25f * RSM_INV_PI * spot_mask_from(L, w, dist));
    return rsm_light_intensity(L, w);
}

v3 rsm_light_intensity(const rsm_light *L, v3 w)
{
    switch (L->type) {
    case RSM_LIGHT_POINT:
        return v3_mul(L->power, 0.25f * RSM_INV_PI);
    case RSM_LIGHT_SPOT:
        return v3_mul(L->power, 0.25f * RSM_INV_PI * spot_mask(L, w));
    case RSM_LIGHT_AREA: {
        /* A one-sided Lambertian emitter of radiance P/(4A): I(theta) = P/4 cos(theta). */
        float c = v3_dot(w, L->dir);
        return c > 0.0f ? v3_mul(L->power, 0.25f * c) : v3_make(0, 0, 0);
    }
    default:
        return v3_make(0, 0, 0);
    }
}

enum { ELLIPSE_SEGMENTS = 24, MAX_POLY = ELLIPSE_SEGMENTS + 8 };

/* Irradiance at x (normal n) from a uniform Lambertian polygon of unit radiance, by Lambert's
   formula: E = 1/2 sum_i angle(r_i, r_i+1) n . unit(r_i x r_i+1), after clipping the polygon to
   the receiver's upper half-space so that no part below the horizon counts. */
static float polygon_irradiance(const v3 *poly, int n, v3 x, v3 n_x)
{
    v3 a[MAX_POLY * 2], b[MAX_POLY * 2];
    int na = 0;
    for (int i = 0; i < n; i++) a[i] = v3_sub(poly[i], x);
    na = n;
    int nb = 0;
    for (int i = 0; i < na; i++) {
        v3 p = a[i], q = a[(i + 1) % na];
        float dp = v3_dot(p, n_x), dq = v3_dot(q, n_x);
        if (dp >= 0.0f) b[nb++] = p;
        if ((dp >= 0.0f) != (dq >= 0.0f)) {
            float t = dp / (dp - dq);
            b[nb++] = v3_add(p, v3_mul(v3_sub(q, p), t));
        }
    }
    if (nb < 3) return 0.0f;
    float sum = 0.0f;
    for (int i = 0; i < nb; i++) {
        v3 p = v3_normalize_or(b[i], v3_make(0, 0, 0));
        v3 q = v3_normalize_or(b[(i + 1) % nb], v3_make(0, 0, 0));
        v3 c = v3_cross(p, q);
        float s = v3_len(c);
        if (!(s > 1e-12f)) continue;
        float angle = atan2f(s, v3_dot(p, q));
        sum += angle * v3_dot(n_x, c) / s;
    }
    return 0.5f * fabsf(sum);
}

v3 rsm_light_irradiance(const rsm_light *L, v3 x, v3 n, v3 *wi, float *dist)
{
    v3 zero = v3_make(0, 0, 0);
    *wi = n;
    *dist = 0.0f;
    rsm_light_direction(L, x, wi, dist);
    if (L->type == RSM_LIGHT_SUN) {
        float c = v3_dot(n, *wi);
        return c > 0.0f ? v3_mul(L->power, c) : zero;
    }
    if (!(*dist > 0.0f)) return zero;
    const float d2 = *dist * *dist;
    if (L->type == RSM_LIGHT_AREA) {
        /* One-sided: only points on the emitting side (along dir) see it. */
        if (v3_dot(v3_sub(x, L->pos), L->dir) <= 0.0f || !(L->area > 0.0f)) return zero;
        v3 poly[MAX_POLY];
        int np;
        v3 hx = v3_mul(L->frame.x, 0.5f * L->size_x), hy = v3_mul(L->frame.y, 0.5f * L->size_y);
        if (L->shape == RSM_AREA_ELLIPSE) {
            /* Inscribed polygon scaled to the ellipse's area so the power stays right. */
            float k = sqrtf((RSM_PI / (float)ELLIPSE_SEGMENTS) /
                            (0.5f * sinf(2.0f * RSM_PI / (float)ELLIPSE_SEGMENTS)));
            for (int i = 0; i < ELLIPSE_SEGMENTS; i++) {
                float t = 2.0f * RSM_PI * (float)i / (float)ELLIPSE_SEGMENTS;
                poly[i] = v3_add(L->pos, v3_add(v3_mul(hx, k * cosf(t)), v3_mul(hy, k * sinf(t))));
            }
            np = ELLIPSE_SEGMENTS;
        } else {
            poly[0] = v3_add(L->pos, v3_add(hx, hy));
            poly[1] = v3_add(L->pos, v3_sub(hy, hx));
            poly[2] = v3_sub(L->pos, v3_add(hx, hy));
            poly[3] = v3_add(L->pos, v3_sub(hx, hy));
            np = 4;
        }
        float e = polygon_irradiance(poly, np, x, n);
        return v3_mul(L->power, e / (4.0f * L->area));
    }
    float c = v3_dot(n, *wi);
    if (c <= 0.0f) return zero;
    v3 I = rsm_light_intensity_from(L, v3_neg(*wi), *dist);
    return v3_mul(I, c / d2);
}

/* Cube face f looks along +x, -x, +y, -y, +z, -z of the light's frame. */
static void cube_face_axes(const frame3 *f, int face, v3 *forward, v3 *up)
{
    v3 axis[3] = {f->x, f->y, f->z};
    int a = face / 2;
    *forward = face % 2 ? v3_neg(axis[a]) : axis[a];
    *up = a == 2 ? f->y : f->z;
}

static void bounds_corners(rsm_bounds b, v3 c[8])
{
    for (int i = 0; i < 8; i++)
        c[i] = v3_make(i & 1 ? b.hi.x : b.lo.x, i & 2 ? b.hi.y : b.lo.y, i & 4 ? b.hi.z : b.lo.z);
}

/* How far the farthest corner of `b` is from p, plus a little: the far plane of a light. */
static float far_distance(rsm_bounds b, v3 p)
{
    v3 c[8];
    bounds_corners(b, c);
    float m = 0.0f;
    for (int i = 0; i < 8; i++) m = fmaxf(m, v3_len(v3_sub(c[i], p)));
    return m * 1.01f + RSM_TINY;
}

/* A spot up to this half angle gets one perspective face, a wider one cube faces. */
#define SPOT_SINGLE_VIEW_HALF (RSM_PI / 3.0f)

int rsm_light_max_faces(const rsm_light *L)
{
    switch (L->type) {
    case RSM_LIGHT_SUN: return 1;
    case RSM_LIGHT_AREA: return 5;
    case RSM_LIGHT_SPOT:
        return acosf(clampf(L->cos_half_spot, -1.0f, 1.0f)) <= SPOT_SINGLE_VIEW_HALF ? 1 : 6;
    default: return 6;
    }
}

int rsm_view_may_see(const rsm_view *v, rsm_bounds b)
{
    if (b.empty) return 0;
    v3 c[8];
    bounds_corners(b, c);
    /* Each frustum plane as a signed distance, >= 0 inside; the box is out if all its corners
       are outside one plane. Perspective: l <= x/d <= r, b <= y/d <= t with d = -z. */
    int out_mask = 0x3f;
    for (int i = 0; i < 8; i++) {
        v3 q = frame_to_local(&v->frame, c[i]);
        float d = -q.z, sx = v->ortho ? 1.0f : d;
        int mask = 0;
        if (q.x - v->l * sx < 0.0f) mask |= 1;
        if (v->r * sx - q.x < 0.0f) mask |= 2;
        if (q.y - v->b * sx < 0.0f) mask |= 4;
        if (v->t * sx - q.y < 0.0f) mask |= 8;
        if (d < v->znear) mask |= 16;
        if (d > v->zfar) mask |= 32;
        out_mask &= mask;
    }
    return out_mask == 0;
}

void rsm_light_make_views(const rsm_light *L, int size, int margin, rsm_bounds scene,
                          rsm_bounds focus, float grow, const rsm_bounds *need,
                          rsm_light_views *out)
{
    memset(out, 0, sizeof *out);
    for (int f = 0; f < 6; f++) out->view_of_face[f] = -1;
    const float border = 1.0f + 2.0f * (float)margin / (float)size;
    /* Every length below is relative to the scene's size, so that a scene scaled by s renders
       the same maps scaled by s (RSM_TINY only keeps a scene of one point finite). */
    const float extent = fmaxf(v3_len(v3_sub(scene.hi, scene.lo)), RSM_TINY);
    /* The near plane: close enough to keep geometry a hair from the light, far enough for
       float depth precision over the scene. */
    const float znear = 1e-5f * extent;

    if (L->type == RSM_LIGHT_SUN) {
        rsm_view *v = &out->view[0];
        v3 c = v3_mul(v3_add(scene.lo, scene.hi), 0.5f);
        frame3 fr = frame_looking(c, L->dir, L->frame.y);
        v3 corners[8];
        /* Across the light: what the camera sees (grown, clipped to the scene). */
        rsm_bounds fb = focus;
        v3 gext = v3_mul(v3_sub(fb.hi, fb.lo), grow);
        fb.lo = v3_sub(fb.lo, gext);
        fb.hi = v3_add(fb.hi, gext);
        fb.lo = v3_make(fmaxf(fb.lo.x, scene.lo.x), fmaxf(fb.lo.y, scene.lo.y), fmaxf(fb.lo.z, scene.lo.z));
        fb.hi = v3_make(fminf(fb.hi.x, scene.hi.x), fminf(fb.hi.y, scene.hi.y), fminf(fb.hi.z, scene.hi.z));
        bounds_corners(fb, corners);
        float x0 = FLT_MAX, x1 = -FLT_MAX, y0 = FLT_MAX, y1 = -FLT_MAX;
        for (int i = 0; i < 8; i++) {
            v3 q = frame_to_local(&fr, corners[i]);
            x0 = fminf(x0, q.x); x1 = fmaxf(x1, q.x);
            y0 = fminf(y0, q.y); y1 = fmaxf(y1, q.y);
        }
        /* Along the light: everything in the scene that may cast a shadow. */
        bounds_corners(scene, corners);
        float z0 = FLT_MAX, z1 = -FLT_MAX;
        for (int i = 0; i < 8; i++) {
            v3 q = frame_to_local(&fr, corners[i]);
            z0 = fminf(z0, q.z); z1 = fmaxf(z1, q.z);
        }
        /* A square map with the side rounded up to 2^(k/8) of the scene's extent and its corner
           snapped to the texel grid: a camera or light that moves a little moves no texel (no
           shimmering). */
        float side = fmaxf(fmaxf(x1 - x0, y1 - y0), 1e-6f * extent);
        side = extent * exp2f(ceilf(log2f(side / extent) * 8.0f) / 8.0f);
        float texel = side * border / (float)size;
        float cx = 0.5f * (x0 + x1), cy = 0.5f * (y0 + y1);
        float l = floorf((cx - 0.5f * side * border) / texel) * texel;
        float b = floorf((cy - 0.5f * side * border) / texel) * texel;
        fr.origin = frame_to_world(&fr, v3_make(0, 0, z1 + 0.01f * extent));
        v->frame = fr;
        v->ortho = 1;
        v->l = l;
        v->r = l + texel * (float)size;
        v->b = b;
        v->t = b + texel * (float)size;
        v->znear = 0.0f;
        v->zfar = (z1 - z0) * 1.02f + 0.02f * extent;
        v->width = v->height = size;
        v->spp = 1;
        out->n = !need || rsm_view_may_see(v, *need);
        return;
    }

    const float zfar = far_distance(scene, L->pos);
    float half = acosf(clampf(L->cos_half_spot, -1.0f, 1.0f));
    if (L->type == RSM_LIGHT_SPOT && half <= SPOT_SINGLE_VIEW_HALF) {
        rsm_view *v = &out->view[0];
        v->frame = frame_looking(L->pos, L->dir, L->frame.y);
        float t = tanf(half) * border;
        v->l = -t; v->r = t; v->b = -t; v->t = t;
        v->znear = znear;
        v->zfar = zfar;
        v->width = v->height = size;
        v->spp = 1;
        out->n = !need || rsm_view_may_see(v, *need);
        return;
    }
    out->cube = 1;
    for (int f = 0; f < 6; f++) {
        v3 fwd, up;
        cube_face_axes(&L->frame, f, &fwd, &up);
        /* Faces no light leaves through: behind an area light, outside a wide spot's cone
           (a face spans 54.7 degrees from its axis to its corners). */
        if (L->type == RSM_LIGHT_AREA && f == 4) continue;
        if (L->type == RSM_LIGHT_SPOT && acosf(clampf(v3_dot(fwd, L->dir), -1, 1)) > half + 0.9553f)
            continue;
        rsm_view *v = &out->view[out->n];
        v->frame = frame_looking(L->pos, fwd, up);
        v->l = -border; v->r = border; v->b = -border; v->t = border;
        v->znear = znear;
        v->zfar = zfar;
        v->width = v->height = size;
        v->spp = 1;
        if (need && !rsm_view_may_see(v, *need)) continue; /* this face sees nothing needed */
        out->view_of_face[f] = out->n++;
    }
}

int rsm_light_reaches(const rsm_light *L, rsm_bounds scene, rsm_bounds visible)
{
    if (L->type == RSM_LIGHT_SUN) return 1;
    if (L->type == RSM_LIGHT_AREA) {
        v3 c[8];
        bounds_corners(visible, c);
        int in_front = 0;
        for (int i = 0; i < 8; i++)
            if (v3_dot(v3_sub(c[i], L->pos), L->dir) > 0.0f) in_front = 1;
        if (!in_front) return 0;
    }
    rsm_light_views probe;
    rsm_light_make_views(L, 1, 0, scene, visible, 0.0f, &visible, &probe);
    return probe.n > 0;
}
