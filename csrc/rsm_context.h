/* rsm_context.h: the per-render context (allocator, threads, cancel, errors) every stage takes. */
#ifndef RSM_CONTEXT_H
#define RSM_CONTEXT_H

#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "rsm.h"

/* Hot loops get an AVX2 clone chosen at load time by an ifunc resolver. Sanitizer builds go
   without: the resolver runs before the sanitizer's runtime is set up (TSan crashes in it), and
   the clones hide nothing a sanitizer would find in the plain loop. */
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define RSM_SANITIZER_BUILD 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define RSM_SANITIZER_BUILD 1
#endif
#if defined(__GNUC__) && defined(__x86_64__) && !defined(RSM_SANITIZER_BUILD)
#define RSM_AVX2_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define RSM_AVX2_CLONES
#endif

typedef struct rsm_ctx {
    const rsm_callbacks *cb;
    int threads;
    atomic_int cancelled;
    double last_progress_time; /* s, monotonic; touched by the calling thread only */
    float progress_base, progress_span; /* the current stage's share of the whole render */
    float progress_last;       /* the last fraction reported: never goes back */
    char *error;               /* RSM_ERROR_LEN chars or NULL */
} rsm_ctx;

/* Allocation through the caller's allocator; NULL on failure (and the error is set). */
void *rsm_alloc(rsm_ctx *ctx, size_t count, size_t size);
void *rsm_calloc(rsm_ctx *ctx, size_t count, size_t size);
void rsm_free(rsm_ctx *ctx, void *ptr);

/* printf-style message into ctx->error (the first error wins), returns `status`. */
rsm_status rsm_fail(rsm_ctx *ctx, rsm_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

double rsm_now(void); /* monotonic seconds */

/* Runs task(user, i, thread) for i in [0, n) on ctx->threads threads. Tasks must only write
   memory that belongs to task i, so the result does not depend on the thread count. The calling
   thread takes tasks too and reports progress in [base, base + span) between them. Returns
   RSM_ERR_CANCELLED if the progress callback asked to stop (remaining tasks are not run), or
   the first nonzero status a task returned. */
typedef rsm_status (*rsm_task_fn)(void *user, int64_t index, int thread);
rsm_status rsm_parallel_for(rsm_ctx *ctx, int64_t n, rsm_task_fn task, void *user);

/* For tasks that run long (a row of many gathers, a band of many triangles): call it every
   pixel or so with the task's `thread`. On the calling thread (0) it reports progress and asks
   whether to stop at most every 50 ms; on any thread it returns nonzero once the render is
   cancelled, and the task should then return RSM_ERR_CANCELLED. */
int rsm_poll(rsm_ctx *ctx, int thread);

/* Sets the fraction of the render a following rsm_parallel_for covers. */
void rsm_progress_stage(rsm_ctx *ctx, float base, float span);

int rsm_cpu_count(void);
double rsm_physical_memory(void); /* bytes, 0 when unknown */
/* rsm_available_memory() with /proc and the cgroup mounts read under directory `root` ("" for
   the machine's own; a test gives a tree of its own). */
double rsm_available_memory_at(const char *root);

#endif
