/* rsm_bounces.c: the diffuse bounces after the first (rsm_bounces.h). */
#include "rsm_bounces.h"
#include "rsm_texture.h"

#include <stdio.h>
#include <string.h>

enum { POINT_CHUNK = 32 };
/* Visibility rays per point's gather, at most (0, every sample traced, stays so): a receiver
   sums a thousand points, so the noise of each point's visibility averages out there, and the
   receivers' own count bought the bounce figures against Cycles nothing at four times the rays
   (the closing note of issue 14 has the measurement). */
enum { POINT_VIS_RAYS = 8 };

/* A point's side: where it is, which way it faces, what it reflects and the area it stands for. */
typedef struct side {
    v3 p, n, albedo;
    int32_t tri;
} side;

typedef struct bounce_job {
    rsm_ctx *ctx;
    const rsm_rsm *const *rsm;
    int n_rsm;
    rsm_gather_params params; /* the maps' gather, or the points' of the last bounce */
    rsm_gather_scratch *scratch;
    const side *sides;
    int n_sides;
    float area;               /* m^2 each point stands for */
    uint32_t seed;
    int bounce;
    float *flux;              /* 3 per side: what this bounce leaves it with, W */
    const rsm_bounce_seed *direct; /* pass 0's light */
    int64_t *chunk_rays;      /* per chunk: the rays pass 0 traced */
} bounce_job;

/* Pass 0: each side's flux from the world's and the emitters' light, F_0 = albedo x E_0 x area. */
static rsm_status seed_task(void *user, int64_t chunk, int thread)
{
    bounce_job *job = (bounce_job *)user;
    const int i0 = (int)chunk * POINT_CHUNK;
    const int i1 = i0 + POINT_CHUNK < job->n_sides ? i0 + POINT_CHUNK : job->n_sides;
    if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
    int64_t rays = 0;
    for (int i = i0; i < i1; i++) {
        const side *s = &job->sides[i];
        const uint32_t rnd = rsm_hash3((uint32_t)i, 0u, job->seed * 0x9E3779B9u + 7u);
        const v3 E = job->direct->irradiance(job->direct->user, s->p, s->n, s->tri, rnd, &rays);
        const v3 phi = v3_mul(v3_hadamard(s->albedo, E), job->area);
        job->flux[3 * i] = phi.x;
        job->flux[3 * i + 1] = phi.y;
        job->flux[3 * i + 2] = phi.z;
    }
    job->chunk_rays[chunk] = rays;
    return RSM_OK;
}

static rsm_status bounce_task(void *user, int64_t chunk, int thread)
{
    bounce_job *job = (bounce_job *)user;
    const int i0 = (int)chunk * POINT_CHUNK;
    const int i1 = i0 + POINT_CHUNK < job->n_sides ? i0 + POINT_CHUNK : job->n_sides;
    if (rsm_poll(job->ctx, thread)) return RSM_ERR_CANCELLED;
    for (int i = i0; i < i1; i++) {
        const side *s = &job->sides[i];
        int64_t evals = 0, rays = 0;
        const uint32_t rnd = rsm_hash3((uint32_t)i, (uint32_t)job->bounce, job->seed * 0x9E3779B9u + 7u);
        const v3 E = rsm_gather(job->rsm, job->n_rsm, &job->params, s->p, s->n, rnd,
                                job->scratch ? &job->scratch[thread] : NULL, &evals, &rays, NULL);
        const v3 phi = v3_mul(v3_hadamard(s->albedo, E), job->area);
        job->flux[3 * i] = phi.x;
        job->flux[3 * i + 1] = phi.y;
        job->flux[3 * i + 2] = phi.z;
    }
    return RSM_OK;
}

/* The sides that carry light, as gather records with the given fluxes (3 per side). */
static int pack(const side *sides, int n_sides, const float *flux, float r2, rsm_texel *dst)
{
    int n = 0;
    for (int i = 0; i < n_sides; i++) {
        const float *f = flux + 3 * i;
        if (!(f[0] > 0.0f || f[1] > 0.0f || f[2] > 0.0f)) continue;
        rsm_texel *t = &dst[n++];
        t->px = sides[i].p.x;
        t->py = sides[i].p.y;
        t->pz = sides[i].p.z;
        t->r2 = r2;
        t->fr = f[0];
        t->fg = f[1];
        t->fb = f[2];
        t->n_oct = rsm_oct_encode(sides[i].n);
    }
    return n;
}

/* The bound on the radiance a bounce lit by these fluxes adds to a pixel (rsm_bounces.h). */
static double next_bound(const float *flux, int n_sides, float area, float albedo_max)
{
    float most = 0.0f;
    for (int i = 0; i < 3 * n_sides; i++) most = fmaxf(most, flux[i]);
    return (double)albedo_max * RSM_INV_PI * RSM_BOUNCE_LAYERS * (double)most / (double)area;
}

/* Points spread over the triangles in proportion to their area: the k-th of n at k + u0 of n
   along the running sum of areas (systematic sampling, so a triangle of a tenth of the area
   gets a tenth of the points, give or take one), and inside its triangle at the k-th point of
   the R2 sequence (Roberts 2018), folded into the triangle. Each gets both sides. */
static rsm_status place(rsm_ctx *ctx, const rsm_scene *sc, const rsm_lobe *lobes, int n_points,
                        uint32_t seed, side *sides, float *area_each)
{
    const size_t nt = sc->n_triangles;
    double *cdf = rsm_alloc(ctx, nt + 1, sizeof(double));
    if (!cdf) return RSM_ERR_NOMEM;
    cdf[0] = 0.0;
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *tri = sc->triangles + 3 * t;
        const v3 a = v3_load(sc->positions + 3 * (size_t)tri[0]);
        const v3 b = v3_load(sc->positions + 3 * (size_t)tri[1]);
        const v3 c = v3_load(sc->positions + 3 * (size_t)tri[2]);
        const double area = 0.5 * (double)v3_len(v3_cross(v3_sub(b, a), v3_sub(c, a)));
        cdf[t + 1] = cdf[t] + (isfinite(area) ? area : 0.0);
    }
    const double total = cdf[nt];
    *area_each = (float)(total / (double)n_points);
    const double u0 = (double)rsm_u01(rsm_hash(seed * 0x9E3779B9u + 0x632be5abu));
    size_t t = 0;
    for (int k = 0; k < n_points; k++) {
        const double target = ((double)k + u0) / (double)n_points * total;
        while (t + 1 < nt && cdf[t + 1] <= target) t++;
        const double fa = (double)k * 0.7548776662466927, fb = (double)k * 0.5698402909980532;
        float b1 = (float)(0.5 + fa - floor(0.5 + fa)), b2 = (float)(0.5 + fb - floor(0.5 + fb));
        if (b1 + b2 > 1.0f) {
            b1 = 1.0f - b1;
            b2 = 1.0f - b2;
        }
        const uint32_t *tri = sc->triangles + 3 * t;
        const v3 a = v3_load(sc->positions + 3 * (size_t)tri[0]);
        const v3 b = v3_load(sc->positions + 3 * (size_t)tri[1]);
        const v3 c = v3_load(sc->positions + 3 * (size_t)tri[2]);
        const v3 p = v3_add(a, v3_add(v3_mul(v3_sub(b, a), b1), v3_mul(v3_sub(c, a), b2)));
        const v3 n = v3_normalize_or(v3_cross(v3_sub(b, a), v3_sub(c, a)), v3_make(0, 0, 1));
        v3 albedo = rsm_albedo_at(sc, (int32_t)t, b1, b2);
        /* What a lobe other than Lambert's reflects of light from every direction, toward
           every direction (rsm_lobe_diffuse_mean). */
        if (lobes) albedo = v3_mul(albedo, rsm_lobe_diffuse_mean(&lobes[sc->tri_material[t]]));
        /* A surface with alpha reflects alpha of what reaches it (rsm_surface.h). */
        if (rsm_material_alpha_tested(sc, (size_t)sc->tri_material[t]))
            albedo = v3_mul(albedo, rsm_alpha_at(sc, (int32_t)t, b1, b2));
        sides[2 * k] = (side){p, n, albedo, (int32_t)t};
        sides[2 * k + 1] = (side){p, v3_neg(n), albedo, (int32_t)t};
    }
    rsm_free(ctx, cdf);
    return RSM_OK;
}

/* Why the bounces stop at out->ran: the next, `bounce`, could add at most `bound`. */
static void stop(rsm_bounces *out, int bounce, double bound, double prune)
{
    out->next_bound = bound;
    snprintf(out->why, sizeof out->why,
             "%d bounce%s: bounce %d could add at most %.2g W/(m^2 sr), under the display step "
             "(%.2g)", out->ran, out->ran == 1 ? "" : "s", bounce, bound, prune);
}

/* Appends whose light bounced to out->why. */
static void say_what_bounced(rsm_bounces *out, int n_rsm, const rsm_bounce_seed *direct)
{
    if (out->ran == 0) return;
    const size_t used = strlen(out->why);
    const char *lamps = n_rsm > 0 ? "the lights'" : "";
    const char *seeded = out->seeded ? direct->what : "";
    snprintf(out->why + used, sizeof out->why - used, "; bounced: %s%s%s light", lamps,
             n_rsm > 0 && out->seeded ? " and " : "", seeded);
}

rsm_status rsm_bounces_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_lobe *lobes,
                             const rsm_rsm *const *rsm,
                             int n_rsm, const rsm_gather_params *gather,
                             rsm_gather_scratch *scratch, const rsm_bounce_seed *direct,
                             int max_bounces, int n_points, uint32_t seed, float albedo_max,
                             double first_bound, double prune, rsm_bounces *out)
{
    memset(out, 0, sizeof *out);
    out->ran = n_rsm > 0 ? 1 : 0;
    if (direct && !direct->irradiance) direct = NULL;
    /* Bounds of what the points could add at most: the RSMs' second bounce, pass 0's bounce. */
    const double second = n_rsm > 0 && max_bounces > 1
                              ? (double)albedo_max * RSM_BOUNCE_LAYERS * first_bound : 0.0;
    const double seeded_bound =
        direct ? (double)albedo_max * RSM_BOUNCE_LAYERS * direct->direct_bound : 0.0;
    const int want_seed = direct && seeded_bound >= prune;
    if ((n_rsm == 0 && !direct) || (max_bounces <= 1 && !direct) || n_points <= 0 ||
        scene->n_triangles == 0) {
        snprintf(out->why, sizeof out->why, "%d bounce%s: %s", out->ran, out->ran == 1 ? "" : "s",
                 n_rsm == 0 && !direct ? "no light bounces" : "no further bounce asked for");
        say_what_bounced(out, n_rsm, direct);
        return RSM_OK;
    }
    if (!want_seed && second < prune) {
        if (n_rsm > 0 && max_bounces > 1) {
            stop(out, 2, second, prune);
        } else {
            out->next_bound = seeded_bound;
            snprintf(out->why, sizeof out->why,
                     "%d bounce%s: the bounce of %s light could add at most %.2g W/(m^2 sr), "
                     "under the display step (%.2g)", out->ran, out->ran == 1 ? "" : "s",
                     direct ? direct->what : "the", seeded_bound, prune);
        }
        say_what_bounced(out, n_rsm, direct);
        return RSM_OK;
    }
    /* Zeroed before any path to `done`, which frees it. */
    rsm_points lit_points;
    memset(&lit_points, 0, sizeof lit_points);
    const int n_sides = 2 * n_points;
    side *sides = rsm_alloc(ctx, (size_t)n_sides, sizeof(side));
    float *flux = rsm_alloc(ctx, (size_t)n_sides * 3, sizeof(float));
    float *total = rsm_calloc(ctx, (size_t)n_sides * 3, sizeof(float));
    void *lit_block = rsm_alloc(ctx, (size_t)n_sides + 1, sizeof(rsm_texel));
    const int64_t n_chunks = (n_sides + POINT_CHUNK - 1) / POINT_CHUNK;
    int64_t *chunk_rays = rsm_calloc(ctx, (size_t)n_chunks, sizeof(int64_t));
    out->block = rsm_alloc(ctx, (size_t)n_sides + 1, sizeof(rsm_texel));
    rsm_status st = RSM_OK;
    if (!sides || !flux || !total || !lit_block || !chunk_rays || !out->block) {
        st = RSM_ERR_NOMEM;
        goto done;
    }
    rsm_texel *lit = (rsm_texel *)(((uintptr_t)lit_block + 31u) & ~(uintptr_t)31u);
    out->point = (rsm_texel *)(((uintptr_t)out->block + 31u) & ~(uintptr_t)31u);
    float area;
    st = place(ctx, scene, lobes, n_points, seed, sides, &area);
    if (st != RSM_OK) goto done;
    if (!(area > 0.0f) || !isfinite(area)) { /* every triangle degenerate: nothing to bounce off */
        snprintf(out->why, sizeof out->why, "%d bounce%s: the surfaces have no area to bounce from",
                 out->ran, out->ran == 1 ? "" : "s");
        goto done;
    }
    out->placed = n_points;
    const float r2 = fmaxf(area * RSM_INV_PI, RSM_MIN_DIST2);

    bounce_job job;
    memset(&job, 0, sizeof job);
    job.ctx = ctx;
    job.rsm = rsm;
    job.n_rsm = n_rsm;
    job.params = *gather;
    if (job.params.vis_rays > POINT_VIS_RAYS) job.params.vis_rays = POINT_VIS_RAYS;
    job.params.points = NULL;
    job.scratch = gather->rays ? scratch : NULL;
    job.sides = sides;
    job.n_sides = n_sides;
    job.area = area;
    job.seed = seed;
    job.flux = flux;
    job.direct = direct;
    job.chunk_rays = chunk_rays;

    /* Pass 0: the world's and the emitters' light at the points. Kept when what it sends the
       receivers (its bounce, counted as the first) can reach the display step; then pass 1
       gathers from its points beside the maps. */
    if (want_seed) {
        st = rsm_parallel_for(ctx, n_chunks, seed_task, &job);
        if (st != RSM_OK) goto done;
        for (int64_t c = 0; c < n_chunks; c++) out->rays += chunk_rays[c];
        const double bound = next_bound(flux, n_sides, area, albedo_max);
        if (bound >= prune) {
            out->seeded = 1;
            out->ran = 1;
            for (int i = 0; i < 3 * n_sides; i++) total[i] += flux[i];
            st = rsm_points_make(ctx, lit, pack(sides, n_sides, flux, r2, lit), &lit_points);
            if (st != RSM_OK) goto done;
            job.params.points = &lit_points;
        } else if (n_rsm == 0 || max_bounces <= 1) {
            out->next_bound = bound;
            snprintf(out->why, sizeof out->why,
                     "%d bounce%s: the bounce of %s light could add at most %.2g W/(m^2 sr), "
                     "under the display step (%.2g)", out->ran, out->ran == 1 ? "" : "s",
                     direct->what, bound, prune);
        }
    }
    if (max_bounces <= 1 && out->seeded)
        snprintf(out->why, sizeof out->why, "1 bounce, the most asked for");

    /* Pass b (from 1) leaves each side with flux[]: the first from the maps and the points of
       pass 0, each next from the points lit by the one before. */
    for (int b = 1; b < max_bounces; b++) {
        if (job.n_rsm == 0 && (!job.params.points || job.params.points->n == 0)) {
            /* nothing left to gather from */
            snprintf(out->why, sizeof out->why, "%d bounce%s: no light left to bounce", out->ran,
                     out->ran == 1 ? "" : "s");
            break;
        }
        job.bounce = b;
        st = rsm_parallel_for(ctx, n_chunks, bounce_task, &job);
        if (st != RSM_OK) goto done;
        /* The bounce after this one, b + 1, is what this flux adds at the receivers. */
        const double bound = next_bound(flux, n_sides, area, albedo_max);
        if (bound < prune) {
            stop(out, b + 1, bound, prune);
            break;
        }
        for (int i = 0; i < 3 * n_sides; i++) total[i] += flux[i];
        out->ran = b + 1;
        if (b + 1 == max_bounces) {
            snprintf(out->why, sizeof out->why, "%d bounces, the most asked for", out->ran);
            break;
        }
        /* The next pass gathers from the points this bounce lit, and from no map. */
        rsm_points_free(ctx, &lit_points);
        st = rsm_points_make(ctx, lit, pack(sides, n_sides, flux, r2, lit), &lit_points);
        if (st != RSM_OK) goto done;
        job.n_rsm = 0;
        job.rsm = NULL;
        job.params.points = &lit_points;
    }
    out->n = pack(sides, n_sides, total, r2, out->point);
    st = rsm_points_make(ctx, out->point, out->n, &out->points);
done:
    rsm_free(ctx, sides);
    rsm_free(ctx, flux);
    rsm_free(ctx, total);
    rsm_free(ctx, lit_block);
    rsm_free(ctx, chunk_rays);
    rsm_points_free(ctx, &lit_points);
    if (st != RSM_OK) {
        rsm_bounces_free(ctx, out);
        return st;
    }
    say_what_bounced(out, n_rsm, direct);
    return RSM_OK;
}

void rsm_bounces_free(rsm_ctx *ctx, rsm_bounces *b)
{
    rsm_points_free(ctx, &b->points);
    rsm_free(ctx, b->block);
    memset(b, 0, sizeof *b);
}
