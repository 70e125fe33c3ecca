/*
 * dynagen's compiled whole-horizon integrator: RODAS4 with step-size control and dense output.
 *
 * This file is appended to the C that CasADi generates for two functions of one ODE
 * x' = f(t, x, p):
 *   dg_rhs(t, x, p) -> f                     (n)
 *   dg_jac(t, x, p) -> (f, [df/dx, df/dt])    (n, n x (n+1), dense, column-major)
 * so that every right-hand side and Jacobian evaluation is a plain C call: no interpreter,
 * no virtual machine, no allocation inside the loop. The whole horizon, with all output
 * times, is one call from Python (ctypes releases the GIL, so batches run on all cores).
 *
 * The method is RODAS4 of Hairer & Wanner (Solving ODEs II, sec. IV.7): a Rosenbrock
 * method of order 4 with an embedded order-3 solution, L-stable and stiffly accurate, for
 * the stiff closed loops (fast modes K_d M^-1 ~ 1e4 1/s). It is written in Hairer's
 * transformed variables, W k_i = f(t + c_i h, y + sum a_ij k_j) + sum (c_ij / h) k_j
 * + h d_i df/dt with W = I / (h gamma) - J, y_new = y + sum m_i k_i, error = k_6.
 * The exact Jacobian is one CasADi-differentiated call per accepted step, taken at the
 * new point (it returns f there too, the next step's first stage). Output times between
 * steps use RODAS4's continuous extension of order 3.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <stdatomic.h>
#ifdef _OPENMP
#include <omp.h>
#endif

/* Hairer & Wanner's RODAS4 coefficients (rodas.f, METH = 1). */
static const double R_GAMMA = 0.25;
static const double R_C2 = 0.386, R_C3 = 0.21, R_C4 = 0.63;
static const double R_D1 = 0.25, R_D2 = -0.1043, R_D3 = 0.1035, R_D4 = -0.0362;
static const double R_A21 = 1.544;
static const double R_A31 = 0.9466785280815826, R_A32 = 0.2557011698983284;
static const double R_A41 = 3.314825187068521, R_A42 = 2.896124015972201, R_A43 = 0.9986419139977817;
static const double R_A51 = 1.221224509226641, R_A52 = 6.019134481288629, R_A53 = 12.53708332932087,
                    R_A54 = -0.6878860361058950;
static const double R_C21 = -5.6688;
static const double R_C31 = -2.430093356833875, R_C32 = -0.2063599157091915;
static const double R_C41 = -0.1073529058151375, R_C42 = -9.594562251023355, R_C43 = -20.47028614809616;
static const double R_C51 = 7.496443313967647, R_C52 = -10.24680431464352, R_C53 = -33.99990352819905,
                    R_C54 = 11.70890893206160;
static const double R_C61 = 8.083246795921522, R_C62 = -7.981132988064893, R_C63 = -31.52159432874371,
                    R_C64 = 16.31930543123136, R_C65 = -6.058818238834054;
/* Dense output coefficients (rodas.f's D2j, D3j). */
static const double R_H21 = 10.12623508344586, R_H22 = -7.487995877610167, R_H23 = -34.80091861555747,
                    R_H24 = -7.992771707568823, R_H25 = 1.025137723295662;
static const double R_H31 = -0.6762803392801253, R_H32 = 6.087714651680015, R_H33 = 16.43084320892478,
                    R_H34 = 24.76722511418386, R_H35 = -6.594389125716872;

enum {
  DG_OK = 0,
  DG_ERR_MEMORY = -1,
  DG_ERR_MAX_STEPS = -2,
  DG_ERR_STEP_TOO_SMALL = -3,
  DG_ERR_MAX_STATE = -4,
  DG_ERR_BAD_ARGUMENT = -5
};

typedef struct {
  int n;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  const double *p;
  double t;
} dg_ctx;

static int dg_eval_f(dg_ctx *c, double t, const double *x, double *f) {
  c->t = t;
  c->arg[0] = &c->t;
  c->arg[1] = x;
  c->arg[2] = c->p;
  c->res[0] = f;
  return dg_rhs(c->arg, c->res, c->iw, c->w, 0);
}

static int dg_eval_fj(dg_ctx *c, double t, const double *x, double *f, double *jac) {
  c->t = t;
  c->arg[0] = &c->t;
  c->arg[1] = x;
  c->arg[2] = c->p;
  c->res[0] = f;
  c->res[1] = jac;
  return dg_jac(c->arg, c->res, c->iw, c->w, 0);
}

/* The work sizes of dg_rhs and dg_jac together: one work array serves both. */
static void dg_work_sizes(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w) {
  casadi_int a2, r2, i2, w2;
  dg_rhs_work(sz_arg, sz_res, sz_iw, sz_w);
  dg_jac_work(&a2, &r2, &i2, &w2);
  if (a2 > *sz_arg) *sz_arg = a2;
  if (r2 > *sz_res) *sz_res = r2;
  if (i2 > *sz_iw) *sz_iw = i2;
  if (w2 > *sz_w) *sz_w = w2;
}

static int dg_all_finite(const double *v, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* LU with partial pivoting of the column-major n x n matrix a, in place; 0 if a pivot vanished. */
static int dg_lu(double *a, int *piv, int n) {
  for (int k = 0; k < n; ++k) {
    int m = k;
    double best = fabs(a[k + k * n]);
    for (int i = k + 1; i < n; ++i) {
      double v = fabs(a[i + k * n]);
      if (v > best) { best = v; m = i; }
    }
    piv[k] = m;
    if (!(best > 0.0) || !isfinite(best)) return 0;
    if (m != k)
      for (int j = 0; j < n; ++j) {
        double tmp = a[k + j * n]; a[k + j * n] = a[m + j * n]; a[m + j * n] = tmp;
      }
    double inv = 1.0 / a[k + k * n];
    for (int i = k + 1; i < n; ++i) a[i + k * n] *= inv;
    for (int j = k + 1; j < n; ++j) {
      double akj = a[k + j * n];
      if (akj != 0.0)
        for (int i = k + 1; i < n; ++i) a[i + j * n] -= a[i + k * n] * akj;
    }
  }
  return 1;
}

static void dg_lu_solve(const double *a, const int *piv, int n, double *b) {
  /* dg_lu swaps whole rows, L included, so all the row swaps come before the substitution. */
  for (int k = 0; k < n; ++k) {
    int m = piv[k];
    if (m != k) { double tmp = b[k]; b[k] = b[m]; b[m] = tmp; }
  }
  for (int k = 0; k < n; ++k)
    for (int i = k + 1; i < n; ++i) b[i] -= a[i + k * n] * b[k];
  for (int k = n - 1; k >= 0; --k) {
    b[k] /= a[k + k * n];
    for (int i = 0; i < k; ++i) b[i] -= a[i + k * n] * b[k];
  }
}

/*
 * Integrate from tgrid[0] to tgrid[nt-1], writing the state at every tgrid[k] to out[k*n ...].
 *
 * adaptive = 1: error-controlled steps (rtol, atol[n]: the usual weighted RMS norm of the
 * embedded error, with one absolute tolerance per state), first step h0 (<= 0: 1e-6 of the span), at most hmax (<= 0: no bound).
 * adaptive = 0: fixed steps h0 (the last one shortened to land on the end); for order tests.
 * stats: accepted steps, rejected steps, f evaluations, Jacobian evaluations, LU factorizations.
 * On failure returns a negative code and the time reached in *t_fail.
 */
#if defined(__GNUC__) || defined(__clang__)
#define DG_EXPORT __attribute__((visibility("default")))
#else
#define DG_EXPORT
#endif

/* The output rows written so far, for a thread that computes outputs alongside (dg_integrate_outputs):
   published after the rows are written (release), read before they are (acquire). */
typedef _Atomic int dg_published;

static int dg_run(const double *x0, const double *p, const double *tgrid, int nt, double rtol, const double *atol,
                  double h0, double hmax, long max_steps, int adaptive, double max_state, double *out,
                  long *stats, double *t_fail, dg_published *published);

DG_EXPORT int dg_integrate(const double *x0, const double *p, const double *tgrid, int nt, double rtol, const double *atol,
                 double h0, double hmax, long max_steps, int adaptive, double max_state, double *out,
                 long *stats, double *t_fail) {
  return dg_run(x0, p, tgrid, nt, rtol, atol, h0, hmax, max_steps, adaptive, max_state, out, stats, t_fail, NULL);
}

static int dg_run(const double *x0, const double *p, const double *tgrid, int nt, double rtol, const double *atol,
                  double h0, double hmax, long max_steps, int adaptive, double max_state, double *out,
                  long *stats, double *t_fail, dg_published *published) {
  const int n = DG_NX;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  dg_work_sizes(&sz_arg, &sz_res, &sz_iw, &sz_w);
  for (int i = 0; i < 5; ++i) stats[i] = 0;
  *t_fail = tgrid[0];
  if (nt < 2) return DG_ERR_BAD_ARGUMENT;
  for (int k = 1; k < nt; ++k)
    if (!(tgrid[k] > tgrid[k - 1])) return DG_ERR_BAD_ARGUMENT;

  /* One block: 16 vectors of n, three n x (n+1) Jacobian-sized matrices, the work arrays. */
  size_t nd = (size_t)16 * n + (size_t)3 * n * (n + 1) + (size_t)sz_w;
  double *mem = (double *)calloc(nd, sizeof(double));
  int *piv = (int *)calloc((size_t)n, sizeof(int));
  casadi_int *iw = (casadi_int *)calloc((size_t)(sz_iw > 0 ? sz_iw : 1), sizeof(casadi_int));
  const casadi_real **arg = (const casadi_real **)calloc((size_t)sz_arg, sizeof(casadi_real *));
  casadi_real **res = (casadi_real **)calloc((size_t)sz_res, sizeof(casadi_real *));
  if (!mem || !piv || !iw || !arg || !res) {
    free(mem); free(piv); free(iw); free((void *)arg); free(res);
    return DG_ERR_MEMORY;
  }
  double *y = mem, *ynew = y + n, *f0 = ynew + n, *f1 = f0 + n, *u = f1 + n, *fu = u + n;
  double *k1 = fu + n, *k2 = k1 + n, *k3 = k2 + n, *k4 = k3 + n, *k5 = k4 + n, *k6 = k5 + n;
  double *jac0 = k6 + n, *jac1 = jac0 + (size_t)n * (n + 1), *W = jac1 + (size_t)n * (n + 1);
  double *work = W + (size_t)n * (n + 1);
  dg_ctx ctx = {n, arg, res, iw, work, p, 0.0};

  const double t0 = tgrid[0], tend = tgrid[nt - 1], span = tend - t0;
  double t = t0;
  double h = h0 > 0.0 ? h0 : 1e-6 * span;
  if (hmax <= 0.0) hmax = span;
  if (h > hmax) h = hmax;
  int code = DG_OK, rejected = 0, k_out = 1;
  double h_acc = 0.0, err_acc = 1.0;
  memcpy(y, x0, (size_t)n * sizeof(double));
  memcpy(out, x0, (size_t)n * sizeof(double));
  if (published) atomic_store_explicit(published, 1, memory_order_release);

  if (dg_eval_fj(&ctx, t, y, f0, jac0) || !dg_all_finite(f0, n) || !dg_all_finite(jac0, n * (n + 1))) {
    code = DG_ERR_STEP_TOO_SMALL;
    goto done;
  }
  stats[2] += 1; stats[3] += 1;

  while (k_out < nt) {
    if (stats[0] + stats[1] >= max_steps) { code = DG_ERR_MAX_STEPS; break; }
    if (!adaptive) h = h0;
    if (t + h >= tend - 1e-13 * fabs(tend) || t + 1.0000001 * h >= tend) h = tend - t;
    if (!(h > 1e-14 * fmax(1.0, fabs(t)))) { code = DG_ERR_STEP_TOO_SMALL; break; }

    const double *ft = jac0 + (size_t)n * n;
    double fac = 1.0 / (h * R_GAMMA);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) W[i + j * n] = (i == j ? fac : 0.0) - jac0[i + j * n];
    stats[4] += 1;
    int ok = dg_lu(W, piv, n);
    if (ok) {
      double hd1 = h * R_D1, hd2 = h * R_D2, hd3 = h * R_D3, hd4 = h * R_D4;
      double hc21 = R_C21 / h, hc31 = R_C31 / h, hc32 = R_C32 / h, hc41 = R_C41 / h, hc42 = R_C42 / h,
             hc43 = R_C43 / h, hc51 = R_C51 / h, hc52 = R_C52 / h, hc53 = R_C53 / h, hc54 = R_C54 / h,
             hc61 = R_C61 / h, hc62 = R_C62 / h, hc63 = R_C63 / h, hc64 = R_C64 / h, hc65 = R_C65 / h;
      /* stage 1 */
      for (int i = 0; i < n; ++i) k1[i] = f0[i] + hd1 * ft[i];
      dg_lu_solve(W, piv, n, k1);
      /* stage 2 */
      for (int i = 0; i < n; ++i) u[i] = y[i] + R_A21 * k1[i];
      ok = !dg_eval_f(&ctx, t + R_C2 * h, u, fu);
      for (int i = 0; i < n; ++i) k2[i] = fu[i] + hd2 * ft[i] + hc21 * k1[i];
      dg_lu_solve(W, piv, n, k2);
      /* stage 3 */
      for (int i = 0; i < n; ++i) u[i] = y[i] + R_A31 * k1[i] + R_A32 * k2[i];
      ok = ok && !dg_eval_f(&ctx, t + R_C3 * h, u, fu);
      for (int i = 0; i < n; ++i) k3[i] = fu[i] + hd3 * ft[i] + hc31 * k1[i] + hc32 * k2[i];
      dg_lu_solve(W, piv, n, k3);
      /* stage 4 */
      for (int i = 0; i < n; ++i) u[i] = y[i] + R_A41 * k1[i] + R_A42 * k2[i] + R_A43 * k3[i];
      ok = ok && !dg_eval_f(&ctx, t + R_C4 * h, u, fu);
      for (int i = 0; i < n; ++i) k4[i] = fu[i] + hd4 * ft[i] + hc41 * k1[i] + hc42 * k2[i] + hc43 * k3[i];
      dg_lu_solve(W, piv, n, k4);
      /* stage 5 (c5 = 1, d5 = 0) */
      for (int i = 0; i < n; ++i) u[i] = y[i] + R_A51 * k1[i] + R_A52 * k2[i] + R_A53 * k3[i] + R_A54 * k4[i];
      ok = ok && !dg_eval_f(&ctx, t + h, u, fu);
      for (int i = 0; i < n; ++i) k5[i] = fu[i] + hc51 * k1[i] + hc52 * k2[i] + hc53 * k3[i] + hc54 * k4[i];
      dg_lu_solve(W, piv, n, k5);
      /* stage 6, the embedded solution's correction (c6 = 1, d6 = 0) */
      for (int i = 0; i < n; ++i) u[i] += k5[i];
      ok = ok && !dg_eval_f(&ctx, t + h, u, fu);
      for (int i = 0; i < n; ++i)
        k6[i] = fu[i] + hc61 * k1[i] + hc62 * k2[i] + hc63 * k3[i] + hc64 * k4[i] + hc65 * k5[i];
      dg_lu_solve(W, piv, n, k6);
      for (int i = 0; i < n; ++i) ynew[i] = u[i] + k6[i];
      stats[2] += 5;
      ok = ok && dg_all_finite(ynew, n);
    }

    double err = 0.0;
    if (ok && adaptive) {
      for (int i = 0; i < n; ++i) {
        double sk = atol[i] + rtol * fmax(fabs(y[i]), fabs(ynew[i]));
        double r = k6[i] / sk;
        err += r * r;
      }
      err = sqrt(err / n);
    }
    if (ok && (!adaptive || err <= 1.0)) {
      const double tnew = (h == tend - t) ? tend : t + h;
      /* The Jacobian for the next step, taken here (it gives f(tnew), the next first stage, too). */
      if (dg_eval_fj(&ctx, tnew, ynew, f1, jac1) || !dg_all_finite(f1, n) ||
          !dg_all_finite(jac1, n * (n + 1))) {
        ok = 0;
      } else {
        stats[2] += 1; stats[3] += 1;
        if (k_out < nt && tgrid[k_out] <= tnew) {
          /* RODAS4's own continuous extension (order 3, built from the stages, not from f, whose
             values a stiff system amplifies): y(t + s h) = (1-s) y + s (y_new + (1-s)(c2 + s c3)). */
          for (int i = 0; i < n; ++i) {
            u[i] = R_H21 * k1[i] + R_H22 * k2[i] + R_H23 * k3[i] + R_H24 * k4[i] + R_H25 * k5[i];
            fu[i] = R_H31 * k1[i] + R_H32 * k2[i] + R_H33 * k3[i] + R_H34 * k4[i] + R_H35 * k5[i];
          }
          while (k_out < nt && tgrid[k_out] <= tnew) {
            double th = (tgrid[k_out] - t) / h;
            if (th > 1.0) th = 1.0;
            double *o = out + (size_t)k_out * n;
            if (tgrid[k_out] == tnew)
              memcpy(o, ynew, (size_t)n * sizeof(double));
            else
              for (int i = 0; i < n; ++i) o[i] = (1 - th) * y[i] + th * (ynew[i] + (1 - th) * (u[i] + th * fu[i]));
            ++k_out;
          }
          if (published) atomic_store_explicit(published, k_out, memory_order_release);
        }
        for (int i = 0; i < n; ++i)
          if (!(fabs(ynew[i]) <= max_state)) { code = DG_ERR_MAX_STATE; t = tnew; goto done; }
        double *sw;
        sw = y; y = ynew; ynew = sw;
        sw = f0; f0 = f1; f1 = sw;
        sw = jac0; jac0 = jac1; jac1 = sw;
        t = tnew;
        stats[0] += 1;
        if (adaptive) {
          double grow = err > 0.0 ? 0.9 * pow(err, -0.25) : 6.0;
          /* Gustafsson's predictive controller (as in Hairer's RODAS): fewer rejections after growth. */
          if (h_acc > 0.0 && err > 0.0) {
            double gus = 0.9 * (h / h_acc) * pow(err * err / err_acc, -0.25);
            if (gus < grow) grow = gus;
          }
          h_acc = h;
          err_acc = fmax(1e-2, err);
          if (grow > 6.0) grow = 6.0;
          if (grow < 0.2) grow = 0.2;
          if (rejected && grow > 1.0) grow = 1.0;
          h = fmin(hmax, h * grow);
        }
        rejected = 0;
        continue;
      }
    }
    /* Rejected: the error was too large, or the step ran into non-finite values (shrink hard). */
    stats[1] += 1;
    rejected = 1;
    if (!adaptive) { code = DG_ERR_STEP_TOO_SMALL; break; }
    double shrink = ok ? fmax(0.2, 0.9 * pow(err, -0.25)) : 0.25;
    h *= shrink;
  }
done:
  *t_fail = t;
  free(mem); free(piv); free(iw); free((void *)arg); free(res);
  return code;
}

#ifdef DG_NY
/*
 * Everything a simulation reports on its grid, after the integration, in the same library:
 * y_k = dg_out(t_k, x_k, p) (DG_NY values per grid point: the plant state added back from error
 * coordinates, the controller's input, ...) for every row x_k of the integrated trajectory, split
 * across n_threads OpenMP threads when the library was built with OpenMP. Each thread has its own
 * work arrays, padded so that no two threads write one cache line, and every point runs the same C
 * code, so the numbers do not depend on the thread count. Returns nonzero if dg_out failed or memory
 * ran out.
 */
DG_EXPORT int dg_outputs(const double *tgrid, int nt, const double *traj, const double *p, double *y,
                         int n_threads) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  dg_out_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  int flag = 0;
  if (n_threads < 1) n_threads = 1;
#ifdef _OPENMP
  #pragma omp parallel num_threads(n_threads) reduction(||:flag) if(n_threads > 1 && nt > 64)
#endif
  {
    const casadi_real **a = (const casadi_real **)malloc((size_t)(sz_arg + 16) * sizeof(casadi_real *));
    casadi_real **r = (casadi_real **)malloc((size_t)(sz_res + 16) * sizeof(casadi_real *));
    casadi_int *iw = (casadi_int *)malloc((size_t)(sz_iw + 16) * sizeof(casadi_int));
    casadi_real *w = (casadi_real *)malloc((size_t)(sz_w + 16) * sizeof(casadi_real));
    int ok = a && r && iw && w;
    double tk = 0.0;
#ifdef _OPENMP
    #pragma omp for schedule(dynamic, 32)
#endif
    for (int k = 0; k < nt; ++k) {
      if (!ok) continue;
      tk = tgrid[k];
      a[8] = &tk;
      a[9] = traj + (size_t)k * DG_NX;
      a[10] = p;
      r[8] = y + (size_t)k * DG_NY;
      if (dg_out(a + 8, r + 8, iw + 8, w + 8, 0)) flag = 1;
    }
    if (!ok) flag = 1;
    free((void *)a); free(r); free(iw); free(w);
  }
  return flag;
}

static double dg_now(void);


/*
 * dg_integrate and dg_outputs at once: the calling thread integrates while a helper thread computes the
 * outputs of the rows already written, and when the integration ends the calling thread takes every row
 * the helper has not claimed. Rows are claimed one at a time through an atomic counter, and the calling
 * thread waits only for a row the helper is computing at that moment (a fraction of a microsecond): a
 * helper that is asleep or has no core (a busy machine) holds no row and is not waited for. It is detached
 * and finds, when it wakes, nothing left to claim; the block the two share is freed by the last to leave,
 * and the helper touches the caller's arrays only while it holds a claimed row, which the caller waits
 * for. Each row is the same C code as in dg_outputs: the same numbers. The integration's own time (the
 * calling thread's, start to end of the step loop) is returned in *seconds. n_threads < 2 (or no thread
 * could be started) computes the rows after the integration, on the calling thread.
 * Returns dg_integrate's code, or DG_ERR_OUTPUT if an output failed (after a successful integration).
 */
#define DG_ERR_OUTPUT (-6)

typedef struct {
  _Atomic int refs;      /* holders of this block: the caller and the helper */
  _Atomic int next;      /* the next row to claim */
  dg_published published;
  _Atomic int finished;  /* the integration has ended */
  _Atomic int in_flight; /* rows the helper is claiming or computing */
  _Atomic int out_flag;
  const double *tgrid, *traj, *p;
  double *y;
  int nt;
} dg_share;

typedef struct {
  const casadi_real **a;
  casadi_real **r;
  casadi_int *iw;
  casadi_real *w;
} dg_out_mem;

static int dg_out_alloc(dg_out_mem *m) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  dg_out_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  m->a = (const casadi_real **)malloc((size_t)(sz_arg + 16) * sizeof(casadi_real *));
  m->r = (casadi_real **)malloc((size_t)(sz_res + 16) * sizeof(casadi_real *));
  m->iw = (casadi_int *)malloc((size_t)(sz_iw + 16) * sizeof(casadi_int));
  m->w = (casadi_real *)malloc((size_t)(sz_w + 16) * sizeof(casadi_real));
  return m->a && m->r && m->iw && m->w;
}

static void dg_out_free(dg_out_mem *m) {
  free((void *)m->a); free(m->r); free(m->iw); free(m->w);
}

static int dg_out_row(dg_out_mem *m, const dg_share *sh, int k) {
  double tk = sh->tgrid[k];
  m->a[8] = &tk;
  m->a[9] = sh->traj + (size_t)k * DG_NX;
  m->a[10] = sh->p;
  m->r[8] = sh->y + (size_t)k * DG_NY;
  return dg_out(m->a + 8, m->r + 8, m->iw + 8, m->w + 8, 0);
}

static void dg_share_release(dg_share *sh) {
  if (atomic_fetch_sub(&sh->refs, 1) == 1) free(sh);
}

#if defined(_WIN32)
#define DG_HELPER 0
#else
#define DG_HELPER 1
#include <pthread.h>

static void dg_pause(void) {
  struct timespec ts = {0, 20000}; /* 20 us (with the kernel's timer slack, about 70 us) */
  nanosleep(&ts, NULL);
}

static void *dg_helper(void *arg) {
  dg_share *sh = (dg_share *)arg;
  dg_out_mem m;
  int ok = dg_out_alloc(&m);
  /* Without memory the helper does not help: the caller computes every row. */
  for (; ok;) {
    int k = atomic_load(&sh->next);
    if (k >= sh->nt) break;
    if (k >= atomic_load_explicit(&sh->published, memory_order_acquire)) {
      if (atomic_load(&sh->finished)) break;
      /* Nothing written yet: sleep rather than spin or yield (a yielding thread stays runnable), so that on
         a busy machine the helper takes no time from the integration; the integrator writes about a row a
         microsecond, a row's outputs take a fraction of that, so waking every few tens of microseconds
         keeps up. */
      dg_pause();
      continue;
    }
    /* Counted before the claim, so that a caller who takes the remaining rows after it sees the claim. */
    atomic_fetch_add(&sh->in_flight, 1);
    if (atomic_compare_exchange_strong(&sh->next, &k, k + 1) && dg_out_row(&m, sh, k))
      atomic_store(&sh->out_flag, 1);
    atomic_fetch_sub(&sh->in_flight, 1);
  }
  dg_out_free(&m);
  dg_share_release(sh);
  return NULL;
}
#endif

DG_EXPORT int dg_integrate_outputs(const double *x0, const double *p, const double *tgrid, int nt, double rtol,
                                   const double *atol, double h0, double hmax, long max_steps, int adaptive,
                                   double max_state, double *out, long *stats, double *t_fail, double *y,
                                   int n_threads, double *seconds) {
  *seconds = 0.0;
  dg_share *sh = (dg_share *)calloc(1, sizeof(dg_share));
  dg_out_mem m;
  if (!sh || !dg_out_alloc(&m)) {
    free(sh);
    return DG_ERR_MEMORY;
  }
  atomic_store(&sh->refs, 1);
  sh->tgrid = tgrid; sh->traj = out; sh->p = p; sh->y = y; sh->nt = nt;
  int helper = 0;
#if DG_HELPER
  if (n_threads > 1) {
    pthread_t th;
    pthread_attr_t attr;
    atomic_store(&sh->refs, 2);
    if (!pthread_attr_init(&attr)) {
      pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
      helper = !pthread_create(&th, &attr, dg_helper, sh);
      pthread_attr_destroy(&attr);
    }
    if (!helper) atomic_store(&sh->refs, 1);
  }
#endif
  double t0 = dg_now();
  int code = dg_run(x0, p, tgrid, nt, rtol, atol, h0, hmax, max_steps, adaptive, max_state, out, stats, t_fail,
                    &sh->published);
  *seconds = dg_now() - t0;
  atomic_store(&sh->finished, 1);
  /* Take every row the helper has not claimed, then wait for the one it may be computing. */
  int from = atomic_exchange(&sh->next, nt);
  int upto = atomic_load_explicit(&sh->published, memory_order_acquire);
  for (int k = from; k < upto; ++k)
    if (dg_out_row(&m, sh, k)) atomic_store(&sh->out_flag, 1);
  while (atomic_load(&sh->in_flight)) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }
  int failed = atomic_load(&sh->out_flag);
  dg_out_free(&m);
  dg_share_release(sh);
  if (code != 0) return code;
  return failed ? DG_ERR_OUTPUT : 0;
}
#endif

/*
 * What one step is made of, timed here in C (no call overhead): nanoseconds per evaluation of f, of
 * the Jacobian [df/dx, df/dt] (which returns f too), of the LU of W = I/(h gamma) - J, and of one
 * forward and back substitution, each the median of 5 blocks of reps calls at (t, x). For the
 * benchmarks' account of the floor, steps x cost per step. Returns nonzero on failure.
 */
static volatile double dg_sink;

static double dg_now(void) {
  struct timespec ts;
  timespec_get(&ts, TIME_UTC);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double dg_median5(double *v) {
  for (int i = 1; i < 5; ++i)
    for (int j = i; j > 0 && v[j] < v[j - 1]; --j) { double s = v[j]; v[j] = v[j - 1]; v[j - 1] = s; }
  return v[2];
}

DG_EXPORT int dg_step_costs(double t, const double *x, const double *p, int reps, double *ns) {
  const int n = DG_NX;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  dg_work_sizes(&sz_arg, &sz_res, &sz_iw, &sz_w);
  double *mem = (double *)calloc((size_t)(3 * n + 3 * n * (n + 1)) + (size_t)sz_w, sizeof(double));
  int *piv = (int *)calloc((size_t)n, sizeof(int));
  casadi_int *iw = (casadi_int *)calloc((size_t)(sz_iw > 0 ? sz_iw : 1), sizeof(casadi_int));
  const casadi_real **arg = (const casadi_real **)calloc((size_t)sz_arg, sizeof(casadi_real *));
  casadi_real **res = (casadi_real **)calloc((size_t)sz_res, sizeof(casadi_real *));
  int code = 0;
  if (!mem || !piv || !iw || !arg || !res || reps < 1) { code = 1; goto out; }
  double *f = mem, *b = f + n, *y = b + n, *jac = y + n, *W = jac + (size_t)n * (n + 1), *W0 = W + (size_t)n * (n + 1);
  double *work = W0 + (size_t)n * (n + 1);
  dg_ctx ctx = {n, arg, res, iw, work, p, 0.0};
  double blocks[5], sink = 0.0;
  memcpy(y, x, (size_t)n * sizeof(double));
  for (int part = 0; part < 4 && !code; ++part) {
    for (int blk = 0; blk < 5 && !code; ++blk) {
      double t0 = dg_now();
      for (int k = 0; k < reps; ++k) {
        if (part == 0) {
          code |= dg_eval_f(&ctx, t + 1e-9 * k, y, f);
          sink += f[0];
        } else if (part == 1) {
          code |= dg_eval_fj(&ctx, t + 1e-9 * k, y, f, jac);
          sink += jac[0];
        } else if (part == 2) {
          for (int i = 0; i < n * n; ++i) W[i] = W0[i];
          if (!dg_lu(W, piv, n)) code = 1;
          sink += W[0];
        } else {
          for (int i = 0; i < n; ++i) b[i] = f[i] + 1e-9 * k;
          dg_lu_solve(W, piv, n, b);
          sink += b[0];
        }
      }
      blocks[blk] = (dg_now() - t0) / reps * 1e9;
      if (part == 1 && blk == 4) {
        /* The Newton matrix of a typical step (h = 1e-3) for the LU and substitution timings. */
        for (int j = 0; j < n; ++j)
          for (int i = 0; i < n; ++i) W0[i + j * n] = (i == j ? 1.0 / (1e-3 * R_GAMMA) : 0.0) - jac[i + j * n];
        for (int i = 0; i < n * n; ++i) W[i] = W0[i];
        if (!dg_lu(W, piv, n)) code = 1;
      }
    }
    ns[part] = dg_median5(blocks);
  }
  dg_sink = sink;  /* keeps the timed work from being optimised away */
out:
  free(mem); free(piv); free(iw); free((void *)arg); free(res);
  return code;
}
