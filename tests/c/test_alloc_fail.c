/* test_alloc_fail.c: the k-th allocation fails, for k = 1, 2, 3, ... until a render needs no
 * more than k - 1: every failing render returns RSM_ERR_NOMEM with a sentence, and nothing it
 * allocated is left behind (the allocator counts the live blocks). */
#include "test_util.h"

#include <pthread.h>

typedef struct failing_alloc {
    pthread_mutex_t lock;
    long fail_at;  /* the allocation number that fails (1-based); 0: none */
    long count;    /* allocations asked for */
    long live;     /* blocks not yet freed */
    long failed;   /* allocations refused */
    long bad_free; /* frees of a pointer this allocator did not hand out */
    size_t peak_live_bytes, live_bytes;
} failing_alloc;

/* Each block carries its size in front, so that frees can be checked and bytes counted. */
typedef union header { size_t size; max_align_t align; } header;

static void *fa_alloc(void *user, size_t size)
{
    failing_alloc *fa = (failing_alloc *)user;
    pthread_mutex_lock(&fa->lock);
    long n = ++fa->count;
    int fail = fa->fail_at > 0 && n == fa->fail_at;
    if (fail) fa->failed++;
    pthread_mutex_unlock(&fa->lock);
    if (fail || size > SIZE_MAX - sizeof(header)) return NULL;
    header *h = malloc(sizeof(header) + size);
    if (!h) return NULL;
    h->size = size;
    pthread_mutex_lock(&fa->lock);
    fa->live++;
    fa->live_bytes += size;
    if (fa->live_bytes > fa->peak_live_bytes) fa->peak_live_bytes = fa->live_bytes;
    pthread_mutex_unlock(&fa->lock);
    return h + 1;
}

static void fa_free(void *user, void *p)
{
    failing_alloc *fa = (failing_alloc *)user;
    if (!p) return;
    header *h = (header *)p - 1;
    pthread_mutex_lock(&fa->lock);
    if (fa->live <= 0) fa->bad_free++;
    fa->live--;
    fa->live_bytes -= h->size;
    pthread_mutex_unlock(&fa->lock);
    free(h);
}

/* Floor, wall and a block; a spot, a point, a sun and an area light; everything on. */
static void build(tu_scene *s)
{
    tu_scene_init(s);
    int white = tu_material(s, 0.8f, 0.8f, 0.8f, 0, 0, 0);
    int red = tu_material(s, 0.7f, 0.2f, 0.1f, 0.0f, 0.0f, 0.0f);
    const float fc[3] = {-2, -2, 0}, fu[3] = {4, 0, 0}, fv[3] = {0, 4, 0};
    tu_quad(s, fc, fu, fv, white);
    const float wc[3] = {-2, 1, 0}, wu[3] = {4, 0, 0}, wv[3] = {0, 0, 2};
    tu_quad(s, wc, wu, wv, red);
    const float bc[3] = {-0.3f, -0.3f, 0.5f}, bu[3] = {0.6f, 0, 0}, bv[3] = {0, 0.6f, 0};
    tu_quad(s, bc, bu, bv, white);
    float *l = tu_light(s, RSM_LIGHT_SPOT, 300.0f);
    tu_light_pos(l, 0.5f, -0.5f, 2.0f);
    tu_light_dir(l, -0.2f, 0.3f, -1.0f);
    l[RSM_L_radius] = 0.1f;
    l = tu_light(s, RSM_LIGHT_POINT, 100.0f);
    tu_light_pos(l, -0.8f, 0.0f, 1.2f);
    l = tu_light(s, RSM_LIGHT_SUN, 2.0f);
    tu_light_dir(l, 0.3f, 0.5f, -1.0f);
    l[RSM_L_radius] = 0.05f;
    l = tu_light(s, RSM_LIGHT_AREA, 80.0f);
    tu_light_pos(l, 0.0f, -0.5f, 1.8f);
    l[RSM_L_map_size] = 12.0f;
    const float eye[3] = {0.2f, -4, 2.5f}, target[3] = {0, 0, 0.4f}, up[3] = {0, 0, 1};
    tu_camera_look_at(&s->camera, 0, eye, target, up);
    s->camera.plane[0] = -0.5f;
    s->camera.plane[1] = 0.5f;
    s->camera.plane[2] = -0.4f;
    s->camera.plane[3] = 0.4f;
    s->camera.clip_start = 0.1f;
    s->camera.clip_end = 50.0f;
    /* A sky, so that the world's grid and its plane are allocated too. */
    s->world[0] = 0.2f;
    s->world[1] = 0.3f;
    s->world[2] = 0.4f;
}

/* many: 20 weak point lights more, so that the plan samples them from the light tree
   (csrc/rsm_many_lights.h) and its allocations are counted too. */
static void run_until_success(int threads, int interpolation, int many)
{
    tu_scene s;
    build(&s);
    for (int i = 0; many && i < 20; i++) {
        float *l = tu_light(&s, RSM_LIGHT_POINT, 0.5f);
        tu_light_pos(l, -1.5f + 0.15f * (float)i, -1.0f + 0.1f * (float)(i % 5), 1.0f + 0.05f * (float)i);
    }
    rsm_scene sc = tu_scene_view(&s);
    /* A world map too, so that its sampling distribution is allocated: 8 x 4 texels, a bright
       one among a dim sky. */
    static float world_map[8 * 4 * 3];
    for (int i = 0; i < 8 * 4 * 3; i++) world_map[i] = i == 3 * 21 ? 50.0f : 0.3f;
    sc.world_map = world_map;
    sc.world_map_width = 8;
    sc.world_map_height = 4;
    const float identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    memcpy(sc.world_map_rotation, identity, sizeof identity);
    rsm_settings set;
    tu_settings(&set, 20, 17);
    set.threads = threads;
    set.aa_samples = 2;
    set.samples = 16;
    set.map_size = 16;
    set.shadow_map_size = 64;
    set.indirect = 1;
    set.interpolation = interpolation;
    set.interp_step = 3;
    tu_image im;
    tu_image_alloc(&im, set.width, set.height);

    long wrong_status = 0, leaks = 0, no_message = 0, k;
    long needed = -1;
    for (k = 1; k < 100000; k++) {
        failing_alloc fa;
        memset(&fa, 0, sizeof fa);
        pthread_mutex_init(&fa.lock, NULL);
        fa.fail_at = k;
        rsm_callbacks cb;
        memset(&cb, 0, sizeof cb);
        cb.alloc = fa_alloc;
        cb.free = fa_free;
        cb.alloc_user = &fa;
        char error[RSM_ERROR_LEN];
        rsm_status st = rsm_render(&sc, &set, &im.out, NULL, &cb, error);
        if (fa.live != 0 || fa.bad_free != 0) {
            if (leaks++ < 5)
                fprintf(stderr, "    allocation %ld failed: %ld blocks (%zu bytes) left, %ld bad frees\n", k,
                        fa.live, fa.live_bytes, fa.bad_free);
        }
        pthread_mutex_destroy(&fa.lock);
        if (fa.failed == 0) {
            /* Fewer than k allocations: the render had everything it asked for. */
            CHECK_STATUS(st, RSM_OK, error);
            needed = fa.count;
            if (st == RSM_OK) CHECK_INT_EQ(tu_count_nonfinite(&im), 0);
            break;
        }
        if (st != RSM_ERR_NOMEM) {
            if (wrong_status++ < 5)
                fprintf(stderr, "    allocation %ld failed: status %s (%s)\n", k, tu_status_name(st),
                        st == RSM_OK ? "" : error);
        } else if (error[0] == '\0') {
            no_message++;
        }
    }
    CHECK_MSG(needed > 0, "a render never succeeded (k reached %ld)", k);
    CHECK_MSG(wrong_status == 0, "%ld failing renders returned another status than RSM_ERR_NOMEM", wrong_status);
    CHECK_MSG(leaks == 0, "%ld renders left blocks allocated", leaks);
    CHECK_MSG(no_message == 0, "%ld RSM_ERR_NOMEM without an error sentence", no_message);
    printf("     threads %d, interpolation %d%s: %ld allocations per render, each failed once\n",
           threads, interpolation, many ? ", 24 lights" : "", needed);
    /* Every allocation counts: a render with no injected failure frees all it took. */
    tu_image_free(&im);
}

static void test_every_allocation_fails_cleanly(void)
{
    run_until_success(1, 1, 0);
    run_until_success(2, 1, 0);
    run_until_success(2, 0, 0);
    run_until_success(2, 1, 1);
}

/* An allocator that always fails: RSM_ERR_NOMEM at once; no allocator: malloc and free. */
static void test_always_failing_and_default(void)
{
    tu_scene s;
    build(&s);
    rsm_scene sc = tu_scene_view(&s);
    rsm_settings set;
    tu_settings(&set, 12, 10);
    tu_image im;
    tu_image_alloc(&im, set.width, set.height);
    failing_alloc fa;
    memset(&fa, 0, sizeof fa);
    pthread_mutex_init(&fa.lock, NULL);
    fa.fail_at = 1;
    rsm_callbacks cb;
    memset(&cb, 0, sizeof cb);
    cb.alloc = fa_alloc;
    cb.free = fa_free;
    cb.alloc_user = &fa;
    char error[RSM_ERROR_LEN];
    CHECK_STATUS(rsm_render(&sc, &set, &im.out, NULL, &cb, error), RSM_ERR_NOMEM, error);
    CHECK_HAS(error, "memory");
    CHECK_INT_EQ(fa.live, 0);
    pthread_mutex_destroy(&fa.lock);
    /* Callbacks with only a progress function use malloc (ASan's leak check watches it). */
    memset(&cb, 0, sizeof cb);
    CHECK_STATUS(rsm_render(&sc, &set, &im.out, NULL, &cb, error), RSM_OK, error);
    tu_image_free(&im);
}

int main(void)
{
    RUN(test_every_allocation_fails_cleanly);
    RUN(test_always_failing_and_default);
    TEST_FINISH();
}
