/* test_rays.c: the ray-query stage: segments blocked exactly by the triangles between their
 * ends, never by the surfaces they start and end on, the same answers for any thread count,
 * an empty scene, and a cancel while the hierarchy builds. */
#include "test_util.h"

#include "rsm_rays.h"

static int cancel_now(void *user, float fraction)
{
    (void)user;
    (void)fraction;
    return 1;
}

/* A floor at z = 0 (2 x 2 m around the origin) and a wall in the plane x = 0 from z = 0.5 to 1
   (a gap under it), both one quad. */
static void floor_and_wall(tu_scene *s)
{
    tu_scene_init(s);
    const int m = tu_material(s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    tu_quad(s, (float[]){-1, -1, 0}, (float[]){2, 0, 0}, (float[]){0, 2, 0}, m);
    tu_quad(s, (float[]){0, -1, 0.5f}, (float[]){0, 2, 0}, (float[]){0, 0, 0.5f}, m);
}

/* pixels: the camera's, which choose the hierarchy's build quality (rsm_rays_build): 0 for
   the low one, a billion for the medium one. */
static rsm_status build(const tu_scene *s, int threads, int64_t pixels, rsm_rays *rays,
                        const rsm_callbacks *cb)
{
    rsm_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.threads = threads;
    ctx.cb = cb;
    atomic_init(&ctx.cancelled, 0);
    const rsm_scene sc = tu_scene_view(s);
    return rsm_rays_build(&ctx, &sc, pixels, rays);
}

static int blocked(const rsm_rays *rays, v3 a, v3 na, v3 b, v3 nb)
{
    rsm_segment seg;
    if (!rsm_rays_segment(rays, a, na, b, nb, &seg)) return 0;
    unsigned char occluded = 2;
    rsm_rays_occluded(rays, 1, &seg, 0, &occluded);
    CHECK(occluded == 0 || occluded == 1);
    return occluded;
}

static void test_segments(void)
{
    tu_scene s;
    floor_and_wall(&s);
    /* On one and two threads, with either hierarchy: the same answers. */
    for (int run = 0; run < 4; run++) {
        const int threads = 1 + run % 2;
        rsm_rays rays;
        CHECK_INT_EQ(build(&s, threads, run < 2 ? 1000000000 : 0, &rays, NULL), RSM_OK);
        const v3 up = v3_make(0, 0, 1);
        /* Floor to floor across the wall's gap: free; above the gap, through the wall: not. */
        CHECK_INT_EQ(blocked(&rays, v3_make(-0.5f, 0, 0), up, v3_make(0.5f, 0, 0), up), 0);
        CHECK_INT_EQ(blocked(&rays, v3_make(-0.5f, 0, 0.7f), v3_make(0, 0, 0), v3_make(0.5f, 0, 0.7f),
                             v3_make(0, 0, 0)), 1);
        /* A floor point to the wall's own face (ends on it): the wall does not block itself. */
        CHECK_INT_EQ(blocked(&rays, v3_make(-0.5f, 0.3f, 0), up, v3_make(0, 0.3f, 0.75f),
                             v3_make(-1, 0, 0)), 0);
        /* Grazing along the floor, a millimetre above it: the floor does not block it. */
        CHECK_INT_EQ(blocked(&rays, v3_make(-0.9f, -0.9f, 0), up, v3_make(-0.1f, 0.9f, 0), up), 0);
        /* A point a hair in front of the wall to a point a hair behind it: blocked. */
        CHECK_INT_EQ(blocked(&rays, v3_make(-1e-3f, 0, 0.75f), v3_make(0, 0, 0), v3_make(1e-3f, 0, 0.75f),
                             v3_make(0, 0, 0)), 1);
        /* Toward a sun at 45 degrees over the wall: from 0.8 m away the ray meets the wall's
           plane at z = 0.8 (the wall), from 0.3 m at z = 0.3 (the gap under it). */
        const v3 sun = v3_mul(v3_make(-1, 0, 1), 1.0f / sqrtf(2.0f));
        rsm_segment seg[2] = {rsm_rays_toward(&rays, v3_make(0.8f, 0.2f, 0), up, sun, 3.4e38f),
                              rsm_rays_toward(&rays, v3_make(0.3f, 0.2f, 0), up, sun, 3.4e38f)};
        unsigned char occ[2];
        rsm_rays_occluded(&rays, 2, seg, 1, occ);
        CHECK_INT_EQ(occ[0], 1);
        CHECK_INT_EQ(occ[1], 0);
        rsm_rays_free(&rays);
        CHECK(rays.scene == NULL && rays.device == NULL);
    }
}

static void test_empty_scene(void)
{
    tu_scene s;
    tu_scene_init(&s);
    rsm_rays rays;
    CHECK_INT_EQ(build(&s, 2, 0, &rays, NULL), RSM_OK);
    rsm_segment seg = rsm_rays_toward(&rays, v3_make(0, 0, 0), v3_make(0, 0, 1), v3_make(0, 0, 1), 10.0f);
    unsigned char occ = 2;
    rsm_rays_occluded(&rays, 1, &seg, 0, &occ);
    CHECK_INT_EQ(occ, 0);
    rsm_rays_free(&rays);
}

static void test_cancel_while_building(void)
{
    /* Embree may finish a small build before it asks: either way the status is one of the two
       and nothing is left allocated (the sanitizer build checks that). */
    tu_scene s;
    tu_scene_init(&s);
    const int m = tu_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0);
    for (int i = 0; s.nv + 4 <= TU_MAX_VERTS && s.nt + 2 <= TU_MAX_TRIS; i++)
        tu_quad(&s, (float[]){(float)(i % 64), (float)(i / 64), 0}, (float[]){0.5f, 0, 0},
                (float[]){0, 0.5f, 0.1f}, m);
    rsm_callbacks cb;
    memset(&cb, 0, sizeof cb);
    cb.progress = cancel_now;
    rsm_rays rays;
    const rsm_status st = build(&s, 1, 1000000000, &rays, &cb);
    CHECK_MSG(st == RSM_ERR_CANCELLED || st == RSM_OK, "status %s", tu_status_name(st));
    rsm_rays_free(&rays);
}

int main(void)
{
    RUN(test_segments);
    RUN(test_empty_scene);
    RUN(test_cancel_while_building);
    TEST_FINISH();
}
