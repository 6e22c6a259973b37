/* rsm_sky.c: the Sky Texture node's Nishita and Preetham skies as equirectangular world maps
 * (see rsm.h, rsm_sky_map and rsm_sky_preetham_map; Preetham at the end of the file).
 *
 * The Nishita model is Cycles' (as in Blender 3.4 and 4.5): single scattering of sunlight by air (Rayleigh)
 * and dust (Mie), with ozone absorption, integrated along the view ray in 32 segments over 21
 * wavelengths (380 to 780 nm) and turned into CIE XYZ by the colour matching functions; the
 * light reaching each segment is attenuated along the ray toward the sun, its optical depth
 * integrated by an 8-node Gauss-Laguerre quadrature. Cycles computes this once into a 512 x 128
 * lookup table over the upper hemisphere (rows spaced quadratically in elevation, more toward
 * the horizon; the two halves in azimuth mirror each other about the sun) and reads it with
 * bilinear interpolation, clamped at its edges; below the horizon it fades the horizon's row
 * to black by 0.4 down in z. This file does the same: the table first, at Cycles' size and
 * with Cycles' sample positions, then each texel of the map looked up in it as Cycles' shader
 * looks it up, so that the map holds the colours Cycles shows.
 *
 * The sun disc (its radiance from the sun's spectrum attenuated along the ray toward its bottom
 * and top edges, interpolated in elevation, darkened toward its limb by 1 - 0.6 (1 - cos)) is
 * far smaller than a texel of any map the world's light can afford, and a texel whose centre
 * happens to fall in it or out of it would make the sun's power wrong by a large factor. Each
 * texel near the sun instead holds the mean radiance over its area (SUN_SUBSAMPLES^2 points,
 * weighted by their solid angle): the disc's power is kept whatever the map's size, and the
 * world's light finds the sun in the map and evaluates it on its own (rsm_world.h). */
#include <math.h>
#include <string.h>

#include "rsm.h"
#include "rsm_context.h"
#include "rsm_math.h"

/* The atmosphere (Cycles' constants). */
#define RAYLEIGH_SCALE 8e3f       /* m, scale height of air */
#define MIE_SCALE 1.2e3f          /* m, scale height of dust */
#define MIE_COEFF 2e-5f           /* 1/m, dust scattering */
#define MIE_G 0.76f               /* dust's anisotropy */
#define EARTH_RADIUS 6360e3f      /* m */
#define ATMOSPHERE_RADIUS 6420e3f /* m */
#define STEPS 32                  /* segments of a view ray */
#define N_WAVELENGTHS 21          /* 380 to 780 nm in steps of 20 */
#define STEP_LAMBDA 20.0f         /* nm */

/* The lookup table, as Cycles makes it. */
#define LUT_W 512
#define LUT_H 128

/* Sub-samples per side of a texel near the sun (see the file's comment). */
#define SUN_SUBSAMPLES 16

/* Sun irradiance at the top of the atmosphere, W/(m^2 nm), per wavelength. */
static const float IRRADIANCE[N_WAVELENGTHS] = {
    1.45756829855592995315f, 1.56596305559738380175f, 1.65148449067670455293f,
    1.71496242737209314555f, 1.75797983805020541226f, 1.78256407885924539336f,
    1.79095108475838560302f, 1.78541550133410664714f, 1.76815554864306845317f,
    1.74122069647250410362f, 1.70647127164943679389f, 1.66556087452739887134f,
    1.61993437242451854274f, 1.57083597368892080581f, 1.51932335059305478886f,
    1.46628494965214395407f, 1.41245852740172450623f, 1.35844961970384092709f,
    1.30474913844739281998f, 1.25174963272610817455f, 1.19975998755420620867f};
/* Rayleigh scattering, 1/m. */
static const float RAYLEIGH[N_WAVELENGTHS] = {
    0.00005424820087636473f, 0.00004418549866505454f, 0.00003635151910165377f,
    0.00003017929012024763f, 0.00002526320226989157f, 0.00002130859310621843f,
    0.00001809838025320633f, 0.00001547057129129042f, 0.00001330284977336850f,
    0.00001150184784075764f, 0.00000999557429990163f, 0.00000872799973630707f,
    0.00000765513700977967f, 0.00000674217203751443f, 0.00000596134125832052f,
    0.00000529034598065810f, 0.00000471115687557433f, 0.00000420910481110487f,
    0.00000377218381260133f, 0.00000339051255477280f, 0.00000305591531679811f};
/* Ozone absorption, 1/m. */
static const float OZONE[N_WAVELENGTHS] = {
    0.00000000325126849861f, 0.00000000585395365047f, 0.00000001977191155085f,
    0.00000007309568762914f, 0.00000020084561514287f, 0.00000040383958096161f,
    0.00000063551335912363f, 0.00000096707041180970f, 0.00000154797400424410f,
    0.00000209038647223331f, 0.00000246128056164565f, 0.00000273551299461512f,
    0.00000215125863128643f, 0.00000159051840791988f, 0.00000112356197979857f,
    0.00000073527551487574f, 0.00000046450130357806f, 0.00000033096079921048f,
    0.00000022512612292678f, 0.00000014879129266490f, 0.00000016828623364192f};
/* CIE 1931 colour matching functions x, y, z at the same wavelengths. */
static const float CMF[N_WAVELENGTHS][3] = {
    {0.00136800000f, 0.00003900000f, 0.00645000100f}, {0.01431000000f, 0.00039600000f, 0.06785001000f},
    {0.13438000000f, 0.00400000000f, 0.64560000000f}, {0.34828000000f, 0.02300000000f, 1.74706000000f},
    {0.29080000000f, 0.06000000000f, 1.66920000000f}, {0.09564000000f, 0.13902000000f, 0.81295010000f},
    {0.00490000000f, 0.32300000000f, 0.27200000000f}, {0.06327000000f, 0.71000000000f, 0.07824999000f},
    {0.29040000000f, 0.95400000000f, 0.02030000000f}, {0.59450000000f, 0.99500000000f, 0.00390000000f},
    {0.91630000000f, 0.87000000000f, 0.00165000100f}, {1.06220000000f, 0.63100000000f, 0.00080000000f},
    {0.85444990000f, 0.38100000000f, 0.00019000000f}, {0.44790000000f, 0.17500000000f, 0.00002000000f},
    {0.16490000000f, 0.06100000000f, 0.00000000000f}, {0.04677000000f, 0.01700000000f, 0.00000000000f},
    {0.01135916000f, 0.00410200000f, 0.00000000000f}, {0.00289932700f, 0.00104700000f, 0.00000000000f},
    {0.00069007860f, 0.00024920000f, 0.00000000000f}, {0.00016615050f, 0.00006000000f, 0.00000000000f},
    {0.00004150994f, 0.00001499000f, 0.00000000000f}};

/* Gauss-Laguerre nodes and weights (8 of them, the weights times e^node) scaled so that the
   last node lies inside the atmosphere: the optical depth along a ray falls about
   exponentially, which this quadrature integrates well. */
static const float QUAD_NODES[8] = {0.006811185292f, 0.03614807107f, 0.09004346519f,
                                    0.1706680068f,   0.2818362161f,  0.4303406404f,
                                    0.6296271457f,   0.9145252695f};
static const float QUAD_WEIGHTS[8] = {0.01750893642f, 0.04135477391f, 0.06678839063f,
                                      0.09507698807f, 0.1283416365f,  0.1707430204f,
                                      0.2327233347f,  0.3562490486f};

/* CIE XYZ (D65 white) to linear Rec.709, the inverse of Blender's srgb_to_xyz matrix. */
static const float XYZ_TO_RGB[3][3] = {{3.2404542f, -1.5371385f, -0.4985314f},
                                       {-0.9692660f, 1.8760108f, 0.0415560f},
                                       {0.0556434f, -0.2040259f, 1.0572252f}};

static v3 geographic(float lat, float lon)
{
    return v3_make(cosf(lat) * cosf(lon), cosf(lat) * sinf(lon), sinf(lat));
}

/* Relative densities of air, dust and ozone at a height above sea level (m). */
static v3 densities(float height)
{
    float ozone = 0.0f;
    if (height >= 10000.0f && height < 25000.0f) ozone = height / 15000.0f - 2.0f / 3.0f;
    else if (height >= 25000.0f && height < 40000.0f) ozone = 8.0f / 3.0f - height / 15000.0f;
    return v3_make(expf(-height / RAYLEIGH_SCALE), expf(-height / MIE_SCALE), ozone);
}

/* Distance from p (inside the atmosphere) along unit d to the atmosphere's outer sphere. */
static float to_atmosphere(v3 p, v3 d)
{
    const float b = 2.0f * v3_dot(d, p), c = v3_len2(p) - ATMOSPHERE_RADIUS * ATMOSPHERE_RADIUS;
    return 0.5f * (-b + sqrtf(b * b - 4.0f * c));
}

/* Does the ray from p along d (downward) meet the Earth? */
static int hits_earth(v3 p, v3 d)
{
    if (d.z >= 0.0f) return 0;
    const float b = 2.0f * v3_dot(d, p), c = v3_len2(p) - EARTH_RADIUS * EARTH_RADIUS;
    return b * b - 4.0f * c >= 0.0f;
}

/* Optical depth (air, dust, ozone, each in metres of sea-level density) from p along d out of
   the atmosphere. */
static v3 optical_depth(v3 p, v3 d)
{
    const float length = to_atmosphere(p, d);
    v3 depth = v3_make(0, 0, 0);
    for (int i = 0; i < 8; i++) {
        const v3 q = v3_madd(p, d, QUAD_NODES[i] * length);
        depth = v3_madd(depth, densities(v3_len(q) - EARTH_RADIUS), QUAD_WEIGHTS[i]);
    }
    return v3_mul(depth, length);
}

static v3 spectrum_to_xyz(const float *spectrum)
{
    v3 xyz = v3_make(0, 0, 0);
    for (int i = 0; i < N_WAVELENGTHS; i++)
        xyz = v3_add(xyz, v3_mul(v3_make(CMF[i][0], CMF[i][1], CMF[i][2]), spectrum[i]));
    return v3_mul(xyz, STEP_LAMBDA);
}

static float phase_rayleigh(float mu) { return 3.0f / (16.0f * RSM_PI) * (1.0f + mu * mu); }

static float phase_mie(float mu)
{
    const float g2 = MIE_G * MIE_G;
    return 3.0f * (1.0f - g2) * (1.0f + mu * mu) /
           (8.0f * RSM_PI * (2.0f + g2) * powf(1.0f + g2 - 2.0f * MIE_G * mu, 1.5f));
}

/* The sky's single-scattered radiance, CIE XYZ, seen from `origin` along unit `dir`. */
static v3 single_scattering(v3 dir, v3 sun, v3 origin, v3 density_scale)
{
    const float segment_length = to_atmosphere(origin, dir) / (float)STEPS;
    const v3 segment = v3_mul(dir, segment_length);
    const float mu = v3_dot(dir, sun);
    const float phase_r = phase_rayleigh(mu), phase_m = phase_mie(mu);
    float spectrum[N_WAVELENGTHS] = {0};
    v3 depth = v3_make(0, 0, 0); /* from the origin to the current segment, scaled */
    v3 p = v3_madd(origin, segment, 0.5f); /* each segment evaluated at its middle */
    for (int s = 0; s < STEPS; s++, p = v3_add(p, segment)) {
        const v3 density = v3_hadamard(density_scale, densities(v3_len(p) - EARTH_RADIUS));
        depth = v3_madd(depth, density, segment_length);
        if (hits_earth(p, sun)) continue; /* in the Earth's shadow */
        const v3 total = v3_add(depth, v3_hadamard(density_scale, optical_depth(p, sun)));
        for (int wl = 0; wl < N_WAVELENGTHS; wl++) {
            const float extinction = total.x * RAYLEIGH[wl] + total.y * 1.11f * MIE_COEFF + total.z * OZONE[wl];
            const float scattering = phase_r * density.x * RAYLEIGH[wl] + phase_m * density.y * MIE_COEFF;
            spectrum[wl] += expf(-extinction) * scattering * IRRADIANCE[wl] * segment_length;
        }
    }
    return spectrum_to_xyz(spectrum);
}

/* The sun's radiance, CIE XYZ, seen along unit `dir` (its light attenuated by air and dust,
   spread evenly over the disc's solid angle). */
static v3 sun_radiance(v3 dir, float altitude, float air, float dust, float solid_angle)
{
    const v3 depth = optical_depth(v3_make(0, 0, EARTH_RADIUS + altitude), dir);
    float spectrum[N_WAVELENGTHS];
    for (int i = 0; i < N_WAVELENGTHS; i++)
        spectrum[i] = IRRADIANCE[i] * expf(-(RAYLEIGH[i] * depth.x * air + 1.11f * MIE_COEFF * depth.y * dust)) /
                      solid_angle;
    return spectrum_to_xyz(spectrum);
}

typedef struct sky_job {
    rsm_sky p;               /* altitude clamped, sun size floored */
    float *lut;              /* LUT_H x LUT_W x 3, XYZ */
    v3 sun_dir;              /* world direction of the sun's centre */
    v3 sun_bottom, sun_top;  /* XYZ radiance at the disc's lower and upper edge */
    float half_angle;        /* of the disc, rad; < 0: no disc */
    float *rgb;
    int width, height;
} sky_job;

static rsm_status lut_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    const sky_job *job = (const sky_job *)user;
    const v3 origin = v3_make(0, 0, EARTH_RADIUS + job->p.altitude);
    const v3 sun = geographic(job->p.sun_elevation, 0.0f);
    const v3 scale = v3_make(job->p.air_density, job->p.dust_density, job->p.ozone_density);
    const float lat_step = 0.5f * RSM_PI / (float)LUT_H, lon_step = 2.0f * RSM_PI / (float)LUT_W;
    const float t = (float)y / (float)LUT_H;
    const float lat = (0.5f * RSM_PI + 0.5f * lat_step) * t * t; /* more rows near the horizon */
    float *row = job->lut + (size_t)y * LUT_W * 3;
    for (int x = 0; x < LUT_W / 2; x++) {
        const v3 xyz = single_scattering(geographic(lat, lon_step * (float)x - RSM_PI), sun, origin, scale);
        float *a = row + 3 * x, *b = row + 3 * (LUT_W - 1 - x); /* mirrored about the sun */
        a[0] = b[0] = xyz.x;
        a[1] = b[1] = xyz.y;
        a[2] = b[2] = xyz.z;
    }
    return RSM_OK;
}

/* The table at (x, y) in [0, 1]^2, bilinear with texel centres at (i + 0.5) / size, clamped at
   the edges (Cycles' linear interpolation with extension "extend"). */
static v3 lut_at(const float *lut, float x, float y)
{
    const float fx = x * (float)LUT_W - 0.5f, fy = y * (float)LUT_H - 0.5f;
    const float x0f = floorf(fx), y0f = floorf(fy);
    const float tx = fx - x0f, ty = fy - y0f;
    const int x0 = clampi((int)x0f, 0, LUT_W - 1), x1 = clampi((int)x0f + 1, 0, LUT_W - 1);
    const int y0 = clampi((int)y0f, 0, LUT_H - 1), y1 = clampi((int)y0f + 1, 0, LUT_H - 1);
    const float *a = lut + 3 * ((size_t)y0 * LUT_W + x0), *b = lut + 3 * ((size_t)y0 * LUT_W + x1);
    const float *c = lut + 3 * ((size_t)y1 * LUT_W + x0), *d = lut + 3 * ((size_t)y1 * LUT_W + x1);
    v3 r;
    float *out = &r.x;
    for (int k = 0; k < 3; k++)
        out[k] = (a[k] * (1.0f - tx) + b[k] * tx) * (1.0f - ty) + (c[k] * (1.0f - tx) + d[k] * tx) * ty;
    return r;
}

/* The sky without the sun's disc at unit world direction d, XYZ, as Cycles' shader reads it. */
static v3 sky_xyz(const sky_job *job, v3 d)
{
    const float phi = atan2f(d.y, d.x);
    float x = (-phi - 0.5f * RSM_PI + job->p.sun_rotation) / (2.0f * RSM_PI);
    x -= floorf(x);
    if (d.z >= 0.0f) {
        const float elevation = asinf(clampf(d.z, 0.0f, 1.0f));
        return lut_at(job->lut, x, sqrtf(elevation / (0.5f * RSM_PI)));
    }
    if (d.z < -0.4f) return v3_make(0, 0, 0);
    const float fade = 1.0f + 2.5f * d.z;
    return v3_mul(lut_at(job->lut, x, -0.5f), fade * fade * fade); /* the horizon's row, faded */
}

/* The sun's disc alone at unit world direction d, XYZ (0 outside it); *inside says whether d
   is in the disc (where Cycles draws it in place of the sky). */
static v3 disc_xyz(const sky_job *job, v3 d, int *inside)
{
    const float half = job->half_angle;
    *inside = 0;
    if (half < 0.0f || d.z < 0.0f) return v3_make(0, 0, 0);
    const float cos_a = clampf(v3_dot(d, job->sun_dir), -1.0f, 1.0f);
    /* The angle by atan2 of the cross and dot products: acos loses the disc's few arcminutes. */
    const float angle = atan2f(v3_len(v3_cross(d, job->sun_dir)), cos_a);
    if (!(angle < half)) return v3_make(0, 0, 0);
    const float elevation = asinf(clampf(d.z, -1.0f, 1.0f)), sun_el = job->p.sun_elevation;
    float t;
    if (sun_el - half > 0.0f) t = (elevation - sun_el) / (2.0f * half) + 0.5f;
    else if (sun_el + half > 0.0f) t = elevation / (sun_el + half);
    else return v3_make(0, 0, 0);
    *inside = 1;
    const float r = angle / half;
    const float limb = 1.0f - 0.6f * (1.0f - sqrtf(fmaxf(0.0f, 1.0f - r * r)));
    const v3 xyz = v3_add(v3_mul(job->sun_bottom, 1.0f - t), v3_mul(job->sun_top, t));
    return v3_mul(xyz, job->p.sun_intensity * limb);
}

/* What the camera sees along d: the disc where it is, the sky elsewhere (Cycles draws the disc
   in place of the sky), linear Rec.709 with negative channels clamped, as Cycles. */
static v3 radiance_rgb(const sky_job *job, v3 d)
{
    int inside;
    v3 xyz = disc_xyz(job, d, &inside);
    if (!inside) xyz = sky_xyz(job, d);
    v3 rgb;
    float *o = &rgb.x;
    for (int k = 0; k < 3; k++)
        o[k] = fmaxf(0.0f, XYZ_TO_RGB[k][0] * xyz.x + XYZ_TO_RGB[k][1] * xyz.y + XYZ_TO_RGB[k][2] * xyz.z);
    return rgb;
}

/* The world direction of map coordinates (u, v) (Blender's equirectangular layout). */
static v3 map_direction(float u, float v)
{
    return geographic((v - 0.5f) * RSM_PI, (0.5f - u) * 2.0f * RSM_PI);
}

static rsm_status map_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    const sky_job *job = (const sky_job *)user;
    const int W = job->width, H = job->height;
    /* A texel is near the sun when the disc may reach into it: the disc's radius plus the
       texel's half-diagonal (its width shrinks toward the poles; its height does not). */
    const float du = 2.0f * RSM_PI / (float)W, dv = RSM_PI / (float)H;
    const float reach = job->half_angle + 0.75f * (du + dv);
    const float cos_reach = job->half_angle >= 0.0f ? cosf(fminf(reach, RSM_PI)) : 2.0f;
    float *row = job->rgb + (size_t)y * (size_t)W * 3;
    for (int x = 0; x < W; x++) {
        const float u = ((float)x + 0.5f) / (float)W, v = ((float)y + 0.5f) / (float)H;
        const v3 d = map_direction(u, v);
        v3 c;
        if (v3_dot(d, job->sun_dir) >= cos_reach) {
            /* The texel's mean over its solid angle (cos(latitude) weights), sky and disc. */
            double sum[3] = {0, 0, 0}, weight = 0.0;
            for (int j = 0; j < SUN_SUBSAMPLES; j++) {
                const float vs = ((float)y + ((float)j + 0.5f) / SUN_SUBSAMPLES) / (float)H;
                const float w = cosf((vs - 0.5f) * RSM_PI);
                for (int i = 0; i < SUN_SUBSAMPLES; i++) {
                    const float us = ((float)x + ((float)i + 0.5f) / SUN_SUBSAMPLES) / (float)W;
                    const v3 s = radiance_rgb(job, map_direction(us, vs));
                    sum[0] += (double)(w * s.x);
                    sum[1] += (double)(w * s.y);
                    sum[2] += (double)(w * s.z);
                    weight += (double)w;
                }
            }
            c = weight > 0.0 ? v3_make((float)(sum[0] / weight), (float)(sum[1] / weight), (float)(sum[2] / weight))
                             : radiance_rgb(job, d);
        } else {
            c = radiance_rgb(job, d);
        }
        row[3 * x] = c.x;
        row[3 * x + 1] = c.y;
        row[3 * x + 2] = c.z;
    }
    return RSM_OK;
}

static int finite_in(float v, float lo, float hi) { return isfinite(v) && v >= lo && v <= hi; }

/* Readies the context of a sky map's computation and checks its size and output. */
static rsm_status sky_begin(rsm_ctx *ctx, int width, int height, int threads, const void *input,
                            const float *rgb, char *error)
{
    memset(ctx, 0, sizeof *ctx);
    ctx->threads = threads > 0 ? threads : rsm_cpu_count();
    atomic_init(&ctx->cancelled, 0);
    ctx->error = error;
    if (error) error[0] = '\0';
    if (!input || !rgb) return rsm_fail(ctx, RSM_ERR_INVALID, "sky map: the sky and the output are required");
    if (width < 2 || width > RSM_SKY_MAX_WIDTH || height < 1 || height > RSM_SKY_MAX_WIDTH / 2)
        return rsm_fail(ctx, RSM_ERR_INVALID, "sky map: size %d x %d is outside 2..%d x 1..%d", width, height,
                        RSM_SKY_MAX_WIDTH, RSM_SKY_MAX_WIDTH / 2);
    return RSM_OK;
}

rsm_status rsm_sky_map(const rsm_sky *sky, int width, int height, int threads, float *rgb,
                       rsm_sky_sun *sun, char *error)
{
    rsm_ctx ctx;
    const rsm_status begun = sky_begin(&ctx, width, height, threads, sky, rgb, error);
    if (begun != RSM_OK) return begun;
#define CHECK(field, lo, hi)                                                                         \
    if (!finite_in(sky->field, lo, hi))                                                              \
        return rsm_fail(&ctx, RSM_ERR_INVALID, "sky map: " #field " %g is not a finite value in [%g, %g]", \
                        (double)sky->field, (double)(lo), (double)(hi));
    CHECK(sun_elevation, -1e6f, 1e6f)
    CHECK(sun_rotation, -1e6f, 1e6f)
    CHECK(sun_size, 0.0f, 0.5f * RSM_PI)
    CHECK(sun_intensity, 0.0f, 1e30f)
    CHECK(altitude, -1e30f, 1e30f)
    CHECK(air_density, 0.0f, 1e3f)
    CHECK(dust_density, 0.0f, 1e3f)
    CHECK(ozone_density, 0.0f, 1e3f)
#undef CHECK

    sky_job job;
    memset(&job, 0, sizeof job);
    job.p = *sky;
    /* Any elevation, as Cycles takes it (an animated sun may go round): wrapped into
       [-pi, pi], and past a pole onto the other side, the rotation then half a turn on. */
    float elevation = fmodf(sky->sun_elevation, 2.0f * RSM_PI), rotation = sky->sun_rotation;
    if (fabsf(elevation) >= RSM_PI) elevation -= copysignf(2.0f * RSM_PI, elevation);
    if (elevation >= 0.5f * RSM_PI || elevation <= -0.5f * RSM_PI) {
        elevation = copysignf(RSM_PI, elevation) - elevation;
        rotation += RSM_PI;
    }
    job.p.sun_elevation = elevation;
    /* Cycles' limits: below 1 m the model's numbers break down, above 60 km is space; a disc
       narrower than 0.0005 rad is drawn at that size. */
    job.p.altitude = clampf(sky->altitude, 1.0f, 59999.0f);
    job.p.sun_size = fmaxf(sky->sun_size, 0.0005f);
    job.rgb = rgb;
    job.width = width;
    job.height = height;
    /* Cycles turns the node's rotation the other way before its shader reads it (measured
       against Cycles' panoramas: the sky matches with the angle negated). The sun is then at
       that elevation, turned about z from +y toward +x by the node's rotation. */
    job.p.sun_rotation = -rotation;
    const float ce = cosf(job.p.sun_elevation);
    job.sun_dir = v3_make(ce * sinf(rotation), ce * cosf(rotation), sinf(job.p.sun_elevation));
    job.half_angle = sky->sun_disc ? 0.5f * job.p.sun_size : -1.0f;
    const float half = 0.5f * job.p.sun_size;
    const float solid_angle = 2.0f * RSM_PI * (1.0f - cosf(half));
    job.sun_bottom = sun_radiance(geographic(fmaxf(job.p.sun_elevation - half, 0.0f), 0.0f), job.p.altitude,
                                  job.p.air_density, job.p.dust_density, solid_angle);
    job.sun_top = sun_radiance(geographic(fmaxf(job.p.sun_elevation + half, 0.0f), 0.0f), job.p.altitude,
                               job.p.air_density, job.p.dust_density, solid_angle);

    job.lut = rsm_alloc(&ctx, (size_t)LUT_W * LUT_H * 3, sizeof(float));
    if (!job.lut) return RSM_ERR_NOMEM;
    rsm_status st = rsm_parallel_for(&ctx, LUT_H, lut_row_task, &job);
    if (st == RSM_OK) st = rsm_parallel_for(&ctx, height, map_row_task, &job);
    rsm_free(&ctx, job.lut);
    if (st != RSM_OK) return st;

    if (sun) {
        /* The disc's irradiance on a surface facing it: its radiance integrated over the disc
           (rings of equal angular width, 64 of them, each at its ring's middle elevation
           offset, which the interpolation across the disc makes exact to first order). */
        memset(sun, 0, sizeof *sun);
        sun->direction[0] = job.sun_dir.x;
        sun->direction[1] = job.sun_dir.y;
        sun->direction[2] = job.sun_dir.z;
        if (job.half_angle >= 0.0f) {
            double e[3] = {0, 0, 0};
            enum { RINGS = 64, SECTORS = 64 };
            const v3 up = v3_normalize_or(v3_cross(v3_cross(job.sun_dir, v3_make(0, 0, 1)), job.sun_dir),
                                          v3_make(0, 0, 1));
            const v3 side = v3_cross(job.sun_dir, up);
            for (int r = 0; r < RINGS; r++) {
                const float a = ((float)r + 0.5f) / RINGS * half;
                const float ring = 2.0f * RSM_PI * (cosf((float)r / RINGS * half) - cosf((float)(r + 1) / RINGS * half));
                for (int s = 0; s < SECTORS; s++) {
                    const float b = ((float)s + 0.5f) / SECTORS * 2.0f * RSM_PI;
                    const v3 d = v3_normalize_or(
                        v3_add(v3_mul(job.sun_dir, cosf(a)),
                               v3_add(v3_mul(up, sinf(a) * cosf(b)), v3_mul(side, sinf(a) * sinf(b)))),
                        job.sun_dir);
                    int inside;
                    const v3 xyz = disc_xyz(&job, d, &inside);
                    for (int k = 0; k < 3; k++) {
                        const float c = XYZ_TO_RGB[k][0] * xyz.x + XYZ_TO_RGB[k][1] * xyz.y + XYZ_TO_RGB[k][2] * xyz.z;
                        e[k] += (double)fmaxf(c, 0.0f) * (double)(ring / SECTORS) * (double)cosf(a);
                    }
                }
            }
            for (int k = 0; k < 3; k++) sun->irradiance[k] = (float)e[k];
        }
    }
    return RSM_OK;
}

/* ---------------------------------------------------------------------------------------
 * The Preetham sky ("A Practical Analytic Model for Daylight", Preetham, Shirley and Smits
 * 1999) as Cycles evaluates it: the Perez function of the view's zenith angle and its angle to
 * the sun, for the luminance Y and the chromaticities x and y, each normalised by its value at
 * the zenith and scaled by the zenith's value; Y scaled by 0.06; the view's zenith angle held
 * just above the horizon (the ground shows the horizon's colour). No sun disc. */

typedef struct preetham_job {
    float theta_sun, phi_sun;        /* the sun's zenith angle and azimuth (atan2(y, x)) */
    float zenith[3];                 /* Y, x, y at the zenith, over the Perez function there */
    float perez[3][5];               /* Y, x, y coefficients */
    float *rgb;
    int width, height;
} preetham_job;

static float perez(const float *c, float theta, float gamma)
{
    const float cg = cosf(gamma);
    return (1.0f + c[0] * expf(c[1] / cosf(theta))) * (1.0f + c[2] * expf(c[3] * gamma) + c[4] * cg * cg);
}

static rsm_status preetham_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    const preetham_job *job = (const preetham_job *)user;
    float *row = job->rgb + (size_t)y * (size_t)job->width * 3;
    const float v = ((float)y + 0.5f) / (float)job->height;
    for (int x = 0; x < job->width; x++) {
        const v3 d = map_direction(((float)x + 0.5f) / (float)job->width, v);
        float theta = acosf(clampf(d.z, -1.0f, 1.0f));
        const float phi = atan2f(d.y, d.x);
        const float cos_gamma = sinf(theta) * sinf(job->theta_sun) * cosf(job->phi_sun - phi) +
                                cosf(theta) * cosf(job->theta_sun);
        const float gamma = acosf(clampf(cos_gamma, -1.0f, 1.0f));
        theta = fminf(theta, 0.5f * RSM_PI - 0.001f);
        const float Y = job->zenith[0] * perez(job->perez[0], theta, gamma);
        const float cx = job->zenith[1] * perez(job->perez[1], theta, gamma);
        const float cy = job->zenith[2] * perez(job->perez[2], theta, gamma);
        const float X = cy != 0.0f ? cx / cy * Y : 0.0f;
        const float Z = cy != 0.0f && Y != 0.0f ? (1.0f - cx - cy) / cy * Y : 0.0f;
        for (int k = 0; k < 3; k++)
            row[3 * x + k] = fmaxf(0.0f, XYZ_TO_RGB[k][0] * X + XYZ_TO_RGB[k][1] * Y + XYZ_TO_RGB[k][2] * Z);
    }
    return RSM_OK;
}

rsm_status rsm_sky_preetham_map(const float sun_direction[3], float turbidity, int width,
                                int height, int threads, float *rgb, char *error)
{
    rsm_ctx ctx;
    const rsm_status begun = sky_begin(&ctx, width, height, threads, sun_direction, rgb, error);
    if (begun != RSM_OK) return begun;
    if (!finite_in(turbidity, 0.0f, 1e3f))
        return rsm_fail(&ctx, RSM_ERR_INVALID, "sky map: turbidity %g is not a finite value in [0, 1000]",
                        (double)turbidity);
    for (int k = 0; k < 3; k++)
        if (!finite_in(sun_direction[k], -1e6f, 1e6f))
            return rsm_fail(&ctx, RSM_ERR_INVALID, "sky map: sun_direction[%d] = %g is not finite", k,
                            (double)sun_direction[k]);
    const v3 sun = v3_normalize_or(v3_load(sun_direction), v3_make(0, 0, 0));
    if (v3_len2(sun) == 0.0f)
        return rsm_fail(&ctx, RSM_ERR_INVALID, "sky map: sun_direction has no length");

    preetham_job job;
    memset(&job, 0, sizeof job);
    job.rgb = rgb;
    job.width = width;
    job.height = height;
    const float theta = acosf(clampf(sun.z, -1.0f, 1.0f)), T = turbidity;
    job.theta_sun = theta;
    job.phi_sun = atan2f(sun.y, sun.x);
    const float t2 = theta * theta, t3 = t2 * theta, T2 = T * T;
    const float chi = (4.0f / 9.0f - T / 120.0f) * (RSM_PI - 2.0f * theta);
    job.zenith[0] = 0.06f * ((4.0453f * T - 4.9710f) * tanf(chi) - 0.2155f * T + 2.4192f);
    job.zenith[1] = (0.00166f * t3 - 0.00375f * t2 + 0.00209f * theta) * T2 +
                    (-0.02903f * t3 + 0.06377f * t2 - 0.03202f * theta + 0.00394f) * T +
                    (0.11693f * t3 - 0.21196f * t2 + 0.06052f * theta + 0.25886f);
    job.zenith[2] = (0.00275f * t3 - 0.00610f * t2 + 0.00317f * theta) * T2 +
                    (-0.04214f * t3 + 0.08970f * t2 - 0.04153f * theta + 0.00516f) * T +
                    (0.15346f * t3 - 0.26756f * t2 + 0.06670f * theta + 0.26688f);
    static const float A[3][5][2] = { /* each coefficient = a T + b, for Y, x and y */
        {{0.1787f, -1.4630f}, {-0.3554f, 0.4275f}, {-0.0227f, 5.3251f}, {0.1206f, -2.5771f}, {-0.0670f, 0.3703f}},
        {{-0.0193f, -0.2592f}, {-0.0665f, 0.0008f}, {-0.0004f, 0.2125f}, {-0.0641f, -0.8989f}, {-0.0033f, 0.0452f}},
        {{-0.0167f, -0.2608f}, {-0.0950f, 0.0092f}, {-0.0079f, 0.2102f}, {-0.0441f, -1.6537f}, {-0.0109f, 0.0529f}}};
    for (int c = 0; c < 3; c++) {
        for (int i = 0; i < 5; i++) job.perez[c][i] = A[c][i][0] * T + A[c][i][1];
        job.zenith[c] /= perez(job.perez[c], 0.0f, theta);
    }
    return rsm_parallel_for(&ctx, height, preetham_row_task, &job);
}
