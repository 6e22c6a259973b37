/* rsm_rays.c: the ray-query stage on Embree 3. */
#include "rsm_rays.h"

#include "rsm_surface.h"

#include <embree3/rtcore.h>
#include <float.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

/* A segment's ends move off their surfaces by this share of the scene's diagonal at least. */
#define OFFSET_SCENE_SHARE 2e-6f

/* The first error Embree reports, kept for the message. */
typedef struct build_state {
    rsm_ctx *ctx;
    pthread_t caller;
    int have_error;
    enum RTCError error;
    char message[160];
} build_state;

static void on_error(void *user, enum RTCError code, const char *str)
{
    build_state *bs = (build_state *)user;
    if (!bs || bs->have_error) return;
    bs->have_error = 1;
    bs->error = code;
    snprintf(bs->message, sizeof bs->message, "%s", str ? str : "");
}

/* Embree calls this while it builds, from its own threads too: only the calling thread may ask
   the progress callback (a Python one takes the interpreter lock); any thread sees a cancel. */
static bool on_progress(void *user, double fraction)
{
    build_state *bs = (build_state *)user;
    if (pthread_equal(pthread_self(), bs->caller)) return rsm_poll(bs->ctx, 0) == 0;
    return rsm_poll(bs->ctx, 1) == 0;
}

/* Bits of a float, for the alpha filter's hash. */
static inline uint32_t float_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

/* Embree's filter for the hits on alpha-tested surfaces (rsm_surface.h): a hit counts with
   probability the surface's alpha there, by a hash of the ray and the triangle, so that a
   segment's answer is the same however the threads share the rays (and however often Embree
   asks about the same hit); opaque surfaces always count. Over many rays a surface of alpha a
   lets 1 - a of them through, as Cycles' transparent shadows do. */
static void alpha_filter(const struct RTCFilterFunctionNArguments *args)
{
    const rsm_scene *sc = (const rsm_scene *)args->geometryUserPtr;
    const unsigned N = args->N;
    /* Embree's SOA layouts (rtcore_ray.h): a hit's Ng x, y, z, u, v, primID, ...; a ray's
       org x, y, z, tnear, dir x, y, z, ..., each N wide. */
    const float *hit = (const float *)args->hit, *ray = (const float *)args->ray;
    const uint32_t *hit_prim = (const uint32_t *)args->hit + 5 * (size_t)N;
    for (unsigned i = 0; i < N; i++) {
        if (args->valid[i] == 0) continue;
        const uint32_t prim = hit_prim[i];
        if (!rsm_material_alpha_tested(sc, (size_t)sc->tri_material[prim])) continue;
        const float u = hit[3 * N + i], v = hit[4 * N + i];
        const uint32_t h = rsm_hash3(
            float_bits(ray[i]) ^ rsm_hash(float_bits(ray[N + i])) ^ float_bits(ray[2 * N + i]) * 0x9E3779B9u,
            float_bits(ray[4 * N + i]) ^ rsm_hash(float_bits(ray[5 * N + i])) ^
                float_bits(ray[6 * N + i]) * 0x85ebca6bu,
            prim * 0xc2b2ae35u + RSM_ALPHA_PURPOSE);
        if (!rsm_alpha_passes(sc, (int32_t)prim, u, v, h)) args->valid[i] = 0;
    }
}

double rsm_rays_memory(size_t n_vertices, size_t n_triangles)
{
    /* Embree's own vertex and index copies, and a BVH4 over Triangle4 leaves (about 100 bytes
       a triangle), with room for the builder's scratch. */
    return 16.0 * (double)n_vertices + 12.0 * (double)n_triangles + 160.0 * (double)n_triangles;
}

rsm_status rsm_rays_build(rsm_ctx *ctx, const rsm_scene *sc, int64_t pixels, rsm_rays *rays)
{
    memset(rays, 0, sizeof *rays);
    build_state bs;
    memset(&bs, 0, sizeof bs);
    bs.ctx = ctx;
    bs.caller = pthread_self();
    char config[64];
    snprintf(config, sizeof config, "threads=%d,verbose=0", ctx->threads > 0 ? ctx->threads : 1);
    RTCDevice device = rtcNewDevice(config);
    if (!device) {
        return rsm_fail(ctx, RSM_ERR_NOMEM, "the ray tracer (Embree) could not start: %s",
                        rtcGetDeviceError(NULL) == RTC_ERROR_OUT_OF_MEMORY ? "out of memory"
                                                                           : "unsupported CPU");
    }
    rtcSetDeviceErrorFunction(device, on_error, &bs);
    rays->device = device;

    RTCScene scene = rtcNewScene(device);
    /* A scene without triangles is an empty hierarchy: nothing is ever occluded. */
    const int any = sc->n_triangles > 0;
    RTCGeometry geom = any ? rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE) : NULL;
    float *vertices = NULL;
    uint32_t *indices = NULL;
    if (scene && geom) {
        /* Embree's own buffers: it reads vertices 16 bytes at a time and pads its copy. */
        vertices = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                           3 * sizeof(float), sc->n_vertices);
        indices = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                          3 * sizeof(uint32_t), sc->n_triangles);
    }
    if (!scene || (any && (!geom || !vertices || !indices))) {
        if (geom) rtcReleaseGeometry(geom);
        if (scene) rtcReleaseScene(scene);
        rsm_rays_free(rays);
        return rsm_fail(ctx, RSM_ERR_NOMEM, "the ray tracer (Embree) could not allocate %zu "
                        "triangles", sc->n_triangles);
    }
    /* Embree's low quality (its Morton builder) where the triangles outnumber the pixels, else
       medium (SAH binning). Measured with callgrind, one thread: on the 270k-triangle hall at
       256 x 256 the low build takes 110M instructions against 668M, and the queries 5% more
       (1012M against 966M); on 300k triangles at 1920 x 1080 the build saves 685M but the
       gather's queries cost 26% more (4.83G against 3.83G). The answers are the same (the
       same triangle test; only the tree differs). */
    const enum RTCBuildQuality quality =
        (double)sc->n_triangles >= (double)pixels ? RTC_BUILD_QUALITY_LOW : RTC_BUILD_QUALITY_MEDIUM;
    if (any) {
        memcpy(vertices, sc->positions, sc->n_vertices * 3 * sizeof(float));
        memcpy(indices, sc->triangles, sc->n_triangles * 3 * sizeof(uint32_t));
        rtcSetGeometryBuildQuality(geom, quality);
        if (rsm_scene_has_alpha(sc)) { /* no filter, and no cost, for opaque scenes */
            rtcSetGeometryUserData(geom, (void *)sc);
            rtcSetGeometryOccludedFilterFunction(geom, alpha_filter);
            rtcSetGeometryIntersectFilterFunction(geom, alpha_filter);
        }
        rtcCommitGeometry(geom);
        rtcAttachGeometry(scene, geom);
        rtcReleaseGeometry(geom);
    }
    /* Robust: no optimisation that trades accuracy for speed (a segment between two walls must
       not slip through the edge they share). */
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene, quality);
    rtcSetSceneProgressMonitorFunction(scene, on_progress, &bs);
    rtcCommitScene(scene);
    rtcSetSceneProgressMonitorFunction(scene, NULL, NULL);
    rays->scene = scene;
    if (bs.have_error || rtcGetDeviceError(device) != RTC_ERROR_NONE) {
        const int cancelled = atomic_load(&ctx->cancelled) || bs.error == RTC_ERROR_CANCELLED;
        const rsm_status st = cancelled ? RSM_ERR_CANCELLED : RSM_ERR_NOMEM;
        rsm_rays_free(rays);
        if (cancelled) return RSM_ERR_CANCELLED;
        return rsm_fail(ctx, st, "the ray tracer (Embree) failed to build over %zu triangles: %s",
                        sc->n_triangles, bs.message[0] ? bs.message : "error");
    }
    rtcSetDeviceErrorFunction(device, NULL, NULL);

    struct RTCBounds b;
    rtcGetSceneBounds(scene, &b);
    const v3 d = v3_make(b.upper_x - b.lower_x, b.upper_y - b.lower_y, b.upper_z - b.lower_z);
    const float diag = sc->n_triangles > 0 && isfinite(v3_len2(d)) ? v3_len(d) : 0.0f;
    rays->offset_abs = OFFSET_SCENE_SHARE * diag + 1e-30f;
    return RSM_OK;
}

void rsm_rays_free(rsm_rays *rays)
{
    if (rays->scene) rtcReleaseScene((RTCScene)rays->scene);
    if (rays->device) rtcReleaseDevice((RTCDevice)rays->device);
    memset(rays, 0, sizeof *rays);
}

int rsm_rays_segment(const rsm_rays *rays, v3 a, v3 na, v3 b, v3 nb, rsm_segment *seg)
{
    return rsm_rays_segment_from(rays, rsm_rays_lift(rays, a, na), b, nb, seg);
}

int rsm_rays_segment_from(const rsm_rays *rays, v3 a_off, v3 b, v3 nb, rsm_segment *seg)
{
    const v3 b_off = rsm_rays_lift(rays, b, nb);
    const v3 ab = v3_sub(b_off, a_off);
    const float len = v3_len(ab);
    if (!(len > 0.0f) || !isfinite(len)) return 0;
    seg->org = a_off;
    seg->dir = v3_mul(ab, 1.0f / len);
    seg->tfar = len;
    return 1;
}

rsm_segment rsm_rays_toward(const rsm_rays *rays, v3 a, v3 na, v3 dir, float dist)
{
    rsm_segment s;
    const float off = rsm_rays_offset(rays, a);
    s.org = v3_madd(a, na, off);
    s.dir = dir;
    s.tfar = dist == FLT_MAX ? INFINITY : rsm_fmaxf(dist - 2.0f * off, 0.0f);
    return s;
}

enum { STREAM = 64 };

void rsm_rays_occluded(const rsm_rays *rays, int n, const rsm_segment *seg, int coherent,
                       unsigned char *occluded)
{
    struct RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT
                             : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    struct RTCRay ray[STREAM];
    for (int i0 = 0; i0 < n; i0 += STREAM) {
        const int m = n - i0 < STREAM ? n - i0 : STREAM;
        for (int j = 0; j < m; j++) {
            const rsm_segment *s = &seg[i0 + j];
            struct RTCRay *r = &ray[j];
            r->org_x = s->org.x;
            r->org_y = s->org.y;
            r->org_z = s->org.z;
            r->tnear = 0.0f;
            r->dir_x = s->dir.x;
            r->dir_y = s->dir.y;
            r->dir_z = s->dir.z;
            r->time = 0.0f;
            r->tfar = s->tfar;
            r->mask = 0xFFFFFFFFu;
            r->id = (unsigned)j;
            r->flags = 0;
        }
        rtcOccluded1M((RTCScene)rays->scene, &context, ray, (unsigned)m, sizeof(struct RTCRay));
        /* Embree marks a blocked segment by setting its tfar to -inf. */
        for (int j = 0; j < m; j++) occluded[i0 + j] = ray[j].tfar < 0.0f;
    }
}

/* Segments one run of rsm_rays_free_sum holds (on the stack). */
enum { FREE_SUM_RUN = 256 };

v3 rsm_rays_free_sum(const rsm_rays *rays, int n, rsm_ray_sample_fn sample, const void *user,
                     int64_t *traced, int *n_free)
{
    rsm_segment seg[FREE_SUM_RUN];
    v3 weight[FREE_SUM_RUN];
    unsigned char occluded[FREE_SUM_RUN];
    v3 sum = v3_make(0, 0, 0);
    int free_count = 0;
    for (int i0 = 0; i0 < n; i0 += FREE_SUM_RUN) {
        const int m = n - i0 < FREE_SUM_RUN ? n - i0 : FREE_SUM_RUN;
        int k = 0;
        for (int j = 0; j < m; j++) k += sample(user, i0 + j, &seg[k], &weight[k]) != 0;
        rsm_rays_occluded(rays, k, seg, 0, occluded);
        for (int j = 0; j < k; j++) {
            if (occluded[j]) continue;
            sum = v3_add(sum, weight[j]);
            free_count++;
        }
        *traced += k;
    }
    if (n_free) *n_free = free_count;
    return sum;
}
