/* rsm_validate.c: every array and setting is checked before any work starts, so that a bad
 * scene becomes a sentence naming the field and the value, never a crash. */
#include "rsm_validate.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "rsm_context.h"
#include "rsm_program.h"
#include "rsm_rays.h"
#include "rsm_world.h"

void rsm_settings_default(rsm_settings *s)
{
#define RSM_X_DEFAULT(type, name, def) s->name = (type)(def);
    RSM_SETTINGS(RSM_X_DEFAULT)
#undef RSM_X_DEFAULT
}

#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
static rsm_status fail(char *error, const char *fmt, ...)
{
    if (error) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(error, RSM_ERROR_LEN, fmt, ap);
        va_end(ap);
    }
    return RSM_ERR_INVALID;
}

#define CHECK_RANGE(field, lo, hi)                                                            \
    do {                                                                                      \
        if (!(s->field >= (lo) && s->field <= (hi)))                                          \
            return fail(error, "setting " #field " = %g is outside [%g, %g]",                 \
                        (double)s->field, (double)(lo), (double)(hi));                         \
    } while (0)

/* The bytes of a render by what they are for: the camera's samples and per-pixel planes, the
   light maps, and the scene (the caller's arrays and the core's per-triangle scratch). */
typedef struct memory_parts { double camera, maps, scene; } memory_parts;

static memory_parts memory_estimate(const rsm_settings *s, size_t n_vertices, size_t n_triangles,
                                    size_t n_texels, size_t n_light_faces)
{
    memory_parts m;
    const double px = (double)s->width * (double)s->height;
    const double samples = px * (double)s->aa_samples;
    const double nv = (double)n_vertices, nt = (double)n_triangles;
    /* Camera visibility buffer: triangle id and two barycentrics per sample, and the raster's
       depth scratch (16 rows per thread, at most one float per sample). */
    m.camera = samples * 16.0;
    /* Per pixel: the output planes (21 floats), the indirect light's scratch (3), an
       emitter's edge classes (a byte), the coarse interpolation grid and per-row sums. */
    m.camera += px * (24.0 * 4.0 + 1.0) + px / ((double)s->interp_step * (double)s->interp_step) * 44.0 +
                (double)s->height * 64.0 + (double)s->samples * 8.0 + 4096.0;
    /* The world's light (counted whether the world lights the scene or not): its planes (3
       floats per pixel for the sky, 3 for a map's sun), its grid and its per-row counters; the
       emitters' light: a plane and per-row counters. */
    m.camera += px * 36.0 + px / ((double)s->interp_step * (double)s->interp_step) * 41.0 +
                2.0 * (double)s->height * 40.0;
    /* Its pilot: a row of the guide's cells (doubles) and two counters per row of it, and the
       guide's distribution. */
    m.camera += (double)rsm_world_pilot_rows(s->width, s->height) * (RSM_WORLD_GUIDE_CELLS * 8.0 + 16.0) +
                (RSM_WORLD_GUIDE_CELLS + 7.0 * RSM_WORLD_GUIDE_G + 1.0) * 4.0;
    /* Per light face: the shadow depth and triangles stay while the RSMs are made (RSM texels
       are a 32-byte record and a 16-byte compact copy), and the largest face's visibility
       buffer is alive while it renders. */
    const double sm = (double)s->shadow_map_size * (double)s->shadow_map_size;
    const double rm = (double)s->map_size * (double)s->map_size;
    /* Depth, triangle and the thin-occluder flags; a soft shadow's tiles (12 bytes a tile of
       RSM_SHADOW_TILE^2 = 16 texels). */
    double per_face = sm * (9.0 + 12.0 / 16.0);
    if (s->indirect) per_face += rm * 48.0;
    m.maps = (double)n_light_faces * per_face + (sm > rm ? sm : rm) * 16.0;
    /* The further bounces' points, both sides of each (rsm_bounces.c): the side, two fluxes,
       two gather records and their arrays (rsm_points), and room for it in each thread's
       gather scratch (49 bytes a sample; counted for 16 threads); their light's pass (added
       to the indirect plane): per-row counters, its grid and its fine grid (rsm_render.c's
       further_stage; an rsm_lazy_grid, nodes 2 pixels apart, each its irradiance, depth,
       position, normal and two bytes). */
    if (s->indirect && s->bounces > 1) {
        m.maps += (double)s->bounce_points * 2.0 * (36.0 + 24.0 + 64.0 + 72.0 + 16.0 * 49.0);
        m.camera += (double)s->height * 32.0 +
                    px / ((double)s->interp_step * (double)s->interp_step) * 44.0 + px / 4.0 * 42.0;
    }
    /* The scene as the caller holds it (positions, normals, uvs and colours per vertex;
       indices and material per triangle; texels), which the add-on's export made for this
       render; then per triangle two 128-byte setups and their band lists, its plane, the
       light maps' face mask, the plan's boxes and its spatial order (with the sort's scratch);
       per vertex a face outcode per view. */
    m.scene = nv * (12.0 + 12.0 + 8.0 + 12.0) + nt * 16.0 + (double)n_texels * 12.0;
    m.scene += nt * (2.0 * 128.0 + 16.0 + 16.0 + 1.0 + 1.0 + 16.0) + nv * 6.0;
    /* The ray tracer's hierarchy, built for the bounce's visibility or for thin occluders'
       hard shadows. */
    m.scene += rsm_rays_memory(n_vertices, n_triangles);
    return m;
}

double rsm_memory_estimate(const rsm_settings *s, size_t n_vertices, size_t n_triangles,
                           size_t n_light_faces)
{
    const memory_parts m = memory_estimate(s, n_vertices, n_triangles, 0, n_light_faces);
    return m.camera + m.maps + m.scene - (double)s->width * (double)s->height * 84.0;
}

rsm_status rsm_validate_settings(const rsm_settings *s, size_t n_vertices, size_t n_triangles,
                                 size_t n_texels, size_t n_light_faces, char *error)
{
    CHECK_RANGE(width, 1, RSM_MAX_RESOLUTION);
    CHECK_RANGE(height, 1, RSM_MAX_RESOLUTION);
    CHECK_RANGE(aa_samples, 1, RSM_MAX_AA);
    CHECK_RANGE(threads, 0, 256);
    CHECK_RANGE(indirect, 0, 1);
    CHECK_RANGE(samples, 1, 65536);
    CHECK_RANGE(radius, 1e-6, 4.0);
    CHECK_RANGE(map_size, 1, RSM_MAX_MAP_SIZE);
    CHECK_RANGE(shadow_map_size, 1, RSM_MAX_MAP_SIZE);
    CHECK_RANGE(interpolation, 0, 1);
    CHECK_RANGE(interp_step, 1, 64);
    CHECK_RANGE(weighting, 0, 2);
    CHECK_RANGE(brute_force, 0, 1);
    CHECK_RANGE(visibility, 0, 2);
    CHECK_RANGE(visibility_rays, 1, 4096);
    CHECK_RANGE(bounces, 1, 16);
    CHECK_RANGE(bounce_points, 1, 1 << 20);
    CHECK_RANGE(world_samples, 1, RSM_WORLD_MAX_SAMPLES);
    CHECK_RANGE(emitter_samples, 1, RSM_WORLD_MAX_SAMPLES);
    CHECK_RANGE(film_transparent, 0, 1);
    CHECK_RANGE(prune_radiance, 0.0, 1e30);
    CHECK_RANGE(force_all, 0, 1);
    CHECK_RANGE(albedo_cache, 0, 1);
    if (!(s->memory_limit >= 0.0 && isfinite(s->memory_limit)))
        return fail(error, "setting memory_limit = %g must be a finite number of bytes >= 0",
                    s->memory_limit);
    if ((double)s->width * (double)s->height * (double)s->aa_samples > 2147483647.0)
        return fail(error, "%d x %d pixels x %d samples is more than 2^31 camera samples",
                    s->width, s->height, s->aa_samples);
    double limit = s->memory_limit, available = 0.0;
    if (limit == 0.0) limit = available = rsm_available_memory();
    if (limit == 0.0) limit = 0.75 * rsm_physical_memory();
    const memory_parts m = memory_estimate(s, n_vertices, n_triangles, n_texels, n_light_faces);
    const double need = m.camera + m.maps + m.scene, GiB = 1073741824.0;
    if (limit > 0.0 && need > limit) {
        if (error)
            snprintf(error, RSM_ERROR_LEN,
                     "a %d x %d render with %d samples per pixel needs about %.2f GiB (camera "
                     "samples and image %.2f, light maps %.2f, scene %.2f), more than the %.2f "
                     "GiB %s; lower the resolution, the samples per pixel or the map sizes",
                     s->width, s->height, s->aa_samples, need / GiB, m.camera / GiB,
                     m.maps / GiB, m.scene / GiB, limit / GiB,
                     s->memory_limit > 0.0 ? "it may use" : available > 0.0 ? "this machine can still give"
                                                                            : "allowed (3/4 of memory)");
        return RSM_ERR_NOMEM;
    }
    return RSM_OK;
}

rsm_status rsm_check_settings(const rsm_settings *s, size_t n_triangles, size_t n_light_faces,
                              char *error)
{
    return rsm_validate_settings(s, 0, n_triangles, 0, n_light_faces, error);
}

static int finite3(const float *p) { return isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]); }

static const char *const LIGHT_COLUMN_NAMES[] = {
#define RSM_X_NAME(name) #name,
    RSM_LIGHT_COLUMNS(RSM_X_NAME)
#undef RSM_X_NAME
};

static rsm_status validate_light(const float *row, size_t i, char *error)
{
    for (int c = 0; c < RSM_LIGHT_STRIDE; c++)
        if (!isfinite(row[c]))
            return fail(error, "lights[%zu].%s = %g is not finite", i, LIGHT_COLUMN_NAMES[c], row[c]);
    const float type = row[RSM_L_type];
    if (!(type == RSM_LIGHT_POINT || type == RSM_LIGHT_SPOT || type == RSM_LIGHT_SUN ||
          type == RSM_LIGHT_AREA))
        return fail(error, "lights[%zu].type = %g is not 0 (point), 1 (spot), 2 (sun) or 3 (area)",
                    i, type);
    for (int c = 0; c < 3; c++)
        if (!(row[RSM_L_power_r + c] >= 0.0f && row[RSM_L_power_r + c] <= 1e20f))
            return fail(error, "lights[%zu].%s = %g must be in [0, 1e20]", i,
                        LIGHT_COLUMN_NAMES[RSM_L_power_r + c], row[RSM_L_power_r + c]);
    for (int c = 0; c < 3; c++)
        if (!(fabsf(row[RSM_L_pos_x + c]) <= RSM_MAX_COORD))
            return fail(error, "lights[%zu].%s = %g is beyond %g m", i,
                        LIGHT_COLUMN_NAMES[RSM_L_pos_x + c], row[RSM_L_pos_x + c], RSM_MAX_COORD);
    const float *d = row + RSM_L_dir_x;
    if (!(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > 1e-12f))
        return fail(error, "lights[%zu] direction (%g, %g, %g) has no length", i, d[0], d[1], d[2]);
    if (!(row[RSM_L_radius] >= 0.0f && row[RSM_L_radius] <= 1e6f))
        return fail(error, "lights[%zu].radius = %g must be in [0, 1e6]", i, row[RSM_L_radius]);
    if (type == RSM_LIGHT_SUN && !(row[RSM_L_radius] <= 3.1415927f))
        return fail(error, "lights[%zu].radius (sun angle) = %g must be in [0, pi]", i,
                    row[RSM_L_radius]);
    if (type == RSM_LIGHT_SPOT && !(row[RSM_L_spot_size] > 0.0f && row[RSM_L_spot_size] <= 3.1415927f))
        return fail(error, "lights[%zu].spot_size = %g must be in (0, pi]", i, row[RSM_L_spot_size]);
    if (!(row[RSM_L_spot_blend] >= 0.0f && row[RSM_L_spot_blend] <= 1.0f))
        return fail(error, "lights[%zu].spot_blend = %g must be in [0, 1]", i, row[RSM_L_spot_blend]);
    if (!(row[RSM_L_size_x] >= 0.0f && row[RSM_L_size_x] <= 1e6f && row[RSM_L_size_y] >= 0.0f &&
          row[RSM_L_size_y] <= 1e6f))
        return fail(error, "lights[%zu] size (%g, %g) must be in [0, 1e6] m", i, row[RSM_L_size_x],
                    row[RSM_L_size_y]);
    if (!(row[RSM_L_shape] == RSM_AREA_RECTANGLE || row[RSM_L_shape] == RSM_AREA_ELLIPSE))
        return fail(error, "lights[%zu].shape = %g is not 0 (rectangle) or 1 (ellipse)", i,
                    row[RSM_L_shape]);
    if (!(row[RSM_L_use_shadow] == 0.0f || row[RSM_L_use_shadow] == 1.0f))
        return fail(error, "lights[%zu].use_shadow = %g is not 0 or 1", i, row[RSM_L_use_shadow]);
    if (!(row[RSM_L_spot_cos] == 0.0f || row[RSM_L_spot_cos] == 1.0f))
        return fail(error, "lights[%zu].spot_cos = %g is not 0 or 1", i, row[RSM_L_spot_cos]);
    if (!(row[RSM_L_use_rsm] == 0.0f || row[RSM_L_use_rsm] == 1.0f))
        return fail(error, "lights[%zu].use_rsm = %g is not 0 or 1", i, row[RSM_L_use_rsm]);
    const float ms = row[RSM_L_map_size];
    if (!(ms == 0.0f || (ms >= 1.0f && ms <= RSM_MAX_MAP_SIZE && ms == floorf(ms))))
        return fail(error, "lights[%zu].map_size = %g must be 0 or a whole number in [1, %d]", i,
                    ms, RSM_MAX_MAP_SIZE);
    return RSM_OK;
}

static const char *const TEXTURE_COLUMN_NAMES[] = {
#define RSM_X_NAME(name) #name,
    RSM_TEXTURE_COLUMNS(RSM_X_NAME)
#undef RSM_X_NAME
};

/* Code of one program (n_code words over n_regs registers), as rsm_program.h spells it: every
   opcode known, every operand in range, the per-vertex inputs it reads present. `where`
   names the program in the message ("material 3"); word indices count from the code's start. */
rsm_status rsm_program_check_code(const rsm_scene *sc, const int32_t *code, size_t n_code,
                                  int32_t n_regs, unsigned char *defined, const char *where,
                                  char *error)
{
    size_t pc = 0;
    while (pc < n_code) {
        const int32_t op = code[pc];
        if (op < 0 || op >= RSM_OP_COUNT)
            return fail(error, "%s: word %zu of its code is opcode %d, not one in [0, %d)", where, pc,
                        (int)op, RSM_OP_COUNT);
        const rsm_program_op_info *info = &rsm_program_ops[op];
        size_t at = pc + 1;
        for (const char *s = info->signature; *s; s++) {
            const size_t width = (size_t)rsm_program_operand_words(*s);
            if (at + width > n_code)
                return fail(error, "%s: its %s at word %zu runs past the end of its %zu words of code",
                            where, info->name, pc, n_code);
            const int32_t w = code[at];
            const int wide = *s == 'V' || *s == 'v';
            switch (*s) {
            case 'F': case 'f': case 'V': case 'v':
                if (w < 0 || w + (wide ? 3 : 1) > n_regs)
                    return fail(error, "%s: word %zu (%s operand) is register %d, outside its %d "
                                "registers", where, at, info->name, (int)w, (int)n_regs);
                if (defined && (*s == 'f' || *s == 'v'))
                    for (int k = 0; k < (wide ? 3 : 1); k++)
                        if (!defined[w + k])
                            return fail(error, "%s: word %zu (%s operand) reads register %d before "
                                        "any constant or instruction sets it", where, at,
                                        info->name, (int)(w + k));
                break;
            case 'e': {
                const int n = rsm_program_enum_count(info->enums);
                if (w < 0 || w >= n)
                    return fail(error, "%s: word %zu (%s operand) is %d, not one of its %d kinds",
                                where, at, info->name, (int)w, n);
                break;
            }
            case 'b':
                if (w != 0 && w != 1)
                    return fail(error, "%s: word %zu (%s flag) is %d, not 0 or 1", where, at,
                                info->name, (int)w);
                break;
            case 't':
                if (w < 0 || (size_t)w >= (sc ? sc->n_textures : 0))
                    return fail(error, "%s: word %zu (%s) is texture %d, not one of the scene's %zu",
                                where, at, info->name, (int)w, sc ? sc->n_textures : 0);
                break;
            case 'u':
                if (w < 0 || (size_t)w >= (sc ? sc->n_uv_maps : 0))
                    return fail(error, "%s: word %zu (%s) is UV map %d, not one of the scene's %zu "
                                "(prog_uvs)", where, at, info->name, (int)w, sc ? sc->n_uv_maps : 0);
                break;
            default: /* 'k', 'T': finite floats */
                for (size_t k = 0; k < width; k++) {
                    float f;
                    memcpy(&f, &code[at + k], sizeof f);
                    if (!isfinite(f))
                        return fail(error, "%s: word %zu (%s constant) is not a finite float", where,
                                    at + k, info->name);
                }
                break;
            }
            at += width;
        }
        const int needs_vertices = sc && sc->n_vertices > 0;
        if ((op == RSM_OP_GENERATED && (!sc || (needs_vertices && !sc->prog_generated))) ||
            (op == RSM_OP_OBJECT && (!sc || (needs_vertices && !sc->prog_object))) ||
            (op == RSM_OP_ATTRIBUTE && (!sc || (needs_vertices && !sc->colors))) ||
            (op == RSM_OP_UV && !sc))
            return fail(error, "%s: its %s at word %zu reads a per-vertex input the scene does not "
                        "have (prog_generated, prog_object or colors)", where, info->name, pc);
        if (defined) { /* what it writes is set from here on */
            size_t o = pc + 1;
            for (const char *s = info->signature; *s; o += (size_t)rsm_program_operand_words(*s), s++)
                if (*s == 'F' || *s == 'V')
                    for (int k = 0; k < (*s == 'V' ? 3 : 1); k++) defined[code[o] + k] = 1;
        }
        pc = at;
    }
    return RSM_OK;
}

/* Every material's program: its header, its constants, its outputs and its code. */
static rsm_status validate_programs(const rsm_scene *sc, char *error)
{
    if (!sc->mat_program) return RSM_OK;
    if (sc->n_program_words > RSM_MAX_ELEMENTS || sc->n_uv_maps > 64)
        return fail(error, "the scene has %zu program words and %zu UV maps: over the limit of %d "
                    "words and 64 maps", sc->n_program_words, sc->n_uv_maps, RSM_MAX_ELEMENTS);
    if ((sc->n_program_words && !sc->program) || (sc->n_uv_maps && !sc->prog_uvs))
        return fail(error, "a program array with a nonzero count is missing (NULL)");
    for (size_t i = 0; i < sc->n_uv_maps * sc->n_vertices * 2; i++)
        if (!(fabsf(sc->prog_uvs[i]) <= 1e30f))
            return fail(error, "prog_uvs[%zu] = %g is not finite", i, sc->prog_uvs[i]);
    const float *coords[2] = {sc->prog_generated, sc->prog_object};
    const char *names[2] = {"prog_generated", "prog_object"};
    for (int c = 0; c < 2; c++)
        for (size_t i = 0; coords[c] && i < sc->n_vertices * 3; i++)
            if (!(fabsf(coords[c][i]) <= 1e30f))
                return fail(error, "%s[%zu] = %g is not finite", names[c], i, coords[c][i]);
    for (size_t m = 0; m < sc->n_materials; m++) {
        const int32_t off = sc->mat_program[m];
        if (off == -1) continue;
        char where[64];
        snprintf(where, sizeof where, "material %zu's program", m);
        if (off < 0 || (size_t)off + RSM_PROGRAM_HEADER > sc->n_program_words)
            return fail(error, "mat_program[%zu] = %d is not -1 or the start of a program in the "
                        "%zu words of program", m, (int)off, sc->n_program_words);
        const int32_t *p = sc->program + off;
        const int32_t n_regs = p[0], n_consts = p[1], n_code = p[2];
        if (n_regs < 1 || n_regs > RSM_PROGRAM_MAX_REGS)
            return fail(error, "%s: word 0 (registers) is %d, not in [1, %d]", where, (int)n_regs,
                        RSM_PROGRAM_MAX_REGS);
        if (n_consts < 0 || n_consts > n_regs || n_code < 0)
            return fail(error, "%s: words 1-2 (%d constants, %d words of code) are out of range", where,
                        (int)n_consts, (int)n_code);
        const size_t end = (size_t)off + RSM_PROGRAM_HEADER + 2 * (size_t)n_consts + (size_t)n_code;
        if (end > sc->n_program_words)
            return fail(error, "%s reaches word %zu, past the %zu words of program", where, end,
                        sc->n_program_words);
        static const char *const outs[3] = {"colour", "alpha", "normal colour"};
        for (int k = 0; k < 3; k++) {
            const int32_t o = p[3 + k], width = k == 1 ? 1 : 3;
            if (o < -1 || (o >= 0 && o + width > n_regs))
                return fail(error, "%s: word %d (its %s output) is register %d, outside its %d "
                            "registers", where, 3 + k, outs[k], (int)o, (int)n_regs);
        }
        const int32_t *consts = p + RSM_PROGRAM_HEADER;
        /* Registers are not cleared before a program runs: each must be a constant or written
           before it is read. */
        unsigned char defined[RSM_PROGRAM_MAX_REGS];
        memset(defined, 0, (size_t)n_regs);
        for (int32_t i = 0; i < n_consts; i++) {
            float f;
            memcpy(&f, &consts[2 * i + 1], sizeof f);
            if (consts[2 * i] < 0 || consts[2 * i] >= n_regs || !isfinite(f))
                return fail(error, "%s: constant %d (words %d-%d) is register %d = %g: a register "
                            "outside its %d or not finite", where, (int)i, RSM_PROGRAM_HEADER + 2 * (int)i,
                            RSM_PROGRAM_HEADER + 2 * (int)i + 1, (int)consts[2 * i], (double)f, (int)n_regs);
            defined[consts[2 * i]] = 1;
        }
        const rsm_status st = rsm_program_check_code(sc, consts + 2 * n_consts, (size_t)n_code, n_regs,
                                                     defined, where, error);
        if (st != RSM_OK) return st;
        for (int k = 0; k < 3; k++) {
            const int32_t o = p[3 + k];
            for (int c = 0; o >= 0 && c < (k == 1 ? 1 : 3); c++)
                if (!defined[o + c])
                    return fail(error, "%s: its %s output (word %d) is register %d, which nothing "
                                "sets", where, outs[k], 3 + k, (int)(o + c));
        }
    }
    return RSM_OK;
}

/* UVs, vertex colours, textures and the per-material texture indices and flags. */
static rsm_status validate_surface_data(const rsm_scene *sc, char *error)
{
    if (sc->n_textures > RSM_MAX_ELEMENTS || sc->n_texels > RSM_MAX_ELEMENTS)
        return fail(error, "the scene has %zu textures with %zu texels: over the limit of %d",
                    sc->n_textures, sc->n_texels, RSM_MAX_ELEMENTS);
    if ((sc->n_textures && !sc->textures) || (sc->n_texels && !sc->tex_pixels))
        return fail(error, "a texture array with a nonzero count is missing (NULL)");
    for (size_t i = 0; i < sc->n_texels; i++) {
        const float *c = sc->tex_pixels + 3 * i;
        for (int k = 0; k < 3; k++)
            if (!(c[k] >= 0.0f && c[k] <= 1.0f))
                return fail(error, "tex_pixels[%zu][%d] = %g must be in [0, 1]", i, k, c[k]);
    }
    for (size_t t = 0; t < sc->n_textures; t++) {
        const int32_t *row = sc->textures + (size_t)RSM_TEXTURE_STRIDE * t;
        const int32_t w = row[RSM_T_width], h = row[RSM_T_height], off = row[RSM_T_offset];
        if (w < 1 || h < 1 || w > RSM_MAX_TEXTURE_SIZE || h > RSM_MAX_TEXTURE_SIZE)
            return fail(error, "textures[%zu] is %d x %d texels: each side must be in [1, %d]", t,
                        (int)w, (int)h, RSM_MAX_TEXTURE_SIZE);
        if (off < 0 || (uint64_t)off + (uint64_t)w * (uint64_t)h > (uint64_t)sc->n_texels)
            return fail(error, "textures[%zu] (%d x %d texels from offset %d) reaches past the "
                        "%zu texels of tex_pixels", t, (int)w, (int)h, (int)off, sc->n_texels);
        if (!(row[RSM_T_extension] >= RSM_TEX_REPEAT && row[RSM_T_extension] <= RSM_TEX_CLIP))
            return fail(error, "textures[%zu].%s = %d is not 0 (repeat), 1 (extend) or 2 (clip)",
                        t, TEXTURE_COLUMN_NAMES[RSM_T_extension], (int)row[RSM_T_extension]);
        if (!(row[RSM_T_interpolation] == RSM_TEX_LINEAR || row[RSM_T_interpolation] == RSM_TEX_CLOSEST))
            return fail(error, "textures[%zu].%s = %d is not 0 (linear) or 1 (closest)", t,
                        TEXTURE_COLUMN_NAMES[RSM_T_interpolation], (int)row[RSM_T_interpolation]);
        if (!(row[RSM_T_srgb] == 0 || row[RSM_T_srgb] == 1))
            return fail(error, "textures[%zu].%s = %d is not 0 or 1", t,
                        TEXTURE_COLUMN_NAMES[RSM_T_srgb], (int)row[RSM_T_srgb]);
    }
    int need_uvs = 0, need_colors = 0;
    for (size_t m = 0; m < sc->n_materials; m++) {
        if (sc->mat_texture) {
            const int32_t t = sc->mat_texture[m];
            if (t < -1 || (t >= 0 && (size_t)t >= sc->n_textures))
                return fail(error, "mat_texture[%zu] = %d is not -1 or a texture index in [0, %zu)",
                            m, (int)t, sc->n_textures);
            if (t >= 0) need_uvs = 1;
        }
        if (sc->mat_flags) {
            const int32_t f = sc->mat_flags[m];
            if (f & ~RSM_MAT_ALL_FLAGS)
                return fail(error, "mat_flags[%zu] = %d has bits other than 1 (vertex colour), 2 "
                            "(holdout) and 4 (hidden from the camera)", m, (int)f);
            if (f & RSM_MAT_VERTEX_COLOR) need_colors = 1;
        }
        if (sc->mat_bsdf) {
            const float *b = sc->mat_bsdf + (size_t)RSM_BSDF_STRIDE * m;
            static const char *const names[] = {
#define RSM_X_STR(name) #name,
                RSM_BSDF_COLUMNS(RSM_X_STR)
#undef RSM_X_STR
            };
            /* Each column's range: the enums, the two flags, the IOR; the rest in [0, 1]. */
            for (int c = 0; c < RSM_BSDF_STRIDE; c++) {
                const float v = b[c];
                float lo = 0.0f, hi = 1.0f;
                if (c == RSM_B_spec_model) hi = RSM_SPEC_LAST;
                if (c == RSM_B_ior) lo = 1.0f, hi = 100.0f;
                const int whole = c == RSM_B_model || c == RSM_B_spec_model || c == RSM_B_multiscatter;
                if (!(v >= lo && v <= hi) || (whole && v != floorf(v)))
                    return fail(error, "mat_bsdf[%zu].%s = %g must be %s in [%g, %g]", m, names[c], v,
                                whole ? "a whole number" : "a number", lo, hi);
            }
        }
    }
    const rsm_status programs = validate_programs(sc, error);
    if (programs != RSM_OK) return programs;
    if (need_uvs && sc->n_vertices && !sc->uvs)
        return fail(error, "a material has a texture but the scene has no uvs");
    if (need_colors && sc->n_vertices && !sc->colors)
        return fail(error, "a material multiplies by the vertex colour but the scene has no colors");
    if (sc->uvs)
        for (size_t i = 0; i < sc->n_vertices; i++) {
            const float *uv = sc->uvs + 2 * i;
            if (!(isfinite(uv[0]) && isfinite(uv[1]) && fabsf(uv[0]) <= 1e30f && fabsf(uv[1]) <= 1e30f))
                return fail(error, "uvs[%zu] = (%g, %g) is not finite", i, uv[0], uv[1]);
        }
    if (sc->colors)
        for (size_t i = 0; i < sc->n_vertices; i++) {
            const float *c = sc->colors + 3 * i;
            for (int k = 0; k < 3; k++)
                if (!(c[k] >= 0.0f && c[k] <= 1.0f))
                    return fail(error, "colors[%zu][%d] = %g must be in [0, 1]", i, k, c[k]);
        }
    return RSM_OK;
}

static const char *const DETAIL_COLUMN_NAMES[] = {
#define RSM_X_NAME(name) #name,
    RSM_DETAIL_COLUMNS(RSM_X_NAME)
#undef RSM_X_NAME
};

/* Whether v names texture -1 (none) or one of the scene's. */
static int texture_index_ok(float v, size_t n_textures)
{
    return v == floorf(v) && v >= -1.0f && (v < 0.0f || (double)v < (double)n_textures);
}

/* The surface detail (rsm_surface.h): mat_detail's columns, the tangents the tangent-space
   normal maps need, and the alpha planes the alpha textures read. */
static rsm_status validate_surface_detail(const rsm_scene *sc, char *error)
{
    if (sc->n_alpha_texels > RSM_MAX_ELEMENTS)
        return fail(error, "tex_alpha has %zu texels: over the limit of %d", sc->n_alpha_texels,
                    RSM_MAX_ELEMENTS);
    if (sc->n_alpha_texels && !sc->tex_alpha)
        return fail(error, "tex_alpha is missing (NULL) but n_alpha_texels is %zu", sc->n_alpha_texels);
    for (size_t i = 0; i < sc->n_alpha_texels; i++)
        if (!(sc->tex_alpha[i] >= 0.0f && sc->tex_alpha[i] <= 1.0f))
            return fail(error, "tex_alpha[%zu] = %g must be in [0, 1]", i, sc->tex_alpha[i]);
    if (sc->tex_alpha_offset)
        for (size_t t = 0; t < sc->n_textures; t++) {
            const int32_t off = sc->tex_alpha_offset[t];
            const int32_t *row = sc->textures + (size_t)RSM_TEXTURE_STRIDE * t;
            if (off < -1 || (off >= 0 && (uint64_t)off + (uint64_t)row[RSM_T_width] *
                                                   (uint64_t)row[RSM_T_height] > sc->n_alpha_texels))
                return fail(error, "tex_alpha_offset[%zu] = %d: a %d x %d alpha plane there does "
                            "not fit in the %zu texels of tex_alpha", t, (int)off,
                            (int)row[RSM_T_width], (int)row[RSM_T_height], sc->n_alpha_texels);
        }
    if (!sc->mat_detail) return RSM_OK;
    int need_tangents = 0, need_uvs = 0;
    for (size_t m = 0; m < sc->n_materials; m++) {
        const float *d = sc->mat_detail + (size_t)RSM_DETAIL_STRIDE * m;
        for (int c = 0; c < RSM_DETAIL_STRIDE; c++)
            if (!isfinite(d[c]) || fabsf(d[c]) > 1e30f)
                return fail(error, "mat_detail[%zu].%s = %g is not finite", m, DETAIL_COLUMN_NAMES[c], d[c]);
        const float space = d[RSM_D_normal_space];
        if (!(space >= 0.0f && space <= RSM_NORMAL_LAST && space == floorf(space)))
            return fail(error, "mat_detail[%zu].normal_space = %g is not a whole number in [0, %d]",
                        m, space, RSM_NORMAL_LAST);
        static const int textures[] = {RSM_D_normal_texture, RSM_D_alpha_texture};
        for (int k = 0; k < 2; k++) {
            /* RSM_DETAIL_PROGRAM: the program's normal (word 5) or alpha (word 4) output,
               which the material's program must have (validate_programs checked it). */
            if (d[textures[k]] == (float)RSM_DETAIL_PROGRAM) {
                const int word = k == 0 ? 5 : 4;
                if (!rsm_material_has_program(sc, m) || sc->program[sc->mat_program[m] + word] < 0)
                    return fail(error, "mat_detail[%zu].%s = %d (the program's output) but "
                                "material %zu has no program with its %s output", m,
                                DETAIL_COLUMN_NAMES[textures[k]], RSM_DETAIL_PROGRAM, m,
                                k == 0 ? "normal" : "alpha");
                continue;
            }
            if (!texture_index_ok(d[textures[k]], sc->n_textures))
                return fail(error, "mat_detail[%zu].%s = %g is not -1, %d (the program's output) "
                            "or a texture index in [0, %zu)", m, DETAIL_COLUMN_NAMES[textures[k]],
                            d[textures[k]], RSM_DETAIL_PROGRAM, sc->n_textures);
        }
        if (!(d[RSM_D_normal_strength] >= 0.0f))
            return fail(error, "mat_detail[%zu].normal_strength = %g must be >= 0", m,
                        d[RSM_D_normal_strength]);
        static const int unit[] = {RSM_D_normal_r, RSM_D_normal_g, RSM_D_normal_b, RSM_D_alpha};
        for (int k = 0; k < 4; k++)
            if (!(d[unit[k]] >= 0.0f && d[unit[k]] <= 1.0f))
                return fail(error, "mat_detail[%zu].%s = %g must be in [0, 1]", m,
                            DETAIL_COLUMN_NAMES[unit[k]], d[unit[k]]);
        if (!(d[RSM_D_terminator] >= 0.0f && d[RSM_D_terminator] <= RSM_TERMINATOR_4X &&
              d[RSM_D_terminator] == floorf(d[RSM_D_terminator])))
            return fail(error, "mat_detail[%zu].terminator = %g is not 0, 1 or 2", m,
                        d[RSM_D_terminator]);
        if (!(d[RSM_D_bump_step] >= 0.0f && d[RSM_D_bump_step] <= 100.0f))
            return fail(error, "mat_detail[%zu].bump_step = %g must be in [0, 100]", m,
                        d[RSM_D_bump_step]);
        static const int flags[] = {RSM_D_strength_mix};
        for (int k = 0; k < 1; k++)
            if (!(d[flags[k]] == 0.0f || d[flags[k]] == 1.0f))
                return fail(error, "mat_detail[%zu].%s = %g is not 0 or 1", m,
                            DETAIL_COLUMN_NAMES[flags[k]], d[flags[k]]);
        const int32_t at = (int32_t)d[RSM_D_alpha_texture];
        if (at >= 0 && (!sc->tex_alpha_offset || sc->tex_alpha_offset[at] < 0))
            return fail(error, "mat_detail[%zu].alpha_texture = %d has no alpha plane "
                        "(tex_alpha_offset)", m, (int)at);
        if (space == RSM_NORMAL_TANGENT) need_tangents = 1;
        if (d[RSM_D_normal_texture] >= 0.0f || at >= 0) need_uvs = 1;
    }
    if (need_uvs && sc->n_vertices && !sc->uvs)
        return fail(error, "a material's mat_detail reads a texture but the scene has no uvs");
    if (need_tangents && sc->n_vertices && !sc->tangents)
        return fail(error, "a material has a tangent-space normal map but the scene has no tangents");
    if (sc->tangents)
        for (size_t i = 0; i < sc->n_vertices; i++) {
            const float *t = sc->tangents + 4 * i;
            for (int k = 0; k < 4; k++)
                if (!isfinite(t[k]) || fabsf(t[k]) > 1e30f)
                    return fail(error, "tangents[%zu][%d] = %g is not finite", i, k, t[k]);
            if (!(fabsf(t[3]) <= 1.0f))
                return fail(error, "tangents[%zu] sign = %g must be in [-1, 1]", i, t[3]);
        }
    return RSM_OK;
}

rsm_status rsm_validate_scene(const rsm_scene *sc, char *error)
{
    if (sc->n_vertices > RSM_MAX_ELEMENTS || sc->n_triangles > RSM_MAX_ELEMENTS ||
        sc->n_materials > RSM_MAX_ELEMENTS || sc->n_lights > 65536)
        return fail(error, "the scene has %zu vertices, %zu triangles, %zu materials, %zu lights: "
                    "over the limit of %d elements (65536 lights)",
                    sc->n_vertices, sc->n_triangles, sc->n_materials, sc->n_lights, RSM_MAX_ELEMENTS);
    if ((sc->n_vertices && (!sc->positions || !sc->normals)) ||
        (sc->n_triangles && (!sc->triangles || !sc->tri_material)) ||
        (sc->n_materials && (!sc->mat_albedo || !sc->mat_emission)) || (sc->n_lights && !sc->lights))
        return fail(error, "a scene array with a nonzero count is missing (NULL)");
    for (size_t i = 0; i < sc->n_vertices; i++) {
        const float *p = sc->positions + 3 * i;
        if (!finite3(p))
            return fail(error, "positions[%zu] = (%g, %g, %g) is not finite", i, p[0], p[1], p[2]);
        if (!(fabsf(p[0]) <= RSM_MAX_COORD && fabsf(p[1]) <= RSM_MAX_COORD && fabsf(p[2]) <= RSM_MAX_COORD))
            return fail(error, "positions[%zu] = (%g, %g, %g) is beyond %g m", i, p[0], p[1], p[2],
                        RSM_MAX_COORD);
        const float *n = sc->normals + 3 * i;
        if (!finite3(n))
            return fail(error, "normals[%zu] = (%g, %g, %g) is not finite", i, n[0], n[1], n[2]);
    }
    if (sc->n_triangles && !sc->n_materials)
        return fail(error, "the scene has %zu triangles but no materials", sc->n_triangles);
    for (size_t t = 0; t < sc->n_triangles; t++) {
        for (int c = 0; c < 3; c++)
            if (sc->triangles[3 * t + c] >= sc->n_vertices)
                return fail(error, "triangles[%zu][%d] = %u is not below the vertex count %zu", t, c,
                            (unsigned)sc->triangles[3 * t + c], sc->n_vertices);
        if (sc->tri_material[t] < 0 || (size_t)sc->tri_material[t] >= sc->n_materials)
            return fail(error, "tri_material[%zu] = %d is not a material index in [0, %zu)", t,
                        (int)sc->tri_material[t], sc->n_materials);
    }
    for (size_t m = 0; m < sc->n_materials; m++) {
        const float *a = sc->mat_albedo + 3 * m, *e = sc->mat_emission + 3 * m;
        for (int c = 0; c < 3; c++) {
            if (!(a[c] >= 0.0f && a[c] <= 1.0f))
                return fail(error, "mat_albedo[%zu][%d] = %g must be in [0, 1]", m, c, a[c]);
            if (!(e[c] >= 0.0f && e[c] <= 1e20f))
                return fail(error, "mat_emission[%zu][%d] = %g must be in [0, 1e20]", m, c, e[c]);
        }
    }
    rsm_status st = validate_surface_data(sc, error);
    if (st != RSM_OK) return st;
    st = validate_surface_detail(sc, error);
    if (st != RSM_OK) return st;
    for (size_t l = 0; l < sc->n_lights; l++) {
        rsm_status st = validate_light(sc->lights + (size_t)RSM_LIGHT_STRIDE * l, l, error);
        if (st != RSM_OK) return st;
    }
    const rsm_camera *cam = &sc->camera;
    for (int i = 0; i < 16; i++)
        if (!isfinite(cam->to_world[i]))
            return fail(error, "camera.to_world[%d] = %g is not finite", i, cam->to_world[i]);
    const float *m = cam->to_world;
    float ax[3] = {m[0], m[4], m[8]}, ay[3] = {m[1], m[5], m[9]}, az[3] = {m[2], m[6], m[10]};
    float cx = ay[1] * az[2] - ay[2] * az[1], cy = ay[2] * az[0] - ay[0] * az[2],
          cz = ay[0] * az[1] - ay[1] * az[0];
    float det = ax[0] * cx + ax[1] * cy + ax[2] * cz;
    if (!(fabsf(det) > 1e-18f))
        return fail(error, "camera.to_world is singular (determinant %g): the camera has no "
                    "orientation", det);
    if (!(cam->ortho == 0 || cam->ortho == 1))
        return fail(error, "camera.ortho = %d is not 0 or 1", cam->ortho);
    for (int i = 0; i < 4; i++)
        if (!isfinite(cam->plane[i]))
            return fail(error, "camera.plane[%d] = %g is not finite", i, cam->plane[i]);
    if (!(cam->plane[1] - cam->plane[0] > 1e-9f) || !(cam->plane[3] - cam->plane[2] > 1e-9f))
        return fail(error, "camera.plane (%g, %g, %g, %g) must have left < right and bottom < top",
                    cam->plane[0], cam->plane[1], cam->plane[2], cam->plane[3]);
    if (!(cam->clip_start >= 0.0f && cam->clip_end > cam->clip_start && isfinite(cam->clip_end)) ||
        (!cam->ortho && !(cam->clip_start > 0.0f)))
        return fail(error, "camera clip range (%g, %g) must satisfy 0 < start < end (start may be "
                    "0 only for an orthographic camera)", cam->clip_start, cam->clip_end);
    for (int c = 0; c < 3; c++)
        if (!(sc->background[c] >= 0.0f && sc->background[c] <= 1e20f))
            return fail(error, "background[%d] = %g must be in [0, 1e20]", c, sc->background[c]);
    for (int c = 0; c < 3; c++)
        if (!(sc->world[c] >= 0.0f && sc->world[c] <= 1e20f))
            return fail(error, "world[%d] = %g must be in [0, 1e20]", c, sc->world[c]);
    if (sc->world_map) {
        if (!(sc->world_map_width >= 1 && sc->world_map_height >= 1 &&
              sc->world_map_width <= RSM_MAX_RESOLUTION && sc->world_map_height <= RSM_MAX_RESOLUTION))
            return fail(error, "world map of %d x %d texels: each side must be in [1, %d]",
                        sc->world_map_width, sc->world_map_height, RSM_MAX_RESOLUTION);
        const size_t n = (size_t)sc->world_map_width * (size_t)sc->world_map_height * 3;
        for (size_t i = 0; i < n; i++)
            if (!(sc->world_map[i] >= 0.0f && sc->world_map[i] <= 1e20f))
                return fail(error, "world_map[%zu][%d] = %g must be in [0, 1e20]", i / 3,
                            (int)(i % 3), sc->world_map[i]);
        for (int k = 0; k < 9; k++)
            if (!isfinite(sc->world_map_rotation[k]))
                return fail(error, "world_map_rotation[%d] = %g must be finite", k,
                            sc->world_map_rotation[k]);
        /* A rotation: its rows orthonormal (sampling maps directions back by its transpose). */
        const float *R = sc->world_map_rotation;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                const float d = R[3 * i] * R[3 * j] + R[3 * i + 1] * R[3 * j + 1] + R[3 * i + 2] * R[3 * j + 2];
                if (!(fabsf(d - (i == j ? 1.0f : 0.0f)) <= 1e-3f))
                    return fail(error, "world_map_rotation is not a rotation (rows %d and %d: dot "
                                "product %g)", i, j, d);
            }
    }
    return RSM_OK;
}
