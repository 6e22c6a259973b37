/* rsm_binding.c: the CPython module rsm_render._core, the only file that includes Python.h.
 * It takes arrays through the buffer protocol, checks their dtype, shape, contiguity and
 * writability, turns dicts into the core's structs, releases the GIL around the render and
 * turns a status into an exception that names the problem. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <limits.h>
#include <string.h>

#include "rsm.h"
#include "rsm_program.h"

static PyObject *Cancelled;

typedef struct buffers {
    Py_buffer views[48];
    const char *names[48]; /* the key each was taken from */
    int n;
} buffers;

/* The first buffer of b from index `first` on whose bytes meet those of another buffer of b
   (-1 if none); *other gets that other one. The core reads its inputs while it writes its
   outputs, so an output that shares memory with any array would be read half written. */
static int overlapping(const buffers *b, int first, int *other)
{
    for (int i = first; i < b->n; i++) {
        const char *lo = (const char *)b->views[i].buf, *hi = lo + b->views[i].len;
        if (b->views[i].len == 0) continue;
        for (int j = 0; j < b->n; j++) {
            const char *lo2 = (const char *)b->views[j].buf, *hi2 = lo2 + b->views[j].len;
            if (j == i || b->views[j].len == 0) continue;
            if (lo < hi2 && lo2 < hi) {
                *other = j;
                return i;
            }
        }
    }
    return -1;
}

static void buffers_release(buffers *b)
{
    for (int i = 0; i < b->n; i++) PyBuffer_Release(&b->views[i]);
    b->n = 0;
}

/* Borrows dict[key] as a C-contiguous buffer of `format` items whose count is a multiple of
   `group`; stores the pointer and the number of groups. */
static int get_array(PyObject *dict, const char *key, const char *format, Py_ssize_t itemsize,
                     Py_ssize_t group, int writable, buffers *b, void **ptr, size_t *count)
{
    PyObject *obj = PyDict_GetItemString(dict, key);
    if (!obj) {
        PyErr_Format(PyExc_ValueError, "scene array %s is missing", key);
        return -1;
    }
    if (b->n >= (int)(sizeof b->views / sizeof b->views[0])) {
        PyErr_SetString(PyExc_RuntimeError, "too many arrays");
        return -1;
    }
    Py_buffer *view = &b->views[b->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous%s array of %s (got %R)", key,
                     writable ? ", writable" : "", format[0] == 'f' ? "float32" :
                     format[0] == 'I' ? "uint32" : "int32", (PyObject *)Py_TYPE(obj));
        return -1;
    }
    b->names[b->n] = key;
    b->n++;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '=' || f[0] == '<' || f[0] == '@') f++;
    /* uint32 is 'I' (or 'L' where long is 32 bits); int32 'i' (or 'l'). */
    int ok = view->itemsize == itemsize &&
             (f[0] == format[0] || (format[0] == 'I' && f[0] == 'L' && sizeof(long) == 4) ||
              (format[0] == 'i' && f[0] == 'l' && sizeof(long) == 4)) && f[1] == '\0';
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s must hold %s items, not format '%s' of %zd bytes", key,
                     format[0] == 'f' ? "float32" : format[0] == 'I' ? "uint32" : "int32", f,
                     view->itemsize);
        return -1;
    }
    Py_ssize_t items = view->len / itemsize;
    if (items % group != 0) {
        PyErr_Format(PyExc_ValueError, "%s has %zd items, not a multiple of %zd", key, items, group);
        return -1;
    }
    *ptr = view->buf;
    *count = (size_t)(items / group);
    return 0;
}

/* Like get_array, for an array the scene may leave out (missing or None: NULL, count 0). */
static int get_optional_array(PyObject *dict, const char *key, const char *format,
                              Py_ssize_t itemsize, Py_ssize_t group, buffers *b, void **ptr,
                              size_t *count)
{
    PyObject *obj = PyDict_GetItemString(dict, key);
    *ptr = NULL;
    *count = 0;
    if (!obj || obj == Py_None) return 0;
    if (get_array(dict, key, format, itemsize, group, 0, b, ptr, count) < 0) return -1;
    if (*count == 0) *ptr = NULL;
    return 0;
}

/* An optional per-vertex or per-material array has either no rows or one per element. */
static int check_rows(const char *key, size_t count, const char *what, size_t expected)
{
    if (count != 0 && count != expected) {
        PyErr_Format(PyExc_ValueError, "%s has %zu rows but the scene has %zu %s", key, count,
                     expected, what);
        return -1;
    }
    return 0;
}

/* get_optional_array for an array of one row per vertex, material, ... (`what`, of which the
   scene has `expected`): absent, empty or that many rows. */
static int get_optional_rows(PyObject *dict, const char *key, const char *format, Py_ssize_t group,
                             buffers *b, void **ptr, const char *what, size_t expected)
{
    size_t count;
    if (get_optional_array(dict, key, format, 4, group, b, ptr, &count) < 0) return -1;
    return check_rows(key, count, what, expected);
}

static int get_float_seq(PyObject *dict, const char *key, float *dst, int n)
{
    buffers b = {0};
    void *p;
    size_t count;
    if (get_array(dict, key, "f", 4, n, 0, &b, &p, &count) < 0) return -1;
    if (count != 1) {
        buffers_release(&b);
        PyErr_Format(PyExc_ValueError, "%s must hold exactly %d float32 values", key, n);
        return -1;
    }
    memcpy(dst, p, sizeof(float) * (size_t)n);
    buffers_release(&b);
    return 0;
}

/* Stores finite d into an int, float or double setting. A value the type cannot hold is
   refused before it is converted: out of range, a conversion to int or float is undefined
   behaviour in C (samples = 1e200 or radius = 1e39 would be anything). */
static int store_setting(const char *name, double d, PyObject *value, size_t size, int integer,
                         void *dst)
{
    if (integer) {
        if (!(d >= -2147483648.0 && d <= 2147483647.0)) {
            PyErr_Format(PyExc_ValueError, "setting %s = %R is outside the range of a 32-bit "
                         "integer", name, value);
            return -1;
        }
        if (d != floor(d)) {
            PyErr_Format(PyExc_ValueError, "setting %s = %R must be a whole number", name, value);
            return -1;
        }
        *(int *)dst = (int)d;
    } else if (size == sizeof(float)) {
        if (!(fabs(d) <= (double)FLT_MAX)) {
            PyErr_Format(PyExc_ValueError, "setting %s = %R is outside the range of a 32-bit "
                         "float", name, value);
            return -1;
        }
        *(float *)dst = (float)d;
    } else {
        *(double *)dst = d;
    }
    return 0;
}

/* settings dict -> rsm_settings, refusing unknown keys and values that are not numbers. */
static int parse_settings(PyObject *dict, rsm_settings *s)
{
    rsm_settings_default(s);
    if (!PyDict_Check(dict)) {
        PyErr_SetString(PyExc_TypeError, "settings must be a dict");
        return -1;
    }
    PyObject *key, *value;
    Py_ssize_t pos = 0;
    while (PyDict_Next(dict, &pos, &key, &value)) {
        const char *name = PyUnicode_Check(key) ? PyUnicode_AsUTF8(key) : NULL;
        if (!name) {
            PyErr_Format(PyExc_ValueError, "setting names must be strings, not %R", key);
            return -1;
        }
        int found = 0;
#define RSM_X_PARSE(type, field, def)                                                         \
        if (!found && strcmp(name, #field) == 0) {                                            \
            found = 1;                                                                        \
            if (!PyNumber_Check(value) || PyComplex_Check(value)) {                           \
                PyErr_Format(PyExc_ValueError, "setting %s must be a number, not %R", name, value); \
                return -1;                                                                    \
            }                                                                                 \
            double d = PyFloat_AsDouble(value);                                               \
            if (d == -1.0 && PyErr_Occurred()) return -1;                                     \
            if (d != d) {                                                                     \
                PyErr_Format(PyExc_ValueError, "setting %s is NaN", name);                    \
                return -1;                                                                    \
            }                                                                                 \
            if (d > 1e300 || d < -1e300) {                                                    \
                PyErr_Format(PyExc_ValueError, "setting %s = %R is not finite", name, value); \
                return -1;                                                                    \
            }                                                                                 \
            if (store_setting(name, d, value, sizeof(type), (type)1 / 2 == 0, &s->field) < 0) \
                return -1;                                                                    \
        }
        RSM_SETTINGS(RSM_X_PARSE)
#undef RSM_X_PARSE
        if (!found) {
            PyErr_Format(PyExc_ValueError, "unknown setting %R", key);
            return -1;
        }
    }
    return 0;
}

static PyObject *raise_status(rsm_status st, const char *error)
{
    switch (st) {
    case RSM_ERR_NOMEM: PyErr_SetString(PyExc_MemoryError, error[0] ? error : "out of memory"); break;
    case RSM_ERR_CANCELLED: PyErr_SetString(Cancelled, "render cancelled"); break;
    default: PyErr_SetString(PyExc_ValueError, error[0] ? error : "invalid input"); break;
    }
    return NULL;
}

static PyObject *py_check_size(PyObject *self, PyObject *args)
{
    (void)self;
    int w, h;
    PyObject *settings;
    if (!PyArg_ParseTuple(args, "iiO", &w, &h, &settings)) return NULL;
    rsm_settings s;
    if (parse_settings(settings, &s) < 0) return NULL;
    s.width = w;
    s.height = h;
    char error[RSM_ERROR_LEN] = "";
    rsm_status st = rsm_check_settings(&s, 0, 0, error);
    if (st != RSM_OK) return raise_status(st, error);
    Py_RETURN_NONE;
}

typedef struct progress_state {
    PyObject *fn;
    PyThreadState *saved;
    int failed; /* the callback raised: cancel, and re-raise after */
    PyObject *exc_type, *exc_value, *exc_tb;
} progress_state;

static int progress_cb(void *user, float fraction)
{
    progress_state *ps = (progress_state *)user;
    if (ps->failed) return 1;
    PyEval_RestoreThread(ps->saved);
    int cancel = 0;
    PyObject *r = PyObject_CallFunction(ps->fn, "d", (double)fraction);
    if (!r) {
        ps->failed = 1;
        PyErr_Fetch(&ps->exc_type, &ps->exc_value, &ps->exc_tb);
        cancel = 1;
    } else {
        /* The truth test runs Python too (__bool__) and may raise: kept like the call's own
           exception, it is raised when the render returns, not lost with the lock released. */
        const int truth = PyObject_IsTrue(r);
        Py_DECREF(r);
        if (truth < 0) {
            ps->failed = 1;
            PyErr_Fetch(&ps->exc_type, &ps->exc_value, &ps->exc_tb);
            cancel = 1;
        } else {
            cancel = truth;
        }
    }
    ps->saved = PyEval_SaveThread();
    return cancel;
}

static int put(PyObject *d, const char *k, PyObject *v)
{
    if (!v) return -1;
    int r = PyDict_SetItemString(d, k, v);
    Py_DECREF(v);
    return r;
}

static PyObject *stats_to_dict(const rsm_stats *st)
{
    PyObject *d = PyDict_New();
    if (!d) return NULL;
    if (put(d, "time_raster", PyFloat_FromDouble(st->time_raster)) < 0 ||
        put(d, "time_plan", PyFloat_FromDouble(st->time_plan)) < 0 ||
        put(d, "time_rays", PyFloat_FromDouble(st->time_rays)) < 0 ||
        put(d, "time_shadow", PyFloat_FromDouble(st->time_shadow)) < 0 ||
        put(d, "time_rsm", PyFloat_FromDouble(st->time_rsm)) < 0 ||
        put(d, "time_gather", PyFloat_FromDouble(st->time_gather)) < 0 ||
        put(d, "time_interp", PyFloat_FromDouble(st->time_interp)) < 0 ||
        put(d, "time_shade", PyFloat_FromDouble(st->time_shade)) < 0 ||
        put(d, "time_world", PyFloat_FromDouble(st->time_world)) < 0 ||
        put(d, "time_emitters", PyFloat_FromDouble(st->time_emitters)) < 0 ||
        put(d, "time_total", PyFloat_FromDouble(st->time_total)) < 0 ||
        put(d, "interpolated_share", PyFloat_FromDouble(st->interpolated_share)) < 0 ||
        put(d, "gather_samples", PyLong_FromLongLong(st->gather_samples)) < 0 ||
        put(d, "visibility_rays", PyLong_FromLongLong(st->visibility_rays)) < 0 ||
        put(d, "time_bounces", PyFloat_FromDouble(st->time_bounces)) < 0 ||
        put(d, "bounces", PyLong_FromLong(st->bounces)) < 0 ||
        put(d, "bounce_points", PyLong_FromLong(st->bounce_points)) < 0 ||
        put(d, "bounce_reason", PyUnicode_DecodeUTF8(st->bounce_reason, (Py_ssize_t)strnlen(st->bounce_reason, sizeof st->bounce_reason), "replace")) < 0 ||
        put(d, "bounce_lights", PyLong_FromLong(st->bounce_lights)) < 0 ||
        put(d, "bounce_world", PyBool_FromLong(st->bounce_world)) < 0 ||
        put(d, "bounce_emitters", PyBool_FromLong(st->bounce_emitters)) < 0 ||
        put(d, "bounce_rays", PyLong_FromLongLong(st->bounce_rays)) < 0 ||
        put(d, "world_rays", PyLong_FromLongLong(st->world_rays)) < 0 ||
        put(d, "world_guided", PyBool_FromLong(st->world_guided)) < 0 ||
        put(d, "world_free_share", PyFloat_FromDouble((double)st->world_free_share)) < 0 ||
        put(d, "emitter_rays", PyLong_FromLongLong(st->emitter_rays)) < 0 ||
        put(d, "triangles_drawn", PyLong_FromLongLong(st->triangles_drawn)) < 0 ||
        put(d, "threads", PyLong_FromLong(st->threads)) < 0 ||
        put(d, "faces_rendered", PyLong_FromLong(st->faces_rendered)) < 0 ||
        put(d, "plan_emission", PyBool_FromLong(st->plan_emission)) < 0 ||
        put(d, "plan_background", PyBool_FromLong(st->plan_background)) < 0 ||
        put(d, "plan_interpolation", PyBool_FromLong(st->plan_interpolation)) < 0 ||
        put(d, "plan_grid_step", PyLong_FromLong(st->plan_grid_step)) < 0 ||
        put(d, "plan_world", PyBool_FromLong(st->plan_world)) < 0 ||
        put(d, "world_reason", PyUnicode_FromString(st->world_reason)) < 0 ||
        put(d, "plan_emitters", PyBool_FromLong(st->plan_emitters)) < 0 ||
        put(d, "plan_specular", PyLong_FromLong(st->plan_specular)) < 0 ||
        put(d, "emit_reason", PyUnicode_FromString(st->emit_reason)) < 0 ||
        put(d, "time_many", PyFloat_FromDouble(st->time_many)) < 0 ||
        put(d, "lights_mapped", PyLong_FromLong(st->lights_mapped)) < 0 ||
        put(d, "lights_by_ray", PyLong_FromLong(st->lights_by_ray)) < 0 ||
        put(d, "many_rays", PyLong_FromLongLong(st->many_rays)) < 0 ||
        put(d, "lights_summary", PyUnicode_FromString(st->lights_summary)) < 0) {
        Py_DECREF(d);
        return NULL;
    }
    return d;
}

static PyObject *plan_to_list(const rsm_stats *st)
{
    PyObject *list = PyList_New(0);
    if (!list) return NULL;
    for (int i = 0; i < st->n_plan; i++) {
        const rsm_light_plan *p = st->plan_all ? &st->plan_all[i] : &st->plan[i];
        PyObject *d = PyDict_New();
        if (!d || put(d, "direct", PyBool_FromLong(p->direct)) < 0 ||
            put(d, "shadow_views", PyLong_FromLong(p->shadow_views)) < 0 ||
            put(d, "rsm_views", PyLong_FromLong(p->rsm_views)) < 0 ||
            put(d, "gather", PyBool_FromLong(p->gather)) < 0 ||
            put(d, "by_ray", PyBool_FromLong(p->by_ray)) < 0 ||
            put(d, "bounce_bound", PyFloat_FromDouble(p->bounce_bound)) < 0 ||
            put(d, "map_size", PyLong_FromLong(p->map_size)) < 0 ||
            put(d, "rsm_flux", Py_BuildValue("(ddd)", p->rsm_flux[0], p->rsm_flux[1], p->rsm_flux[2])) < 0 ||
            put(d, "reason", PyUnicode_FromString(p->reason)) < 0 || PyList_Append(list, d) < 0) {
            Py_XDECREF(d);
            Py_DECREF(list);
            return NULL;
        }
        Py_DECREF(d);
    }
    return list;
}

static PyObject *py_render(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *scene_d, *settings_d, *planes_d, *progress;
    if (!PyArg_ParseTuple(args, "O!O!O!O", &PyDict_Type, &scene_d, &PyDict_Type, &settings_d,
                          &PyDict_Type, &planes_d, &progress))
        return NULL;
    if (progress != Py_None && !PyCallable_Check(progress)) {
        PyErr_SetString(PyExc_TypeError, "progress must be callable or None");
        return NULL;
    }
    rsm_settings s;
    if (parse_settings(settings_d, &s) < 0) return NULL;

    rsm_scene sc;
    memset(&sc, 0, sizeof sc);
    buffers b = {0};
    void *p;
    size_t nv_pos, nv_nrm, nt, nt_mat, nm_alb, nm_em, nl;
    PyObject *result = NULL;
    if (get_array(scene_d, "positions", "f", 4, 3, 0, &b, &p, &nv_pos) < 0) goto out;
    sc.positions = p;
    if (get_array(scene_d, "normals", "f", 4, 3, 0, &b, &p, &nv_nrm) < 0) goto out;
    sc.normals = p;
    if (get_array(scene_d, "triangles", "I", 4, 3, 0, &b, &p, &nt) < 0) goto out;
    sc.triangles = p;
    if (get_array(scene_d, "tri_material", "i", 4, 1, 0, &b, &p, &nt_mat) < 0) goto out;
    sc.tri_material = p;
    if (get_array(scene_d, "mat_albedo", "f", 4, 3, 0, &b, &p, &nm_alb) < 0) goto out;
    sc.mat_albedo = p;
    if (get_array(scene_d, "mat_emission", "f", 4, 3, 0, &b, &p, &nm_em) < 0) goto out;
    sc.mat_emission = p;
    if (get_array(scene_d, "lights", "f", 4, RSM_LIGHT_STRIDE, 0, &b, &p, &nl) < 0) goto out;
    sc.lights = p;
    if (nv_pos != nv_nrm) {
        PyErr_Format(PyExc_ValueError, "positions has %zu vertices but normals %zu", nv_pos, nv_nrm);
        goto out;
    }
    if (nt != nt_mat) {
        PyErr_Format(PyExc_ValueError, "triangles has %zu triangles but tri_material %zu", nt, nt_mat);
        goto out;
    }
    if (nm_alb != nm_em) {
        PyErr_Format(PyExc_ValueError, "mat_albedo has %zu materials but mat_emission %zu", nm_alb, nm_em);
        goto out;
    }
    sc.n_vertices = nv_pos;
    sc.n_triangles = nt;
    sc.n_materials = nm_alb;
    sc.n_lights = nl;
    if (get_optional_rows(scene_d, "uvs", "f", 2, &b, &p, "vertices", nv_pos) < 0) goto out;
    sc.uvs = p;
    if (get_optional_rows(scene_d, "colors", "f", 3, &b, &p, "vertices", nv_pos) < 0) goto out;
    sc.colors = p;
    if (get_optional_rows(scene_d, "mat_texture", "i", 1, &b, &p, "materials", nm_alb) < 0) goto out;
    sc.mat_texture = p;
    if (get_optional_rows(scene_d, "mat_flags", "i", 1, &b, &p, "materials", nm_alb) < 0) goto out;
    sc.mat_flags = p;
    if (get_optional_rows(scene_d, "mat_bsdf", "f", RSM_BSDF_STRIDE, &b, &p, "materials", nm_alb) < 0)
        goto out;
    sc.mat_bsdf = p;
    if (get_optional_array(scene_d, "textures", "i", 4, RSM_TEXTURE_STRIDE, &b, &p,
                           &sc.n_textures) < 0) goto out;
    sc.textures = p;
    if (get_optional_array(scene_d, "tex_pixels", "f", 4, 3, &b, &p, &sc.n_texels) < 0) goto out;
    sc.tex_pixels = p;
    /* Material programs (rsm_program.h) and their per-vertex inputs. */
    size_t n_prog_uv;
    if (get_optional_rows(scene_d, "mat_program", "i", 1, &b, &p, "materials", nm_alb) < 0) goto out;
    sc.mat_program = p;
    if (get_optional_array(scene_d, "program", "i", 4, 1, &b, &p, &sc.n_program_words) < 0) goto out;
    sc.program = p;
    if (get_optional_array(scene_d, "prog_uvs", "f", 4, 2, &b, &p, &n_prog_uv) < 0) goto out;
    sc.prog_uvs = p;
    if (n_prog_uv % (nv_pos ? nv_pos : 1) != 0 || (n_prog_uv && !nv_pos)) {
        PyErr_Format(PyExc_ValueError, "prog_uvs has %zu rows, not a whole number of UV maps of "
                     "the scene's %zu vertices", n_prog_uv, nv_pos);
        goto out;
    }
    sc.n_uv_maps = nv_pos ? n_prog_uv / nv_pos : 0;
    if (get_optional_rows(scene_d, "prog_generated", "f", 3, &b, &p, "vertices", nv_pos) < 0) goto out;
    sc.prog_generated = p;
    if (get_optional_rows(scene_d, "prog_object", "f", 3, &b, &p, "vertices", nv_pos) < 0) goto out;
    sc.prog_object = p;
    /* Surface detail (rsm_surface.h): shading normals and alpha. */
    if (get_optional_rows(scene_d, "mat_detail", "f", RSM_DETAIL_STRIDE, &b, &p, "materials", nm_alb) < 0)
        goto out;
    sc.mat_detail = p;
    if (get_optional_rows(scene_d, "tangents", "f", 4, &b, &p, "vertices", nv_pos) < 0) goto out;
    sc.tangents = p;
    if (get_optional_rows(scene_d, "tex_alpha_offset", "i", 1, &b, &p, "textures", sc.n_textures) < 0)
        goto out;
    sc.tex_alpha_offset = p;
    if (get_optional_array(scene_d, "tex_alpha", "f", 4, 1, &b, &p, &sc.n_alpha_texels) < 0) goto out;
    sc.tex_alpha = p;
    if (get_float_seq(scene_d, "cam_to_world", sc.camera.to_world, 16) < 0) goto out;
    if (get_float_seq(scene_d, "cam_plane", sc.camera.plane, 4) < 0) goto out;
    float clip[2];
    if (get_float_seq(scene_d, "cam_clip", clip, 2) < 0) goto out;
    sc.camera.clip_start = clip[0];
    sc.camera.clip_end = clip[1];
    if (get_float_seq(scene_d, "background", sc.background, 3) < 0) goto out;
    if (PyDict_GetItemString(scene_d, "world") &&
        get_float_seq(scene_d, "world", sc.world, 3) < 0) goto out;
    size_t n_world_texels = 0;
    if (get_optional_array(scene_d, "world_map", "f", 4, 3, &b, &p, &n_world_texels) < 0) goto out;
    sc.world_map = p;
    if (sc.world_map) {
        float size[2];
        if (get_float_seq(scene_d, "world_map_size", size, 2) < 0 ||
            get_float_seq(scene_d, "world_map_rotation", sc.world_map_rotation, 9) < 0) goto out;
        if (!(size[0] >= 1.0f && size[1] >= 1.0f && size[0] <= 65536.0f && size[1] <= 65536.0f) ||
            size[0] != floorf(size[0]) || size[1] != floorf(size[1]) ||
            (double)size[0] * (double)size[1] != (double)n_world_texels) {
            PyErr_Format(PyExc_ValueError, "world_map has %zu texels, world_map_size says %g x %g",
                         n_world_texels, (double)size[0], (double)size[1]);
            goto out;
        }
        sc.world_map_width = (int)size[0];
        sc.world_map_height = (int)size[1];
    }
    PyObject *ortho = PyDict_GetItemString(scene_d, "cam_ortho");
    sc.camera.ortho = ortho ? PyObject_IsTrue(ortho) : 0;
    if (sc.camera.ortho < 0) goto out;

    rsm_output o;
    memset(&o, 0, sizeof o);
    struct { const char *name; float **dst; int channels; } planes[] = {
        {"combined", &o.combined, 4}, {"direct", &o.direct, 3}, {"indirect", &o.indirect, 3},
        {"emission", &o.emission, 3}, {"albedo", &o.albedo, 3}, {"normal", &o.normal, 3},
        {"depth", &o.depth, 1},       {"shadow", &o.shadow, 1},
        {"glossy_direct", &o.glossy_direct, 3}, {"glossy_color", &o.glossy_color, 3},
    };
    const size_t n_pixels = (size_t)(s.width > 0 ? s.width : 0) * (size_t)(s.height > 0 ? s.height : 0);
    Py_ssize_t n_given = PyDict_Size(planes_d), n_known = 0;
    const int first_plane = b.n;
    for (size_t i = 0; i < sizeof planes / sizeof planes[0]; i++) {
        if (!PyDict_GetItemString(planes_d, planes[i].name)) continue;
        n_known++;
        size_t count;
        if (get_array(planes_d, planes[i].name, "f", 4, planes[i].channels, 1, &b, &p, &count) < 0)
            goto out;
        if (count != n_pixels) {
            PyErr_Format(PyExc_ValueError, "output %s holds %zu pixels, the settings ask for %d x %d",
                         planes[i].name, count, s.width, s.height);
            goto out;
        }
        *planes[i].dst = p;
    }
    if (n_known != n_given) {
        PyErr_SetString(PyExc_ValueError, "outputs has a plane the core does not know");
        goto out;
    }
    int other;
    const int alias = overlapping(&b, first_plane, &other);
    if (alias >= 0) {
        PyErr_Format(PyExc_ValueError, "output %s shares memory with %s %s: each output needs "
                     "an array of its own", b.names[alias], other >= first_plane ? "output" :
                     "scene array", b.names[other]);
        goto out;
    }

    progress_state ps = {progress, NULL, 0, NULL, NULL, NULL};
    rsm_callbacks cb;
    memset(&cb, 0, sizeof cb);
    if (progress != Py_None) {
        cb.progress = progress_cb;
        cb.progress_user = &ps;
    }
    rsm_stats *stats = PyMem_Calloc(1, sizeof(rsm_stats));
    /* Room for every light's plan (the stats' own holds the first RSM_MAX_LIGHTS_PLAN). */
    rsm_light_plan *plan_all = PyMem_Calloc(sc.n_lights > 0 ? sc.n_lights : 1, sizeof(rsm_light_plan));
    if (!stats || !plan_all) {
        PyMem_Free(stats);
        PyMem_Free(plan_all);
        PyErr_NoMemory();
        goto out;
    }
    o.light_plan = plan_all;
    o.light_plan_capacity = sc.n_lights < (size_t)INT_MAX ? (int)sc.n_lights : INT_MAX;
    char error[RSM_ERROR_LEN] = "";
    ps.saved = PyEval_SaveThread();
    rsm_status st = rsm_render(&sc, &s, &o, stats, &cb, error);
    PyEval_RestoreThread(ps.saved);
    if (ps.failed) {
        PyErr_Restore(ps.exc_type, ps.exc_value, ps.exc_tb);
    } else if (st != RSM_OK) {
        raise_status(st, error);
    } else {
        result = PyDict_New();
        if (result && (put(result, "stats", stats_to_dict(stats)) < 0 ||
                       put(result, "plan", plan_to_list(stats)) < 0))
            Py_CLEAR(result);
    }
    PyMem_Free(stats);
    PyMem_Free(plan_all);
out:
    buffers_release(&b);
    return result;
}

static PyObject *py_available_memory(PyObject *self, PyObject *args)
{
    (void)self;
    (void)args;
    return PyFloat_FromDouble(rsm_available_memory());
}

/* Borrows `out` as the writable float32 output of a sky map of width x height RGB texels
   (released with b); NULL with the exception set if it is not one. */
static float *borrow_sky_map(PyObject *out, int width, int height, buffers *b)
{
    PyObject *holder = PyDict_New();
    if (!holder) return NULL;
    if (PyDict_SetItemString(holder, "sky map", out) < 0) {
        Py_DECREF(holder);
        return NULL;
    }
    void *ptr;
    size_t count;
    int fail = get_array(holder, "sky map", "f", 4, 3, 1, b, &ptr, &count) < 0;
    Py_DECREF(holder);
    if (!fail && (width < 1 || height < 1 || count != (size_t)width * (size_t)height)) {
        PyErr_Format(PyExc_ValueError, "the sky map holds %zu RGB texels, not %d x %d", count,
                     width, height);
        fail = 1;
    }
    if (fail) {
        buffers_release(b);
        return NULL;
    }
    return (float *)ptr;
}

/* sky_map(params, out, width, height, threads): rsm_sky_map into `out`, a writable
   C-contiguous float32 array of height x width x 3. params: a dict of rsm_sky's fields, every
   one of them (numbers; sun_disc true or false). Returns {'sun_direction', 'sun_irradiance'}. */
static PyObject *py_sky_map(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *params, *out_obj;
    int width, height, threads;
    if (!PyArg_ParseTuple(args, "OOiii", &params, &out_obj, &width, &height, &threads)) return NULL;
    if (!PyDict_Check(params)) {
        PyErr_SetString(PyExc_TypeError, "sky parameters must be a dict");
        return NULL;
    }
    rsm_sky sky;
    memset(&sky, 0, sizeof sky);
    static const char *names[] = {"sun_elevation", "sun_rotation", "sun_size", "sun_intensity",
                                  "altitude", "air_density", "dust_density", "ozone_density",
                                  "sun_disc"};
    float *fields[] = {&sky.sun_elevation, &sky.sun_rotation, &sky.sun_size, &sky.sun_intensity,
                       &sky.altitude, &sky.air_density, &sky.dust_density, &sky.ozone_density};
    if (PyDict_Size(params) != (Py_ssize_t)(sizeof names / sizeof names[0])) {
        PyErr_SetString(PyExc_ValueError, "sky parameters must be exactly sun_elevation, "
                        "sun_rotation, sun_size, sun_intensity, altitude, air_density, "
                        "dust_density, ozone_density and sun_disc");
        return NULL;
    }
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        PyObject *v = PyDict_GetItemString(params, names[i]);
        if (!v || !PyNumber_Check(v) || PyComplex_Check(v)) {
            PyErr_Format(PyExc_ValueError, "sky parameter %s must be given as a number", names[i]);
            return NULL;
        }
        double d = PyFloat_AsDouble(v);
        if (d == -1.0 && PyErr_Occurred()) return NULL;
        if (!(fabs(d) <= (double)FLT_MAX)) { /* NaN, infinite or beyond a float */
            PyErr_Format(PyExc_ValueError, "sky parameter %s = %R is not a finite float", names[i], v);
            return NULL;
        }
        if (i < sizeof fields / sizeof fields[0]) *fields[i] = (float)d;
        else sky.sun_disc = d != 0.0;
    }
    buffers b = {0};
    float *pixels = borrow_sky_map(out_obj, width, height, &b);
    if (!pixels) return NULL;
    char error[RSM_ERROR_LEN] = "";
    rsm_sky_sun sun;
    rsm_status st;
    Py_BEGIN_ALLOW_THREADS
    st = rsm_sky_map(&sky, width, height, threads, pixels, &sun, error);
    Py_END_ALLOW_THREADS
    buffers_release(&b);
    if (st != RSM_OK) return raise_status(st, error);
    return Py_BuildValue("{s:(fff),s:(fff)}", "sun_direction", sun.direction[0],
                         sun.direction[1], sun.direction[2], "sun_irradiance", sun.irradiance[0],
                         sun.irradiance[1], sun.irradiance[2]);
}

/* sky_preetham_map(sun_direction, turbidity, out, width, height, threads): the Preetham sky
   (rsm_sky_preetham_map) into `out`, as sky_map. */
static PyObject *py_sky_preetham_map(PyObject *self, PyObject *args)
{
    (void)self;
    float d[3], turbidity;
    PyObject *out_obj;
    int width, height, threads;
    if (!PyArg_ParseTuple(args, "(fff)fOiii", &d[0], &d[1], &d[2], &turbidity, &out_obj, &width,
                          &height, &threads))
        return NULL;
    buffers b = {0};
    float *pixels = borrow_sky_map(out_obj, width, height, &b);
    if (!pixels) return NULL;
    char error[RSM_ERROR_LEN] = "";
    rsm_status st;
    Py_BEGIN_ALLOW_THREADS
    st = rsm_sky_preetham_map(d, turbidity, width, height, threads, pixels, error);
    Py_END_ALLOW_THREADS
    buffers_release(&b);
    if (st != RSM_OK) return raise_status(st, error);
    Py_RETURN_NONE;
}

/* program_fold(code int32, regs float32): runs code that reads no texture or vertex input
   (rsm_program.h) over the writable register file regs; ValueError names a bad word. */
static PyObject *py_program_fold(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *d;
    if (!PyArg_ParseTuple(args, "O!", &PyDict_Type, &d)) return NULL;
    buffers b = {0};
    void *code, *regs;
    size_t n_code, n_regs;
    char error[RSM_ERROR_LEN] = "";
    if (get_array(d, "code", "i", 4, 1, 0, &b, &code, &n_code) < 0 ||
        get_array(d, "regs", "f", 4, 1, 1, &b, &regs, &n_regs) < 0) {
        buffers_release(&b);
        return NULL;
    }
    const rsm_status st = rsm_program_fold(code, n_code, regs, n_regs, error);
    buffers_release(&b);
    if (st != RSM_OK) return raise_status(st, error);
    Py_RETURN_NONE;
}

/* ((name, signature, (enum names...)), ...) of the program's opcodes, in opcode order. */
static PyObject *program_ops(void)
{
    PyObject *ops = PyTuple_New(RSM_OP_COUNT);
    if (!ops) return NULL;
    for (int i = 0; i < RSM_OP_COUNT; i++) {
        const rsm_program_op_info *info = &rsm_program_ops[i];
        const int n = rsm_program_enum_count(info->enums);
        PyObject *names = PyTuple_New(n);
        if (!names) goto fail;
        for (int k = 0; k < n; k++) {
            PyObject *name = PyUnicode_FromString(info->enums[k]);
            if (!name) { Py_DECREF(names); goto fail; }
            PyTuple_SET_ITEM(names, k, name);
        }
        PyObject *row = Py_BuildValue("(ssN)", info->name, info->signature, names);
        if (!row) goto fail;
        PyTuple_SET_ITEM(ops, i, row);
    }
    return ops;
fail:
    Py_DECREF(ops);
    return NULL;
}

static PyMethodDef methods[] = {
    {"program_fold", py_program_fold, METH_VARARGS,
     "program_fold({'code': int32 array, 'regs': float32 array}): runs material-program code "
     "that reads no texture or vertex input over regs, in place (csrc/rsm_program.h)."},
    {"available_memory", py_available_memory, METH_NOARGS,
     "available_memory() -> bytes this process can still allocate (MemAvailable and its memory "
     "cgroups' room, less a margin); 0 when unknown."},
    {"render", py_render, METH_VARARGS,
     "render(scene, settings, planes, progress) -> {'stats': dict, 'plan': list}\n"
     "Renders into the float32 arrays of `planes` (see rsm_render/core.py for the layout)."},
    {"check_size", py_check_size, METH_VARARGS,
     "check_size(width, height, settings): raise MemoryError if the render would not fit."},
    {"sky_map", py_sky_map, METH_VARARGS,
     "sky_map(params, out, width, height, threads) -> {'sun_direction', 'sun_irradiance'}\n"
     "Fills out (float32, height x width x 3) with the Nishita sky (csrc/rsm.h, rsm_sky_map)."},
    {"sky_preetham_map", py_sky_preetham_map, METH_VARARGS,
     "sky_preetham_map(sun_direction, turbidity, out, width, height, threads)\n"
     "Fills out (float32, height x width x 3) with the Preetham sky (rsm_sky_preetham_map)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_core",
                                    "The rsm-render C core (see csrc/rsm.h).", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__core(void)
{
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    Cancelled = PyErr_NewException("rsm_render._core.Cancelled", NULL, NULL);
    if (!Cancelled || PyModule_AddObject(m, "Cancelled", Cancelled) < 0) goto fail;
    Py_INCREF(Cancelled);
    PyObject *cols = Py_BuildValue("("
#define RSM_X_FMT(name) "s"
                                   RSM_LIGHT_COLUMNS(RSM_X_FMT)
#undef RSM_X_FMT
                                   ")"
#define RSM_X_STR(name) , #name
                                   RSM_LIGHT_COLUMNS(RSM_X_STR)
#undef RSM_X_STR
    );
    if (!cols || PyModule_AddObject(m, "LIGHT_COLUMNS", cols) < 0) goto fail;
    rsm_settings s;
    rsm_settings_default(&s);
    PyObject *defaults = PyDict_New();
    if (!defaults) goto fail;
#define RSM_X_DEF(type, name, def)                                                            \
    if (put(defaults, #name, (type)1 / 2 == 0 ? PyLong_FromLong((long)s.name)                 \
                                              : PyFloat_FromDouble((double)s.name)) < 0)     \
        goto fail;
    RSM_SETTINGS(RSM_X_DEF)
#undef RSM_X_DEF
    if (PyModule_AddObject(m, "DEFAULT_SETTINGS", defaults) < 0) goto fail;
    if (PyModule_AddIntConstant(m, "LIGHT_STRIDE", RSM_LIGHT_STRIDE) < 0) goto fail;
    if (PyModule_AddIntConstant(m, "TEXTURE_STRIDE", RSM_TEXTURE_STRIDE) < 0) goto fail;
    if (PyModule_AddIntConstant(m, "BSDF_STRIDE", RSM_BSDF_STRIDE) < 0) goto fail;
    PyObject *ops = program_ops();
    if (!ops || PyModule_AddObject(m, "PROGRAM_OPS", ops) < 0) goto fail;
    if (PyModule_AddIntConstant(m, "PROGRAM_HEADER", RSM_PROGRAM_HEADER) < 0 ||
        PyModule_AddIntConstant(m, "PROGRAM_TABLE", RSM_PROGRAM_TABLE) < 0 ||
        PyModule_AddIntConstant(m, "PROGRAM_MAX_REGS", RSM_PROGRAM_MAX_REGS) < 0) goto fail;
    if (PyModule_AddIntConstant(m, "DETAIL_STRIDE", RSM_DETAIL_STRIDE) < 0) goto fail;
    return m;
fail:
    Py_DECREF(m);
    return NULL;
}
