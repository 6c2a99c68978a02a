/* Compiled kernels of the physics core (private; see amscr_ros/model/accel.py).
 *
 * Each kernel computes exactly what a numpy function of the package computes (the
 * reference the tests compare against), faster:
 *
 *   map_rows      rows of the reduced energy map E*(phi, theta_n) (model/maps.py):
 *                 continuation in the tip angle, column by column, in SIMD blocks of
 *                 columns, OpenMP over the blocks;
 *   march         one robot's stable branch through a list of waypoints (phi, Lambda)
 *                 (model/continuation.py: follow / advance): predictor-corrector with
 *                 step halving, the fold located exactly where the branch ends;
 *   workspaces    the workspace of many robots at once (model/workspace.py), OpenMP
 *                 over the robots.
 *
 * Conventions as in model/energy.py: theta (n), alpha = phi - psi, mu = Lambda w / n^2,
 * e = 1/2 sum (theta_i - theta_{i-1})^2 - sum mu_i cos(alpha_i - theta_i), theta_0 = 0;
 * the Hessian is tridiag(-1, K_ii + mu_i cos(alpha_i - theta_i), -1) with K_ii = 2
 * except K_nn = 1. Arrays arrive through the buffer protocol (C-contiguous float64,
 * int64 or uint8/bool), so the build needs no numpy headers. The GIL is released while
 * a kernel runs.
 *
 * Built by setup.py (an optional extension: without a compiler the package runs on its
 * numpy path); with OpenMP when the compiler has it, else on one thread
 * (AMSCR_NO_OPENMP).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifdef _OPENMP
#include <omp.h>
#endif

/* The Python side refuses a module whose API differs from the one it was written for
 * (a stale build after an update of this file): bump it with every change of a
 * kernel's arguments or results. */
#define KERNEL_API 2

/* Several versions of the SIMD kernels, the best one chosen at load time (x86-64 with
 * GCC on Linux; elsewhere one generic version). */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    (__GNUC__ >= 12)
#define AMSCR_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define AMSCR_CLONES
#endif

#define LANES 32 /* columns per block of the map: several SIMD registers, so that the
                     * latency-bound recurrences of independent columns overlap */
#define PIO4 0.78539816339744830962

/* ------------------------------------------------------------------------------------ */
/* sin and cos of small angles (|x| <= pi/4): the fdlibm kernels (k_sin.c, k_cos.c), within
 * one ulp there; polynomials, so they vectorize. A state's sin/cos are carried from one
 * iterate to the next by the exact rotation (sin(a - x), cos(a - x)) =
 * (s cos x - c sin x, c cos x + s sin x). */

static inline double ksin(double x)
{
    const double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                 S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                 S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
    double z = x * x, v = z * x;
    double r = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    return x + v * (S1 + z * r);
}

static inline double kcos(double x)
{
    const double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                 C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                 C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
    double z = x * x;
    double r = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    double hz = 0.5 * z, w = 1.0 - hz;
    return w + (((1.0 - w) - hz) + z * r);
}

/* ------------------------------------------------------------------------------------ */
/* Buffers */

typedef struct {
    Py_buffer view;
    int held;
} buf_t;

static void buf_release(buf_t *b)
{
    if (b->held) {
        PyBuffer_Release(&b->view);
        b->held = 0;
    }
}

/* kind: 'd' float64, 'q' int64, 'B' uint8 or bool. count < 0: any length. */
static int buf_get(PyObject *obj, buf_t *b, char kind, Py_ssize_t count, int writable,
                   const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) {
        PyErr_Format(PyExc_TypeError, "%s: a C-contiguous%s array is needed", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok;
    switch (kind) {
    case 'd': ok = (b->view.itemsize == 8 && f[0] == 'd' && f[1] == 0); break;
    case 'q': ok = (b->view.itemsize == 8 && (f[0] == 'q' || f[0] == 'l') && f[1] == 0); break;
    default: ok = (b->view.itemsize == 1 && (f[0] == 'B' || f[0] == '?' || f[0] == 'b') &&
                   f[1] == 0);
    }
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: wrong dtype (format %s)", name, f);
        buf_release(b);
        return -1;
    }
    Py_ssize_t have = b->view.len / b->view.itemsize;
    if (count >= 0 && have != count) {
        PyErr_Format(PyExc_ValueError, "%s: %zd values expected, got %zd", name, count, have);
        buf_release(b);
        return -1;
    }
    return 0;
}

static Py_ssize_t buf_count(const buf_t *b) { return b->view.len / b->view.itemsize; }

static int set_threads(int threads)
{
#ifdef _OPENMP
    if (threads <= 0) threads = omp_get_num_procs();
    return threads;
#else
    (void)threads;
    return 1;
#endif
}

/* ==================================================================================== */
/* Energy map rows */

typedef struct {
    Py_ssize_t n;               /* segments (>= 2) */
    Py_ssize_t ncols;           /* columns computed (unique field directions) */
    Py_ssize_t nout;            /* columns of the outputs */
    const double *alpha;        /* (ncols, n) phi - psi */
    const double *mu;           /* (n) */
    const double *tips;         /* (R) tip angle of each row, in marching order */
    const int64_t *rows;        /* (R) output row of each */
    Py_ssize_t R;
    double *theta, *dth, *d2th; /* (ncols, n) state, d theta/d tip, d2 theta/d tip2 */
    double *total, *elastic, *magnetic; /* (T, nout) */
    uint8_t *stable;            /* (T, nout) */
    const int64_t *cptr;        /* (ncols + 1) CSR: computed column -> output columns */
    const int64_t *cidx;        /* (nout) */
    int64_t *pos;               /* (ncols) next row (index into tips) of each column */
    double xtol, max_step;
    int max_iter, resync;
} map_job;

/* Gradient row i < n - 1 of the energy with the tip held, at lane w of a block:
 * (K theta)_i - mu_i sin(alpha_i - theta_i), theta_0 = 0 (K_ii = 2 for every free row). */
static inline double tip_held_gradient(const double *th, const double *sn, const double *mu,
                                       Py_ssize_t i, int w)
{
    double prev = i > 0 ? th[(i - 1) * LANES + w] : 0.0;
    return 2.0 * th[i * LANES + w] - prev - th[(i + 1) * LANES + w] - mu[i] * sn[i * LANES + w];
}

enum { LANE_IDLE = 0, LANE_ACTIVE = 1, LANE_DONE = 2, LANE_FAILED = 3 };

/* The block's lanes (columns c0 .. c0 + LANES - 1) from their own next row to the end.
 * A lane whose Newton does not settle stops there with the state of its previous row
 * (pos = that row: the caller solves it and calls again). Scratch: 11 n LANES. */
AMSCR_CLONES
static void map_block(const map_job *J, Py_ssize_t c0, double *scratch)
{
    const Py_ssize_t n = J->n, k = n - 1;
    double *th = scratch;         /* [n][LANES] */
    double *sn = th + n * LANES;  /* sin(alpha - theta) */
    double *cs = sn + n * LANES;  /* cos(alpha - theta) */
    double *al = cs + n * LANES;  /* alpha */
    double *iv = al + n * LANES;  /* inverse LDL^T pivots (k) */
    double *y = iv + n * LANES;   /* forward substitution */
    double *p = y + n * LANES;    /* Newton step */
    double *u = p + n * LANES;    /* tangent d theta / d tip */
    double *v = u + n * LANES;    /* its derivative */
    double *t0 = v + n * LANES;   /* the state at the start of the row */
    Py_ssize_t m = J->ncols - c0 < LANES ? J->ncols - c0 : LANES;
    int64_t pos[LANES];
    int stopped[LANES];
    Py_ssize_t rmin = J->R;
    for (int w = 0; w < LANES; w++) {
        Py_ssize_t c = c0 + (w < m ? w : m - 1); /* padding lanes repeat the last column */
        pos[w] = w < m ? J->pos[c] : J->R;
        stopped[w] = pos[w] >= J->R;
        if (pos[w] < rmin) rmin = pos[w];
        for (Py_ssize_t i = 0; i < n; i++) {
            th[i * LANES + w] = J->theta[c * n + i];
            al[i * LANES + w] = J->alpha[c * n + i];
            u[i * LANES + w] = J->dth[c * n + i];
            v[i * LANES + w] = J->d2th[c * n + i];
        }
    }
    const double *mu = J->mu;
    for (Py_ssize_t r = rmin; r < J->R; r++) {
        const double tip = J->tips[r];
        const int exact = ((r - rmin) % J->resync) == 0;
        int live = 0;
        int state[LANES];
        for (int w = 0; w < LANES; w++) {
            state[w] = (!stopped[w] && r >= pos[w]) ? LANE_ACTIVE : LANE_IDLE;
            live |= state[w] == LANE_ACTIVE;
        }
        if (!live) {
            int any = 0;
            for (int w = 0; w < LANES; w++) any |= !stopped[w];
            if (!any) break;
            continue;
        }
        memcpy(t0, th, sizeof(double) * (size_t)(n * LANES));
        double on[LANES];
        for (int w = 0; w < LANES; w++) on[w] = state[w] == LANE_ACTIVE ? 1.0 : 0.0;
        double big = 0.0;
        /* predictor: second order along the tip angle, from the exact tangents */
        for (Py_ssize_t i = 0; i < n; i++) {
#pragma omp simd reduction(max : big)
            for (int w = 0; w < LANES; w++) {
                double dt = tip - t0[k * LANES + w];
                double x = i < k ? dt * (u[i * LANES + w] + 0.5 * dt * v[i * LANES + w]) : dt;
                x = on[w] != 0.0 ? x : 0.0;
                th[i * LANES + w] += x;
                double ax = fabs(x);
                big = ax > big ? ax : big;
                if (!exact) {
                    double S = ksin(x), C = kcos(x);
                    double s0 = sn[i * LANES + w], c0_ = cs[i * LANES + w];
                    sn[i * LANES + w] = s0 * C - c0_ * S;
                    cs[i * LANES + w] = c0_ * C + s0 * S;
                }
            }
        }
        for (int w = 0; w < LANES; w++)
            if (on[w] != 0.0) th[k * LANES + w] = tip; /* exactly the row's tip angle */
        if (exact || !(big <= PIO4)) {
            for (Py_ssize_t i = 0; i < n * LANES; i++) {
                double a = al[i] - th[i];
                sn[i] = sin(a);
                cs[i] = cos(a);
            }
        }
        /* Newton with the tip held: the column kernel of model/solver.py */
        double last[LANES], dmin[LANES];
        for (int w = 0; w < LANES; w++) last[w] = INFINITY;
        for (int it = 0; it < J->max_iter; it++) {
            /* The second iteration reuses the first one's pivots (a chord step): after the
             * second-order predictor it only confirms convergence, and the LDL^T
             * recurrence (a division per row) is the kernel's critical path. */
            const int chord = it == 1;
            double step[LANES];
            for (int w = 0; w < LANES; w++) {
                if (!chord) dmin[w] = INFINITY;
                step[w] = 0.0;
            }
            if (chord) {
                for (Py_ssize_t i = 0; i < k; i++) {
#pragma omp simd
                    for (int w = 0; w < LANES; w++) {
                        double g = tip_held_gradient(th, sn, mu, i, w);
                        y[i * LANES + w] =
                            i > 0 ? y[(i - 1) * LANES + w] * iv[(i - 1) * LANES + w] - g : -g;
                    }
                }
            } else {
                for (Py_ssize_t i = 0; i < k; i++) {
#pragma omp simd
                    for (int w = 0; w < LANES; w++) {
                        double g = tip_held_gradient(th, sn, mu, i, w);
                        double h = 2.0 + mu[i] * cs[i * LANES + w];
                        double d, yy;
                        if (i == 0) {
                            d = h;
                            yy = -g;
                        } else {
                            double rr = iv[(i - 1) * LANES + w];
                            d = h - rr;
                            yy = y[(i - 1) * LANES + w] * rr - g;
                        }
                        iv[i * LANES + w] = 1.0 / d;
                        y[i * LANES + w] = yy;
                        dmin[w] = d < dmin[w] ? d : dmin[w];
                    }
                }
            }
#pragma omp simd
            for (int w = 0; w < LANES; w++) {
                double pp = y[(k - 1) * LANES + w] * iv[(k - 1) * LANES + w];
                p[(k - 1) * LANES + w] = pp;
                step[w] = fabs(pp);
            }
            for (Py_ssize_t i = k - 2; i >= 0; i--) {
#pragma omp simd
                for (int w = 0; w < LANES; w++) {
                    double pp = (y[i * LANES + w] + p[(i + 1) * LANES + w]) * iv[i * LANES + w];
                    p[i * LANES + w] = pp;
                    double a = fabs(pp);
                    step[w] = a > step[w] ? a : step[w];
                }
            }
            double scale[LANES];
            for (int w = 0; w < LANES; w++) {
                double sz = step[w] > 1e-300 ? step[w] : 1e-300;
                scale[w] = state[w] != LANE_ACTIVE ? 0.0
                           : J->max_step / sz < 1.0 ? J->max_step / sz
                                                    : 1.0;
            }
            double bigp = 0.0;
            for (Py_ssize_t i = 0; i < k; i++) {
#pragma omp simd reduction(max : bigp)
                for (int w = 0; w < LANES; w++) {
                    double x = scale[w] != 0.0 ? p[i * LANES + w] * scale[w] : 0.0;
                    th[i * LANES + w] += x;
                    double S = ksin(x), C = kcos(x);
                    double s0 = sn[i * LANES + w], c0_ = cs[i * LANES + w];
                    sn[i * LANES + w] = s0 * C - c0_ * S;
                    cs[i * LANES + w] = c0_ * C + s0 * S;
                    double ax = fabs(x);
                    bigp = ax > bigp ? ax : bigp;
                }
            }
            if (!(bigp <= PIO4)) { /* a clamped step beyond the polynomials' range */
                for (Py_ssize_t i = 0; i < k * LANES; i++) {
                    double a = al[i] - th[i];
                    sn[i] = sin(a);
                    cs[i] = cos(a);
                }
            }
            live = 0;
            for (int w = 0; w < LANES; w++) {
                if (state[w] != LANE_ACTIVE) continue;
                int pd = dmin[w] > 0.0;
                if (pd && step[w] <= J->xtol)
                    state[w] = LANE_DONE;
                else if (!pd || !(step[w] < INFINITY) || (it >= 2 && step[w] > 0.5 * last[w]))
                    state[w] = LANE_FAILED;
                else
                    live = 1;
                last[w] = step[w];
            }
            if (!live) break;
        }
        /* energies and outputs of the lanes that settled; the others stop here */
        double el[LANES], mg[LANES];
        for (int w = 0; w < LANES; w++) {
            if (state[w] == LANE_ACTIVE) state[w] = LANE_FAILED; /* out of iterations */
            el[w] = 0.0;
            mg[w] = 0.0;
        }
        for (Py_ssize_t i = 0; i < n; i++) {
#pragma omp simd
            for (int w = 0; w < LANES; w++) {
                double prev = i > 0 ? th[(i - 1) * LANES + w] : 0.0;
                double dd = th[i * LANES + w] - prev;
                el[w] += dd * dd;
                mg[w] -= mu[i] * cs[i * LANES + w];
            }
        }
        const Py_ssize_t row = (Py_ssize_t)J->rows[r];
        for (int w = 0; w < m; w++) {
            if (state[w] == LANE_FAILED) {
                stopped[w] = 1;
                pos[w] = r;
                for (Py_ssize_t i = 0; i < n; i++) th[i * LANES + w] = t0[i * LANES + w];
                continue;
            }
            if (state[w] != LANE_DONE) continue;
            Py_ssize_t c = c0 + w;
            double e = 0.5 * el[w];
            for (int64_t q = J->cptr[c]; q < J->cptr[c + 1]; q++) {
                Py_ssize_t o = row * J->nout + (Py_ssize_t)J->cidx[q];
                J->elastic[o] = e;
                J->magnetic[o] = mg[w];
                J->total[o] = e + mg[w];
                J->stable[o] = 1;
            }
        }
        /* d theta / d tip = H_ff^-1 e_{n-1}; its derivative v solves
         * H_ff v = -mu sin(alpha - theta) u^2 with the same pivots */
        double keep[LANES];
        for (int w = 0; w < LANES; w++) keep[w] = state[w] == LANE_DONE ? 1.0 : 0.0;
#pragma omp simd
        for (int w = 0; w < LANES; w++) {
            double uu = iv[(k - 1) * LANES + w];
            p[(k - 1) * LANES + w] = keep[w] != 0.0 ? uu : u[(k - 1) * LANES + w];
        }
        for (Py_ssize_t i = k - 2; i >= 0; i--) {
#pragma omp simd
            for (int w = 0; w < LANES; w++) {
                double uu = p[(i + 1) * LANES + w] * iv[i * LANES + w];
                p[i * LANES + w] = keep[w] != 0.0 ? uu : u[i * LANES + w];
            }
        }
        for (Py_ssize_t i = 0; i < k; i++) {
#pragma omp simd
            for (int w = 0; w < LANES; w++) {
                double uu = p[i * LANES + w];
                double rhs = -mu[i] * sn[i * LANES + w] * uu * uu;
                y[i * LANES + w] =
                    i > 0 ? rhs + y[(i - 1) * LANES + w] * iv[(i - 1) * LANES + w] : rhs;
                u[i * LANES + w] = uu;
            }
        }
#pragma omp simd
        for (int w = 0; w < LANES; w++) {
            double vv = y[(k - 1) * LANES + w] * iv[(k - 1) * LANES + w];
            v[(k - 1) * LANES + w] = keep[w] != 0.0 ? vv : v[(k - 1) * LANES + w];
        }
        for (Py_ssize_t i = k - 2; i >= 0; i--) {
#pragma omp simd
            for (int w = 0; w < LANES; w++) {
                double vv = (y[i * LANES + w] + v[(i + 1) * LANES + w]) * iv[i * LANES + w];
                v[i * LANES + w] = keep[w] != 0.0 ? vv : v[i * LANES + w];
            }
        }
    }
    for (int w = 0; w < m; w++) {
        Py_ssize_t c = c0 + w;
        if (!stopped[w]) pos[w] = J->R;
        J->pos[c] = pos[w];
        for (Py_ssize_t i = 0; i < n; i++) {
            J->theta[c * n + i] = th[i * LANES + w];
            J->dth[c * n + i] = i < k ? u[i * LANES + w] : 1.0;
            J->d2th[c * n + i] = i < k ? v[i * LANES + w] : 0.0;
        }
    }
}

static const char map_rows_doc[] =
    "map_rows(theta, dtheta, d2theta, alpha, mu, tips, rows, total, elastic, magnetic,\n"
    "         stable, col_ptr, col_idx, pos, xtol, max_step, max_iter, resync, threads)\n"
    "\n"
    "March the columns of an energy map through the rows ``rows`` (tip angles ``tips``),\n"
    "in place. theta, dtheta, d2theta: (C, n) state of each computed column and its first\n"
    "and second derivative along the tip angle (the predictor of the first row); alpha:\n"
    "(C, n); total, elastic, magnetic, stable: (T, P) outputs, column c written to\n"
    "col_idx[col_ptr[c]:col_ptr[c + 1]]; pos: (C,) int64, each column's next row (an index\n"
    "into tips), in and out. A column whose Newton does not settle at a row stops there\n"
    "with the state of the row before (pos = the row; the caller solves it, advances pos\n"
    "and calls again); pos = len(tips) when a column is through. Returns the number of\n"
    "columns that stopped early.";

static PyObject *py_map_rows(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *o_th, *o_dth, *o_d2th, *o_al, *o_mu, *o_tips, *o_rows, *o_tot, *o_el, *o_mg,
        *o_st, *o_cp, *o_ci, *o_pos;
    double xtol, max_step;
    int max_iter, resync, threads;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOOOddiii", &o_th, &o_dth, &o_d2th, &o_al, &o_mu,
                          &o_tips, &o_rows, &o_tot, &o_el, &o_mg, &o_st, &o_cp, &o_ci, &o_pos,
                          &xtol, &max_step, &max_iter, &resync, &threads))
        return NULL;
    buf_t b[14];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    if (buf_get(o_mu, &b[4], 'd', -1, 0, "mu") < 0) goto done;
    Py_ssize_t n = buf_count(&b[4]);
    if (n < 2) {
        PyErr_SetString(PyExc_ValueError, "map_rows needs n >= 2");
        goto done;
    }
    if (buf_get(o_pos, &b[13], 'q', -1, 1, "pos") < 0) goto done;
    Py_ssize_t C = buf_count(&b[13]);
    if (buf_get(o_th, &b[0], 'd', C * n, 1, "theta") < 0 ||
        buf_get(o_dth, &b[1], 'd', C * n, 1, "dtheta") < 0 ||
        buf_get(o_d2th, &b[2], 'd', C * n, 1, "d2theta") < 0 ||
        buf_get(o_al, &b[3], 'd', C * n, 0, "alpha") < 0 ||
        buf_get(o_tips, &b[5], 'd', -1, 0, "tips") < 0)
        goto done;
    Py_ssize_t R = buf_count(&b[5]);
    if (buf_get(o_rows, &b[6], 'q', R, 0, "rows") < 0 ||
        buf_get(o_tot, &b[7], 'd', -1, 1, "total") < 0)
        goto done;
    Py_ssize_t TP = buf_count(&b[7]);
    if (buf_get(o_el, &b[8], 'd', TP, 1, "elastic") < 0 ||
        buf_get(o_mg, &b[9], 'd', TP, 1, "magnetic") < 0 ||
        buf_get(o_st, &b[10], 'B', TP, 1, "stable") < 0 ||
        buf_get(o_cp, &b[11], 'q', C + 1, 0, "col_ptr") < 0 ||
        buf_get(o_ci, &b[12], 'q', -1, 0, "col_idx") < 0)
        goto done;
    Py_ssize_t P = buf_count(&b[12]);
    const int64_t *cp = (const int64_t *)b[11].view.buf;
    const int64_t *ci = (const int64_t *)b[12].view.buf;
    const int64_t *rows = (const int64_t *)b[6].view.buf;
    if (P == 0 || TP % P != 0 || cp[0] != 0 || cp[C] != P) {
        PyErr_SetString(PyExc_ValueError, "map_rows: inconsistent column map");
        goto done;
    }
    for (Py_ssize_t i = 0; i < P; i++)
        if (ci[i] < 0 || ci[i] >= P) {
            PyErr_SetString(PyExc_ValueError, "map_rows: column index out of range");
            goto done;
        }
    for (Py_ssize_t c = 0; c < C; c++)
        if (cp[c + 1] < cp[c]) {
            PyErr_SetString(PyExc_ValueError, "map_rows: column pointers decrease");
            goto done;
        }
    for (Py_ssize_t r = 0; r < R; r++)
        if (rows[r] < 0 || rows[r] >= TP / P) {
            PyErr_SetString(PyExc_ValueError, "map_rows: row index out of range");
            goto done;
        }
    int64_t *pos = (int64_t *)b[13].view.buf;
    for (Py_ssize_t c = 0; c < C; c++)
        if (pos[c] < 0 || pos[c] > R) {
            PyErr_SetString(PyExc_ValueError, "map_rows: pos out of range");
            goto done;
        }
    if (max_iter < 1 || resync < 1) {
        PyErr_SetString(PyExc_ValueError, "map_rows: max_iter and resync must be >= 1");
        goto done;
    }
    map_job J = {n,
                 C,
                 P,
                 (const double *)b[3].view.buf,
                 (const double *)b[4].view.buf,
                 (const double *)b[5].view.buf,
                 rows,
                 R,
                 (double *)b[0].view.buf,
                 (double *)b[1].view.buf,
                 (double *)b[2].view.buf,
                 (double *)b[7].view.buf,
                 (double *)b[8].view.buf,
                 (double *)b[9].view.buf,
                 (uint8_t *)b[10].view.buf,
                 cp,
                 ci,
                 (int64_t *)b[13].view.buf,
                 xtol,
                 max_step,
                 max_iter,
                 resync};
    Py_ssize_t nblocks = (C + LANES - 1) / LANES;
    int nt = set_threads(threads);
    int oom = 0;
    Py_BEGIN_ALLOW_THREADS
#ifdef _OPENMP
#pragma omp parallel num_threads(nt) if (nblocks > 1 && nt > 1)
#endif
    {
        double *scratch = (double *)malloc(sizeof(double) * 11 * (size_t)n * LANES);
        if (scratch == NULL) {
#ifdef _OPENMP
#pragma omp atomic write
#endif
            oom = 1;
        }
#ifdef _OPENMP
#pragma omp for schedule(dynamic, 1)
#endif
        for (Py_ssize_t blk = 0; blk < nblocks; blk++)
            if (scratch != NULL) map_block(&J, blk * LANES, scratch);
        free(scratch);
    }
    Py_END_ALLOW_THREADS
    (void)nt;
    if (oom) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t early = 0;
    for (Py_ssize_t c = 0; c < C; c++) early += J.pos[c] < R;
    result = PyLong_FromSsize_t(early);
done:
    for (int i = 0; i < 14; i++) buf_release(&b[i]);
    return result;
}

/* ==================================================================================== */
/* Branch following: one robot, scalar over its n segments (model/continuation.py) */

typedef struct {
    double max_step;        /* largest phi step of an adaptive step (rad) */
    double max_lambda_step; /* ... and of Lambda, relative to the larger end */
    double min_step;        /* a failing step below this brackets a fold (rad) */
    double jump_tol;        /* largest change of any angle in one accepted step (rad) */
    double xtol;            /* corrector tolerance (rad) */
    double kick;            /* size of the kick along the critical eigenvector (snap) */
    double snap_min_jump;   /* tip change below which a branch change is a bifurcation */
    double newton_max_step; /* largest Newton update of any angle (rad) */
    int waypoint_iter;      /* corrector iterations of a direct waypoint step (follow: 8) */
    int step_iter;          /* ... of an adaptive step (newton_correct: 12) */
    long max_steps;         /* adaptive steps per segment before giving up */
} copts;

typedef struct {
    Py_ssize_t n;
    const double *psi, *wn;
    double *sn, *cs, *h, *g, *d, *y, *p, *tau, *th1, *a, *cv, *u, *gt, *ht, *x, *v, *e, *f;
    long newton_iterations; /* work measure */
} rod_t;

#define ROD_SCRATCH 18 /* arrays of n doubles in a rod_t */

static void rod_init(rod_t *R, Py_ssize_t n, const double *psi, const double *wn, double *mem)
{
    R->n = n;
    R->newton_iterations = 0;
    R->psi = psi;
    R->wn = wn;
    double **slots[ROD_SCRATCH] = {&R->sn, &R->cs, &R->h,  &R->g,  &R->d,  &R->y,
                                   &R->p,  &R->tau, &R->th1, &R->a, &R->cv, &R->u,
                                   &R->gt, &R->ht, &R->x,  &R->v,  &R->e,  &R->f};
    for (int i = 0; i < ROD_SCRATCH; i++) *slots[i] = mem + (size_t)i * (size_t)n;
}

/* sin and cos of alpha - theta = phi - psi - theta */
static void rod_phase(rod_t *R, const double *th, double phi)
{
    for (Py_ssize_t i = 0; i < R->n; i++) {
        double a = phi - R->psi[i] - th[i];
        R->sn[i] = sin(a);
        R->cs[i] = cos(a);
    }
}

/* gradient K theta - mu sin and Hessian diagonal K + mu cos at the current phase */
static void rod_grad_hess(rod_t *R, const double *th, double lam)
{
    const Py_ssize_t n = R->n;
    for (Py_ssize_t i = 0; i < n; i++) {
        double mu = lam * R->wn[i];
        double prev = i > 0 ? th[i - 1] : 0.0;
        double kt = i < n - 1 ? 2.0 * th[i] - prev - th[i + 1] : th[i] - prev;
        R->g[i] = kt - mu * R->sn[i];
        R->h[i] = (i < n - 1 ? 2.0 : 1.0) + mu * R->cs[i];
    }
}

/* energy.total_energy: 1/2 sum (theta_i - theta_{i-1})^2 - sum mu cos(alpha - theta) */
static double rod_energy(const rod_t *R, const double *th, double phi, double lam)
{
    double el = 0.0, mg = 0.0, prev = 0.0;
    for (Py_ssize_t i = 0; i < R->n; i++) {
        double dd = th[i] - prev;
        el += dd * dd;
        mg += lam * R->wn[i] * cos(phi - R->psi[i] - th[i]);
        prev = th[i];
    }
    return 0.5 * el - mg;
}

/* LDL^T factorization of tridiag(-1, h[0:m] + shift, -1): r receives the inverse pivots
 * 1 / d_i (the solves then multiply: the recurrences' divisions are their critical path);
 * 1 if every pivot is positive. A zero pivot is replaced by a tiny one (as
 * linalg.ldl_pivots), so the solve stays finite. */
static int ldl_shifted(Py_ssize_t m, const double *h, double shift, double *r)
{
    int pd = 1;
    for (Py_ssize_t i = 0; i < m; i++) {
        double di = i > 0 ? (h[i] + shift) - r[i - 1] : h[i] + shift;
        if (di == 0.0) di = 1e-300;
        if (!(di > 0.0)) pd = 0;
        r[i] = 1.0 / di;
    }
    return pd;
}

static int ldl(Py_ssize_t m, const double *h, double *r) { return ldl_shifted(m, h, 0.0, r); }

/* x = tridiag(-1, h, -1)^-1 b from the inverse pivots r (x may alias b; y is scratch) */
static void ldl_solve(Py_ssize_t m, const double *r, const double *b, double *y, double *x)
{
    if (m == 0) return;
    y[0] = b[0];
    for (Py_ssize_t i = 1; i < m; i++) y[i] = b[i] + y[i - 1] * r[i - 1];
    x[m - 1] = y[m - 1] * r[m - 1];
    for (Py_ssize_t i = m - 2; i >= 0; i--) x[i] = (y[i] + x[i + 1]) * r[i];
}

/* Number of eigenvalues of tridiag(-1, h, -1) below sigma (Sylvester: non-positive pivots
 * of the shifted matrix). */
static Py_ssize_t count_below(Py_ssize_t m, const double *h, double sigma)
{
    Py_ssize_t count = 0;
    double prev = 1.0;
    for (Py_ssize_t i = 0; i < m; i++) {
        double di = (h[i] - sigma) - (i > 0 ? 1.0 / prev : 0.0);
        if (!(di > 0.0)) count++;
        if (di == 0.0) di = -1e-300;
        prev = di;
    }
    return count;
}

/* Smallest eigenvalue of tridiag(-1, h, -1) (bisection on Sturm counts) and, if v is not
 * NULL, its unit eigenvector (inverse iteration), signed so that v[n-1] >= 0 as
 * linalg.smallest_eigenpair. Scratch: d, y (n each). */
/* The k-th smallest eigenvalue (k >= 1) of tridiag(-1, h, -1), by bisection on Sturm
 * counts from the Gershgorin interval, to the last bit; *lo_out: its lower bracket. */
static double kth_eigen(Py_ssize_t n, const double *h, Py_ssize_t k, double *lo_out)
{
    double lo = INFINITY, hi = -INFINITY;
    for (Py_ssize_t i = 0; i < n; i++) {
        double r = n == 1 ? 0.0 : (i == 0 || i == n - 1) ? 1.0 : 2.0;
        if (h[i] - r < lo) lo = h[i] - r;
        if (h[i] + r > hi) hi = h[i] + r;
    }
    if (!isfinite(lo) || !isfinite(hi)) {
        *lo_out = NAN;
        return NAN;
    }
    for (int it = 0; it < 2200; it++) {
        double mid = 0.5 * (lo + hi);
        if (!(mid > lo && mid < hi)) break;
        if (count_below(n, h, mid) >= k)
            hi = mid;
        else
            lo = mid;
    }
    *lo_out = lo;
    return 0.5 * (lo + hi);
}

/* Smallest eigenvalue of tridiag(-1, h, -1) (bisection on Sturm counts) and, if v is not
 * NULL, its unit eigenvector (inverse iteration), signed so that v[n-1] >= 0 as
 * linalg.smallest_eigenpair. Scratch: d, y (n each). */
static double smallest_eigen(Py_ssize_t n, const double *h, double *v, double *d, double *y)
{
    if (n == 1) {
        if (v) v[0] = 1.0;
        return h[0];
    }
    double lo;
    double lam = kth_eigen(n, h, 1, &lo);
    if (!(lam == lam)) {
        if (v)
            for (Py_ssize_t i = 0; i < n; i++) v[i] = NAN;
        return NAN;
    }
    if (v) {
        /* inverse iteration just below the eigenvalue: tridiag - sigma is positive definite */
        double sigma = lo - 1e-10 * (1.0 + fabs(lo));
        ldl_shifted(n, h, -sigma, d);
        for (Py_ssize_t i = 0; i < n; i++) v[i] = 1.0;
        for (int it = 0; it < 3; it++) {
            ldl_solve(n, d, v, y, v);
            double nrm = 0.0;
            for (Py_ssize_t i = 0; i < n; i++) nrm += v[i] * v[i];
            nrm = sqrt(nrm);
            for (Py_ssize_t i = 0; i < n; i++) v[i] /= nrm;
        }
        if (v[n - 1] < 0.0)
            for (Py_ssize_t i = 0; i < n; i++) v[i] = -v[i];
    }
    return lam;
}

static double max_abs_diff(Py_ssize_t n, const double *a, const double *b)
{
    double m = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = fabs(a[i] - b[i]);
        if (!(v <= m)) m = v; /* NaN wins */
    }
    return m;
}

static double max_abs(Py_ssize_t n, const double *a)
{
    double m = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = fabs(a[i]);
        if (!(v <= m)) m = v;
    }
    return m;
}

/* Plain Newton on the gradient from th (in place): solver.newton_correct for one member.
 * 1: converged (last step <= xtol at a positive-definite Hessian). */
/* solver.effective_xtol: xtol, or the round-off floor of an n-segment rod */
static double effective_xtol(double xtol, Py_ssize_t n)
{
    double floor_ = 100.0 * 2.220446049250313e-16 * (double)n;
    return xtol > floor_ ? xtol : floor_;
}

static int rod_newton(rod_t *R, double *th, double phi, double lam, int max_iter, double xtol,
                      double max_step)
{
    const Py_ssize_t n = R->n;
    xtol = effective_xtol(xtol, n);
    for (int it = 0; it < max_iter; it++) {
        R->newton_iterations++;
        rod_phase(R, th, phi);
        rod_grad_hess(R, th, lam);
        int pd = ldl(n, R->h, R->d);
        for (Py_ssize_t i = 0; i < n; i++) R->p[i] = -R->g[i];
        ldl_solve(n, R->d, R->p, R->y, R->p);
        double big = max_abs(n, R->p);
        double scale = big > max_step ? max_step / big : 1.0;
        if (!(big == big)) return 0;
        for (Py_ssize_t i = 0; i < n; i++) th[i] += scale * R->p[i];
        if (pd && scale * big <= xtol) return 1;
        if (!pd) return 0;
    }
    return 0;
}

enum { MIN_CONVERGED = 0, MIN_MAX_ITER = 1, MIN_LINE_SEARCH = 2 };

/* solver.minimize for one member, every angle free: modified Newton (a shifted Hessian
 * where it is indefinite, an escape along negative curvature at saddles), steps of at most
 * max_step, Armijo line search outside the Newton region. Returns a MIN_* status; *stable:
 * the Hessian is positive definite at the result. */
static int rod_minimize(rod_t *R, double *th, double phi, double lam, double xtol, int max_iter,
                        double max_step, double newton_region, int *stable)
{
    const Py_ssize_t n = R->n;
    xtol = effective_xtol(xtol, n);
    double *p = R->p, *trial = R->f, *v = R->v;
    for (int it = 0; it < max_iter; it++) {
        rod_phase(R, th, phi);
        rod_grad_hess(R, th, lam);
        int pd = ldl(n, R->h, R->d);
        for (Py_ssize_t i = 0; i < n; i++) p[i] = -R->g[i];
        ldl_solve(n, R->d, p, R->y, p);
        if (pd && max_abs(n, p) <= xtol) {
            for (Py_ssize_t i = 0; i < n; i++) th[i] += p[i];
            *stable = 1;
            return MIN_CONVERGED;
        }
        if (!pd) { /* _modified_step */
            double hmax = max_abs(n, R->h);
            double lm = smallest_eigen(n, R->h, v, R->e, R->y);
            double shift = 0.1 * fabs(lm) > 1e-14 * (1.0 + hmax) ? 0.1 * fabs(lm)
                                                               : 1e-14 * (1.0 + hmax);
            shift -= lm;
            ldl_shifted(n, R->h, shift, R->e);
            for (Py_ssize_t i = 0; i < n; i++) p[i] = -R->g[i];
            ldl_solve(n, R->e, p, R->y, p);
            if (max_abs(n, p) < 1e-4) {
                /* at (or next to) a saddle: leave along the eigenvector of negative
                 * curvature, downhill, else toward a positive tip angle (v_n >= 0) */
                double gv = 0.0;
                for (Py_ssize_t i = 0; i < n; i++) gv += R->g[i] * v[i];
                double sg = gv > 1e-12 * (1.0 + max_abs(n, R->g)) ? -1.0 : 1.0;
                for (Py_ssize_t i = 0; i < n; i++) p[i] = 0.1 * sg * v[i];
            }
        }
        double big = max_abs(n, p);
        if (big > max_step) {
            double sc = max_step / (big > 1e-300 ? big : 1e-300);
            for (Py_ssize_t i = 0; i < n; i++) p[i] *= sc;
        }
        if (pd && max_abs(n, p) <= newton_region) {
            for (Py_ssize_t i = 0; i < n; i++) th[i] += p[i];
            continue;
        }
        /* _line_search: Armijo backtracking */
        double e0 = rod_energy(R, th, phi, lam);
        double slope = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) slope += R->g[i] * p[i];
        if (slope > 1e-12 * (1.0 + fabs(e0))) {
            for (Py_ssize_t i = 0; i < n; i++) p[i] = -R->g[i];
            double bg = max_abs(n, p);
            if (bg > 0.5) {
                double sc = 0.5 / (bg > 1e-300 ? bg : 1e-300);
                for (Py_ssize_t i = 0; i < n; i++) p[i] *= sc;
            }
            slope = 0.0;
            for (Py_ssize_t i = 0; i < n; i++) slope += R->g[i] * p[i];
        }
        double floor_ = 1e-15 * (1.0 + fabs(e0)), step = 1.0;
        int accepted = 0;
        for (int hv = 0; hv < 40; hv++) {
            for (Py_ssize_t i = 0; i < n; i++) trial[i] = th[i] + step * p[i];
            double e1 = rod_energy(R, trial, phi, lam);
            if (e1 <= e0 + 1e-4 * step * slope || (e1 < e0 && fabs(step * slope) < floor_)) {
                accepted = 1;
                break;
            }
            step *= 0.5;
        }
        if (!accepted) { /* at the round-off floor: the point, if it is a minimum */
            rod_phase(R, th, phi);
            rod_grad_hess(R, th, lam);
            *stable = ldl(n, R->h, R->d);
            return *stable ? MIN_CONVERGED : MIN_LINE_SEARCH;
        }
        memcpy(th, trial, sizeof(double) * (size_t)n);
    }
    rod_phase(R, th, phi);
    rod_grad_hess(R, th, lam);
    *stable = ldl(n, R->h, R->d);
    return MIN_MAX_ITER;
}

/* d theta / dt along a path with d phi/dt = dphi, d Lambda/dt = dlam:
 * H tau = mu cos(c) dphi + w sin(c) dlam (/ n^2 in w). */
static void rod_tangent(rod_t *R, const double *th, double phi, double lam, double dphi,
                        double dlam, double *tau)
{
    rod_phase(R, th, phi);
    rod_grad_hess(R, th, lam);
    ldl(R->n, R->h, R->d);
    for (Py_ssize_t i = 0; i < R->n; i++)
        tau[i] = lam * R->wn[i] * R->cs[i] * dphi + R->wn[i] * R->sn[i] * dlam;
    ldl_solve(R->n, R->d, tau, R->y, tau);
}

typedef struct {
    double phi0, lam0, dphi, dlam;
} seg_t;

/* A located fold is regular when its smallest eigenvalue is below this fraction of the
 * next one (continuation.FOLD_EIG_RATIO). */
#define FOLD_EIG_RATIO 1e-3

/* A fold of the branch through th near path fraction t (in: guess; out: the fold).
 * Unknowns theta and t; equations g = 0 and d_n = 0, d_n the last LDL^T pivot of H (its
 * Schur complement over the free block H_ff = H[:n-1, :n-1], which stays positive
 * definite at a fold by interlacing). Newton with the bordered Jacobian eliminated
 * through H_ff: O(n) per iteration (continuation.solve_fold). 1 if it converged to a
 * regular fold (one eigenvalue 0, the next one clearly positive); th_out: its state. */
static int rod_fold(rod_t *R, const double *th, double *t_io, const seg_t *S, double *th_out)
{
    const Py_ssize_t n = R->n, k = n - 1;
    double *x = th_out;
    memcpy(x, th, sizeof(double) * (size_t)n);
    double t = *t_io;
    double res_prev = INFINITY;
    /* the state is fixed to round-off only (about 100 eps n for a long rod) */
    double step_tol = 100.0 * 2.220446049250313e-16 * (double)n;
    if (step_tol < 1e-12) step_tol = 1e-12;
    int conv = 0;
    for (int it = 0; it < 12; it++) {
        double phi = S->phi0 + t * S->dphi, lam = S->lam0 + t * S->dlam;
        rod_phase(R, x, phi);
        rod_grad_hess(R, x, lam);
        for (Py_ssize_t i = 0; i < n; i++) {
            double mu = lam * R->wn[i], dmu = S->dlam * R->wn[i];
            R->gt[i] = -dmu * R->sn[i] - mu * R->cs[i] * S->dphi;
            R->ht[i] = dmu * R->cs[i] - mu * R->sn[i] * S->dphi;
        }
        double uL = 0.0, aL = 0.0, cL = 0.0;
        if (k > 0) {
            if (!ldl(k, R->h, R->d)) return 0;
            for (Py_ssize_t i = 0; i < k; i++) {
                R->a[i] = -R->g[i];
                R->cv[i] = -R->gt[i];
            }
            ldl_solve(k, R->d, R->a, R->y, R->a);
            ldl_solve(k, R->d, R->cv, R->y, R->cv);
            R->u[k - 1] = R->d[k - 1];
            for (Py_ssize_t i = k - 2; i >= 0; i--) R->u[i] = R->u[i + 1] * R->d[i];
            uL = R->u[k - 1];
            aL = R->a[k - 1];
            cL = R->cv[k - 1];
        }
        double dn = R->h[k] - uL;
        double qu = 0.0, qc = 0.0, qa = 0.0, dnt = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            double vi = i < k ? R->u[i] : 1.0;
            double qi = lam * R->wn[i] * R->sn[i] * vi * vi;
            qu += qi * vi;
            if (i < k) {
                qc += qi * R->cv[i];
                qa += qi * R->a[i];
            }
            dnt += R->ht[i] * vi * vi;
        }
        double A11 = dn, A12 = R->gt[k] - cL, b1 = aL - R->g[k];
        double A21 = qu, A22 = qc + dnt, b2 = -dn - qa;
        double det = A11 * A22 - A12 * A21;
        if (!(det != 0.0) || !isfinite(det)) return 0;
        double dxn = (b1 * A22 - A12 * b2) / det;
        double dtt = (A11 * b2 - A21 * b1) / det;
        double big = fabs(dxn);
        for (Py_ssize_t i = 0; i < k; i++) {
            R->p[i] = R->a[i] + dtt * R->cv[i] + dxn * R->u[i];
            double v = fabs(R->p[i]);
            if (!(v <= big)) big = v;
        }
        R->p[k] = dxn;
        if (!isfinite(big) || !isfinite(dtt)) return 0;
        double scale = big > 0.3 ? 0.3 / big : 1.0;
        for (Py_ssize_t i = 0; i < n; i++) x[i] += scale * R->p[i];
        t += scale * dtt;
        double rnorm = fabs(dn);
        for (Py_ssize_t i = 0; i < n; i++)
            if (!(fabs(R->g[i]) <= rnorm)) rnorm = fabs(R->g[i]);
        double stepmax = scale * (big > fabs(dtt) ? big : fabs(dtt));
        if (stepmax <= step_tol && rnorm <= 1e-9) {
            conv = 1;
            break;
        }
        if (it >= 3 && rnorm > 0.5 * res_prev) break;
        res_prev = rnorm;
    }
    if (!conv || !isfinite(t)) return 0;
    double lam = S->lam0 + t * S->dlam;
    rod_phase(R, x, S->phi0 + t * S->dphi);
    rod_grad_hess(R, x, lam);
    /* a regular fold: lambda_1 = 0 (to 1e-3 of lambda_2), lambda_2 clearly positive */
    double lo, l1 = kth_eigen(n, R->h, 1, &lo);
    double l2 = n > 1 ? kth_eigen(n, R->h, 2, &lo) : INFINITY;
    if (!(l2 > 1e-12 * (1.0 + max_abs(n, R->h))) || !(fabs(l1) <= FOLD_EIG_RATIO * l2)) return 0;
    *t_io = t;
    return 1;
}

enum {
    SEG_DONE = 0,      /* reached the end of the segment (march: the last waypoint) */
    SEG_FOLD = 1,      /* the branch ends; march: stopped there (stop_at_fold) */
    SEG_STEPS = 2,     /* gave up after max_steps steps */
    MARCH_UNSTABLE = 3 /* (unused by the march itself: it relaxes an unstable start) */
};

/* continuation.advance for one member on one segment, from fraction *t (state th on the
 * branch there) to 1. On SEG_FOLD *t is where the fold is (th its state) and *t_fail the
 * end of its bracket; the caller snaps (or stops) and may call again from there. */
static int rod_advance(rod_t *R, double *th, const seg_t *S, double *t_io, double *t_fail_out,
                       const copts *o)
{
    const Py_ssize_t n = R->n;
    double lam1 = S->lam0 + S->dlam;
    double lam_ref = fabs(S->lam0) > fabs(lam1) ? fabs(S->lam0) : fabs(lam1);
    if (lam_ref < 1e-300) lam_ref = 1e-300;
    double u1 = fabs(S->dphi) / o->max_step, u2 = fabs(S->dlam) / (lam_ref * o->max_lambda_step);
    double units = u1 > u2 ? u1 : u2;
    if (!(units > 0.0)) {
        *t_io = 1.0;
        return SEG_DONE;
    }
    double h_max = 1.0 / units < 1.0 ? 1.0 / units : 1.0;
    double h_min = (o->min_step / o->max_step) / units;
    double t = *t_io, h = h_max, t_fail = INFINITY;
    for (long step = 0; step < o->max_steps; step++) {
        int bracketed = isfinite(t_fail);
        int verify = bracketed && (t_fail - t) < h_min;
        double t_try = verify ? t_fail : bracketed ? 0.5 * (t + t_fail) : (t + h < 1.0 ? t + h : 1.0);
        rod_tangent(R, th, S->phi0 + t * S->dphi, S->lam0 + t * S->dlam, S->dphi, S->dlam, R->tau);
        double dt = bracketed ? 0.0 : t_try - t;
        for (Py_ssize_t i = 0; i < n; i++) R->th1[i] = th[i] + dt * R->tau[i];
        int conv = rod_newton(R, R->th1, S->phi0 + t_try * S->dphi, S->lam0 + t_try * S->dlam,
                              o->step_iter, o->xtol, o->newton_max_step);
        double jump = max_abs_diff(n, R->th1, th);
        if (conv && jump <= o->jump_tol) {
            double t_prev = t;
            memcpy(th, R->th1, sizeof(double) * (size_t)n);
            t = t_try;
            if (!bracketed) h = 2.0 * h < h_max ? 2.0 * h : h_max;
            if (verify) { /* the bracket was no fold, only a steep stretch */
                t_fail = INFINITY;
                h = t_try - t_prev > 4.0 * h_min ? t_try - t_prev : 4.0 * h_min;
            }
            if (t_try >= 1.0) {
                *t_io = 1.0;
                return SEG_DONE;
            }
            continue;
        }
        int fresh = !bracketed;
        if (fresh) h *= 0.5;
        int suspect = fresh && !conv;
        int tiny = fresh && h < h_min;
        if (suspect || tiny) t_fail = t_try;
        if (bracketed && !verify) t_fail = t_try;
        int fold = verify;
        if (suspect) {
            double t_star = t;
            int found = rod_fold(R, th, &t_star, S, R->x);
            found = found && t_star >= t - 1e-12 && t_star <= t_fail + 1e-12 &&
                    max_abs_diff(n, R->x, th) <= 4.0 * o->jump_tol + 0.2;
            if (found) {
                memcpy(th, R->x, sizeof(double) * (size_t)n);
                t = t_star;
                t_fail = t_star + h_min < 1.0 ? t_star + h_min : 1.0;
                fold = 1;
            } else if (h >= h_min) {
                t_fail = INFINITY; /* no fold in the bracket: the step was only too long */
            }
        }
        if (fold) {
            *t_io = t;
            *t_fail_out = t_fail;
            return SEG_FOLD;
        }
    }
    *t_io = t;
    return SEG_STEPS;
}

static int rod_stable(rod_t *R, const double *th, double phi, double lam)
{
    rod_phase(R, th, phi);
    rod_grad_hess(R, th, lam);
    return ldl(R->n, R->h, R->d);
}

/* Branch changes met by a march (continuation.BranchEvent), kept for the caller. */
enum { EV_SNAP = 0, EV_BIFURCATION = 1, EV_FOLD = 2 };

typedef struct {
    int start;          /* the relaxation of an unstable start (not on a segment) */
    Py_ssize_t seg;
    double t, phi, lam, tip_before, tip_after, margin;
    int kind;
    Py_ssize_t theta_at; /* offset of theta_before, theta_after in the event store */
} event_t;

typedef struct {
    event_t *ev;
    Py_ssize_t count, cap;
    double *theta;
    Py_ssize_t tcount, tcap;
    int oom;
} events_t;

static void events_free(events_t *E)
{
    free(E->ev);
    free(E->theta);
}

static event_t *events_add(events_t *E, Py_ssize_t n, const double *before, const double *after)
{
    if (E->count == E->cap) {
        Py_ssize_t cap = E->cap ? 2 * E->cap : 8;
        event_t *ev = (event_t *)realloc(E->ev, sizeof(event_t) * (size_t)cap);
        if (ev == NULL) {
            E->oom = 1;
            return NULL;
        }
        E->ev = ev;
        E->cap = cap;
    }
    if (E->tcount + 2 * n > E->tcap) {
        Py_ssize_t cap = E->tcap ? 2 * E->tcap : 16 * n;
        while (cap < E->tcount + 2 * n) cap *= 2;
        double *th = (double *)realloc(E->theta, sizeof(double) * (size_t)cap);
        if (th == NULL) {
            E->oom = 1;
            return NULL;
        }
        E->theta = th;
        E->tcap = cap;
    }
    event_t *e = &E->ev[E->count++];
    memset(e, 0, sizeof(*e));
    e->theta_at = E->tcount;
    memcpy(E->theta + E->tcount, before, sizeof(double) * (size_t)n);
    memcpy(E->theta + E->tcount + n, after, sizeof(double) * (size_t)n);
    E->tcount += 2 * n;
    return e;
}

static double sgn(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0; }

/* continuation._relax for one member: th is at the end of its branch (fraction t_b of S;
 * the bracket ends at t_a). Stop there (stop_at_fold: a "fold" event), or snap: relax
 * from th kicked along the critical eigenvector (downhill; at a pitchfork toward the way
 * the robot leans, or a positive tip angle; past a symmetric point skip further along the
 * path first). Records the event; returns the path fraction relaxed at (th: the result). */
static double rod_relax(rod_t *R, double *th, double t_b, double t_a, const seg_t *S,
                        const copts *o, int stop_at_fold, double skip, Py_ssize_t seg, int start,
                        events_t *E)
{
    const Py_ssize_t n = R->n;
    double *before = R->x, *v = R->v;
    memcpy(before, th, sizeof(double) * (size_t)n);
    double phi_b = S->phi0 + t_b * S->dphi, lam_b = S->lam0 + t_b * S->dlam;
    rod_phase(R, before, phi_b);
    rod_grad_hess(R, before, lam_b);
    double margin = smallest_eigen(n, R->h, v, R->e, R->y);
    double t_mid = 0.5 * (t_b + t_a);
    double phi_m = S->phi0 + t_mid * S->dphi, lam_m = S->lam0 + t_mid * S->dlam;
    if (stop_at_fold) {
        event_t *e = events_add(E, n, before, before);
        if (e) *e = (event_t){start, seg, t_mid, phi_m, lam_m, before[n - 1], NAN, margin,
                              EV_FOLD, e->theta_at};
        return t_a;
    }
    double phi_a = S->phi0 + t_a * S->dphi, lam_a = S->lam0 + t_a * S->dlam;
    double cubic = 0.0, vmax = 0.0, msum = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double mu = lam_a * R->wn[i];
        cubic += mu * sin(phi_a - R->psi[i] - before[i]) * v[i] * v[i] * v[i];
        msum += fabs(mu);
        if (fabs(v[i]) > vmax) vmax = fabs(v[i]);
    }
    int symmetric = fabs(cubic) <= 1e-3 * msum * vmax * vmax * vmax;
    rod_phase(R, before, phi_a);
    rod_grad_hess(R, before, lam_a);
    double lam_after = smallest_eigen(n, R->h, NULL, R->e, R->y);
    int saddle = lam_after < -1e-6 * (1.0 + fabs(margin));
    double lean = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) lean += v[i] * before[i];
    int leaning = fabs(lean) > 1e-6;
    double lean_sign = leaning ? sgn(lean) : 1.0;
    double sign = (saddle || symmetric) ? ((symmetric && !leaning) ? 1.0 : lean_sign) : -sgn(cubic);
    if (skip > 0.0 && symmetric) {
        t_a = t_a + skip < 1.0 ? t_a + skip : 1.0;
        phi_a = S->phi0 + t_a * S->dphi;
        lam_a = S->lam0 + t_a * S->dlam;
    }
    for (Py_ssize_t i = 0; i < n; i++) th[i] = before[i] + o->kick * sign * v[i];
    int stable = 0;
    rod_minimize(R, th, phi_a, lam_a, o->xtol, 500, 0.5, 0.05, &stable);
    double jump = fabs(th[n - 1] - before[n - 1]);
    int kind = (jump >= o->snap_min_jump && !symmetric) ? EV_SNAP : EV_BIFURCATION;
    event_t *e = events_add(E, n, before, th);
    if (e) *e = (event_t){start, seg, t_mid, phi_m, lam_m, before[n - 1], th[n - 1], margin,
                          kind, e->theta_at};
    return t_a;
}

static double h_max_of(const seg_t *S, const copts *o)
{
    double lam1 = S->lam0 + S->dlam;
    double lam_ref = fabs(S->lam0) > fabs(lam1) ? fabs(S->lam0) : fabs(lam1);
    if (lam_ref < 1e-300) lam_ref = 1e-300;
    double u1 = fabs(S->dphi) / o->max_step, u2 = fabs(S->dlam) / (lam_ref * o->max_lambda_step);
    double units = u1 > u2 ? u1 : u2;
    return units > 0.0 ? (1.0 / units < 1.0 ? 1.0 / units : 1.0) : 1.0;
}

typedef struct {
    int status;
    Py_ssize_t seg; /* the segment (waypoints seg -> seg + 1) where it stopped */
    double t;
} march_t;

/* continuation.follow for one member from waypoint seg0 (fraction t0 of its segment):
 * a direct corrector step to each waypoint, the adaptive advance where that fails, a snap
 * at every branch end (or a stop at the first, stop_at_fold). An unstable start is
 * relaxed first (check_start). out (K, n), when not NULL, receives the state at each
 * waypoint reached; events, the branch changes. */
static march_t rod_march(rod_t *R, double *th, const double *phis, const double *lams,
                         Py_ssize_t K, Py_ssize_t seg0, double t0, int check_start,
                         int stop_at_fold, const copts *o, double *out, events_t *E)
{
    const Py_ssize_t n = R->n;
    march_t res = {SEG_DONE, seg0, t0};
    if (check_start) {
        Py_ssize_t j = seg0 + 1 < K ? seg0 + 1 : seg0;
        seg_t S0 = {phis[seg0] + t0 * (phis[j] - phis[seg0]),
                    lams[seg0] + t0 * (lams[j] - lams[seg0]), 0.0, 0.0};
        if (!rod_stable(R, th, S0.phi0, S0.lam0))
            rod_relax(R, th, 0.0, 0.0, &S0, o, 0, 0.0, seg0, 1, E);
        if (out != NULL && t0 == 0.0) memcpy(out + seg0 * n, th, sizeof(double) * (size_t)n);
    }
    double t = t0;
    for (Py_ssize_t i = seg0; i + 1 < K; i++) {
        seg_t S = {phis[i], lams[i], phis[i + 1] - phis[i], lams[i + 1] - lams[i]};
        int direct = 0;
        if (t == 0.0) {
            rod_tangent(R, th, S.phi0, S.lam0, S.dphi, S.dlam, R->tau);
            for (Py_ssize_t j = 0; j < n; j++) R->th1[j] = th[j] + R->tau[j];
            int conv = rod_newton(R, R->th1, phis[i + 1], lams[i + 1], o->waypoint_iter, o->xtol,
                                  o->newton_max_step);
            if (conv && max_abs_diff(n, R->th1, th) <= o->jump_tol) {
                memcpy(th, R->th1, sizeof(double) * (size_t)n);
                direct = 1;
            }
        }
        while (!direct) {
            double tf = INFINITY;
            int st = rod_advance(R, th, &S, &t, &tf, o);
            if (st == SEG_DONE) break;
            if (st == SEG_STEPS) {
                res.status = SEG_STEPS;
                res.seg = i;
                res.t = t;
                return res;
            }
            double ta = rod_relax(R, th, t, tf, &S, o, stop_at_fold, 0.5 * h_max_of(&S, o), i, 0,
                                  E);
            if (stop_at_fold) {
                res.status = SEG_FOLD;
                res.seg = i;
                res.t = t;
                return res;
            }
            if (ta >= 1.0) break;
            t = ta;
        }
        t = 0.0;
        if (out != NULL) memcpy(out + (i + 1) * n, th, sizeof(double) * (size_t)n);
    }
    res.seg = K - 1;
    res.t = 0.0;
    return res;
}

static int parse_copts(PyObject *tuple, copts *o)
{
    double ms, mls, mins, jt, xt, kick, smj, nms;
    int wi, si;
    long mx;
    if (!PyArg_ParseTuple(tuple, "ddddddddiil", &ms, &mls, &mins, &jt, &xt, &kick, &smj, &nms,
                          &wi, &si, &mx))
        return -1;
    if (!(ms > 0.0) || !(mls > 0.0) || !(mins > 0.0) || !(jt > 0.0) || !(xt > 0.0) ||
        !(kick > 0.0) || !(smj >= 0.0) || !(nms > 0.0) || wi < 1 || si < 1 || mx < 1) {
        PyErr_SetString(PyExc_ValueError, "continuation options must be positive");
        return -1;
    }
    *o = (copts){ms, mls, mins, jt, xt, kick, smj, nms, wi, si, mx};
    return 0;
}

static PyObject *events_to_list(const events_t *E, Py_ssize_t n)
{
    PyObject *list = PyList_New(E->count);
    if (list == NULL) return NULL;
    for (Py_ssize_t i = 0; i < E->count; i++) {
        const event_t *e = &E->ev[i];
        PyObject *tb = PyBytes_FromStringAndSize((const char *)(E->theta + e->theta_at),
                                                 (Py_ssize_t)sizeof(double) * n);
        PyObject *ta = PyBytes_FromStringAndSize((const char *)(E->theta + e->theta_at + n),
                                                 (Py_ssize_t)sizeof(double) * n);
        PyObject *item = (tb && ta) ? Py_BuildValue("(inddddddiOO)", e->start, e->seg, e->t,
                                                    e->phi, e->lam, e->tip_before, e->tip_after,
                                                    e->margin, e->kind, tb, ta)
                                    : NULL;
        Py_XDECREF(tb);
        Py_XDECREF(ta);
        if (item == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SET_ITEM(list, i, item);
    }
    return list;
}

static const char march_doc[] =
    "march(theta, psi, wn, phis, lams, out, seg0, t0, check_start, stop_at_fold, options)\n"
    "  -> (status, seg, t, newton_iterations, events)\n"
    "\n"
    "Follow one robot's stable branch through the waypoints (phis, lams) (K,) from segment\n"
    "seg0, fraction t0, state theta (n,) (in place); out (K, n) receives the state at each\n"
    "waypoint reached. wn: (n,) w / n^2. options: (max_step, max_lambda_step, min_step,\n"
    "jump_tol, xtol, kick, snap_min_jump, newton_max_step, waypoint_iter, step_iter,\n"
    "max_steps). status: 0 done, 1 stopped at a fold on segment seg (stop_at_fold), 2 step\n"
    "limit on segment seg at fraction t. events: (start, seg, t, phi, lam, tip_before,\n"
    "tip_after, margin, kind (0 snap, 1 bifurcation, 2 fold), theta_before, theta_after)\n"
    "with the two states as float64 bytes.";

static PyObject *py_march(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *o_th, *o_psi, *o_wn, *o_phis, *o_lams, *o_out, *o_opts;
    Py_ssize_t seg0;
    double t0;
    int check_start, stop_at_fold;
    if (!PyArg_ParseTuple(args, "OOOOOOndppO", &o_th, &o_psi, &o_wn, &o_phis, &o_lams, &o_out,
                          &seg0, &t0, &check_start, &stop_at_fold, &o_opts))
        return NULL;
    copts o;
    if (parse_copts(o_opts, &o) < 0) return NULL;
    buf_t b[6];
    memset(b, 0, sizeof(b));
    events_t E;
    memset(&E, 0, sizeof(E));
    PyObject *result = NULL;
    double *mem = NULL;
    if (buf_get(o_th, &b[0], 'd', -1, 1, "theta") < 0) goto done;
    Py_ssize_t n = buf_count(&b[0]);
    if (n < 1 || buf_get(o_psi, &b[1], 'd', n, 0, "psi") < 0 ||
        buf_get(o_wn, &b[2], 'd', n, 0, "wn") < 0 ||
        buf_get(o_phis, &b[3], 'd', -1, 0, "phis") < 0)
        goto done;
    Py_ssize_t K = buf_count(&b[3]);
    if (buf_get(o_lams, &b[4], 'd', K, 0, "lams") < 0 ||
        buf_get(o_out, &b[5], 'd', K * n, 1, "out") < 0)
        goto done;
    if (K < 1 || seg0 < 0 || seg0 >= K || !(t0 >= 0.0 && t0 <= 1.0)) {
        PyErr_SetString(PyExc_ValueError, "march: bad start (seg0, t0) or no waypoints");
        goto done;
    }
    mem = (double *)malloc(sizeof(double) * ROD_SCRATCH * (size_t)n);
    if (mem == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    rod_t R;
    rod_init(&R, n, (const double *)b[1].view.buf, (const double *)b[2].view.buf, mem);
    march_t m;
    Py_BEGIN_ALLOW_THREADS
    m = rod_march(&R, (double *)b[0].view.buf, (const double *)b[3].view.buf,
                  (const double *)b[4].view.buf, K, seg0, t0, check_start, stop_at_fold, &o,
                  (double *)b[5].view.buf, &E);
    Py_END_ALLOW_THREADS
    if (E.oom) {
        PyErr_NoMemory();
        goto done;
    }
    PyObject *events = events_to_list(&E, n);
    if (events == NULL) goto done;
    result = Py_BuildValue("(indlN)", m.status, m.seg, m.t, R.newton_iterations, events);
done:
    free(mem);
    events_free(&E);
    for (int i = 0; i < 6; i++) buf_release(&b[i]);
    return result;
}

/* ------------------------------------------------------------------------------------ */
/* Workspaces (model/workspace.py) */

/* workspace.refine_extreme: the extreme sample, improved by the parabola through its
 * neighbours. Returns its index. */
static Py_ssize_t refine_extreme(const double *x, const double *y, Py_ssize_t N, int maximum,
                                 double *xe, double *ye)
{
    Py_ssize_t k = 0;
    double best = maximum ? y[0] : -y[0];
    for (Py_ssize_t i = 1; i < N; i++) {
        double v = maximum ? y[i] : -y[i];
        if (v > best) {
            best = v;
            k = i;
        }
    }
    *xe = x[k];
    *ye = y[k];
    if (0 < k && k < N - 1) {
        double x0 = x[k - 1], x1 = x[k], x2 = x[k + 1];
        double s = maximum ? 1.0 : -1.0;
        double y0 = s * y[k - 1], y1 = s * y[k], y2 = s * y[k + 1];
        double d01 = x1 - x0, d12 = x2 - x1, d02 = x2 - x0;
        if ((d01 > 0 && d12 > 0) || (d01 < 0 && d12 < 0)) {
            double c = ((y2 - y1) / d12 - (y1 - y0) / d01) / d02;
            double bb = (y2 - y1) / d12 - c * d12;
            if (c < 0) {
                double dx = -bb / (2 * c);
                double lim = fabs(d01) > fabs(d12) ? fabs(d01) : fabs(d12);
                if (fabs(dx) <= lim) {
                    double ym = y1 + bb * dx + c * dx * dx;
                    *xe = x1 + dx;
                    *ye = s * ym;
                }
            }
        }
    }
    return k;
}

/* workspace.refine_peaks for one member: Newton on d tip / d phi = 0 inside [lo, hi]. */
static int refine_peak(rod_t *R, double *th, double *phi_io, double lo, double hi, double lam,
                       const copts *o, double *tip_out)
{
    const Py_ssize_t n = R->n;
    double phi = *phi_io;
    int ok = 0;
    for (int it = 0; it < 10; it++) {
        int conv = rod_newton(R, th, phi, lam, 12, o->xtol, 0.5);
        rod_phase(R, th, phi);
        rod_grad_hess(R, th, lam);
        ldl(n, R->h, R->d);
        for (Py_ssize_t i = 0; i < n; i++) R->tau[i] = lam * R->wn[i] * R->cs[i];
        ldl_solve(n, R->d, R->tau, R->y, R->tau);
        for (Py_ssize_t i = 0; i < n; i++) {
            double om = 1.0 - R->tau[i];
            R->a[i] = -lam * R->wn[i] * R->sn[i] * om * om;
        }
        ldl_solve(n, R->d, R->a, R->y, R->a);
        double tpn = R->a[n - 1];
        double step = tpn == 0.0 ? 0.0 : -R->tau[n - 1] / tpn;
        double nw = phi + step;
        nw = nw < lo ? lo : nw > hi ? hi : nw;
        if (!(nw == nw)) nw = phi;
        for (Py_ssize_t i = 0; i < n; i++) th[i] += (nw - phi) * R->tau[i];
        double moved = fabs(nw - phi);
        phi = nw;
        ok = conv && moved <= 1e-12;
        if (ok) break;
    }
    int fin = rod_newton(R, th, phi, lam, 12, o->xtol, 0.5);
    double a = lo < hi ? lo : hi, b = lo < hi ? hi : lo;
    *phi_io = phi;
    *tip_out = th[n - 1];
    return ok && fin && phi > a && phi < b;
}

typedef struct {
    Py_ssize_t n, B, K, S;
    const double *psi;  /* (B, n) */
    const double *wn;   /* (n) */
    const double *lam;  /* (B) */
    const double *grid; /* (K) phi samples of one side, from 0 (>= 0) */
    const int64_t *sides;
    const double *ramp; /* (Q) Lambda fractions of the ramp (0 .. 1) */
    Py_ssize_t Q;
    copts o;
    double *tip0;                                   /* (B) */
    double *ext, *phi_ext, *snap_phi, *snap_tip;    /* (S, B) */
    uint8_t *status;                                /* (B): 0 ok, 1 needs the numpy path */
} ws_job;

/* One robot's workspace (workspace.workspace, compiled). Scratch: rod + 3 K + 2 Q + 3 n. */
static void ws_member(const ws_job *J, Py_ssize_t b, double *mem)
{
    const Py_ssize_t n = J->n, K = J->K, Q = J->Q;
    rod_t R;
    rod_init(&R, n, J->psi + b * n, J->wn, mem);
    double *th = mem + ROD_SCRATCH * n;
    double *start = th + n;
    double *best = start + n;
    double *ph = best + n;     /* K + 1 */
    double *tips = ph + K + 1; /* K + 1 */
    double *phis = tips + K + 1;
    double *rl = phis + K + 1; /* Q: the ramp's Lambda values */
    double *rp = rl + Q;       /* Q: its directions (0) */
    const double lam = J->lam[b];
    for (Py_ssize_t q = 0; q < Q; q++) {
        rl[q] = J->ramp[q] * lam;
        rp[q] = 0.0;
    }
    rl[Q - 1] = lam;
    for (Py_ssize_t i = 0; i < n; i++) th[i] = 0.0;
    events_t E;
    memset(&E, 0, sizeof(E));
    march_t m = rod_march(&R, th, rp, rl, Q, 0, 0.0, 1, 0, &J->o, NULL, &E);
    if (m.status != SEG_DONE || E.oom) {
        events_free(&E);
        J->status[b] = 1;
        return;
    }
    J->tip0[b] = th[n - 1];
    memcpy(start, th, sizeof(double) * (size_t)n);
    for (Py_ssize_t s = 0; s < J->S; s++) {
        const double sign = (double)J->sides[s];
        const int maximum = sign > 0;
        for (Py_ssize_t q = 0; q < K; q++) phis[q] = sign * J->grid[q];
        memcpy(th, start, sizeof(double) * (size_t)n);
        tips[0] = th[n - 1];
        /* the sweep: waypoint by waypoint, keeping the state at the extreme so far */
        Py_ssize_t reached = 1, kbest = 0;
        memcpy(best, th, sizeof(double) * (size_t)n);
        double snap_phi = NAN, snap_tip = NAN;
        double lam2[2] = {lam, lam};
        int failed = !rod_stable(&R, th, 0.0, lam);
        for (Py_ssize_t i = 0; !failed && i + 1 < K; i++) {
            double pp[2] = {phis[i], phis[i + 1]};
            E.count = 0;
            E.tcount = 0;
            march_t mm = rod_march(&R, th, pp, lam2, 2, 0, 0.0, 0, 1, &J->o, NULL, &E);
            if (E.oom) failed = 1;
            if (failed) break;
            if (mm.status == SEG_FOLD) {
                snap_phi = E.ev[E.count - 1].phi;
                snap_tip = E.ev[E.count - 1].tip_before;
                break;
            }
            if (mm.status != SEG_DONE) {
                failed = 1;
                break;
            }
            tips[reached] = th[n - 1];
            double v = maximum ? th[n - 1] : -th[n - 1];
            double bv = maximum ? tips[kbest] : -tips[kbest];
            if (v > bv) {
                kbest = reached;
                memcpy(best, th, sizeof(double) * (size_t)n);
            }
            reached++;
        }
        if (failed) {
            events_free(&E);
            J->status[b] = 1;
            return;
        }
        for (Py_ssize_t q = 0; q < reached; q++) ph[q] = phis[q];
        Py_ssize_t N = reached;
        if (snap_phi == snap_phi) {
            ph[N] = snap_phi;
            tips[N] = snap_tip;
            N++;
        }
        double xe, ye;
        Py_ssize_t k = refine_extreme(ph, tips, N, maximum, &xe, &ye);
        if (0 < k && k < reached - 1) {
            double lo = ph[k - 1] < ph[k + 1] ? ph[k - 1] : ph[k + 1];
            double hi = ph[k - 1] < ph[k + 1] ? ph[k + 1] : ph[k - 1];
            double px = xe, py;
            if (refine_peak(&R, best, &px, lo, hi, lam, &J->o, &py)) {
                xe = px;
                ye = py;
            }
        }
        Py_ssize_t o = s * J->B + b;
        J->ext[o] = ye;
        J->phi_ext[o] = xe;
        J->snap_phi[o] = snap_phi;
        J->snap_tip[o] = snap_tip;
    }
    events_free(&E);
    J->status[b] = 0;
}

static const char workspaces_doc[] =
    "workspaces(psi, wn, lam, grid, sides, ramp, tip0, ext, phi_ext, snap_phi, snap_tip,\n"
    "           status, options, threads)\n"
    "\n"
    "Workspaces of B robots (psi (B, n), lam (B,)): the field ramped up at phi = 0 through\n"
    "the Lambda fractions ramp (Q,), then each side s of sides swept through s * grid (K,)\n"
    "until its first fold. Writes tip0 (B,) and ext, phi_ext, snap_phi, snap_tip (S, B)\n"
    "(the extreme tip angle, where, and the fold; nan: none), status (B,) 1 where the\n"
    "numpy path must take over (a snap during the ramp, an unstable start, a step limit).";

static PyObject *py_workspaces(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *o[12], *o_opts;
    int threads;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOOi", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o_opts, &threads))
        return NULL;
    ws_job J;
    if (parse_copts(o_opts, &J.o) < 0) return NULL;
    buf_t b[12];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    if (buf_get(o[1], &b[1], 'd', -1, 0, "wn") < 0 || buf_get(o[2], &b[2], 'd', -1, 0, "lam") < 0)
        goto done;
    Py_ssize_t n = buf_count(&b[1]), B = buf_count(&b[2]);
    if (buf_get(o[0], &b[0], 'd', B * n, 0, "psi") < 0 ||
        buf_get(o[3], &b[3], 'd', -1, 0, "grid") < 0 ||
        buf_get(o[4], &b[4], 'q', -1, 0, "sides") < 0 ||
        buf_get(o[5], &b[5], 'd', -1, 0, "ramp") < 0)
        goto done;
    Py_ssize_t K = buf_count(&b[3]), S = buf_count(&b[4]), Q = buf_count(&b[5]);
    if (n < 1 || K < 1 || Q < 2) {
        PyErr_SetString(PyExc_ValueError, "workspaces: n, grid and ramp must not be empty");
        goto done;
    }
    if (buf_get(o[6], &b[6], 'd', B, 1, "tip0") < 0 ||
        buf_get(o[7], &b[7], 'd', S * B, 1, "ext") < 0 ||
        buf_get(o[8], &b[8], 'd', S * B, 1, "phi_ext") < 0 ||
        buf_get(o[9], &b[9], 'd', S * B, 1, "snap_phi") < 0 ||
        buf_get(o[10], &b[10], 'd', S * B, 1, "snap_tip") < 0 ||
        buf_get(o[11], &b[11], 'B', B, 1, "status") < 0)
        goto done;
    J.n = n;
    J.B = B;
    J.K = K;
    J.S = S;
    J.psi = (const double *)b[0].view.buf;
    J.wn = (const double *)b[1].view.buf;
    J.lam = (const double *)b[2].view.buf;
    J.grid = (const double *)b[3].view.buf;
    J.sides = (const int64_t *)b[4].view.buf;
    J.ramp = (const double *)b[5].view.buf;
    J.Q = Q;
    J.tip0 = (double *)b[6].view.buf;
    J.ext = (double *)b[7].view.buf;
    J.phi_ext = (double *)b[8].view.buf;
    J.snap_phi = (double *)b[9].view.buf;
    J.snap_tip = (double *)b[10].view.buf;
    J.status = (uint8_t *)b[11].view.buf;
    size_t per = (size_t)(ROD_SCRATCH + 3) * (size_t)n + 3 * (size_t)(K + 1) + 2 * (size_t)Q;
    int nt = set_threads(threads);
    int oom = 0;
    Py_BEGIN_ALLOW_THREADS
#ifdef _OPENMP
#pragma omp parallel num_threads(nt) if (B > 1 && nt > 1)
#endif
    {
        double *mem = (double *)malloc(sizeof(double) * per);
        if (mem == NULL) {
#ifdef _OPENMP
#pragma omp atomic write
#endif
            oom = 1;
        }
#ifdef _OPENMP
#pragma omp for schedule(dynamic, 4)
#endif
        for (Py_ssize_t m = 0; m < B; m++)
            if (mem != NULL) ws_member(&J, m, mem);
        free(mem);
    }
    Py_END_ALLOW_THREADS
    (void)nt;
    if (oom) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    for (int i = 0; i < 12; i++) buf_release(&b[i]);
    return result;
}

/* ==================================================================================== */

static PyObject *py_info(PyObject *self, PyObject *args)
{
    (void)self;
    (void)args;
    int openmp = 0, procs = 1;
#ifdef _OPENMP
    openmp = 1;
    procs = omp_get_num_procs();
#endif
    return Py_BuildValue("{s:i,s:O,s:i,s:i}", "api", KERNEL_API, "openmp",
                         openmp ? Py_True : Py_False, "procs", procs, "lanes", LANES);
}

static PyObject *py_small_sincos(PyObject *self, PyObject *arg)
{
    (void)self;
    double x = PyFloat_AsDouble(arg);
    if (x == -1.0 && PyErr_Occurred()) return NULL;
    return Py_BuildValue("(dd)", ksin(x), kcos(x));
}

static PyMethodDef methods[] = {
    {"map_rows", py_map_rows, METH_VARARGS, map_rows_doc},
    {"march", py_march, METH_VARARGS, march_doc},
    {"workspaces", py_workspaces, METH_VARARGS, workspaces_doc},
    {"info", py_info, METH_NOARGS, "Build facts: api, openmp, procs, lanes."},
    {"small_sincos", py_small_sincos, METH_O,
     "small_sincos(x) -> (sin x, cos x) by the kernels' polynomials (|x| <= pi/4; tests)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ckernels", "Compiled kernels of amscr_ros.model (private).", -1,
    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__ckernels(void) { return PyModule_Create(&module); }
