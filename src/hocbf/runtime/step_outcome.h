/* step_outcome.h: the outcome of one safety-filter QP step in C (hocbf.runtime).
 *
 * The one C statement of what hocbf.qp computes in Python for a step's QP
 *     min 1/2 z'Hz + f'z  s.t.  c <= A z,  lower <= z <= upper
 * held in DAQP's layout (blower = [lower; c], bupper = [upper; +inf], rows At (k, nz)):
 * DAQP set-up and cold solve (both DAQP update APIs), the verdict (qp.verify.residual
 * <= PRIMAL_TOL), the certificate of infeasibility and the certified least-violation
 * fallback (qp.verify.closest_least_violation). Compiled by the export (copied next to
 * <name>.c) and by the rollout's chunk loop (hocbf.sim.chunk_loop, inline); sizes are
 * run-time arguments.
 *
 * Define HOCBF_DAQP_NEW_API 1 for DAQP >= 0.6 (daqp_update_ldp), 0 for update_ldp.
 */
#ifndef HOCBF_STEP_OUTCOME_H
#define HOCBF_STEP_OUTCOME_H

#ifdef HOCBF_DAQP_IN_SUBDIR /* the CasADi wheel's include/ (the rollout's chunk loop) */
#include <daqp/api.h>
#else
#include "api.h" /* DAQP's public API (its folder on the include path: the export) */
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* Linkage of the unit's functions: the export includes the two .c files into <name>.c
 * with HOCBF_API static (one translation unit: calls inlined, no symbol shared between
 * two exports linked into one program); the rollout's chunk loop leaves it empty. */
#ifndef HOCBF_API
#define HOCBF_API
#endif

#define HOCBF_PRIMAL_TOL 1e-6      /* hocbf.qp.verify.PRIMAL_TOL */
#define HOCBF_ROW_NORM_FLOOR 1e-12 /* hocbf.qp.problem.ROW_NORM_FLOOR */

enum { HOCBF_OUTCOME_OPTIMAL = 0, HOCBF_OUTCOME_INFEASIBLE = 1, HOCBF_OUTCOME_FAILED = 3 };

/* One DAQP problem with its workspace, set up once (n variables, m = n + k bounds). */
typedef struct {
    int n, k;
    double *H, *f, *A, *blower, *bupper, *x, *lam; /* H NULL: an LP (proximal DAQP) */
    int *sense;
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPSettings settings;
    DAQPResult result;
    int ready;
} hocbf_daqp;

/* Doubles and ints of the auxiliary buffer of a step's QP (nz variables, k rows): the
 * relaxed QP and the least-violation LP, each with a DAQP workspace set up once, so that
 * no step allocates. */
#define HOCBF_AUX_DOUBLES(nz, k) \
    ((nz) * (nz) + 3 * (nz) + (nz) * (k) + 2 * ((nz) + (k)) + \
     3 * ((nz) + 1) + ((nz) + 1) * (k) + 3 * ((nz) + 1 + (k)) + (k) + (nz))
#define HOCBF_AUX_INTS(nz, k) (2 * ((nz) + (k)) + 1)

/* A step's QP: the main DAQP problem (the caller points H, f, A (scaled rows, k x nz),
 * blower (m, the scaled copy), bupper, x, lam (m), sense (m) at its buffers, H, f and
 * bupper read in place) and the auxiliary buffers (HOCBF_AUX_DOUBLES / _INTS). */
typedef struct {
    int nz, k;
    hocbf_daqp main, relaxed, lp;
    double *aux;
    int *aux_int;
    int rows_scaled; /* 1: the rows come at unit inf-norm already (not rescaled) */
    int ready;
} hocbf_solver;

/* What one step's QP came to. */
typedef struct {
    int status;             /* HOCBF_OUTCOME_* */
    int daqp_exitflag;      /* DAQP's exit flag of the first solve (or its update flag < 0) */
    int iterations;         /* DAQP's iterations of the first solve */
    int fallback;           /* 1 when z is the least-violation fallback */
    double residual;        /* worst scaled violation of DAQP's point when OPTIMAL, else NaN */
    double least_violation; /* the fallback's least violation (NaN when OPTIMAL) */
    double certified_lower; /* proved lower bound on the least violation (-inf if none) */
} hocbf_outcome;

/* The row scale of a row a (nz): ||a||_inf where that is >= ROW_NORM_FLOOR, else 1 (a
 * zero row keeps its units); hocbf.qp.problem.row_scales, hocbf.qp.measure.row_scale. */
HOCBF_API double hocbf_row_scale(const double *a, int nz);

/* qp.verify.residual: worst of the box violations and the scaled row violations of z;
 * +inf for a non-finite z or NaN data. */
HOCBF_API double hocbf_residual(int nz, int k, const double *At, const double *blower,
                      const double *bupper, const double *z);

/* Set up the three DAQP problems on valid dummy data (a non-diagonal H, so that DAQP
 * keeps a full factor): nz, k, the main buffers and aux, aux_int set by the caller.
 * Returns setup_daqp's flag (< 0: failed). */
HOCBF_API int hocbf_solver_setup(hocbf_solver *s);

/* Release what setup_daqp allocated. */
HOCBF_API void hocbf_solver_free(hocbf_solver *s);

/* Cold DAQP solve of the rows At (k, nz) and bounds blower, s->main.bupper (H and f read
 * in place): rows scaled into s->main.A, working set and factor reset. Returns DAQP's
 * exit flag (update flag when < 0 and the update failed). */
HOCBF_API int hocbf_cold_solve(hocbf_solver *s, const double *At, const double *blower);

/* The whole outcome: cold solve, verdict, certificate, fallback. z_out (nz) receives the
 * point to apply (inside the box exactly). */
HOCBF_API void hocbf_step_outcome(hocbf_solver *s, const double *At, const double *blower,
                        double *z_out, hocbf_outcome *out);

/* Internal, shared by step_outcome.c and least_violation.c. */
static inline double hocbf_clip(double v, double lo, double hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}

static inline double hocbf_dot(const double *a, const double *z, int nz) {
    double s = 0.0;
    for (int j = 0; j < nz; ++j) s += a[j] * z[j];
    return s;
}

#define HOCBF_RELAXED_PRIMAL_TOL 1e-10 /* the relaxed QP's (closest_least_violation) */

/* A cold solve of d's current data (working set and factor reset, data updated), as
 * Python's daqp.solve sets DAQP up afresh: DAQP's exit flag, or the update's when < 0. */
HOCBF_API int hocbf_daqp_cold(hocbf_daqp *d);

/* The certificate and the fallback of a QP DAQP did not solve to a verified optimum
 * (flag: DAQP's exit flag): out's status, least_violation, certified_lower; z_out. */
HOCBF_API void hocbf_fallback(hocbf_solver *s, const double *At, const double *blower, int flag,
                    double *z_out, hocbf_outcome *out);

#ifdef __cplusplus
}
#endif

#endif /* HOCBF_STEP_OUTCOME_H */
