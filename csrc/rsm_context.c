/* rsm_context.c: allocation, errors, timing and the deterministic parallel-for. */
#define _POSIX_C_SOURCE 200809L
#define _DEFAULT_SOURCE /* madvise */
#include "rsm_context.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

/* Buffers this large (the camera's samples: 530 MB at 1920 x 1080 x 16) are asked to be
   backed by 2 MB pages where the kernel leaves that to the program (transparent huge pages in
   "madvise" mode, Debian's default): 512 times fewer page faults when they are first written. */
enum { HUGE_BUFFER = 8 << 20, HUGE_PAGE = 2 << 20 };

static void advise_huge_pages(void *p, size_t bytes)
{
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (bytes < HUGE_BUFFER) return;
    const uintptr_t lo = ((uintptr_t)p + HUGE_PAGE - 1) & ~(uintptr_t)(HUGE_PAGE - 1);
    const uintptr_t hi = ((uintptr_t)p + bytes) & ~(uintptr_t)(HUGE_PAGE - 1);
    if (hi > lo) (void)madvise((void *)lo, hi - lo, MADV_HUGEPAGE); /* advice: may be refused */
#else
    (void)p;
    (void)bytes;
#endif
}

void *rsm_alloc(rsm_ctx *ctx, size_t count, size_t size)
{
    if (count == 0 || size == 0) count = size = 1; /* never ask for zero bytes */
    if (count > SIZE_MAX / size) {
        rsm_fail(ctx, RSM_ERR_NOMEM, "allocation of %zu x %zu bytes overflows", count, size);
        return NULL;
    }
    void *p = ctx->cb && ctx->cb->alloc ? ctx->cb->alloc(ctx->cb->alloc_user, count * size)
                                        : malloc(count * size);
    if (!p) rsm_fail(ctx, RSM_ERR_NOMEM, "out of memory allocating %zu bytes", count * size);
    else if (!(ctx->cb && ctx->cb->alloc)) advise_huge_pages(p, count * size);
    return p;
}

void *rsm_calloc(rsm_ctx *ctx, size_t count, size_t size)
{
    void *p = rsm_alloc(ctx, count, size);
    if (p) memset(p, 0, count * size); /* rsm_alloc refused an overflowing product */
    return p;
}

void rsm_free(rsm_ctx *ctx, void *ptr)
{
    if (!ptr) return;
    if (ctx->cb && ctx->cb->alloc) {
        if (ctx->cb->free) ctx->cb->free(ctx->cb->alloc_user, ptr);
    } else {
        free(ptr);
    }
}

rsm_status rsm_fail(rsm_ctx *ctx, rsm_status status, const char *fmt, ...)
{
    if (ctx->error && ctx->error[0] == '\0') {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(ctx->error, RSM_ERROR_LEN, fmt, ap);
        va_end(ap);
    }
    return status;
}

double rsm_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int rsm_cpu_count(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : (n > 256 ? 256 : (int)n);
}

double rsm_physical_memory(void)
{
    long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    return (pages > 0 && page > 0) ? (double)pages * (double)page : 0.0;
}

/* MemAvailable of /proc/meminfo (what can be allocated without swapping, page cache that can
   be dropped included), bytes; -1 when unknown. */
static double meminfo_available(const char *root)
{
    char name[1100];
    snprintf(name, sizeof name, "%s/proc/meminfo", root);
    FILE *f = fopen(name, "r");
    if (!f) return -1.0;
    char line[256];
    double kb = -1.0;
    while (fgets(line, sizeof line, f))
        if (sscanf(line, "MemAvailable: %lf kB", &kb) == 1) break;
    fclose(f);
    return kb >= 0.0 ? kb * 1024.0 : -1.0;
}

/* A number from the first line of a file (limits of v1 and v2, usage); 0 if unreadable,
   -1 for "max" (no limit). */
static int read_number(const char *path, double *value)
{
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    char buf[64] = "";
    int ok = fgets(buf, sizeof buf, f) != NULL;
    fclose(f);
    if (!ok) return 0;
    if (strncmp(buf, "max", 3) == 0) return -1;
    char *end;
    *value = strtod(buf, &end);
    return end != buf;
}

/* The least room (limit - usage) of the cgroup at `dir` and of each parent up to `top`, whose
   limits bind it too; -1 when none has a limit. v2: memory.max, memory.current; v1:
   memory.limit_in_bytes, memory.usage_in_bytes (2^62 and more means none). */
static double cgroup_dir_room(char *dir, size_t top, int v2)
{
    double room = -1.0;
    for (;;) {
        char path[4200];
        double limit = 0.0, usage = 0.0;
        snprintf(path, sizeof path, "%s/%s", dir, v2 ? "memory.max" : "memory.limit_in_bytes");
        if (read_number(path, &limit) == 1 && limit < 4.0e18) {
            snprintf(path, sizeof path, "%s/%s", dir, v2 ? "memory.current" : "memory.usage_in_bytes");
            if (read_number(path, &usage) == 1) {
                const double r = limit > usage ? limit - usage : 0.0;
                room = room < 0.0 || r < room ? r : room;
            }
        }
        char *slash = strrchr(dir, '/');
        if (!slash || (size_t)(slash - dir) < top) break;
        *slash = '\0';
    }
    return room;
}

/* The room left in this process's memory cgroups (v2, and v1 where mounted), bytes; -1 when
   no cgroup limits it. Each hierarchy's mount comes from /proc/self/mountinfo and the process's
   place in it from /proc/self/cgroup. */
static double cgroup_room(const char *root_dir)
{
    char v2_path[2048] = "", v1_path[2048] = "", line[4096], name[1100];
    int have_v2 = 0, have_v1 = 0;
    snprintf(name, sizeof name, "%s/proc/self/cgroup", root_dir);
    FILE *f = fopen(name, "r");
    if (!f) return -1.0;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\n")] = '\0';
        char *c1 = strchr(line, ':'), *c2 = c1 ? strchr(c1 + 1, ':') : NULL;
        if (!c2) continue;
        *c1 = *c2 = '\0';
        const char *controllers = c1 + 1, *path = c2 + 1;
        if (strcmp(line, "0") == 0 && controllers[0] == '\0') {
            snprintf(v2_path, sizeof v2_path, "%s", path);
            have_v2 = 1;
        } else {
            char list[1024];
            snprintf(list, sizeof list, ",%s,", controllers);
            if (strstr(list, ",memory,")) {
                snprintf(v1_path, sizeof v1_path, "%s", path);
                have_v1 = 1;
            }
        }
    }
    fclose(f);
    double room = -1.0;
    snprintf(name, sizeof name, "%s/proc/self/mountinfo", root_dir);
    f = fopen(name, "r");
    if (!f) return -1.0;
    while (fgets(line, sizeof line, f)) {
        /* id parent major:minor root mountpoint options ... - fstype source superoptions */
        char root[1024], mount[1024], fstype[64], super[1024] = "";
        const char *sep = strstr(line, " - ");
        if (!sep || sscanf(line, "%*s %*s %*s %1023s %1023s", root, mount) != 2 ||
            sscanf(sep + 3, "%63s %*s %1023s", fstype, super) < 1)
            continue;
        const int v2 = strcmp(fstype, "cgroup2") == 0;
        char opts[1100];
        snprintf(opts, sizeof opts, ",%s,", super);
        const int v1 = strcmp(fstype, "cgroup") == 0 && strstr(opts, ",memory,") != NULL;
        if (!((v2 && have_v2) || (v1 && have_v1))) continue;
        const char *path = v2 ? v2_path : v1_path;
        /* The mount shows the hierarchy from `root` down (a container sees its own part). */
        const size_t lr = strcmp(root, "/") == 0 ? 0 : strlen(root);
        if (lr && strncmp(path, root, lr) == 0) path += lr;
        else if (lr) path = "";
        char dir[4096];
        snprintf(dir, sizeof dir, "%s%s%s", root_dir, mount, path);
        const size_t n = strlen(dir);
        if (n > 1 && dir[n - 1] == '/') dir[n - 1] = '\0';
        const double r = cgroup_dir_room(dir, strlen(root_dir) + strlen(mount), v2);
        if (r >= 0.0 && (room < 0.0 || r < room)) room = r;
    }
    fclose(f);
    return room;
}

double rsm_available_memory_at(const char *root)
{
    double avail = meminfo_available(root);
    const double room = cgroup_room(root);
    if (room >= 0.0 && (avail < 0.0 || room < avail)) avail = room;
    if (avail < 0.0) return 0.0;
    /* Kept back for what Blender and the other programs allocate while the render runs. */
    double margin = avail / 8.0;
    if (margin < 256.0 * 1048576.0) margin = 256.0 * 1048576.0;
    return avail > margin ? avail - margin : 1.0;
}

double rsm_available_memory(void) { return rsm_available_memory_at(""); }

void rsm_progress_stage(rsm_ctx *ctx, float base, float span)
{
    ctx->progress_base = base;
    ctx->progress_span = span;
}

typedef struct pool_job {
    rsm_ctx *ctx;
    int64_t n;
    rsm_task_fn task;
    void *user;
    atomic_llong next;
    atomic_llong done;
    atomic_int status; /* first failure */
} pool_job;

/* Progress and cancel are asked on the calling thread only, where a Python callback may take
   the interpreter lock. Every 50 ms keeps Esc well under a second. */
static void report_progress(rsm_ctx *ctx, float f)
{
    if (!ctx->cb || !ctx->cb->progress || atomic_load(&ctx->cancelled)) return;
    double t = rsm_now();
    if (t - ctx->last_progress_time <= 0.05) return;
    ctx->last_progress_time = t;
    /* A stage made of several loops reports each from its start: keep it rising. */
    if (f < ctx->progress_last) f = ctx->progress_last;
    ctx->progress_last = f;
    if (ctx->cb->progress(ctx->cb->progress_user, f)) atomic_store(&ctx->cancelled, 1);
}

int rsm_poll(rsm_ctx *ctx, int thread)
{
    if (thread == 0) report_progress(ctx, ctx->progress_last);
    return atomic_load_explicit(&ctx->cancelled, memory_order_relaxed);
}

static void run_tasks(pool_job *job, int thread, int is_caller)
{
    rsm_ctx *ctx = job->ctx;
    for (;;) {
        if (atomic_load(&ctx->cancelled) || atomic_load(&job->status) != RSM_OK) return;
        int64_t i = atomic_fetch_add(&job->next, 1);
        if (i >= job->n) return;
        rsm_status st = job->task(job->user, i, thread);
        if (st != RSM_OK) {
            int expected = RSM_OK;
            atomic_compare_exchange_strong(&job->status, &expected, (int)st);
        }
        int64_t done = atomic_fetch_add(&job->done, 1) + 1;
        if (is_caller)
            report_progress(ctx, ctx->progress_base + ctx->progress_span * (float)done / (float)job->n);
    }
}

typedef struct worker_arg { pool_job *job; int thread; } worker_arg;

static void *worker_main(void *p)
{
    worker_arg *a = (worker_arg *)p;
    run_tasks(a->job, a->thread, 0);
    return NULL;
}

rsm_status rsm_parallel_for(rsm_ctx *ctx, int64_t n, rsm_task_fn task, void *user)
{
    if (atomic_load(&ctx->cancelled)) return RSM_ERR_CANCELLED;
    if (n <= 0) return RSM_OK;
    pool_job job;
    job.ctx = ctx;
    job.n = n;
    job.task = task;
    job.user = user;
    atomic_init(&job.next, 0);
    atomic_init(&job.done, 0);
    atomic_init(&job.status, RSM_OK);

    enum { MAX_WORKERS = 255 };
    pthread_t tids[MAX_WORKERS];
    worker_arg args[MAX_WORKERS];
    int want = ctx->threads - 1;
    if (want > MAX_WORKERS) want = MAX_WORKERS;
    if ((int64_t)want > n - 1) want = (int)(n - 1);
    int started = 0;
    for (int t = 0; t < want; t++) {
        args[t].job = &job;
        args[t].thread = t + 1;
        /* A thread that cannot be started only costs speed: the others take its tasks. */
        if (pthread_create(&tids[started], NULL, worker_main, &args[t]) != 0) break;
        started++;
    }
    run_tasks(&job, 0, 1);
    for (int t = 0; t < started; t++) pthread_join(tids[t], NULL);

    /* Cancelled first: tasks that saw it return RSM_ERR_CANCELLED without a message. */
    if (atomic_load(&ctx->cancelled)) return rsm_fail(ctx, RSM_ERR_CANCELLED, "cancelled");
    if (atomic_load(&job.status) != RSM_OK) return (rsm_status)atomic_load(&job.status);
    return RSM_OK;
}
