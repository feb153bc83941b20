/* The real-time iteration's QP, handed straight to a compiled solver: HPIPM's OCP solver or,
 * where the library is built with it (VC_OCP_IPM), the interior-point solver of ocp_ipm.c.
 *
 * Part of vlm-case (see vlm_case/control/mpc/hpipm_qp.py, which builds, compiles and calls
 * this file). HPIPM (BSD 2-clause, G. Frison) and BLASFEO ship with CasADi's wheel; this file
 * links against those copies.
 *
 * CasADi's `conic("hpipm")` plugin rebuilds HPIPM's dimensions, QP, solution, arguments and
 * workspace (five allocations) on every call and copies the QP out of CasADi's sparse
 * matrices; on the MPC's 20-stage QP that was about 0.4 ms of a 1.3 ms solve. Here everything
 * is allocated once per problem and a call only copies the dense stage blocks in.
 *
 * The blocks come in one array, stage by stage (k = 0 .. N), each matrix column-major:
 *     k < N: A (nx[k+1] x nx[k]), B (nx[k+1] x nu[k]), b (nx[k+1])
 *     Q (nx x nx), S (nu x nx), R (nu x nu), q (nx), r (nu)
 *     lbx, ubx (nbx), lbu, ubu (nbu)
 *     C (ng x nx), D (ng x nu), lg, ug (ng)
 * An infinite bound is masked out (HPIPM never sees it). Entries after the last stage's are
 * not read. The result comes back stage by stage:
 *     u (nu), x (nx), k < N: pi (nx[k+1]), lam_lbu, lam_ubu (nbu), lam_lbx, lam_ubx (nbx),
 *     lam_lg, lam_ug (ng)
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

typedef struct {
    int n;
    int *nx, *nu, *nbx, *nbu, *ng;
    int **idxbx, **idxbu;
    double *bound, *mask; /* scratch for one bound vector and its mask */
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg arg;
    struct d_ocp_qp_ipm_ws ws;
    void *memory[5];
    /* work space of the CasADi functions compiled with this file (see the end) */
    const double **fn_arg;
    double **fn_res;
    long long *fn_iw;
    double *fn_w;
    void *ipm; /* ocp_ipm.c's solver, which then solves every QP in HPIPM's place */
} vc_qp;

static int *copy_ints(const int *values, int count) {
    int *copy = malloc((count > 0 ? count : 1) * sizeof(int));
    if (copy != NULL && count > 0) memcpy(copy, values, count * sizeof(int));
    return copy;
}

void vc_qp_free(vc_qp *s) {
    int k;
    if (s == NULL) return;
#ifdef VC_OCP_IPM
    vc_ipm_free(s->ipm);
#endif
    for (k = 0; k < 5; ++k) free(s->memory[k]);
    if (s->idxbx != NULL)
        for (k = 0; k <= s->n; ++k) free(s->idxbx[k]);
    if (s->idxbu != NULL)
        for (k = 0; k <= s->n; ++k) free(s->idxbu[k]);
    free(s->idxbx);
    free(s->idxbu);

    free(s->nx);
    free(s->nu);
    free(s->nbx);
    free(s->nbu);
    free(s->ng);
    free(s->bound);
    free(s->mask);
    free(s->fn_arg);
    free(s->fn_res);
    free(s->fn_iw);
    free(s->fn_w);
    free(s);
}

/* A solver for one QP structure. idxbx and idxbu hold each stage's box indices, concatenated.
 * mode: 0 speed_abs, 1 speed, 2 balance, 3 robust (HPIPM's enum); tolerance: on each of the
 * four residuals; mu0: the initial barrier parameter. eliminated: NULL for HPIPM, else the
 * controls ocp_ipm.c eliminates (its vc_ipm_create), which then solves the QPs (mode unused).
 * Returns NULL when out of memory or when ocp_ipm.c was not built for these sizes. */
vc_qp *vc_qp_create(int n, const int *nx, const int *nu, const int *nbx, const int *nbu,
                    const int *ng, const int *idxbx, const int *idxbu, int mode, int iter_max,
                    double tolerance, double mu0, const int *eliminated) {
    int warm_start = 1; /* HPIPM starts from the zero step (the primal guess it is given) */
    int k, widest = 1, offset_x = 0, offset_u = 0;
    vc_qp *s = calloc(1, sizeof(vc_qp));
    if (s == NULL) return NULL;
    s->n = n;
    s->nx = copy_ints(nx, n + 1);
    s->nu = copy_ints(nu, n + 1);
    s->nbx = copy_ints(nbx, n + 1);
    s->nbu = copy_ints(nbu, n + 1);
    s->ng = copy_ints(ng, n + 1);
    s->idxbx = calloc(n + 1, sizeof(int *));
    s->idxbu = calloc(n + 1, sizeof(int *));
    if (!s->nx || !s->nu || !s->nbx || !s->nbu || !s->ng || !s->idxbx || !s->idxbu) {
        vc_qp_free(s);
        return NULL;
    }
    for (k = 0; k <= n; ++k) {
        s->idxbx[k] = copy_ints(idxbx + offset_x, nbx[k]);
        s->idxbu[k] = copy_ints(idxbu + offset_u, nbu[k]);
        if (!s->idxbx[k] || !s->idxbu[k]) {
            vc_qp_free(s);
            return NULL;
        }
        offset_x += nbx[k];
        offset_u += nbu[k];

        if (nbx[k] > widest) widest = nbx[k];
        if (nbu[k] > widest) widest = nbu[k];
        if (ng[k] > widest) widest = ng[k];
    }
    s->bound = malloc(widest * sizeof(double));
    s->mask = malloc(widest * sizeof(double));
    if (!s->bound || !s->mask) {
        vc_qp_free(s);
        return NULL;
    }

    s->memory[0] = malloc(d_ocp_qp_dim_memsize(n));
    if (!s->memory[0]) {
        vc_qp_free(s);
        return NULL;
    }
    d_ocp_qp_dim_create(n, &s->dim, s->memory[0]);
    for (k = 0; k <= n; ++k) {
        d_ocp_qp_dim_set_nx(k, nx[k], &s->dim);
        d_ocp_qp_dim_set_nu(k, nu[k], &s->dim);
        d_ocp_qp_dim_set_nbx(k, nbx[k], &s->dim);
        d_ocp_qp_dim_set_nbu(k, nbu[k], &s->dim);
        d_ocp_qp_dim_set_ng(k, ng[k], &s->dim);
        d_ocp_qp_dim_set_ns(k, 0, &s->dim);
    }

    s->memory[1] = malloc(d_ocp_qp_memsize(&s->dim));
    s->memory[2] = malloc(d_ocp_qp_sol_memsize(&s->dim));
    s->memory[3] = malloc(d_ocp_qp_ipm_arg_memsize(&s->dim));
    if (!s->memory[1] || !s->memory[2] || !s->memory[3]) {
        vc_qp_free(s);
        return NULL;
    }
    d_ocp_qp_create(&s->dim, &s->qp, s->memory[1]);
    d_ocp_qp_sol_create(&s->dim, &s->sol, s->memory[2]);
    d_ocp_qp_ipm_arg_create(&s->dim, &s->arg, s->memory[3]);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)mode, &s->arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_stat(&tolerance, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tolerance, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tolerance, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tolerance, &s->arg);
    d_ocp_qp_ipm_arg_set_mu0(&mu0, &s->arg);
    d_ocp_qp_ipm_arg_set_warm_start(&warm_start, &s->arg);
    s->memory[4] = malloc(d_ocp_qp_ipm_ws_memsize(&s->dim, &s->arg));
    if (!s->memory[4]) {
        vc_qp_free(s);
        return NULL;
    }
    d_ocp_qp_ipm_ws_create(&s->dim, &s->arg, &s->ws, s->memory[4]);
    for (k = 0; k <= n; ++k) {
        d_ocp_qp_set_idxbx(k, s->idxbx[k], &s->qp);
        d_ocp_qp_set_idxbu(k, s->idxbu[k], &s->qp);
    }
    if (eliminated != NULL) {
#ifdef VC_OCP_IPM
        s->ipm = vc_ipm_create(n, nx, nu, nbx, nbu, ng, idxbx, idxbu, eliminated, iter_max,
                               tolerance, mu0);
#endif
        if (s->ipm == NULL) {
            vc_qp_free(s);
            return NULL;
        }
    }
    return s;
}

typedef void (*bound_setter)(int, double *, struct d_ocp_qp *);

/* One bound vector with its mask: an infinite entry is switched off. */
static void set_bound(vc_qp *s, int stage, const double *values, int count, bound_setter values_to,
                      bound_setter mask_to) {
    int i;
    if (count == 0) return;
    for (i = 0; i < count; ++i) {
        int finite = isfinite(values[i]);
        s->bound[i] = finite ? values[i] : 0.0;
        s->mask[i] = finite ? 1.0 : 0.0;
    }
    values_to(stage, s->bound, &s->qp);
    mask_to(stage, s->mask, &s->qp);
}

/* Solve the QP whose blocks are given (layout above) into `out`. info receives the iteration
 * count and HPIPM's four residuals (stationarity, equality, inequality, complementarity).
 * Returns HPIPM's status (0 success, 1 iteration cap, 2 minimum step, 3 NaN). */
int vc_qp_solve(vc_qp *s, double *blocks, double *out, double *info) {
    int k, status, iterations;
    double *p = blocks, *o = out;
    for (k = 0; k <= s->n; ++k) {
        int nx = s->nx[k], nu = s->nu[k], nbx = s->nbx[k], nbu = s->nbu[k], ng = s->ng[k];
        if (k < s->n) {
            int nx1 = s->nx[k + 1];
            d_ocp_qp_set_A(k, p, &s->qp);
            p += nx1 * nx;
            d_ocp_qp_set_B(k, p, &s->qp);
            p += nx1 * nu;
            d_ocp_qp_set_b(k, p, &s->qp);
            p += nx1;
        }
        d_ocp_qp_set_Q(k, p, &s->qp);
        p += nx * nx;
        d_ocp_qp_set_S(k, p, &s->qp);
        p += nu * nx;
        d_ocp_qp_set_R(k, p, &s->qp);
        p += nu * nu;
        d_ocp_qp_set_q(k, p, &s->qp);
        p += nx;
        d_ocp_qp_set_r(k, p, &s->qp);
        p += nu;
        set_bound(s, k, p, nbx, d_ocp_qp_set_lbx, d_ocp_qp_set_lbx_mask);
        p += nbx;
        set_bound(s, k, p, nbx, d_ocp_qp_set_ubx, d_ocp_qp_set_ubx_mask);
        p += nbx;
        set_bound(s, k, p, nbu, d_ocp_qp_set_lbu, d_ocp_qp_set_lbu_mask);
        p += nbu;
        set_bound(s, k, p, nbu, d_ocp_qp_set_ubu, d_ocp_qp_set_ubu_mask);
        p += nbu;
        if (ng > 0) {
            d_ocp_qp_set_C(k, p, &s->qp);
            p += ng * nx;
            d_ocp_qp_set_D(k, p, &s->qp);
            p += ng * nu;
            set_bound(s, k, p, ng, d_ocp_qp_set_lg, d_ocp_qp_set_lg_mask);
            p += ng;
            set_bound(s, k, p, ng, d_ocp_qp_set_ug, d_ocp_qp_set_ug_mask);
            p += ng;
        }
    }
    d_ocp_qp_sol_set_zero(&s->sol);
    d_ocp_qp_ipm_solve(&s->qp, &s->sol, &s->arg, &s->ws);
    d_ocp_qp_ipm_get_status(&s->ws, &status);
    d_ocp_qp_ipm_get_iter(&s->ws, &iterations);
    info[0] = iterations;
    d_ocp_qp_ipm_get_max_res_stat(&s->ws, info + 1);
    d_ocp_qp_ipm_get_max_res_eq(&s->ws, info + 2);
    d_ocp_qp_ipm_get_max_res_ineq(&s->ws, info + 3);
    d_ocp_qp_ipm_get_max_res_comp(&s->ws, info + 4);
    for (k = 0; k <= s->n; ++k) {
        int nbx = s->nbx[k], nbu = s->nbu[k], ng = s->ng[k];
        d_ocp_qp_sol_get_u(k, &s->sol, o);
        o += s->nu[k];
        d_ocp_qp_sol_get_x(k, &s->sol, o);
        o += s->nx[k];
        if (k < s->n) {
            d_ocp_qp_sol_get_pi(k, &s->sol, o);
            o += s->nx[k + 1];
        }
        if (nbu > 0) {
            d_ocp_qp_sol_get_lam_lbu(k, &s->sol, o);
            d_ocp_qp_sol_get_lam_ubu(k, &s->sol, o + nbu);
            o += 2 * nbu;
        }
        if (nbx > 0) {
            d_ocp_qp_sol_get_lam_lbx(k, &s->sol, o);
            d_ocp_qp_sol_get_lam_ubx(k, &s->sol, o + nbx);
            o += 2 * nbx;
        }
        if (ng > 0) {
            d_ocp_qp_sol_get_lam_lg(k, &s->sol, o);
            d_ocp_qp_sol_get_lam_ug(k, &s->sol, o + ng);
            o += 2 * ng;
        }
    }
    return status;
}

/* The QP of `blocks` solved by whichever solver the library was created with (as vc_rti_qp,
 * without evaluating the blocks): what benchmarks/bench_qp.py times. */
int vc_solve_blocks(vc_qp *s, double *blocks, double *out, double *info) {
#ifdef VC_OCP_IPM
    if (s->ipm != NULL) return vc_ipm_solve(s->ipm, blocks, out, info);
#endif
    return vc_qp_solve(s, blocks, out, info);
}

#ifdef VC_CASADI_FUNCTIONS
/* The QP's blocks and the NLP's rows, generated by CasADi into the same library
 * (rti_ocp_blocks, rti_rows; their declarations precede this file). One call each, with the
 * work space kept in the solver. */

static int vc_work(vc_qp *s) {
    casadi_int sizes[2][4];
    casadi_int most[4] = {0, 0, 0, 0};
    int i;
    if (s->fn_arg != NULL) return 0;
    rti_ocp_blocks_work(&sizes[0][0], &sizes[0][1], &sizes[0][2], &sizes[0][3]);
    rti_rows_work(&sizes[1][0], &sizes[1][1], &sizes[1][2], &sizes[1][3]);
    for (i = 0; i < 4; ++i) most[i] = sizes[0][i] > sizes[1][i] ? sizes[0][i] : sizes[1][i];
    s->fn_arg = malloc((most[0] + 1) * sizeof(double *));
    s->fn_res = malloc((most[1] + 1) * sizeof(double *));
    s->fn_iw = malloc((most[2] + 1) * sizeof(long long));
    s->fn_w = malloc((most[3] + 1) * sizeof(double));
    if (!s->fn_arg || !s->fn_res || !s->fn_iw || !s->fn_w) return -1;
    return 0;
}

/* The blocks of the QP at w (inputs w, p, lbx, ubx, lbg, ubg, lam_g), then its solution (as
 * vc_qp_solve). Returns HPIPM's status, or -1 when out of memory, -2 when CasADi fails. */
int vc_rti_qp(vc_qp *s, const double *w, const double *p, const double *lbx, const double *ubx,
              const double *lbg, const double *ubg, const double *lam_g, double *blocks,
              double *out, double *info) {
    if (vc_work(s) != 0) return -1;
    s->fn_arg[0] = w;
    s->fn_arg[1] = p;
    s->fn_arg[2] = lbx;
    s->fn_arg[3] = ubx;
    s->fn_arg[4] = lbg;
    s->fn_arg[5] = ubg;
    s->fn_arg[6] = lam_g;
    s->fn_res[0] = blocks;
    if (rti_ocp_blocks(s->fn_arg, s->fn_res, (casadi_int *)s->fn_iw, s->fn_w, 0) != 0) return -2;
    return vc_solve_blocks(s, blocks, out, info);
}

/* The NLP's rows g(w, p). Returns 0, or -1 when out of memory, -2 when CasADi fails. */
int vc_rows(vc_qp *s, const double *w, const double *p, double *g) {
    if (vc_work(s) != 0) return -1;
    s->fn_arg[0] = w;
    s->fn_arg[1] = p;
    s->fn_res[0] = g;
    return rti_rows(s->fn_arg, s->fn_res, (casadi_int *)s->fn_iw, s->fn_w, 0) != 0 ? -2 : 0;
}
#endif
