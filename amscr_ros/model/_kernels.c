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
#define KERNEL_API 1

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
    {"info", py_info, METH_NOARGS, "Build facts: api, openmp, procs, lanes."},
    {"small_sincos", py_small_sincos, METH_O,
     "small_sincos(x) -> (sin x, cos x) by the kernels' polynomials (|x| <= pi/4; tests)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ckernels",
                                    "Compiled kernels of amscr_ros.model (private).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return PyModule_Create(&module); }
