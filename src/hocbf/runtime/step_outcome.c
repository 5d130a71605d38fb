/* step_outcome.c: see step_outcome.h. Each function names the Python it states in C. */
#include "step_outcome.h"

#include <float.h>
#include <math.h>
#include <string.h>

#ifdef HOCBF_DAQP_IN_SUBDIR
#include <daqp/utils.h>
#else
#include "utils.h" /* DAQP: update_ldp / daqp_update_ldp */
#endif

#ifndef HOCBF_DAQP_NEW_API
#define HOCBF_DAQP_NEW_API 0
#endif

#if HOCBF_DAQP_NEW_API /* DAQP >= 0.6 */
#define HOCBF_UPDATE_ALL \
    (DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense)
#else
#define HOCBF_UPDATE_ALL (UPDATE_Rinv | UPDATE_M | UPDATE_v | UPDATE_d | UPDATE_sense)
#endif

static double row_norm(const double *a, int nz) { /* ||a||_inf, NaN entries left out */
    double s = 0.0;
    for (int j = 0; j < nz; ++j) s = fabs(a[j]) > s ? fabs(a[j]) : s;
    return s;
}

HOCBF_API double hocbf_row_scale(const double *a, int nz) {
    double s = row_norm(a, nz);
    return s >= HOCBF_ROW_NORM_FLOOR ? s : 1.0;
}

HOCBF_API double hocbf_residual(int nz, int k, const double *At, const double *blower,
                      const double *bupper, const double *z) {
    double worst = 0.0;
    for (int j = 0; j < nz; ++j) {
        if (!isfinite(z[j])) return INFINITY;
        double below = blower[j] - z[j], above = z[j] - bupper[j];
        if (below != below || above != above) return INFINITY;
        worst = below > worst ? below : worst;
        worst = above > worst ? above : worst;
    }
    for (int i = 0; i < k; ++i) {
        const double *a = At + i * nz;
        double gap = blower[nz + i] - hocbf_dot(a, z, nz);
        if (gap != gap) return INFINITY;
        if (gap > 0.0) {
            double scaled = gap / hocbf_row_scale(a, nz);
            worst = scaled > worst ? scaled : worst;
        }
    }
    return worst;
}

/* Set up d on a valid dummy problem in its buffers: n variables in a box -1..1, k rows
 * e_0, a non-diagonal H (so that DAQP keeps a full factor) unless an LP. */
static int daqp_setup(hocbf_daqp *d, double primal_tol) {
    int n = d->n, k = d->k, m = n + k;
    memset(&d->qp, 0, sizeof d->qp);
    memset(&d->work, 0, sizeof d->work);
    memset(&d->result, 0, sizeof d->result);
    for (int r = 0; r < n; ++r) {
        if (d->H)
            for (int j = 0; j < n; ++j) d->H[r * n + j] = r == j ? 2.0 : (j == r + 1 || r == j + 1);
        d->f[r] = d->H ? 0.0 : 1.0;
        d->blower[r] = -1.0;
        d->bupper[r] = 1.0;
    }
    for (int i = 0; i < k; ++i) {
        for (int j = 0; j < n; ++j) d->A[i * n + j] = j == 0;
        d->blower[n + i] = -1.0;
        d->bupper[n + i] = 1.0;
    }
    memset(d->sense, 0, sizeof(int) * m);
    d->qp.n = n;
    d->qp.m = m;
    d->qp.ms = n;
    d->qp.H = d->H;
    d->qp.f = d->f;
    d->qp.A = d->A;
    d->qp.bupper = d->bupper;
    d->qp.blower = d->blower;
    d->qp.sense = d->sense;
    daqp_default_settings(&d->settings);
    if (primal_tol > 0.0) d->settings.primal_tol = primal_tol;
    if (!d->H && d->settings.eps_prox == 0.0) d->settings.eps_prox = 1.0; /* an LP */
    d->work.settings = &d->settings;
    double setup_time = 0.0;
    int flag = setup_daqp(&d->qp, &d->work, &setup_time);
    d->result.x = d->x;
    d->result.lam = d->lam;
    d->ready = flag >= 0;
    return flag;
}

static void daqp_release(hocbf_daqp *d) {
    if (!d->ready) return;
    d->work.settings = NULL; /* ours, not DAQP's to free */
    free_daqp_workspace(&d->work);
    free_daqp_ldp(&d->work);
    d->ready = 0;
}

/* A cold DAQP solve of d's current data (as Python's daqp.solve, which sets DAQP up
 * afresh): working set and factor reset, data updated. DAQP's exit flag, or the update's
 * flag when it failed. */
HOCBF_API int hocbf_daqp_cold(hocbf_daqp *d) {
    memset(d->sense, 0, sizeof(int) * (d->n + d->k));
    reset_daqp_workspace(&d->work);
    /* DAQP keeps one factor buffer, as Rinv (full H) or RinvD (diagonal H); older DAQPs
     * crash updating a diagonal H twice in a row: always start from the full state */
    if (d->H && d->work.Rinv == NULL && d->work.RinvD != NULL) {
        d->work.Rinv = d->work.RinvD;
        d->work.RinvD = NULL;
    }
    /* an LP's factor is the proximal weight's, fixed at set-up: H is not read */
#if HOCBF_DAQP_NEW_API
    int mask = d->H ? HOCBF_UPDATE_ALL : HOCBF_UPDATE_ALL & ~DAQP_UPDATE_Rinv;
    int flag = daqp_update_ldp(mask, &d->work, &d->qp);
#else
    int mask = d->H ? HOCBF_UPDATE_ALL : HOCBF_UPDATE_ALL & ~UPDATE_Rinv;
    int flag = update_ldp(mask, &d->work);
#endif
    if (flag < 0) return d->result.exitflag = flag;
    daqp_solve(&d->result, &d->work);
    return d->result.exitflag;
}

HOCBF_API int hocbf_solver_setup(hocbf_solver *s) {
    int nz = s->nz, k = s->k, n = nz + 1;
    double *p = s->aux;
    int *q = s->aux_int;
    hocbf_daqp *r = &s->relaxed, *l = &s->lp;
    r->n = nz;
    r->k = k;
    r->H = p, p += nz * nz;
    r->f = p, p += nz;
    r->A = p, p += nz * k;
    r->blower = p, p += nz + k;
    r->bupper = p, p += nz + k;
    r->x = p, p += nz;
    r->lam = p, p += nz + k;
    r->sense = q, q += nz + k;
    l->n = n;
    l->k = k;
    l->H = NULL;
    l->f = p, p += n;
    l->A = p, p += n * k;
    l->blower = p, p += n + k;
    l->bupper = p, p += n + k;
    l->x = p, p += n;
    l->lam = p, p += n + k;
    l->sense = q;
    s->main.n = nz;
    s->main.k = k;
    int flag = daqp_setup(&s->main, 0.0);
    if (flag >= 0) flag = daqp_setup(r, HOCBF_RELAXED_PRIMAL_TOL);
    if (flag >= 0) flag = daqp_setup(l, HOCBF_RELAXED_PRIMAL_TOL);
    s->ready = flag >= 0;
    if (!s->ready) hocbf_solver_free(s);
    return flag;
}

HOCBF_API void hocbf_solver_free(hocbf_solver *s) {
    daqp_release(&s->main);
    daqp_release(&s->relaxed);
    daqp_release(&s->lp);
    s->ready = 0;
}

HOCBF_API int hocbf_cold_solve(hocbf_solver *s, const double *At, const double *blower) {
    hocbf_daqp *d = &s->main;
    int nz = s->nz, k = s->k;
    memcpy(d->A, At, sizeof(double) * nz * k);
    memcpy(d->blower, blower, sizeof(double) * (nz + k));
    for (int i = 0; i < k; ++i) {
        double *a = d->A + i * nz;
        if (blower[nz + i] == -INFINITY && d->bupper[nz + i] == INFINITY) {
            int zero = 1; /* a vacuous zero row would be normalised by 0 */
            for (int j = 0; j < nz; ++j) zero = zero && a[j] == 0.0;
            if (zero) a[0] = 1.0;
            continue;
        }
        if (row_norm(a, nz) < HOCBF_ROW_NORM_FLOOR && blower[nz + i] > -INFINITY) {
            /* a zero row is the constant 0 >= c (scale 1): decided here, as DAQP's set-up
             * (Python's daqp.solve) decides it; its update path called 0 >= 1e-5 feasible */
            if (blower[nz + i] > d->settings.primal_tol) {
                d->result.iter = 0;
                return d->result.exitflag = -1; /* DAQP's EXIT_INFEASIBLE */
            }
            memset(a, 0, sizeof(double) * nz);
            a[0] = 1.0;
            d->blower[nz + i] = -INFINITY; /* holds within the tolerance: switched off */
            continue;
        }
        if (s->rows_scaled) continue;
        /* rows divided by their scale, as hocbf.qp.fast.PreparedQP hands them to DAQP */
        double sc = hocbf_row_scale(a, nz);
        for (int j = 0; j < nz; ++j) a[j] /= sc;
        d->blower[nz + i] = blower[nz + i] / sc;
    }
    return hocbf_daqp_cold(d);
}

HOCBF_API void hocbf_step_outcome(hocbf_solver *s, const double *At, const double *blower,
                        double *z_out, hocbf_outcome *out) {
    int nz = s->nz, k = s->k;
    const double *lo = blower, *hi = s->main.bupper;
    int flag = hocbf_cold_solve(s, At, blower);
    out->daqp_exitflag = flag;
    out->iterations = flag < 0 && flag != -1 ? 0 : s->main.result.iter;
    out->fallback = 0;
    out->residual = NAN;
    out->least_violation = NAN;
    out->certified_lower = -INFINITY;
    if (flag > 0) {
        double res = hocbf_residual(nz, k, At, blower, s->main.bupper, s->main.x);
        if (res <= HOCBF_PRIMAL_TOL) {
            for (int j = 0; j < nz; ++j) z_out[j] = hocbf_clip(s->main.x[j], lo[j], hi[j]);
            out->residual = res;
            out->status = HOCBF_OUTCOME_OPTIMAL;
            return;
        }
    }
    hocbf_fallback(s, At, blower, flag, z_out, out);
}
