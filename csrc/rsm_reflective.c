/* rsm_reflective.c: RSM generation. Flux per texel (rsm.md): a perspective texel at angle theta
 * off the axis subtends Omega_p = a cos^3(theta) (a = its area on the plane at distance 1) and
 * receives I(w) Omega_p; an orthographic texel of area A receives E_sun A. */
#include "rsm_reflective.h"
#include "rsm_texture.h"

#include <float.h>
#include <string.h>

typedef struct rsm_job {
    const rsm_scene *scene;
    const rsm_light *light;
    const rsm_view *view;
    const rsm_vbuffer *vb;
    rsm_rsm_view *map;
    double *row_flux; /* 3 per row, summed in row order afterwards (deterministic) */
} rsm_job;

static rsm_status rsm_row_task(void *user, int64_t y, int thread)
{
    (void)thread;
    rsm_job *job = (rsm_job *)user;
    const rsm_view *v = job->view;
    const rsm_light *L = job->light;
    rsm_rsm_view *m = job->map;
    const int size = m->size;
    const float du = (v->r - v->l) / (float)size, dv = (v->t - v->b) / (float)size;
    double fsum[3] = {0, 0, 0};
    for (int x = 0; x < size; x++) {
        const size_t i = (size_t)y * size + x;
        m->px[i] = m->py[i] = m->pz[i] = 0.0f;
        m->nx[i] = m->ny[i] = 0.0f;
        m->nz[i] = 1.0f;
        m->fr[i] = m->fg[i] = m->fb[i] = 0.0f;
        m->r2[i] = 1.0f;
        int32_t tri = job->vb->tri[i];
        if (tri < 0) continue;
        v3 eye;
        v3 w = rsm_view_ray(v, (float)x + 0.5f, (float)y + 0.5f, &eye); /* from the light */
        rsm_surface s = rsm_surface_at(job->scene, v, tri, job->vb->b1[i], job->vb->b2[i]);
        const v3 albedo = rsm_albedo_at(job->scene, tri, job->vb->b1[i], job->vb->b2[i]);
        v3 flux;          /* W reaching the texel */
        float area_perp;  /* m^2 of the texel's footprint across the light direction */
        if (v->ortho) {
            area_perp = du * dv;
            flux = v3_mul(L->power, area_perp);
        } else {
            float u = v->l + du * ((float)x + 0.5f), t = v->b + dv * ((float)y + 0.5f);
            float cos_axis = 1.0f / sqrtf(1.0f + u * u + t * t);
            float omega = du * dv * cos_axis * cos_axis * cos_axis;
            /* Direction from the light through the texel centre, toward the surface point. */
            v3 wl = v3_normalize_or(v3_sub(s.p, L->pos), w);
            flux = v3_mul(rsm_light_intensity(L, wl), omega);
            float dist = v3_len(v3_sub(s.p, L->pos));
            area_perp = omega * dist * dist;
        }
        v3 phi = v3_hadamard(albedo, flux);
        /* The texel's area on the surface grows as 1/cos at grazing light; capped at 20x. */
        float cos_s = fmaxf(fabsf(v3_dot(s.ng, w)), 0.05f);
        m->px[i] = s.p.x; m->py[i] = s.p.y; m->pz[i] = s.p.z;
        m->nx[i] = s.n.x; m->ny[i] = s.n.y; m->nz[i] = s.n.z;
        m->fr[i] = phi.x; m->fg[i] = phi.y; m->fb[i] = phi.z;
        m->r2[i] = fmaxf(area_perp / cos_s * RSM_INV_PI, RSM_MIN_DIST2);
        fsum[0] += phi.x; fsum[1] += phi.y; fsum[2] += phi.z;
    }
    for (int c = 0; c < 3; c++) job->row_flux[3 * y + c] = fsum[c];
    return RSM_OK;
}

static rsm_status alloc_map(rsm_ctx *ctx, rsm_rsm_view *m, int size)
{
    const size_t n = (size_t)size * size;
    float **planes[10] = {&m->px, &m->py, &m->pz, &m->nx, &m->ny, &m->nz,
                          &m->fr, &m->fg, &m->fb, &m->r2};
    m->size = size;
    for (int p = 0; p < 10; p++) {
        *planes[p] = rsm_alloc(ctx, n, sizeof(float));
        if (!*planes[p]) return RSM_ERR_NOMEM;
    }
    return RSM_OK;
}

static void free_map(rsm_ctx *ctx, rsm_rsm_view *m)
{
    float *planes[10] = {m->px, m->py, m->pz, m->nx, m->ny, m->nz, m->fr, m->fg, m->fb, m->r2};
    for (int p = 0; p < 10; p++) rsm_free(ctx, planes[p]);
    memset(m, 0, sizeof *m);
}

rsm_status rsm_rsm_build(rsm_ctx *ctx, const rsm_scene *scene, const rsm_light *light, int size,
                         rsm_bounds scene_bounds, rsm_bounds visible, float grow, int cull,
                         rsm_rsm *rsm)
{
    memset(rsm, 0, sizeof *rsm);
    rsm_light_make_views(light, size, 0, scene_bounds, visible, grow, cull ? &scene_bounds : NULL,
                         &rsm->views);
    double *row_flux = rsm_alloc(ctx, (size_t)size * 3, sizeof(double));
    if (!row_flux) return RSM_ERR_NOMEM;
    rsm_status st = RSM_OK;
    for (int v = 0; v < rsm->views.n && st == RSM_OK; v++) {
        rsm_vbuffer vb;
        st = alloc_map(ctx, &rsm->map[v], size);
        if (st != RSM_OK) break;
        st = rsm_vbuffer_alloc(ctx, &vb, (int64_t)size * size);
        if (st != RSM_OK) break;
        st = rsm_raster_view(ctx, scene, &rsm->views.view[v], &vb, NULL);
        if (st == RSM_OK) {
            rsm_job job = {scene, light, &rsm->views.view[v], &vb, &rsm->map[v], row_flux};
            st = rsm_parallel_for(ctx, size, rsm_row_task, &job);
        }
        rsm_vbuffer_free(ctx, &vb);
        if (st == RSM_OK)
            for (int y = 0; y < size; y++)
                for (int c = 0; c < 3; c++) rsm->flux[c] += row_flux[3 * y + c];
    }
    rsm_free(ctx, row_flux);
    return st;
}

double rsm_rsm_radiance_bound(const rsm_rsm *rsm, rsm_bounds visible, float albedo_max)
{
    double sum = 0.0;
    for (int v = 0; v < rsm->views.n; v++) {
        const rsm_rsm_view *m = &rsm->map[v];
        for (size_t i = 0; i < (size_t)m->size * m->size; i++) {
            double phi = fmax((double)m->fr[i], fmax((double)m->fg[i], (double)m->fb[i]));
            if (phi == 0.0) continue;
            /* Squared distance from the texel to the box (0 inside). */
            double d2 = 0.0, p[3] = {m->px[i], m->py[i], m->pz[i]};
            double lo[3] = {visible.lo.x, visible.lo.y, visible.lo.z};
            double hi[3] = {visible.hi.x, visible.hi.y, visible.hi.z};
            for (int c = 0; c < 3; c++) {
                double e = p[c] < lo[c] ? lo[c] - p[c] : (p[c] > hi[c] ? p[c] - hi[c] : 0.0);
                d2 += e * e;
            }
            sum += phi / (d2 + (double)m->r2[i]);
        }
    }
    return (double)albedo_max * sum / (3.14159265358979323846 * 3.14159265358979323846);
}

void rsm_rsm_free(rsm_ctx *ctx, rsm_rsm *rsm)
{
    for (int v = 0; v < RSM_MAX_VIEWS; v++) free_map(ctx, &rsm->map[v]);
    memset(rsm, 0, sizeof *rsm);
}
