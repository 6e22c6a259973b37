/* test_sky.c: the Nishita and Preetham sky maps (rsm_sky_map, rsm_sky_preetham_map): finite,
 * non-negative texels, the Nishita disc's irradiance equal to what its texels hold, the same
 * texels on 1 and 3 threads, and every refused input named. */
#include "test_util.h"

#define PI 3.14159265358979323846

static rsm_sky default_sky(void)
{
    rsm_sky s;
    memset(&s, 0, sizeof s);
    s.sun_elevation = 0.5236f; /* 30 degrees */
    s.sun_rotation = 2.0944f;  /* 120 degrees */
    s.sun_size = 0.009512f;
    s.sun_intensity = 1.0f;
    s.sun_disc = 1;
    s.air_density = s.dust_density = s.ozone_density = 1.0f;
    return s;
}

/* Channel c of the map's radiance times the texels' solid angle, summed over the texels
   within cos_near of the direction `sun`. */
static double map_power(const float *rgb, int w, int h, const float *sun, double cos_near, int c)
{
    double sum = 0.0;
    for (int y = 0; y < h; y++) {
        const double lat = ((y + 0.5) / h - 0.5) * PI;
        for (int x = 0; x < w; x++) {
            const double phi = (0.5 - (x + 0.5) / w) * 2.0 * PI;
            const double d[3] = {cos(lat) * cos(phi), cos(lat) * sin(phi), sin(lat)};
            if (d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2] < cos_near) continue;
            sum += rgb[3 * ((size_t)y * w + x) + c] * cos(lat) * (2.0 * PI / w) * (PI / h);
        }
    }
    return sum;
}

static void test_nishita_disc_power(void)
{
    enum { W = 512, H = 256 };
    float *with = malloc(sizeof(float) * W * H * 3), *without = malloc(sizeof(float) * W * H * 3);
    char error[RSM_ERROR_LEN];
    rsm_sky s = default_sky();
    rsm_sky_sun sun, none;
    CHECK_INT_EQ(rsm_sky_map(&s, W, H, 2, with, &sun, error), RSM_OK);
    s.sun_disc = 0;
    CHECK_INT_EQ(rsm_sky_map(&s, W, H, 2, without, &none, error), RSM_OK);
    int finite = 1;
    for (int i = 0; i < W * H * 3; i++) finite &= isfinite(with[i]) && with[i] >= 0.0f;
    CHECK(finite);
    CHECK(none.irradiance[0] == 0.0f);
    const double cos_near = cos(3.0 * PI / 180.0);
    for (int c = 0; c < 3; c++) {
        const double disc = map_power(with, W, H, sun.direction, cos_near, c) -
                            map_power(without, W, H, sun.direction, cos_near, c);
        CHECK_REL(disc, sun.irradiance[c], 0.01);
        CHECK(sun.irradiance[c] > 10.0f);
    }
    free(with);
    free(without);
}

static void test_threads(void)
{
    enum { W = 256, H = 128 };
    float *a = malloc(sizeof(float) * W * H * 3), *b = malloc(sizeof(float) * W * H * 3);
    char error[RSM_ERROR_LEN];
    rsm_sky s = default_sky();
    CHECK_INT_EQ(rsm_sky_map(&s, W, H, 1, a, NULL, error), RSM_OK);
    CHECK_INT_EQ(rsm_sky_map(&s, W, H, 3, b, NULL, error), RSM_OK);
    CHECK(memcmp(a, b, sizeof(float) * W * H * 3) == 0);
    const float dir[3] = {0.3f, -0.6f, 0.5f};
    CHECK_INT_EQ(rsm_sky_preetham_map(dir, 3.0f, W, H, 1, a, error), RSM_OK);
    CHECK_INT_EQ(rsm_sky_preetham_map(dir, 3.0f, W, H, 3, b, error), RSM_OK);
    CHECK(memcmp(a, b, sizeof(float) * W * H * 3) == 0);
    int ok = 1;
    for (int i = 0; i < W * H * 3; i++) ok &= isfinite(a[i]) && a[i] >= 0.0f;
    CHECK(ok);
    free(a);
    free(b);
}

static void expect_refused(rsm_sky s, const char *field)
{
    float out[8 * 4 * 3];
    char error[RSM_ERROR_LEN] = "";
    CHECK_INT_EQ(rsm_sky_map(&s, 8, 4, 1, out, NULL, error), RSM_ERR_INVALID);
    CHECK_MSG(strstr(error, field) != NULL, "error '%s' does not name %s", error, field);
}

static void test_validation(void)
{
    rsm_sky s;
#define REFUSED(field, value)                                                               \
    s = default_sky();                                                                       \
    s.field = value;                                                                         \
    expect_refused(s, #field);
    REFUSED(sun_elevation, NAN)
    REFUSED(sun_size, -1.0f)
    REFUSED(sun_intensity, INFINITY)
    REFUSED(altitude, NAN)
    REFUSED(air_density, -0.5f)
    REFUSED(dust_density, 1e9f)
    REFUSED(ozone_density, NAN)
#undef REFUSED
    s = default_sky();
    float out[8 * 4 * 3];
    char error[RSM_ERROR_LEN] = "";
    CHECK_INT_EQ(rsm_sky_map(&s, 1, 4, 1, out, NULL, error), RSM_ERR_INVALID);
    CHECK(strstr(error, "size") != NULL);
    CHECK_INT_EQ(rsm_sky_map(NULL, 8, 4, 1, out, NULL, error), RSM_ERR_INVALID);
    CHECK_INT_EQ(rsm_sky_map(&s, 8, 4, 1, NULL, NULL, error), RSM_ERR_INVALID);
    const float zero[3] = {0, 0, 0}, nan_dir[3] = {0, NAN, 1}, up[3] = {0, 0, 1};
    CHECK_INT_EQ(rsm_sky_preetham_map(zero, 3.0f, 8, 4, 1, out, error), RSM_ERR_INVALID);
    CHECK(strstr(error, "sun_direction") != NULL);
    CHECK_INT_EQ(rsm_sky_preetham_map(nan_dir, 3.0f, 8, 4, 1, out, error), RSM_ERR_INVALID);
    CHECK(strstr(error, "sun_direction") != NULL);
    CHECK_INT_EQ(rsm_sky_preetham_map(up, NAN, 8, 4, 1, out, error), RSM_ERR_INVALID);
    CHECK(strstr(error, "turbidity") != NULL);
    CHECK_INT_EQ(rsm_sky_preetham_map(up, 3.0f, 8, 40000, 1, out, error), RSM_ERR_INVALID);
}

int main(void)
{
    RUN(test_nishita_disc_power);
    RUN(test_threads);
    RUN(test_validation);
    TEST_FINISH();
}
