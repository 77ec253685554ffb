/* Scene files: the defaults of docs/model.md, every key through --set, every error path
 * with the file, line and key in its message, design files and their relative paths, precedence of scene
 * over design file over defaults, and every file under designs/ and experiments/.
 * VM_SOURCE_DIR (set by meson) points at the source tree. */
#include "veinmorph/design.h"
#include "veinmorph/mesh.h"
#include "veinmorph/scene.h"
#include "vmtest.h"

#include <dirent.h>
#include <sys/stat.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[256];

/* Writes `text` to tmpdir/name and returns the full path (static buffer rotation). */
static const char *put(const char *name, const char *text)
{
    static char paths[8][512];
    static int next;
    char *p = paths[next++ % 8];
    snprintf(p, 512, "%s/%s", tmpdir, name);
    FILE *f = fopen(p, "w");
    if (!f) {
        fprintf(stderr, "cannot write %s\n", p);
        exit(2);
    }
    fputs(text, f);
    fclose(f);
    return p;
}

static int contains(const char *hay, const char *needle)
{
    return strstr(hay, needle) != NULL;
}

/* Loads `text` as scene file `name` with overrides and checks the status and that the
 * message contains each of the NULL-terminated needles. */
static void expect_fail_v(const char *name, const char *text, const char *const *set, int n_set,
                          vm_status want, const char *const *needles, int line)
{
    vm_scene *s = (vm_scene *)1;
    vm_error err;
    vm_error_clear(&err);
    const char *path = text ? put(name, text) : name;
    const vm_status st = vm_scene_load(path, set, n_set, &s, &err);
    CHECK(st == want, "test at line %d: status %d (%s), want %d; message: %s", line, st,
          vm_strerror(st), want, err.message);
    CHECK(s == NULL, "test at line %d: *out not NULL on failure", line);
    CHECK(err.status == st, "test at line %d: err.status %d != %d", line, err.status, st);
    CHECK(strchr(err.message, '\n') == NULL, "test at line %d: message is not one line", line);
    for (int j = 0; needles[j]; j++)
        CHECK(contains(err.message, needles[j]), "test at line %d: message '%s' lacks '%s'", line,
              err.message, needles[j]);
    if (st == VM_OK)
        vm_scene_destroy(s);
}

#define EXPECT_FAIL(name, text, want, ...)                                                  \
    do {                                                                                    \
        const char *const nd_[] = {__VA_ARGS__, NULL};                                      \
        expect_fail_v(name, text, NULL, 0, want, nd_, __LINE__);                            \
    } while (0)
#define EXPECT_FAIL_SET(name, text, set1, want, ...)                                        \
    do {                                                                                    \
        const char *const nd_[] = {__VA_ARGS__, NULL};                                      \
        const char *const st_[] = {set1};                                                   \
        expect_fail_v(name, text, st_, 1, want, nd_, __LINE__);                             \
    } while (0)

static vm_scene *load_ok(const char *path, const char *const *set, int n, int line)
{
    vm_scene *s = NULL;
    vm_error err;
    vm_error_clear(&err);
    const vm_status st = vm_scene_load(path, set, n, &s, &err);
    CHECK(st == VM_OK && s, "load at line %d failed: %s", line, err.message);
    return st == VM_OK ? s : NULL;
}

static const char *param(const vm_scene *s, const char *section, const char *key, int *given,
                         const char **origin)
{
    for (int j = 0; j < vm_scene_n_params(s); j++) {
        vm_scene_param p;
        if (vm_scene_param_get(s, j, &p) == VM_OK && strcmp(p.section, section) == 0 &&
            strcmp(p.key, key) == 0) {
            if (given)
                *given = p.given;
            if (origin)
                *origin = p.origin;
            return p.value;
        }
    }
    return NULL;
}

static void test_defaults(void)
{
    vm_scene *s = NULL;
    vm_error err;
    CHECK(vm_scene_default(&s, &err) == VM_OK, "%s", err.message);
    if (!s)
        return;
    CHECK(s->path == NULL, "default scene has a path");
    CHECK(s->mesh.midline == 37 && s->mesh.half_rows == 16, "mesh %d %d", s->mesh.midline,
          s->mesh.half_rows);
    CHECK(s->design.family == VM_FAMILY_UNIFORM, "family %d", s->design.family);
    CHECK(s->design.R0 == 0.2 && s->design.R == 0.2 && s->design.ratio == 1000.0,
          "R0 %g R %g ratio %g", s->design.R0, s->design.R, s->design.ratio);
    CHECK(s->design.spine == 1 && s->design.n_rows == 0 && s->design.n_major_edges == 0 &&
              !s->design.major_edges && !s->design.edge_resistance,
          "design lists not empty");
    CHECK(s->design_file == NULL && s->resistance_file == NULL, "design files set");
    CHECK(s->flow.params.C == 2 && s->flow.params.Rc == 1 && s->flow.params.Rp == 0.001 && s->flow.params.Pp == 1,
          "C %g Rc %g Rp %g Pp %g", s->flow.params.C, s->flow.params.Rc, s->flow.params.Rp, s->flow.params.Pp);
    /* "auto", the default name, is the flow library's default integrator. */
    CHECK(strcmp(vm_scene_integrator_names()[0], "auto") == 0 &&
              s->flow.params.integrator == vm_flow_params_default().integrator &&
              strcmp(param(s, "flow", "integrator", NULL, NULL), "auto") == 0,
          "integrator %d", (int)s->flow.params.integrator);
    CHECK(s->flow.params.dt == 0.01 && s->flow.t_end == 100 && s->flow.params.output_every == 1,
          "dt %g t_end %g every %g", s->flow.params.dt, s->flow.t_end, s->flow.params.output_every);
    CHECK(s->flow.n_outputs == 101, "n_outputs %d", s->flow.n_outputs);
    CHECK(s->flow.params.initial == VM_INITIAL_EMPTY, "initial %d", (int)s->flow.params.initial);
    const vm_scene_mechanics *m = &s->mechanics;
    const vm_shape_params *mp = &m->params;
    CHECK(m->enabled == 1 && mp->eps == 1 && mp->kappa == 0.093636 && mp->rho0 == 1 && mp->m == 1,
          "mechanics %d %g %g %g %g", m->enabled, mp->eps, mp->kappa, mp->rho0, mp->m);
    CHECK_NEAR(mp->kappa, 0.306 * 0.306, 1e-15);
    CHECK(mp->minimizer == VM_MIN_NEWTON && mp->gtol == 1e-8 && mp->max_iter == 200 &&
              mp->seed == 1 && mp->perturbation == 1e-3,
          "minimizer %d gtol %g max_iter %d seed %llu perturbation %g", (int)mp->minimizer, mp->gtol,
          mp->max_iter, mp->seed, mp->perturbation);
    /* The fields no key sets are the shape library's defaults. */
    const vm_shape_params lib = vm_shape_params_default();
    CHECK(mp->max_eval == lib.max_eval && mp->factor == lib.factor && mp->pre_gtol == lib.pre_gtol &&
              mp->reuse_factor == lib.reuse_factor && mp->extrapolate == lib.extrapolate,
          "unset shape fields differ from vm_shape_params_default");
    CHECK(!m->fluid_field_file && !m->fluid_field_dataset && strcmp(m->on_failure, "continue") == 0,
          "fluid field or on_failure");
    CHECK(s->analysis.curvature && s->analysis.regression && s->analysis.tau_fit &&
              s->analysis.regression_t_min == 1 && s->analysis.regression_t_max == 50,
          "analysis");
    CHECK(s->output.file == NULL && s->output.store == VM_STORE_ALL, "output store %u",
          s->output.store);
    /* Every parameter is listed, none given, with its default text. */
    int n_given = 0;
    for (int j = 0; j < vm_scene_n_params(s); j++) {
        vm_scene_param p;
        CHECK(vm_scene_param_get(s, j, &p) == VM_OK, "param %d", j);
        n_given += p.given;
        CHECK(strcmp(p.origin, "default") == 0, "%s.%s origin %s", p.section, p.key, p.origin);
    }
    CHECK(n_given == 0, "%d params given in the default scene", n_given);
    vm_scene_param p;
    CHECK(vm_scene_param_get(s, vm_scene_n_params(s), &p) == VM_ERR_INVALID, "index past end");
    CHECK(strcmp(param(s, "mesh", "midline", NULL, NULL), "37") == 0, "midline text");
    CHECK(strcmp(param(s, "flow", "Rp", NULL, NULL), "0.001") == 0, "Rp text");
    CHECK(strcmp(param(s, "design", "R", NULL, NULL), "0.2") == 0, "R defaults to R0's text");
    CHECK(strcmp(param(s, "design", "file", NULL, NULL), "") == 0, "unset file is ''");
    vm_scene_destroy(s);
    vm_scene_destroy(NULL);
}

/* A non-default value for every key, with the context its family needs. */
static void test_every_key_by_set(void)
{
    char design[512], csv[512], h5[512], res[512];
    snprintf(design, sizeof design, "%s", put("set_design.ini", "[design]\nfamily = leaf\nspacing = 3\n"));
    snprintf(csv, sizeof csv, "%s", put("field.csv", "0.5\n"));
    snprintf(h5, sizeof h5, "%s", put("field.h5", "not really hdf5; only existence is checked\n"));
    /* midline 3, half_rows 1 has 12 edges. */
    snprintf(res, sizeof res, "%s", put("res.csv", "1,2,3,4\n5 6 7 8\n# comment\n9\n10\n11\n12\n"));
    char a_design[600], a_csv[600], a_h5[600], a_res[600];
    snprintf(a_design, sizeof a_design, "design.file=%s", design);
    snprintf(a_csv, sizeof a_csv, "mechanics.fluid_field=%s", csv);
    snprintf(a_h5, sizeof a_h5, "mechanics.fluid_field=%s:/flow/relative_fluid", h5);
    snprintf(a_res, sizeof a_res, "design.resistance_file=%s", res);
    static const char *const fork[] = {"design.family=fork"};
    static const char *const leaf[] = {"design.family=leaf"};
    static const char *const expl[] = {"design.family=explicit", "mesh.midline=3", "mesh.half_rows=1"};
    const struct {
        const char *key; /* section.key */
        const char *set; /* the override; NULL: section.key=value */
        const char *value;
        const char *const *ctx;
        int n_ctx;
    } cases[] = {
        {"mesh.midline", NULL, "20", NULL, 0},
        {"mesh.half_rows", NULL, "5", NULL, 0},
        {"design.file", a_design, design, NULL, 0},
        {"design.family", "design.family=fork", "fork", NULL, 0},
        {"design.R0", NULL, "0.4", NULL, 0},
        {"design.ratio", NULL, "50", NULL, 0},
        {"design.R", NULL, "0.05", NULL, 0},
        {"design.spine", NULL, "false", fork, 1},
        {"design.rows", NULL, "0 8 16", fork, 1},
        {"design.spacing", NULL, "6", leaf, 1},
        {"design.major", "design.major=0,0-0,1 0,1-1,0", "0,0-0,1 0,1-1,0", expl, 3},
        {"design.resistance_file", a_res, res, expl, 3},
        {"flow.C", NULL, "3", NULL, 0},
        {"flow.Rc", NULL, "0.5", NULL, 0},
        {"flow.Rp", NULL, "0.2", NULL, 0},
        {"flow.Pp", NULL, "2", NULL, 0},
        {"flow.integrator", NULL, "crank_nicolson", NULL, 0},
        {"flow.dt", NULL, "0.005", NULL, 0},
        {"flow.initial", NULL, "zero_pressure", NULL, 0},
        {"flow.t_end", NULL, "500", NULL, 0},
        {"flow.output_every", NULL, "2", NULL, 0},
        {"mechanics.enabled", NULL, "false", NULL, 0},
        {"mechanics.eps", NULL, "2", NULL, 0},
        {"mechanics.kappa", NULL, "0.5", NULL, 0},
        {"mechanics.rho0", NULL, "1.5", NULL, 0},
        {"mechanics.m", NULL, "-0.5", NULL, 0},
        {"mechanics.minimizer", NULL, "lbfgs", NULL, 0},
        {"mechanics.gtol", NULL, "1e-6", NULL, 0},
        {"mechanics.max_iter", NULL, "50", NULL, 0},
        {"mechanics.seed", NULL, "42", NULL, 0},
        {"mechanics.perturbation", NULL, "0.01", NULL, 0},
        {"mechanics.escape", NULL, "false", NULL, 0},
        {"mechanics.fluid_field", a_csv, csv, NULL, 0},
        {"mechanics.on_failure", NULL, "stop", NULL, 0},
        {"mechanics.contact", NULL, "barrier", NULL, 0},
        {"mechanics.contact_gap", NULL, "0.5", NULL, 0},
        {"analysis.curvature", NULL, "no", NULL, 0},
        {"analysis.regression", NULL, "off", NULL, 0},
        {"analysis.regression_t_min", NULL, "2", NULL, 0},
        {"analysis.regression_t_max", NULL, "40", NULL, 0},
        {"analysis.tau_fit", NULL, "0", NULL, 0},
        {"output.file", "output.file=/tmp/x.h5", "/tmp/x.h5", NULL, 0},
        {"output.store", NULL, "pressure positions", NULL, 0},
    };
    const int n_cases = (int)(sizeof cases / sizeof cases[0]);
    vm_scene *d = NULL;
    vm_scene_default(&d, NULL);
    /* The table covers the registry exactly. */
    CHECK(d && vm_scene_n_params(d) == n_cases, "registry has %d keys, table %d",
          d ? vm_scene_n_params(d) : -1, n_cases);
    for (int j = 0; d && j < vm_scene_n_params(d); j++) {
        vm_scene_param p;
        vm_scene_param_get(d, j, &p);
        char name[128];
        snprintf(name, sizeof name, "%s.%s", p.section, p.key);
        int found = -1;
        for (int c = 0; c < n_cases; c++)
            if (strcmp(cases[c].key, name) == 0)
                found = c;
        CHECK(found >= 0, "key %s has no --set case", name);
        CHECK(found < 0 || strcmp(p.value, cases[found].value) != 0, "%s: case value equals the default",
              name);
    }
    vm_scene_destroy(d);

    for (int c = 0; c < n_cases; c++) {
        char set[700];
        const char *args[6];
        int n = 0;
        for (int j = 0; j < cases[c].n_ctx; j++)
            args[n++] = cases[c].ctx[j];
        if (cases[c].set)
            snprintf(set, sizeof set, "%s", cases[c].set);
        else
            snprintf(set, sizeof set, "%s=%s", cases[c].key, cases[c].value);
        args[n++] = set;
        vm_scene *s = load_ok(NULL, args, n, __LINE__);
        if (!s)
            continue;
        char section[32];
        const char *dot = strchr(cases[c].key, '.');
        snprintf(section, sizeof section, "%.*s", (int)(dot - cases[c].key), cases[c].key);
        int g = 0;
        const char *origin = "";
        const char *v = param(s, section, dot + 1, &g, &origin);
        CHECK(v && strcmp(v, cases[c].value) == 0, "%s: param value '%s', want '%s'", cases[c].key,
              v ? v : "(none)", cases[c].value);
        CHECK(g == 1 && strcmp(origin, "--set") == 0, "%s: given %d origin %s", cases[c].key, g, origin);
        vm_scene_destroy(s);
    }

    /* The struct fields, all at once where the families allow. */
    const char *const all[] = {
        "mesh.midline=20", "mesh.half_rows=5", "design.family=fork", "design.R0=0.4",
        "design.ratio=50", "design.spine=no", "design.rows=0 2,4", "flow.C=3", "flow.Rc=0.5",
        "flow.Rp=0.2", "flow.Pp=2", "flow.integrator=bdf2", "flow.dt=0.005",
        "flow.initial=zero_pressure", "flow.t_end=500", "flow.output_every=2.5",
        "mechanics.enabled=yes", "mechanics.eps=2", "mechanics.kappa=0.5", "mechanics.rho0=1.5",
        "mechanics.m=-0.5", "mechanics.minimizer=lbfgs", "mechanics.gtol=1e-6",
        "mechanics.max_iter=50", "mechanics.seed=42", "mechanics.perturbation=0.01", a_h5,
        "mechanics.on_failure=stop", "mechanics.contact_gap=0.7", "analysis.curvature=no",
        "analysis.regression=off",
        "analysis.regression_t_min=2", "analysis.regression_t_max=40", "analysis.tau_fit=0",
        "output.file=out.h5", "output.store=pressure, gaussian_curvature",
    };
    vm_scene *s = load_ok(NULL, all, (int)(sizeof all / sizeof all[0]), __LINE__);
    if (s) {
        CHECK(s->mesh.midline == 20 && s->mesh.half_rows == 5, "mesh");
        CHECK(s->design.family == VM_FAMILY_FORK && s->design.R0 == 0.4 && s->design.ratio == 50 &&
                  s->design.spine == 0 && s->design.n_rows == 3 && s->design.rows[0] == 0 &&
                  s->design.rows[1] == 2 && s->design.rows[2] == 4,
              "design");
        CHECK(s->flow.params.C == 3 && s->flow.params.Rc == 0.5 && s->flow.params.Rp == 0.2 && s->flow.params.Pp == 2 &&
                  s->flow.params.integrator == VM_INTEGRATOR_BDF2 && s->flow.params.dt == 0.005 &&
                  s->flow.params.initial == VM_INITIAL_ZERO_PRESSURE && s->flow.t_end == 500 &&
                  s->flow.params.output_every == 2.5 && s->flow.n_outputs == 201,
              "flow (n_outputs %d)", s->flow.n_outputs);
        const vm_scene_mechanics *m = &s->mechanics;
        const vm_shape_params *mp = &m->params;
        CHECK(m->enabled && mp->eps == 2 && mp->kappa == 0.5 && mp->rho0 == 1.5 && mp->m == -0.5 &&
                  mp->minimizer == VM_MIN_LBFGS && mp->gtol == 1e-6 && mp->max_iter == 50 &&
                  mp->seed == 42 && mp->perturbation == 0.01 && strcmp(m->on_failure, "stop") == 0 &&
                  mp->contact == VM_CONTACT_NONE && mp->contact_gap == 0.7,
              "mechanics");
        CHECK(m->fluid_field_file && strcmp(m->fluid_field_file, h5) == 0 && m->fluid_field_dataset &&
                  strcmp(m->fluid_field_dataset, "/flow/relative_fluid") == 0,
              "fluid field %s : %s", m->fluid_field_file ? m->fluid_field_file : "(null)",
              m->fluid_field_dataset ? m->fluid_field_dataset : "(null)");
        CHECK(!s->analysis.curvature && !s->analysis.regression && !s->analysis.tau_fit &&
                  s->analysis.regression_t_min == 2 && s->analysis.regression_t_max == 40,
              "analysis");
        CHECK(s->output.file && strcmp(s->output.file, "out.h5") == 0 &&
                  s->output.store == (VM_STORE_PRESSURE | VM_STORE_GAUSSIAN_CURVATURE),
              "output %s %u", s->output.file ? s->output.file : "(null)", s->output.store);
        vm_scene_destroy(s);
    }

    /* The contact gap defaults to the thickness 2 sqrt(2 kappa / eps) of the scene's moduli. */
    s = load_ok(NULL, (const char *const[]){"mechanics.eps=2", "mechanics.kappa=0.5"}, 2,
                __LINE__);
    if (s) {
        CHECK(s->mechanics.params.contact == VM_CONTACT_NONE &&
                  fabs(s->mechanics.params.contact_gap - 2 * sqrt(0.5)) < 1e-15,
              "default gap %.17g", s->mechanics.params.contact_gap);
        vm_scene_destroy(s);
    }

    /* The explicit resistance file: one value per edge, in order, and the edge count agrees
     * with the mesh module's. */
    s = load_ok(NULL, (const char *const[]){expl[0], expl[1], expl[2], a_res}, 4, __LINE__);
    if (s) {
        vm_mesh *mesh = NULL;
        vm_mesh_create(3, 1, &mesh, NULL);
        CHECK(mesh && mesh->n_edges == 12, "mesh(3,1) has %d edges", mesh ? mesh->n_edges : -1);
        CHECK(s->design.edge_resistance && s->design.edge_resistance[0] == 1 &&
                  s->design.edge_resistance[11] == 12,
              "resistances");
        vm_design *des = NULL;
        vm_error err;
        CHECK(vm_design_build(mesh, &s->design, &des, &err) == VM_OK, "build: %s", err.message);
        CHECK(des && des->resistance[5] == 6, "resistance[5] %g", des ? des->resistance[5] : -1);
        vm_design_destroy(des);
        vm_mesh_destroy(mesh);
        vm_scene_destroy(s);
    }
    /* Explicit major edges reach vm_design_build as lattice edges. */
    s = load_ok(NULL, (const char *const[]){expl[0], "design.major=0,0-0,1 0,1--1,1 0,1-0,2"}, 2,
                __LINE__);
    if (s) {
        CHECK(s->design.n_major_edges == 3 && s->design.major_edges[1].k0 == 0 &&
                  s->design.major_edges[1].i0 == 1 && s->design.major_edges[1].k1 == -1 &&
                  s->design.major_edges[1].i1 == 1,
              "major edges");
        vm_scene_destroy(s);
    }
    /* A repeated --set: the last wins. */
    s = load_ok(NULL, (const char *const[]){"flow.C=3", "flow.C = 4 "}, 2, __LINE__);
    CHECK(s && s->flow.params.C == 4, "last --set wins: C %g", s ? s->flow.params.C : -1);
    vm_scene_destroy(s);
}

static void test_errors(void)
{
    const vm_status P = VM_ERR_PARSE, I = VM_ERR_INVALID, O = VM_ERR_IO;
    /* Syntax. */
    EXPECT_FAIL("malformed.ini", "[flow]\nC = 2\nRc 1\n", P, "malformed.ini:3:", "Rc 1");
    EXPECT_FAIL("header.ini", "; a comment\n[flow\nC = 2\n", P, "header.ini:2:", "[flow");
    EXPECT_FAIL("nosection.ini", "C = 2\n", P, "nosection.ini:1:", "C = 2", "outside any section");
    EXPECT_FAIL("section.ini", "[mesh]\nmidline = 5\n[flwo]\ndt = 0.1\n", P, "section.ini:4:",
                "[flwo] dt", "unknown section", "allowed: mesh, design, flow");
    EXPECT_FAIL("key.ini", "[flow]\n\nc = 2\n", P, "key.ini:3:", "[flow] c = 2", "unknown key",
                "did you mean 'C'");
    EXPECT_FAIL("dup.ini", "[flow]\nC = 2\nRc = 1\n; again\nC = 3\n", P, "dup.ini:5:", "[flow] C = 3",
                "first on line 2");
    /* Same key in a second [flow] header is still a duplicate. */
    EXPECT_FAIL("dup2.ini", "[flow]\nC = 2\n[mesh]\nmidline = 9\n[flow]\nC = 2\n", P, "dup2.ini:6:",
                "first on line 2");
    EXPECT_FAIL("indent.ini", "[flow]\nRc = 1\n  C = 2\n", P, "indent.ini:3:", "[flow] Rc",
                "leading white space");
    char longline[400];
    snprintf(longline, sizeof longline, "[design]\nfamily = fork\nrows = 0%0230d\n", 0);
    EXPECT_FAIL("long.ini", longline, P, "long.ini:3:", "longer than 198");
    /* Numbers. */
    EXPECT_FAIL("nan.ini", "[flow]\nC = nan\n", I, "nan.ini:2:", "[flow] C = nan", "not a finite",
                "allowed: real > 0");
    EXPECT_FAIL("inf.ini", "[flow]\nRc = -inf\n", I, "inf.ini:2:", "[flow] Rc = -inf", "not a finite");
    EXPECT_FAIL("big.ini", "[flow]\n\ndt = 1e400\n", I, "big.ini:3:", "[flow] dt = 1e400", "range");
    EXPECT_FAIL("tiny.ini", "[flow]\ndt = 1e-400\n", I, "tiny.ini:2:", "range");
    EXPECT_FAIL("empty.ini", "[flow]\nC =\n", I, "empty.ini:2:", "[flow] C", "empty value");
    EXPECT_FAIL("text.ini", "[mechanics]\neps = stiff\n", I, "text.ini:2:", "[mechanics] eps = stiff",
                "not a number");
    EXPECT_FAIL("trail.ini", "[flow]\nC = 2 # two\n", I, "trail.ini:2:", "[flow] C = 2 # two",
                "after the number");
    EXPECT_FAIL("hex.ini", "[flow]\nC = 0x10\n", I, "hex.ini:2:", "hexadecimal");
    EXPECT_FAIL("neg.ini", "[flow]\nC = -2\n", I, "neg.ini:2:", "[flow] C = -2", "must be > 0");
    EXPECT_FAIL("negzero.ini", "[flow]\nRp = -0\n", I, "negzero.ini:2:", "must be > 0");
    EXPECT_FAIL("ratio.ini", "[design]\nratio = 0.5\n", I, "ratio.ini:2:", "must be >= 1");
    EXPECT_FAIL("kappa.ini", "[mechanics]\nkappa = -1e-3\n", I, "kappa.ini:2:", "must be >= 0");
    EXPECT_FAIL("int.ini", "[mesh]\nmidline = 1.5\n", I, "int.ini:2:", "[mesh] midline", "not an integer");
    EXPECT_FAIL("intbig.ini", "[mesh]\nmidline = 99999999999\n", I, "intbig.ini:2:", "range of int");
    EXPECT_FAIL("intmin.ini", "[mesh]\nmidline = 1\n", I, "intmin.ini:2:", "must be >= 2");
    EXPECT_FAIL("bool.ini", "[mechanics]\nenabled = maybe\n", I, "bool.ini:2:", "enabled = maybe",
                "allowed: true, false");
    /* Names. */
    EXPECT_FAIL("integ.ini", "[flow]\nintegrator = rk4\n", I, "integ.ini:2:", "[flow] integrator = rk4",
                "allowed: auto, euler, backward_euler, crank_nicolson, bdf2, exact, chebyshev");
    EXPECT_FAIL("family.ini", "[design]\nfamily = tree\n", I, "family.ini:2:", "family = tree",
                "allowed: uniform, fork, leaf, loop, explicit");
    EXPECT_FAIL("store.ini", "[output]\nstore = pressure shape\n", I, "store.ini:2:", "'shape'");
    EXPECT_FAIL("store2.ini", "[output]\nstore = all pressure\n", I, "store2.ini:2:", "stand alone");
    /* Cross-key rules name the entry that breaks them. */
    EXPECT_FAIL("rows.ini", "[mesh]\nmidline = 10\nhalf_rows = 10\n", I, "rows.ini:3:",
                "[mesh] half_rows = 10", "must be < midline");
    EXPECT_FAIL_SET("rows2.ini", "[mesh]\nhalf_rows = 10\n", "mesh.midline=10", I, "--set mesh.midline=10",
                    "half_rows = 10");
    EXPECT_FAIL("window.ini", "[analysis]\nregression_t_min = 60\n", I, "window.ini:2:", "regression_t_min",
                "regression_t_max = 50");
    EXPECT_FAIL("every.ini", "[flow]\nt_end = 10.5\n", I, "every.ini:2:", "[flow] t_end = 10.5",
                "whole number");
    EXPECT_FAIL("every2.ini", "[flow]\nt_end = 10\noutput_every = 20\n", I, "every2.ini:3:",
                "output_every = 20", "<= t_end");
    EXPECT_FAIL("dt.ini", "[flow]\ndt = 0.003\n", I, "dt.ini:2:", "[flow] dt = 0.003", "whole number");
    EXPECT_FAIL("R.ini", "[design]\nfamily = fork\nR = 0.1\n", I, "R.ini:3:", "[design] R = 0.1",
                "only to family uniform");
    EXPECT_FAIL("spacing.ini", "[design]\nfamily = leaf\n", I, "spacing.ini:2:", "family = leaf",
                "needs spacing");
    EXPECT_FAIL("loop.ini", "[design]\nfamily = loop\nspacing = 4\n", I, "loop.ini:2:", "needs rows");
    EXPECT_FAIL("rowsoff.ini", "[design]\nfamily = fork\nrows = 0 17\n", I, "rowsoff.ini:3:",
                "row 17 is not on the mesh", "half_rows = 16");
    EXPECT_FAIL("rowsdup.ini", "[design]\nfamily = fork\nrows = 0 8 0\n", I, "rowsdup.ini:3:", "twice");
    EXPECT_FAIL("rowsneg.ini", "[design]\nfamily = fork\nrows = 0 -8\n", I, "rowsneg.ini:3:", "-8");
    EXPECT_FAIL("expl.ini", "[design]\nfamily = explicit\n", I, "expl.ini:2:", "exactly one of major");
    /* Explicit edges. */
    EXPECT_FAIL("edge.ini", "[design]\nfamily = explicit\nmajor = 0,0-0,1 0,1-0\n", I, "edge.ini:3:",
                "[design] major", "edge 2 '0,1-0'", "k,i-k,i");
    EXPECT_FAIL("edge2.ini", "[design]\nfamily = explicit\nmajor = 0,0-0,2\n", I, "edge2.ini:3:",
                "edge 1", "not neighbours");
    EXPECT_FAIL("edge3.ini", "[design]\nfamily = explicit\nmajor = 0,0-0,1\n  16,20-16,21\n", I,
                "edge3.ini:3:", "edge 2", "not on the mesh");
    EXPECT_FAIL("edge4.ini", "[design]\nfamily = explicit\nmajor = 0,0-0,1 0,1-0,0\n", I, "edge4.ini:3:",
                "listed twice");
    /* Files. */
    EXPECT_FAIL("/nonexistent/dir/scene.ini", NULL, O, "/nonexistent/dir/scene.ini: cannot open: No such file");
    EXPECT_FAIL("nodesign.ini", "[flow]\nC = 2\n[design]\nfile = nothere.ini\n", O, "nodesign.ini:4:",
                "[design] file = nothere.ini", "cannot open", "nothere.ini: No such file");
    EXPECT_FAIL("nofield.ini", "[mechanics]\nfluid_field = gone.csv\n", O, "nofield.ini:2:", "gone.csv",
                "cannot open");
    EXPECT_FAIL("field.ini", "[mechanics]\nfluid_field = w.h5\n", I, "field.ini:2:", "name the dataset");
    put("w.csv", "0\n");
    EXPECT_FAIL("field3.ini", "[mechanics]\nenabled = false\nfluid_field = w.csv\n", I, "field3.ini:3:",
                "mechanics.enabled = false");
    EXPECT_FAIL("outputs.ini", "[flow]\nt_end = 1e12\noutput_every = 1e-3\ndt = 1e-3\n", I,
                "outputs.ini:3:", "more than");
    EXPECT_FAIL("field2.ini", "[mechanics]\nfluid_field = w.txt\n", I, "field2.ini:2:", "FILE.csv");
    EXPECT_FAIL("nores.ini", "[design]\nfamily = explicit\nresistance_file = r.csv\n", O, "nores.ini:3:",
                "cannot open");
    put("short.csv", "1 2 3\n");
    EXPECT_FAIL("res.ini", "[mesh]\nmidline = 3\nhalf_rows = 1\n[design]\nfamily = explicit\n"
                           "resistance_file = short.csv\n", I, "res.ini:6:", "3 resistances", "12 edges");
    put("badres.csv", "1 2\n3 -4\n");
    EXPECT_FAIL("res2.ini", "[design]\nfamily = explicit\nresistance_file = badres.csv\n", I,
                "badres.csv:2:", "resistance 4", "must be > 0");
    /* Errors inside a design file name the design file and its line. */
    put("bad_design.ini", "[design]\nfamily = fork\nrows = 0 x\n");
    EXPECT_FAIL("uses_bad.ini", "[design]\nfile = bad_design.ini\n", I, "bad_design.ini:3:", "[design] rows",
                "'x' is not an integer");
    put("flow_design.ini", "[design]\nfamily = fork\n[flow]\nC = 1\n");
    EXPECT_FAIL("uses_flow.ini", "[design]\nfile = flow_design.ini\n", P, "flow_design.ini:4:",
                "unknown section [flow]");
    put("nested_design.ini", "[design]\nfile = other.ini\n");
    EXPECT_FAIL("uses_nested.ini", "[design]\nfile = nested_design.ini\n", P, "nested_design.ini:2:",
                "cannot name another design file");
    /* --set. */
    EXPECT_FAIL_SET("ok.ini", "[flow]\nC = 2\n", "flow.dx=1", P, "--set flow.dx=1", "unknown key flow.dx",
                    "allowed: C, Rc");
    EXPECT_FAIL_SET("ok.ini", "[flow]\nC = 2\n", "flw.C=1", P, "--set flw.C=1", "unknown section [flw]");
    EXPECT_FAIL_SET("ok.ini", "[flow]\nC = 2\n", "flow.C", P, "--set flow.C", "SECTION.KEY=VALUE");
    EXPECT_FAIL_SET("ok.ini", "[flow]\nC = 2\n", "flow.C=-1", I, "--set flow.C=-1", "must be > 0");
    EXPECT_FAIL_SET("ok.ini", "[flow]\nC = 2\n", "flow.C=", I, "--set flow.C=", "empty value");
    EXPECT_FAIL_SET("ok.ini", "[flow]\nC = 2\n", "design.file=/no/such.ini", O, "--set design.file=/no/such.ini",
                    "cannot open");
}

static void test_values_accepted(void)
{
    /* -0 is 0 where 0 is allowed; booleans in every spelling; continuation lines; comments;
     * a decimal ratio that is not exact in binary. */
    const char *path = put("good.ini",
                           "; comment\n# comment\n[mechanics]\nkappa = -0\nperturbation = 0 ; none\n"
                           "enabled = off\n[design]\nfamily = fork\nrows = 0 2\n\t4, 6\n   8\n"
                           "spine = yes\n[flow]\nt_end = 0.3\noutput_every = 0.1\ndt = 0.01\n"
                           "[output]\nstore = none\n");
    vm_scene *s = load_ok(path, NULL, 0, __LINE__);
    if (!s)
        return;
    CHECK(s->mechanics.params.kappa == 0 && !signbit(s->mechanics.params.kappa), "kappa %g", s->mechanics.params.kappa);
    CHECK(s->mechanics.params.perturbation == 0 && !s->mechanics.enabled, "perturbation, enabled");
    CHECK(s->design.n_rows == 5 && s->design.rows[4] == 8 && s->design.spine == 1, "rows %d",
          s->design.n_rows);
    CHECK(s->flow.n_outputs == 4, "0.3 / 0.1: n_outputs %d", s->flow.n_outputs);
    CHECK(s->output.store == 0, "store none: %u", s->output.store);
    CHECK(strcmp(s->path, path) == 0, "path");
    int g = 0;
    const char *origin = NULL;
    CHECK(strcmp(param(s, "design", "rows", &g, &origin), "0 2 4, 6 8") == 0 && g &&
              strcmp(origin, "scene") == 0,
          "rows text '%s'", param(s, "design", "rows", NULL, NULL));
    vm_scene_destroy(s);
}

/* CRLF line ends and a UTF-8 byte-order mark; a list continued over many lines past the
 * single-line limit; the resistance count agrees with the mesh module on several sizes. */
static void test_file_forms(void)
{
    const char *p = put("crlf.ini", "\xEF\xBB\xBF[mesh]\r\nmidline = 9\r\nhalf_rows = 2\r\n[design]\r\n"
                                    "family = fork\r\nrows = 0\r\n  2\r\n");
    vm_scene *s = load_ok(p, NULL, 0, __LINE__);
    CHECK(s && s->mesh.midline == 9 && s->design.n_rows == 2 && s->design.rows[1] == 2, "CRLF + BOM");
    vm_scene_destroy(s);

    /* 36 midline edges, 4 per line: 9 lines, about 400 characters in all. */
    char text[2048] = "[design]\nfamily = explicit\nmajor =";
    for (int i = 0; i < 36; i++)
        snprintf(text + strlen(text), sizeof text - strlen(text), "%s%d,%d-%d,%d", i % 4 == 0 ? "\n    " : " ",
                 0, i, 0, i + 1);
    strcat(text, "\n[flow]\nC = 3\n");
    s = load_ok(put("long_list.ini", text), NULL, 0, __LINE__);
    CHECK(s && s->design.n_major_edges == 36 && s->design.major_edges[35].i1 == 36 && s->flow.params.C == 3,
          "continued edge list: %d edges", s ? s->design.n_major_edges : -1);
    if (s) {
        vm_mesh *mesh = NULL;
        vm_design *d = NULL;
        vm_error err;
        vm_mesh_create(37, 16, &mesh, NULL);
        CHECK(mesh && vm_design_build(mesh, &s->design, &d, &err) == VM_OK && d->n_major == 36,
              "midline design: %s", err.message);
        vm_design_destroy(d);
        vm_mesh_destroy(mesh);
    }
    vm_scene_destroy(s);

    const int sizes[][2] = {{37, 16}, {5, 0}, {2, 1}, {10, 7}};
    for (size_t j = 0; j < sizeof sizes / sizeof sizes[0]; j++) {
        vm_mesh *mesh = NULL;
        vm_mesh_create(sizes[j][0], sizes[j][1], &mesh, NULL);
        if (!mesh)
            continue;
        char path[512];
        snprintf(path, sizeof path, "%s/count.csv", tmpdir);
        FILE *f = fopen(path, "w");
        for (int e = 0; f && e < mesh->n_edges; e++)
            fprintf(f, "%g\n", 0.1 + e);
        if (f)
            fclose(f);
        char set[3][600];
        snprintf(set[0], sizeof set[0], "mesh.midline=%d", sizes[j][0]);
        snprintf(set[1], sizeof set[1], "mesh.half_rows=%d", sizes[j][1]);
        snprintf(set[2], sizeof set[2], "design.resistance_file=%s", path);
        const char *const args[] = {"design.family=explicit", set[0], set[1], set[2]};
        s = load_ok(NULL, args, 4, __LINE__);
        CHECK(s && s->design.edge_resistance[mesh->n_edges - 1] == 0.1 + (mesh->n_edges - 1),
              "mesh %d,%d: %d edges", sizes[j][0], sizes[j][1], mesh->n_edges);
        vm_scene_destroy(s);
        vm_mesh_destroy(mesh);
    }
}

static void test_design_files(void)
{
    /* Layout: tmp/designs/d.ini (with its own resistance path), tmp/sub/scene.ini naming
     * ../designs/d.ini; loaded through the scene's path so both resolve relative to files. */
    char dir[512];
    snprintf(dir, sizeof dir, "%s/designs", tmpdir);
    if (access(dir, F_OK) != 0 && mkdir(dir, 0700) != 0)
        CHECK(0, "mkdir %s", dir);
    snprintf(dir, sizeof dir, "%s/sub", tmpdir);
    if (access(dir, F_OK) != 0 && mkdir(dir, 0700) != 0)
        CHECK(0, "mkdir %s", dir);
    put("designs/d.ini", "; a fork\n[design]\nfamily = fork\nrows = 0 8 16\nratio = 500\nR0 = 0.3\n"
                         "spine = false\n");
    const char *scene = put("sub/scene.ini", "[flow]\nC = 2\n[design]\nratio = 100\nfile = ../designs/d.ini\n");
    char want[600];
    snprintf(want, sizeof want, "%s/sub/../designs/d.ini", tmpdir);
    vm_scene *s = load_ok(scene, NULL, 0, __LINE__);
    if (s) {
        CHECK(s->design_file && strcmp(s->design_file, want) == 0, "design_file %s",
              s->design_file ? s->design_file : "(null)");
        CHECK(s->design.family == VM_FAMILY_FORK && s->design.n_rows == 3 && s->design.rows[2] == 16 &&
                  s->design.spine == 0 && s->design.R0 == 0.3,
              "design file keys");
        CHECK(s->design.ratio == 100, "scene's ratio overrides the design file's: %g", s->design.ratio);
        int g = 0;
        const char *origin = NULL;
        param(s, "design", "ratio", &g, &origin);
        CHECK(g && strcmp(origin, "scene") == 0, "ratio origin %s", origin);
        param(s, "design", "R0", &g, &origin);
        CHECK(g && strcmp(origin, "design file") == 0, "R0 origin %s", origin);
        CHECK(strcmp(param(s, "design", "file", NULL, NULL), want) == 0, "file param is resolved");
        vm_scene_destroy(s);
    }
    /* --set beats both. */
    s = load_ok(scene, (const char *const[]){"design.ratio=7", "design.R0=0.1"}, 2, __LINE__);
    CHECK(s && s->design.ratio == 7 && s->design.R0 == 0.1, "--set over scene and design file");
    vm_scene_destroy(s);
    /* A scene's family overriding the design file's leaves keys that no longer apply. */
    const char *s2 = put("sub/scene2.ini", "[design]\nfile = ../designs/d.ini\nfamily = leaf\nspacing = 4\n");
    EXPECT_FAIL(s2, NULL, VM_ERR_INVALID, "d.ini:7:", "[design] spine = false", "family is leaf");
    /* A design file's resistance file resolves against the design file's directory. */
    put("designs/r.csv", "0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.25\n");
    put("designs/e.ini", "[design]\nfamily = explicit\nresistance_file = r.csv\n");
    const char *s3 = put("sub/scene3.ini", "[mesh]\nmidline = 3\nhalf_rows = 1\n[design]\nfile = ../designs/e.ini\n");
    s = load_ok(s3, NULL, 0, __LINE__);
    snprintf(want, sizeof want, "%s/sub/../designs/r.csv", tmpdir);
    CHECK(s && s->resistance_file && strcmp(s->resistance_file, want) == 0 && s->design.edge_resistance &&
              s->design.edge_resistance[11] == 0.25,
          "resistance file %s", s && s->resistance_file ? s->resistance_file : "(null)");
    vm_scene_destroy(s);
}

/* Every shipped design and experiment loads; the designs say what docs/model.md §3 says and build
 * on the default mesh under the conserved cost. */
/* 1 when the file's text contains `needle`. */
static int file_has(const char *path, const char *needle)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return 0;
    static char text[1 << 16];
    const size_t n = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[n] = '\0';
    return strstr(text, needle) != NULL;
}

static vm_sweep *sweep_ok(const char *path, int line);

static void test_shipped_files(void)
{
    const char *src = getenv("VM_SOURCE_DIR");
    CHECK(src != NULL, "VM_SOURCE_DIR is not set (run through meson test)");
    if (!src)
        return;
    static const struct {
        const char *name;
        vm_family family;
        const char *rows; /* as a list */
        int spacing;
        double R;
    } want[] = {
        {"uniform_a", VM_FAMILY_UNIFORM, "", 0, 0.05},   {"uniform_b", VM_FAMILY_UNIFORM, "", 0, 0.1},
        {"uniform_c", VM_FAMILY_UNIFORM, "", 0, 0.2},    {"fork_a", VM_FAMILY_FORK, "0 2 4 6 8 10 12 14 16", 0, 0},
        {"fork_b", VM_FAMILY_FORK, "0 4 8 12 16", 0, 0}, {"fork_c", VM_FAMILY_FORK, "0 8 16", 0, 0},
        {"fork_d", VM_FAMILY_FORK, "4 12", 0, 0},        {"fork_e", VM_FAMILY_FORK, "8", 0, 0},
        {"leaf_a", VM_FAMILY_LEAF, "", 2, 0},            {"leaf_b", VM_FAMILY_LEAF, "", 4, 0},
        {"leaf_c", VM_FAMILY_LEAF, "", 8, 0},            {"leaf_d", VM_FAMILY_LEAF, "", 12, 0},
        {"loop_a", VM_FAMILY_LOOP, "4 8 12 16", 4, 0},   {"loop_b", VM_FAMILY_LOOP, "6 12", 6, 0},
        {"loop_c", VM_FAMILY_LOOP, "8", 12, 0},          {"loop_d", VM_FAMILY_LOOP, "8 16", 18, 0},
    };
    vm_mesh *mesh = NULL;
    vm_mesh_create(37, 16, &mesh, NULL);
    for (size_t j = 0; j < sizeof want / sizeof want[0]; j++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/designs/%s.ini", src, want[j].name);
        vm_scene *s = load_ok(path, NULL, 0, __LINE__); /* a design file is a valid scene */
        if (!s)
            continue;
        const vm_design_params *p = &s->design;
        char rows[256] = "";
        for (int r = 0; r < p->n_rows; r++)
            snprintf(rows + strlen(rows), sizeof rows - strlen(rows), "%s%d", r ? " " : "", p->rows[r]);
        CHECK(p->family == want[j].family && strcmp(rows, want[j].rows) == 0, "%s: family %d rows '%s'",
              want[j].name, p->family, rows);
        if (want[j].spacing)
            CHECK(p->spacing == want[j].spacing, "%s: spacing %d", want[j].name, p->spacing);
        if (want[j].family == VM_FAMILY_UNIFORM)
            CHECK(p->R == want[j].R, "%s: R %g", want[j].name, p->R);
        else
            CHECK(p->R0 == 0.2 && p->ratio == 1000 && p->spine == 1, "%s: R0 %g ratio %g", want[j].name,
                  p->R0, p->ratio);
        vm_design *d = NULL;
        vm_error err;
        CHECK(mesh && vm_design_build(mesh, p, &d, &err) == VM_OK, "%s: %s", want[j].name, err.message);
        if (d) {
            CHECK_NEAR(d->cost, mesh->n_edges / sqrt(p->family == VM_FAMILY_UNIFORM ? p->R : 0.2),
                       1e-9 * d->cost);
            CHECK((d->n_major > 0) == (p->family != VM_FAMILY_UNIFORM), "%s: %d major edges",
                  want[j].name, d->n_major);
        }
        vm_design_destroy(d);
        vm_scene_destroy(s);
    }
    vm_mesh_destroy(mesh);

    /* Every file in both directories loads (so a new file is checked without editing here). */
    const char *dirs[] = {"designs", "experiments"};
    int n_exp = 0;
    for (int di = 0; di < 2; di++) {
        char dpath[1024];
        snprintf(dpath, sizeof dpath, "%s/%s", src, dirs[di]);
        DIR *dir = opendir(dpath);
        CHECK(dir != NULL, "cannot open %s", dpath);
        if (!dir)
            continue;
        struct dirent *ent;
        while ((ent = readdir(dir))) {
            const size_t n = strlen(ent->d_name);
            if (n < 5 || strcmp(ent->d_name + n - 4, ".ini") != 0)
                continue;
            char path[2048];
            snprintf(path, sizeof path, "%s/%s", dpath, ent->d_name);
            /* Sweep files (paper.ini, choices.ini) hold a [sweep] section: they must load as
             * sweeps, and every case they name must load as a scene. */
            if (file_has(path, "[sweep]")) {
                vm_sweep *sw = sweep_ok(path, __LINE__);
                for (int c = 0; sw && c < sw->n_cases; c++) {
                    vm_scene *cs = NULL;
                    vm_error err;
                    CHECK(vm_sweep_case_load(sw, c, NULL, 0, &cs, &err) == VM_OK, "%s case %s: %s",
                          ent->d_name, sw->cases[c].name, err.message);
                    vm_scene_destroy(cs);
                }
                vm_sweep_destroy(sw);
                continue;
            }
            vm_scene *s = load_ok(path, NULL, 0, __LINE__);
            if (s && di == 1) {
                n_exp++;
                const int uniform = s->design.family == VM_FAMILY_UNIFORM;
                CHECK(s->design_file != NULL, "%s names no design file", ent->d_name);
                CHECK(s->flow.t_end == (uniform ? 500 : 100), "%s: t_end %g", ent->d_name, s->flow.t_end);
                CHECK(s->analysis.regression_t_min == 1 && s->analysis.regression_t_max == 50,
                      "%s: regression window", ent->d_name);
                /* experiments/NAME.ini names designs/NAME.ini */
                char stem[256];
                snprintf(stem, sizeof stem, "/%.*s", (int)(n - 4), ent->d_name);
                if (strcmp(ent->d_name, "default.ini") == 0)
                    snprintf(stem, sizeof stem, "/fork_c");
                CHECK(s->design_file && strstr(s->design_file, stem), "%s names %s", ent->d_name,
                      s->design_file ? s->design_file : "(null)");
            }
            vm_scene_destroy(s);
        }
        closedir(dir);
    }
    CHECK(n_exp == 17, "%d experiment scenes (want 16 designs + default)", n_exp);
}

static vm_sweep *sweep_ok(const char *path, int line)
{
    vm_sweep *sw = NULL;
    vm_error err;
    vm_error_clear(&err);
    CHECK(vm_sweep_load(path, &sw, &err) == VM_OK && sw, "sweep at line %d: %s", line, err.message);
    return sw;
}

static void sweep_fail(const char *name, const char *text, vm_status want, const char *n1,
                       const char *n2, int line)
{
    vm_sweep *sw = (vm_sweep *)1;
    vm_error err;
    vm_error_clear(&err);
    const vm_status st = vm_sweep_load(put(name, text), &sw, &err);
    CHECK(st == want && sw == NULL, "sweep test at line %d: status %d want %d: %s", line, st, want,
          err.message);
    CHECK(contains(err.message, name) && contains(err.message, n1) && (!n2 || contains(err.message, n2)),
          "sweep test at line %d: message '%s' lacks '%s' / '%s'", line, err.message, n1, n2 ? n2 : "");
}

static void test_sweep(void)
{
    char dir[512];
    snprintf(dir, sizeof dir, "%s/sw", tmpdir);
    if (access(dir, F_OK) != 0 && mkdir(dir, 0700) != 0)
        CHECK(0, "mkdir %s", dir);
    put("sw/a.ini", "[flow]\nC = 2\n");
    put("sw/b.ini", "[flow]\nC = 5\n");
    /* A list of scenes: names are the stems, paths relative to the sweep file. */
    vm_sweep *sw = sweep_ok(put("sw/list.ini", "[sweep]\nscenes = a.ini\n  b.ini\n"), __LINE__);
    if (sw) {
        char want[600];
        snprintf(want, sizeof want, "%s/sw/b.ini", tmpdir);
        CHECK(sw->n_cases == 2 && strcmp(sw->cases[0].name, "a") == 0 && strcmp(sw->cases[1].name, "b") == 0 &&
                  strcmp(sw->cases[1].scene_path, want) == 0 && sw->cases[1].n_overrides == 0,
              "scene list cases");
        vm_scene *s = NULL;
        vm_error err;
        const char *const cli[] = {"flow.Rc=3"};
        CHECK(vm_sweep_case_load(sw, 1, cli, 1, &s, &err) == VM_OK, "%s", err.message);
        CHECK(s && s->flow.params.C == 5 && s->flow.params.Rc == 3, "case b with the command line's --set");
        vm_scene_destroy(s);
        vm_sweep_destroy(sw);
    }
    /* base + vary: the Cartesian product, first key slowest, vary beating the command line. */
    sw = sweep_ok(put("sw/vary.ini", "[sweep]\nbase = a.ini\n[vary]\nflow.Rp = 0.001 0.2\n"
                                     "design.ratio = 10 100 1000\n"),
                  __LINE__);
    if (sw) {
        CHECK(sw->n_cases == 6, "%d cases", sw->n_cases);
        static const char *const names[] = {"a_Rp=0.001_ratio=10", "a_Rp=0.001_ratio=100",
                                            "a_Rp=0.001_ratio=1000", "a_Rp=0.2_ratio=10",
                                            "a_Rp=0.2_ratio=100", "a_Rp=0.2_ratio=1000"};
        for (int c = 0; c < sw->n_cases && c < 6; c++)
            CHECK(strcmp(sw->cases[c].name, names[c]) == 0, "case %d named %s", c, sw->cases[c].name);
        CHECK(sw->n_cases == 6 && sw->cases[4].n_overrides == 2 &&
                  strcmp(sw->cases[4].overrides[0], "flow.Rp=0.2") == 0 &&
                  strcmp(sw->cases[4].overrides[1], "design.ratio=100") == 0,
              "case overrides");
        vm_scene *s = NULL;
        vm_error err;
        const char *const cli[] = {"flow.Rp=0.5", "mechanics.enabled=false"};
        CHECK(vm_sweep_case_load(sw, 4, cli, 2, &s, &err) == VM_OK, "%s", err.message);
        CHECK(s && s->flow.params.Rp == 0.2 && s->design.ratio == 100 && !s->mechanics.enabled && s->flow.params.C == 2,
              "case 4 values");
        vm_scene_destroy(s);
        /* A varied value is applied as the value the sweep checked, not parsed again from the
         * case's "section.key=value" record: spoiling the record changes nothing. */
        sw->cases[4].overrides[0][0] = '#';
        s = NULL;
        CHECK(vm_sweep_case_load(sw, 4, NULL, 0, &s, &err) == VM_OK && s && s->flow.params.Rp == 0.2 &&
                  s->design.ratio == 100,
              "case 4 from its values: %s", s ? "wrong values" : err.message);
        CHECK(s && strcmp(param(s, "flow", "Rp", NULL, NULL), "0.2") == 0, "Rp's text from the value");
        vm_scene_destroy(s);
        /* A case error names the case. */
        const char *const bad[] = {"flow.C=-1"};
        CHECK(vm_sweep_case_load(sw, 0, bad, 1, &s, &err) == VM_ERR_INVALID && !s &&
                  contains(err.message, "sweep case a_Rp=0.001_ratio=10: --set flow.C=-1"),
              "case error: %s", err.message);
        vm_sweep_destroy(sw);
    }
    sweep_fail("sw/both.ini", "[sweep]\nscenes = a.ini\nbase = b.ini\n", VM_ERR_INVALID, ":3:", "not both", __LINE__);
    sweep_fail("sw/none.ini", "; nothing\n", VM_ERR_INVALID, "needs [sweep]", NULL, __LINE__);
    sweep_fail("sw/vs.ini", "[sweep]\nscenes = a.ini\n[vary]\nflow.C = 1 2\n", VM_ERR_INVALID, ":4:",
               "base", __LINE__);
    sweep_fail("sw/vk.ini", "[sweep]\nbase = a.ini\n[vary]\nflow.dx = 1 2\n", VM_ERR_PARSE, ":4:",
               "unknown key flow.dx", __LINE__);
    sweep_fail("sw/vv.ini", "[sweep]\nbase = a.ini\n[vary]\n\nflow.C = 1 -2\n", VM_ERR_INVALID, ":5:",
               "value '-2': must be > 0", __LINE__);
    sweep_fail("sw/vd.ini", "[sweep]\nbase = a.ini\n[vary]\nflow.C = 1 2 1\n", VM_ERR_INVALID, ":4:",
               "listed twice", __LINE__);
    sweep_fail("sw/miss.ini", "[sweep]\nscenes = a.ini gone.ini\n", VM_ERR_IO, ":2:", "gone.ini", __LINE__);
    sweep_fail("sw/dupname.ini", "[sweep]\nscenes = a.ini ../sw/a.ini\n", VM_ERR_INVALID, "two cases are named a",
               NULL, __LINE__);
    sweep_fail("sw/sec.ini", "[sweep]\nbase = a.ini\n[vray]\nflow.C = 1\n", VM_ERR_PARSE, ":4:",
               "unknown section [vray]", __LINE__);
    sweep_fail("sw/dupkey.ini", "[sweep]\nbase = a.ini\n[vary]\nflow.C = 1\nflow.C = 2\n", VM_ERR_PARSE,
               ":5:", "first on line 4", __LINE__);

    /* The paper's sweep: one case per lettered design, each loading. */
    const char *src = getenv("VM_SOURCE_DIR");
    if (!src)
        return;
    char path[1024];
    snprintf(path, sizeof path, "%s/experiments/paper.ini", src);
    sw = sweep_ok(path, __LINE__);
    if (sw) {
        CHECK(sw->n_cases == 16 && strcmp(sw->cases[0].name, "uniform_a") == 0 &&
                  strcmp(sw->cases[15].name, "loop_d") == 0,
              "paper sweep: %d cases", sw->n_cases);
        for (int c = 0; c < sw->n_cases; c++) {
            vm_scene *s = NULL;
            vm_error err;
            CHECK(vm_sweep_case_load(sw, c, NULL, 0, &s, &err) == VM_OK, "%s", err.message);
            CHECK(s && s->design_file && strstr(s->design_file, sw->cases[c].name), "case %s design",
                  sw->cases[c].name);
            vm_scene_destroy(s);
        }
        vm_sweep_destroy(sw);
    }
}

static void test_print_keys(void)
{
    FILE *f = tmpfile();
    CHECK(f != NULL, "tmpfile");
    if (!f)
        return;
    vm_scene_print_keys(f);
    rewind(f);
    char text[16384];
    const size_t n = fread(text, 1, sizeof text - 1, f);
    text[n] = '\0';
    fclose(f);
    vm_scene *s = NULL;
    vm_scene_default(&s, NULL);
    for (int j = 0; s && j < vm_scene_n_params(s); j++) {
        vm_scene_param p;
        vm_scene_param_get(s, j, &p);
        char sec[64], key[96];
        snprintf(sec, sizeof sec, "[%s]\n", p.section);
        snprintf(key, sizeof key, "  %s = ", p.key);
        CHECK(contains(text, sec) && contains(text, key), "listing lacks %s%s", sec, key);
    }
    CHECK(contains(text, "integrator = auto") && contains(text, "crank_nicolson"), "integrators listed");
    vm_scene_destroy(s);
}

int main(void)
{
    vm_init();
    snprintf(tmpdir, sizeof tmpdir, "/tmp/vm_test_scene_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 2;
    }
    test_defaults();
    test_every_key_by_set();
    test_errors();
    test_values_accepted();
    test_file_forms();
    test_design_files();
    test_shipped_files();
    test_sweep();
    test_print_keys();
    /* The files are small; leave removal to the temp cleaner only on failure, for inspection. */
    if (!vm_test_failed) {
        char cmd[300];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
        if (system(cmd) != 0)
            fprintf(stderr, "could not remove %s\n", tmpdir);
    }
    return vm_test_summary("scene");
}
