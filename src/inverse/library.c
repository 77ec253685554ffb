/* The layout library of the edges search (veinmorph/inverse_library.h): a folder of design
 * files as corners of the box, and their full-path objectives against a target. */
#include <dirent.h>
#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#include "model/clock.h"
#include "veinmorph/inverse_library.h"
#include "veinmorph/scene.h"

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* The names of the `*.ini` files of dir, sorted (owned: free each, then the array). */
static vm_status list_designs(const char *dir, char ***names, int *n, vm_error *err)
{
    *names = NULL;
    *n = 0;
    DIR *d = opendir(dir);
    if (!d)
        return vm_error_set(err, VM_ERR_IO, "library %s: cannot read the folder", dir);
    int cap = 0;
    vm_status st = VM_OK;
    for (struct dirent *e; (e = readdir(d));) {
        const size_t len = strlen(e->d_name);
        if (len <= 4 || strcmp(e->d_name + len - 4, ".ini") || e->d_name[0] == '.')
            continue;
        if (*n == cap) {
            cap = cap ? 2 * cap : 16;
            char **grown = realloc(*names, sizeof(char *) * (size_t)cap);
            if (!grown) {
                st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
                break;
            }
            *names = grown;
        }
        if (!((*names)[*n] = strdup(e->d_name))) {
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
            break;
        }
        (*n)++;
    }
    closedir(d);
    if (*n > 1)
        qsort(*names, (size_t)*n, sizeof(char *), cmp_str);
    return st;
}

void vm_layout_library_destroy(vm_layout_library *lib)
{
    if (!lib)
        return;
    free(lib->name);
    free(lib->x);
    free(lib);
}

vm_status vm_layout_library_load(const vm_mesh *mesh, const vm_space *space, const char *dir,
                                 vm_layout_library **out, vm_error *err)
{
    *out = NULL;
    if (vm_space_get_params(space)->kind != VM_SPACE_EDGES)
        return vm_error_set(err, VM_ERR_INVALID,
                            "library: needs space = edges (its layouts are corners of the "
                            "edges space's box)");
    const int E = mesh->n_edges;
    char **files = NULL;
    int n_files = 0;
    vm_status st = list_designs(dir, &files, &n_files, err);
    vm_layout_library *lib = calloc(1, sizeof *lib);
    if (st == VM_OK && !lib)
        st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    if (st == VM_OK) {
        lib->n_edges = E;
        lib->name = calloc((size_t)n_files + 1, sizeof *lib->name);
        lib->x = calloc(((size_t)n_files + 1) * (size_t)E, sizeof(double));
        if (!lib->name || !lib->x)
            st = vm_error_set(err, VM_ERR_NOMEM, "out of memory");
    }
    if (st == VM_OK) {
        snprintf(lib->name[0], sizeof lib->name[0], "uniform");
        lib->n = 1;
    }
    for (int k = 0; st == VM_OK && k < n_files; k++) {
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", dir, files[k]);
        vm_scene *sc = NULL;
        vm_design *d = NULL;
        if ((st = vm_scene_load(path, NULL, 0, &sc, err)) != VM_OK) {
            vm_error_prefix(err, "library %s: %s: ", dir, files[k]);
            break;
        }
        vm_error ignored;
        if (vm_design_build(mesh, &sc->design, &d, &ignored) != VM_OK) {
            lib->n_unfit++; /* e.g. rows beyond a smaller mesh's half_rows */
            vm_scene_destroy(sc);
            continue;
        }
        int n_major = 0;
        for (int e = 0; e < E; e++)
            n_major += d->major[e] != 0;
        if (n_major == 0 || n_major == E) {
            lib->n_skipped++;
        } else {
            double *x = lib->x + (size_t)lib->n * (size_t)E;
            for (int e = 0; e < E; e++) {
                double lo, hi;
                vm_space_param_bounds(space, e, &lo, &hi);
                x[e] = d->major[e] ? hi : lo;
            }
            snprintf(lib->name[lib->n], sizeof lib->name[0], "%.*s",
                     (int)(strlen(files[k]) - 4), files[k]);
            lib->n++;
        }
        vm_design_destroy(d);
        vm_scene_destroy(sc);
    }
    if (st == VM_OK && lib->n < 2)
        st = vm_error_set(err, VM_ERR_INVALID,
                          "library %s: no design file with major edges in the folder (%d "
                          "*.ini file%s read)",
                          dir, n_files, n_files == 1 ? "" : "s");
    for (int k = 0; k < n_files; k++)
        free(files[k]);
    free(files);
    if (st != VM_OK) {
        vm_layout_library_destroy(lib);
        return st;
    }
    *out = lib;
    return VM_OK;
}

vm_status vm_layout_library_run(const vm_layout_library *lib, const vm_mesh *mesh,
                                const vm_space *space, const vm_target *target,
                                const vm_forward_model *model, int n_threads,
                                volatile sig_atomic_t *stop, vm_eval_result *res, double *K,
                                double *w, vm_error *err)
{
    int stopped = 0;
    const size_t NT = (size_t)target->n_nodes * (size_t)target->n_times;
    vm_status st = VM_OK;
    const int T = n_threads < 1 ? 1 : n_threads < lib->n ? n_threads : lib->n;
#pragma omp parallel num_threads(T)
    {
        void *work = NULL;
        vm_space_work *sw = NULL;
        vm_error e;
        double *Kt = malloc(sizeof(double) * NT), *wt = malloc(sizeof(double) * NT);
        vm_status ts = Kt && wt ? VM_OK : vm_error_set(&e, VM_ERR_NOMEM, "out of memory");
        if (ts == VM_OK)
            ts = vm_space_work_create(space, &sw, &e);
        if (ts == VM_OK)
            ts = model->create(model->config, mesh, target, &work, &e);
#pragma omp for schedule(dynamic, 1)
        for (int i = 0; i < lib->n; i++) {
            if (ts != VM_OK)
                continue;
            vm_eval_result *r = &res[i];
            memset(r, 0, sizeof *r);
            if (stop && *stop) {
                r->objective = NAN; /* not run */
                r->grad_norm = NAN;
                r->self_intersections = -1;
#pragma omp atomic write
                stopped = 1;
                continue;
            }
            r->objective = INFINITY;
            r->grad_norm = NAN;
            r->self_intersections = -1;
            const double t0 = vm_clock_seconds();
            vm_design *d = NULL;
            if ((ts = vm_space_design(space, sw, lib->x + (size_t)i * (size_t)lib->n_edges, &d,
                                      &e)) != VM_OK)
                continue;
            if (model->reset)
                model->reset(work);
            vm_forward_out fo = {.K = Kt, .w = wt, .self_intersections = -1};
            const vm_status fs = model->eval(work, d, &fo, &e);
            if (fs >= 0) {
                vm_objective_from_fields(target, Kt, wt, r);
                r->converged = fo.converged;
                r->verified = fo.verified;
                r->self_intersections = fo.self_intersections;
            }
            r->cost = d->cost;
            r->n_major = d->n_major;
            r->wall = vm_clock_seconds() - t0;
            vm_design_destroy(d);
            for (size_t v = 0; v < NT; v++) {
                if (K)
                    K[(size_t)i * NT + v] = fs >= 0 ? Kt[v] : NAN;
                if (w)
                    w[(size_t)i * NT + v] = fs >= 0 ? wt[v] : NAN;
            }
        }
        if (ts != VM_OK)
#pragma omp critical(vm_library_err)
        {
            if (st == VM_OK) {
                st = ts;
                *err = e;
            }
        }
        if (work)
            model->destroy(work);
        vm_space_work_destroy(sw);
        free(Kt);
        free(wt);
    }
    return st == VM_OK && stopped ? VM_WARN_STOPPED : st;
}

int vm_layout_library_best(const vm_eval_result *res, int n)
{
    int best = -1;
    for (int i = 0; i < n; i++)
        if (isfinite(res[i].objective) && (best < 0 || res[i].objective < res[best].objective))
            best = i;
    return best;
}
