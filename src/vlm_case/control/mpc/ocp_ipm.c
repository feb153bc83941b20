/* A small interior-point solver for the real-time iteration's optimal-control QP.
 *
 * Part of vlm-case (see vlm_case/control/mpc/ocp_ipm.py). It solves the QP that hpipm_qp.c
 * hands to HPIPM, read from the same stage blocks and written back in the same order, so the
 * two are interchangeable:
 *
 *     min  sum_k 1/2 [u;x]' [R S; S' Q] [u;x] + r'u + q'x
 *     s.t. x_{k+1} = A x_k + B u_k + b_k,
 *          lbu <= u[idxbu] <= ubu,  lbx <= x[idxbx] <= ubx,  lg <= C x + D u <= ug
 *
 * with Mehrotra's predictor-corrector method and one Riccati factorisation per iteration.
 * What makes it cheaper than a general solver on this QP is the MPC's slacks: six of the
 * eight controls of a stage are slack variables, each of which enters no dynamics, is coupled
 * to nothing in the Hessian and appears in at most one row. Such a control is eliminated from
 * the Newton system before the recursion: its row's barrier weight sigma becomes
 * sigma h0 / (h0 + sigma d^2) (h0 its own curvature with its bounds' barrier, d its
 * coefficient in the row), the Riccati recursion runs over the two real controls, and the
 * slack's step follows from its row afterwards. Which controls qualify is decided once per
 * problem from the QP's sparsity (ocp_ipm.py) and passed in as `eliminated`.
 *
 * Every matrix is column-major, as in hpipm_qp.c. The iterates start from zero (the step of
 * the real-time iteration), with each inequality's slack t = max(value - bound, 1) and its
 * multiplier mu0 / t.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The sizes this copy is compiled for (ocp_ipm.py defines them): every stage but the first
 * has VC_NX states, every stage but the last VC_NU controls, VC_NR of them left in the
 * recursion. Fixed sizes let the compiler unroll and vectorise the small dense products. */
#ifndef VC_NX
#error "define VC_NX, VC_NU and VC_NR"
#endif
#define VC_NUX (VC_NR + VC_NX)

/* A block's non-zero entries (found in its values by every solve): row, column, value. */
typedef struct {
    int n, *row, *col;
    double *value;
} vc_sparse;

typedef struct {
    int nx, nu, nx1, nbx, nbu, ng, nc, ne, nr; /* nr: controls left in the recursion */
    int *idxbx, *idxbu;
    int *rest;      /* [nr] the controls left, as positions in u */
    int *e_control; /* [ne] the eliminated controls, as positions in u */
    int *e_row;     /* [ne] the general row each appears in (position among the rows), or -1 */
    int *e_box;     /* [ne] its box (position among the control boxes), or -1 */
    int *row_e;     /* [ng] the eliminated control the row carries (index into e_*), or -1 */
    int *row_nnz;   /* [ng] how many of the row's coefficients on [u_rest; x] are non-zero */
    int *row_at;    /* [ng x VC_NUX] where they are */
    /* each row's non-zero coefficients on u and on x: counts, positions, values */
    int *ru_n, *ru_at, *rx_n, *rx_at; /* [ng], [ng x VC_NU], [ng], [ng x VC_NX] */
    double *ru_val, *rx_val;
    /* this stage's blocks (pointers into the caller's array, set by every solve) */
    const double *A, *B, *b, *Q, *S, *R, *q, *r, *C, *D;
    vc_sparse sA, sB, sQ, sR, sS; /* their non-zero entries */
    int *rest_at;                 /* [nu] each control's position among those left, or -1 */
    /* iterate and step */
    double *u, *x, *pi, *du, *dx, *dpi;
    double *lo, *hi, *mlo, *mhi;       /* [nc] bounds and their masks (box u, box x, rows) */
    double *tl, *th, *ll, *lh;         /* [nc] slacks and multipliers, lower and upper */
    double *dtl, *dth, *dll, *dlh;     /* [nc] their steps */
    double *rl, *rh, *v, *dv;          /* [nc] primal residuals, values and their steps */
    double *sigma, *rho;               /* [nc] barrier weight and right-hand side term */
    double *rd_u, *rd_x, *rp;          /* stationarity and dynamics residuals */
    double *g_u, *g_x;                 /* the Newton system's gradient */
    double *h_e, *g_e;                 /* [ne] eliminated controls' curvature and gradient */
    /* the recursion */
    double *M;       /* VC_NUX x VC_NUX: the stage's reduced Hessian over [u_rest; x] */
    double *P, *p;   /* nx: the cost-to-go at this stage */
    double *L;       /* nr x nr: Cholesky factor of R + B'PB */
    double *Su, *Kt; /* nr x nx: S + B'PA and L^-T L^-1 Su */
    double *kff;     /* nr */
    double *Br;      /* nx1 x nr: B's columns of the controls left */
} vc_stage;

typedef struct {
    int n, iter_max;
    double tolerance, mu0;
    vc_stage *stages;
    void *memory;
} vc_ipm;

void vc_ipm_free(vc_ipm *s) {
    if (s == NULL) return;
    free(s->memory);
    free(s->stages);
    free(s);
}

/* Carving one allocation into arrays: a first pass counts, a second hands out. */
typedef struct {
    char *next;
    size_t used;
} vc_arena;

static void *take(vc_arena *a, size_t bytes) {
    void *here = a->next == NULL ? NULL : a->next + a->used;
    a->used += (bytes + 7) & ~(size_t)7;
    return here;
}

static void carve_sparse(vc_sparse *sp, int capacity, vc_arena *a) {
    sp->row = take(a, capacity * sizeof(int));
    sp->col = take(a, capacity * sizeof(int));
    sp->value = take(a, capacity * sizeof(double));
}

static void carve(vc_ipm *s, const int *nx, const int *nu, const int *nbx, const int *nbu,
                  const int *ng, const int *idxbx, const int *idxbu, const int *eliminated,
                  vc_arena *a) {
    int k, i, offset_x = 0, offset_u = 0;
    for (k = 0; k <= s->n; ++k) {
        vc_stage *st = &s->stages[k];
        int nc = nbu[k] + nbx[k] + ng[k], nx1 = k < s->n ? nx[k + 1] : 0;
        int ne = 0;
        for (i = 0; i < nu[k]; ++i) ne += eliminated[offset_u + i] >= -1;
        st->nx = nx[k];
        st->nu = nu[k];
        st->nx1 = nx1;
        st->nbx = nbx[k];
        st->nbu = nbu[k];
        st->ng = ng[k];
        st->nc = nc;
        st->ne = ne;
        st->nr = nu[k] - ne;
        st->idxbx = take(a, nbx[k] * sizeof(int));
        st->idxbu = take(a, nbu[k] * sizeof(int));
        st->rest = take(a, st->nr * sizeof(int));
        st->rest_at = take(a, nu[k] * sizeof(int));
        carve_sparse(&st->sA, nx1 * nx[k], a);
        carve_sparse(&st->sB, nx1 * nu[k], a);
        carve_sparse(&st->sQ, nx[k] * nx[k], a);
        carve_sparse(&st->sR, nu[k] * nu[k], a);
        carve_sparse(&st->sS, nu[k] * nx[k], a);
        st->e_control = take(a, ne * sizeof(int));
        st->e_row = take(a, ne * sizeof(int));
        st->e_box = take(a, ne * sizeof(int));
        st->row_e = take(a, ng[k] * sizeof(int));
        st->row_nnz = take(a, ng[k] * sizeof(int));
        st->row_at = take(a, ng[k] * VC_NUX * sizeof(int));
        st->ru_n = take(a, ng[k] * sizeof(int));
        st->rx_n = take(a, ng[k] * sizeof(int));
        st->ru_at = take(a, ng[k] * VC_NU * sizeof(int));
        st->rx_at = take(a, ng[k] * VC_NX * sizeof(int));
        st->ru_val = take(a, ng[k] * VC_NU * sizeof(double));
        st->rx_val = take(a, ng[k] * VC_NX * sizeof(double));
        if (a->next != NULL) {
            int e = 0, j = 0;
            memcpy(st->idxbx, idxbx + offset_x, nbx[k] * sizeof(int));
            memcpy(st->idxbu, idxbu + offset_u, nbu[k] * sizeof(int));
            for (i = 0; i < ng[k]; ++i) st->row_e[i] = -1;
            for (i = 0; i < nu[k]; ++i) {
                int row = eliminated[offset_u + i];
                if (row >= -1) {
                    int box;
                    st->e_control[e] = i;
                    st->e_row[e] = row;
                    st->e_box[e] = -1;
                    for (box = 0; box < nbu[k]; ++box)
                        if (st->idxbu[box] == i) st->e_box[e] = box;
                    if (row >= 0) st->row_e[row] = e;
                    ++e;
                    st->rest_at[i] = -1;
                } else {
                    st->rest_at[i] = j;
                    st->rest[j++] = i;
                }
            }
        }
        st->u = take(a, nu[k] * sizeof(double));
        st->du = take(a, nu[k] * sizeof(double));
        st->x = take(a, nx[k] * sizeof(double));
        st->dx = take(a, nx[k] * sizeof(double));
        st->pi = take(a, nx1 * sizeof(double));
        st->dpi = take(a, nx1 * sizeof(double));
        st->lo = take(a, nc * sizeof(double));
        st->hi = take(a, nc * sizeof(double));
        st->mlo = take(a, nc * sizeof(double));
        st->mhi = take(a, nc * sizeof(double));
        st->tl = take(a, nc * sizeof(double));
        st->th = take(a, nc * sizeof(double));
        st->ll = take(a, nc * sizeof(double));
        st->lh = take(a, nc * sizeof(double));
        st->dtl = take(a, nc * sizeof(double));
        st->dth = take(a, nc * sizeof(double));
        st->dll = take(a, nc * sizeof(double));
        st->dlh = take(a, nc * sizeof(double));
        st->rl = take(a, nc * sizeof(double));
        st->rh = take(a, nc * sizeof(double));
        st->v = take(a, nc * sizeof(double));
        st->dv = take(a, nc * sizeof(double));
        st->sigma = take(a, nc * sizeof(double));
        st->rho = take(a, nc * sizeof(double));
        st->rd_u = take(a, nu[k] * sizeof(double));
        st->rd_x = take(a, nx[k] * sizeof(double));
        st->rp = take(a, nx1 * sizeof(double));
        st->g_u = take(a, nu[k] * sizeof(double));
        st->g_x = take(a, nx[k] * sizeof(double));
        st->h_e = take(a, ne * sizeof(double));
        st->g_e = take(a, ne * sizeof(double));
        st->M = take(a, VC_NUX * VC_NUX * sizeof(double));
        st->P = take(a, nx[k] * nx[k] * sizeof(double));
        st->p = take(a, nx[k] * sizeof(double));
        st->L = take(a, st->nr * st->nr * sizeof(double));
        st->Su = take(a, st->nr * nx[k] * sizeof(double));
        st->Kt = take(a, st->nr * nx[k] * sizeof(double));
        st->kff = take(a, st->nr * sizeof(double));
        st->Br = take(a, nx1 * st->nr * sizeof(double));
        offset_x += nbx[k];
        offset_u += nu[k];
    }
}

/* A solver for one QP structure (the dimensions as hpipm_qp.c's vc_qp_create takes them).
 * eliminated: for every control of every stage (concatenated), -2 where it stays in the
 * recursion, else the general row it appears in (its position among the stage's rows) or -1
 * for none; such a control must enter no dynamics and have no Hessian entry off its diagonal.
 * Returns NULL when out of memory. */
vc_ipm *vc_ipm_create(int n, const int *nx, const int *nu, const int *nbx, const int *nbu,
                      const int *ng, const int *idxbx, const int *idxbu, const int *eliminated,
                      int iter_max, double tolerance, double mu0) {
    vc_arena count = {NULL, 0}, hand_out;
    int k, i, offset = 0;
    vc_ipm *s;
    for (k = 0; k <= n; ++k) {
        int kept = 0;
        for (i = 0; i < nu[k]; ++i) kept += eliminated[offset + i] < -1;
        offset += nu[k];
        if (nx[k] != (k > 0 ? VC_NX : 0) || nu[k] != (k < n ? VC_NU : 0) ||
            kept != (k < n ? VC_NR : 0))
            return NULL; /* not the sizes this copy was compiled for */
    }
    s = calloc(1, sizeof(vc_ipm));
    if (s == NULL) return NULL;
    s->n = n;
    s->iter_max = iter_max;
    s->tolerance = tolerance;
    s->mu0 = mu0;
    s->stages = calloc(n + 1, sizeof(vc_stage));
    if (s->stages == NULL) {
        vc_ipm_free(s);
        return NULL;
    }
    carve(s, nx, nu, nbx, nbu, ng, idxbx, idxbu, eliminated, &count);
    s->memory = calloc(1, count.used + 8);
    if (s->memory == NULL) {
        vc_ipm_free(s);
        return NULL;
    }
    hand_out.next = s->memory;
    hand_out.used = 0;
    carve(s, nx, nu, nbx, nbu, ng, idxbx, idxbu, eliminated, &hand_out);
    return s;
}

/* y += alpha op(A) x for a column-major rows x cols matrix (op: A or A'). Inlined where the
 * sizes are the compiled constants, which the compiler then unrolls. */
static inline void gemv(int rows, int cols, double alpha, const double *restrict A,
                        int transpose, const double *restrict x, double *restrict y) {
    int i, j;
    if (transpose) {
        for (j = 0; j < cols; ++j) {
            double sum = 0.0;
            for (i = 0; i < rows; ++i) sum += A[i + j * rows] * x[i];
            y[j] += alpha * sum;
        }
    } else {
        for (j = 0; j < cols; ++j) {
            double xj = alpha * x[j];
            for (i = 0; i < rows; ++i) y[i] += A[i + j * rows] * xj;
        }
    }
}

/* C = A B, all column-major: A rows x inner, B inner x cols. */
static inline void gemm(int rows, int inner, int cols, const double *restrict A,
                        const double *restrict B, double *restrict C) {
    int i, j, c;
    for (j = 0; j < cols; ++j) {
        for (i = 0; i < rows; ++i) C[i + j * rows] = 0.0;
        for (c = 0; c < inner; ++c) {
            double b = B[c + j * inner];
            for (i = 0; i < rows; ++i) C[i + j * rows] += A[i + c * rows] * b;
        }
    }
}

/* C += A' B: A inner x rows, B inner x cols, C rows x cols. */
static inline void gemm_tn(int rows, int inner, int cols, const double *restrict A,
                           const double *restrict B, double *restrict C) {
    int i, j, c;
    for (j = 0; j < cols; ++j)
        for (i = 0; i < rows; ++i) {
            double sum = 0.0;
            for (c = 0; c < inner; ++c) sum += A[c + i * inner] * B[c + j * inner];
            C[i + j * rows] += sum;
        }
}

/* The non-zero entries of a column-major rows x cols block. */
static void find_entries(const double *M, int rows, int cols, vc_sparse *sp) {
    int i, j;
    sp->n = 0;
    for (j = 0; j < cols; ++j)
        for (i = 0; i < rows; ++i)
            if (M[i + j * rows] != 0.0) {
                sp->row[sp->n] = i;
                sp->col[sp->n] = j;
                sp->value[sp->n++] = M[i + j * rows];
            }
}

/* y += alpha M x, and y += alpha M' x, over a block's entries. */
static inline void sparse_mv(const vc_sparse *sp, double alpha, const double *x, double *y) {
    int e;
    for (e = 0; e < sp->n; ++e) y[sp->row[e]] += alpha * sp->value[e] * x[sp->col[e]];
}

static inline void sparse_mtv(const vc_sparse *sp, double alpha, const double *x, double *y) {
    int e;
    for (e = 0; e < sp->n; ++e) y[sp->col[e]] += alpha * sp->value[e] * x[sp->row[e]];
}

/* Read the stage's blocks from `blocks` (hpipm_qp.c's layout); returns the pointer past them.
 * An infinite bound is switched off; a NaN bound sets *broken (it must not drop its row). */
static const double *read_blocks(vc_stage *st, const double *p, int last, int *broken) {
    int i, nc = st->nc;
    const double *bounds[2];
    if (!last) {
        st->A = p;
        p += st->nx1 * st->nx;
        st->B = p;
        p += st->nx1 * st->nu;
        st->b = p;
        p += st->nx1;
    }
    st->Q = p;
    p += st->nx * st->nx;
    st->S = p;
    p += st->nu * st->nx;
    st->R = p;
    p += st->nu * st->nu;
    st->q = p;
    p += st->nx;
    st->r = p;
    p += st->nu;
    /* bounds: lbx ubx (nbx), lbu ubu (nbu), then C D lg ug; ours run box u, box x, rows */
    bounds[0] = p;
    bounds[1] = p + st->nbx;
    for (i = 0; i < st->nbx; ++i) {
        st->lo[st->nbu + i] = bounds[0][i];
        st->hi[st->nbu + i] = bounds[1][i];
    }
    p += 2 * st->nbx;
    for (i = 0; i < st->nbu; ++i) {
        st->lo[i] = p[i];
        st->hi[i] = p[st->nbu + i];
    }
    p += 2 * st->nbu;
    if (st->ng > 0) {
        st->C = p;
        p += st->ng * st->nx;
        st->D = p;
        p += st->ng * st->nu;
        for (i = 0; i < st->ng; ++i) {
            st->lo[st->nbu + st->nbx + i] = p[i];
            st->hi[st->nbu + st->nbx + i] = p[st->ng + i];
        }
        p += 2 * st->ng;
    }
    if (!last) {
        find_entries(st->A, st->nx1, st->nx, &st->sA);
        find_entries(st->B, st->nx1, st->nu, &st->sB);
    }
    find_entries(st->Q, st->nx, st->nx, &st->sQ);
    find_entries(st->R, st->nu, st->nu, &st->sR);
    find_entries(st->S, st->nu, st->nx, &st->sS);
    for (i = 0; i < st->ng; ++i) {
        int c, *at = st->row_at + i * VC_NUX, count = 0;
        for (c = 0; c < st->nr; ++c)
            if (st->D[i + st->rest[c] * st->ng] != 0.0) at[count++] = c;
        for (c = 0; c < st->nx; ++c)
            if (st->C[i + c * st->ng] != 0.0) at[count++] = VC_NR + c;
        st->row_nnz[i] = count;
        for (count = 0, c = 0; c < st->nu; ++c)
            if (st->D[i + c * st->ng] != 0.0) {
                st->ru_at[i * VC_NU + count] = c;
                st->ru_val[i * VC_NU + count++] = st->D[i + c * st->ng];
            }
        st->ru_n[i] = count;
        for (count = 0, c = 0; c < st->nx; ++c)
            if (st->C[i + c * st->ng] != 0.0) {
                st->rx_at[i * VC_NX + count] = c;
                st->rx_val[i * VC_NX + count++] = st->C[i + c * st->ng];
            }
        st->rx_n[i] = count;
    }
    for (i = 0; i < nc; ++i) {
        if (isnan(st->lo[i]) || isnan(st->hi[i])) *broken = 1;
        st->mlo[i] = isfinite(st->lo[i]) ? 1.0 : 0.0;
        st->mhi[i] = isfinite(st->hi[i]) ? 1.0 : 0.0;
        if (!st->mlo[i]) st->lo[i] = 0.0;
        if (!st->mhi[i]) st->hi[i] = 0.0;
    }
    return p;
}

/* v = the constraints' values at (u, x), or their steps at (du, dx). */
static void constraint_values(const vc_stage *st, const double *u, const double *x, double *v) {
    int i, c, nb = st->nbu + st->nbx;
    for (i = 0; i < st->nbu; ++i) v[i] = u[st->idxbu[i]];
    for (i = 0; i < st->nbx; ++i) v[st->nbu + i] = x[st->idxbx[i]];
    for (i = 0; i < st->ng; ++i) {
        const int *at_u = st->ru_at + i * VC_NU, *at_x = st->rx_at + i * VC_NX;
        const double *val_u = st->ru_val + i * VC_NU, *val_x = st->rx_val + i * VC_NX;
        double sum = 0.0;
        for (c = 0; c < st->ru_n[i]; ++c) sum += val_u[c] * u[at_u[c]];
        for (c = 0; c < st->rx_n[i]; ++c) sum += val_x[c] * x[at_x[c]];
        v[nb + i] = sum;
    }
}

/* Row i's coefficients times alpha added to (y_u, y_x), leaving control `skip` (-1: none). */
static inline void add_row(const vc_stage *st, int i, double alpha, int skip, double *y_u,
                           double *y_x) {
    int c;
    const int *at_u = st->ru_at + i * VC_NU, *at_x = st->rx_at + i * VC_NX;
    const double *val_u = st->ru_val + i * VC_NU, *val_x = st->rx_val + i * VC_NX;
    for (c = 0; c < st->ru_n[i]; ++c)
        if (at_u[c] != skip) y_u[at_u[c]] += alpha * val_u[c];
    for (c = 0; c < st->rx_n[i]; ++c) y_x[at_x[c]] += alpha * val_x[c];
}

/* y += alpha * (the constraints' Jacobian)' w, split into its u and x parts. */
static void constraint_transpose(const vc_stage *st, double alpha, const double *w, double *y_u,
                                 double *y_x) {
    int i, nb = st->nbu + st->nbx;
    for (i = 0; i < st->nbu; ++i) y_u[st->idxbu[i]] += alpha * w[i];
    for (i = 0; i < st->nbx; ++i) y_x[st->idxbx[i]] += alpha * w[st->nbu + i];
    for (i = 0; i < st->ng; ++i)
        if (w[nb + i] != 0.0) add_row(st, i, alpha * w[nb + i], -1, y_u, y_x);
}

/* The residuals at the iterate; returns (in res) the largest of each kind and the mean
 * complementarity in *mu. */
static void residuals(vc_ipm *s, double res[4], double *mu) {
    int k, i, active = 0;
    double total = 0.0;
    res[0] = res[1] = res[2] = res[3] = 0.0;
    for (k = 0; k <= s->n; ++k) {
        vc_stage *st = &s->stages[k];
        double *nu_c = st->rho; /* scratch: lower minus upper multiplier */
        constraint_values(st, st->u, st->x, st->v);
        for (i = 0; i < st->nc; ++i) {
            st->rl[i] = st->mlo[i] * (st->v[i] - st->lo[i] - st->tl[i]);
            st->rh[i] = st->mhi[i] * (st->hi[i] - st->v[i] - st->th[i]);
            nu_c[i] = st->mlo[i] * st->ll[i] - st->mhi[i] * st->lh[i];
            if (fabs(st->rl[i]) > res[2]) res[2] = fabs(st->rl[i]);
            if (fabs(st->rh[i]) > res[2]) res[2] = fabs(st->rh[i]);
            if (st->mlo[i]) {
                double c = st->tl[i] * st->ll[i];
                total += c;
                ++active;
                if (c > res[3]) res[3] = c;
            }
            if (st->mhi[i]) {
                double c = st->th[i] * st->lh[i];
                total += c;
                ++active;
                if (c > res[3]) res[3] = c;
            }
        }
        memcpy(st->rd_u, st->r, st->nu * sizeof(double));
        memcpy(st->rd_x, st->q, st->nx * sizeof(double));
        sparse_mv(&st->sR, 1.0, st->u, st->rd_u);
        sparse_mv(&st->sQ, 1.0, st->x, st->rd_x);
        sparse_mv(&st->sS, 1.0, st->x, st->rd_u);
        sparse_mtv(&st->sS, 1.0, st->u, st->rd_x);
        constraint_transpose(st, -1.0, nu_c, st->rd_u, st->rd_x);
        if (k < s->n) {
            const vc_stage *next = &s->stages[k + 1];
            sparse_mtv(&st->sB, 1.0, st->pi, st->rd_u);
            for (i = 0; i < VC_NX; ++i) st->rp[i] = st->b[i] - next->x[i];
            sparse_mv(&st->sB, 1.0, st->u, st->rp);
            sparse_mtv(&st->sA, 1.0, st->pi, st->rd_x);
            sparse_mv(&st->sA, 1.0, st->x, st->rp);
            for (i = 0; i < VC_NX; ++i)
                if (fabs(st->rp[i]) > res[1]) res[1] = fabs(st->rp[i]);
        }
        if (k > 0) {
            const vc_stage *before = &s->stages[k - 1];
            for (i = 0; i < VC_NX; ++i) st->rd_x[i] -= before->pi[i];
        }
        for (i = 0; i < st->nu; ++i)
            if (fabs(st->rd_u[i]) > res[0]) res[0] = fabs(st->rd_u[i]);
        for (i = 0; i < st->nx; ++i)
            if (fabs(st->rd_x[i]) > res[0]) res[0] = fabs(st->rd_x[i]);
    }
    *mu = active > 0 ? total / active : 0.0;
}

/* In place: the lower Cholesky factor of a column-major n x n matrix (a pivot below a floor
 * is replaced, so a flat direction is regularised rather than fatal). */
static inline void cholesky(int n, double *L) {
    int i, j, c;
    for (j = 0; j < n; ++j) {
        double d = L[j + j * n];
        for (c = 0; c < j; ++c) d -= L[j + c * n] * L[j + c * n];
        d = d > 1e-12 ? sqrt(d) : 1e-6;
        L[j + j * n] = d;
        for (i = j + 1; i < n; ++i) {
            double sum = L[i + j * n];
            for (c = 0; c < j; ++c) sum -= L[i + c * n] * L[j + c * n];
            L[i + j * n] = sum / d;
        }
        for (i = 0; i < j; ++i) L[i + j * n] = 0.0;
    }
}

/* x := (L L')^-1 x for one vector. */
static inline void cholesky_solve(int n, const double *L, double *x) {
    int i, c;
    for (i = 0; i < n; ++i) {
        for (c = 0; c < i; ++c) x[i] -= L[i + c * n] * x[c];
        x[i] /= L[i + i * n];
    }
    for (i = n - 1; i >= 0; --i) {
        for (c = i + 1; c < n; ++c) x[i] -= L[c + i * n] * x[c];
        x[i] /= L[i + i * n];
    }
}

/* The stage's reduced Hessian M over [u_rest; x] (leading dimension VC_NUX, u_rest first,
 * x from VC_NR on) with the barrier weights of its boxes and rows, the eliminated controls'
 * rows reweighted; sets sigma and h_e. */
static void reduced_hessian(vc_stage *st) {
    int i, j, c, nr = st->nr, nb = st->nbu + st->nbx;
    double *M = st->M, a[VC_NUX];
    for (i = 0; i < st->nc; ++i)
        st->sigma[i] = st->mlo[i] * st->ll[i] / st->tl[i] + st->mhi[i] * st->lh[i] / st->th[i];
    memset(M, 0, VC_NUX * VC_NUX * sizeof(double));
    for (c = 0; c < st->sR.n; ++c) {
        int ri = st->rest_at[st->sR.row[c]], rj = st->rest_at[st->sR.col[c]];
        if (ri >= 0 && rj >= 0) M[ri + rj * VC_NUX] = st->sR.value[c];
    }
    for (c = 0; c < st->sS.n; ++c) {
        int ri = st->rest_at[st->sS.row[c]], xj = VC_NR + st->sS.col[c];
        if (ri < 0) continue;
        M[ri + xj * VC_NUX] = st->sS.value[c];
        M[xj + ri * VC_NUX] = st->sS.value[c];
    }
    for (c = 0; c < st->sQ.n; ++c)
        M[VC_NR + st->sQ.row[c] + (VC_NR + st->sQ.col[c]) * VC_NUX] = st->sQ.value[c];
    for (i = 0; i < st->nbu; ++i)
        for (j = 0; j < nr; ++j)
            if (st->rest[j] == st->idxbu[i]) M[j + j * VC_NUX] += st->sigma[i];
    for (i = 0; i < st->nbx; ++i) {
        int at = VC_NR + st->idxbx[i];
        M[at + at * VC_NUX] += st->sigma[st->nbu + i];
    }
    for (j = 0; j < st->ne; ++j) {
        int control = st->e_control[j];
        st->h_e[j] = st->R[control + control * st->nu];
        if (st->e_box[j] >= 0) st->h_e[j] += st->sigma[st->e_box[j]];
    }
    for (i = 0; i < st->ng; ++i) {
        double w = st->sigma[nb + i];
        int e = st->row_e[i];
        const int *at = st->row_at + i * VC_NUX;
        if (e >= 0) {
            double d = st->D[i + st->e_control[e] * st->ng], h0 = st->h_e[e];
            st->h_e[e] = h0 + w * d * d;
            w = w * h0 / st->h_e[e]; /* the row's weight once its control is eliminated */
        }
        if (w == 0.0) continue;
        for (c = 0; c < st->row_nnz[i]; ++c)
            a[c] = at[c] < VC_NR ? st->D[i + st->rest[at[c]] * st->ng]
                                 : st->C[i + (at[c] - VC_NR) * st->ng];
        for (j = 0; j < st->row_nnz[i]; ++j) {
            double wa = w * a[j];
            for (c = 0; c < st->row_nnz[i]; ++c) M[at[c] + at[j] * VC_NUX] += wa * a[c];
        }
    }
}

/* The backward Riccati factorisation of every stage (P, L, Su, Kt) over the reduced
 * Hessians. */
static void factorise(vc_ipm *s) {
    int k, i, j, c;
    double PA[VC_NX * VC_NX], PB[VC_NX * VC_NR];
    for (k = s->n; k >= 0; --k) {
        vc_stage *st = &s->stages[k];
        const double *M = st->M;
        reduced_hessian(st);
        if (k == s->n) {
            for (j = 0; j < VC_NX; ++j)
                for (i = 0; i < VC_NX; ++i) st->P[i + j * VC_NX] = M[VC_NR + i + (VC_NR + j) * VC_NUX];
            continue;
        }
        {
            const double *P = s->stages[k + 1].P;
            for (j = 0; j < VC_NR; ++j)
                memcpy(st->Br + j * VC_NX, st->B + st->rest[j] * VC_NX, VC_NX * sizeof(double));
            /* L = chol(M_uu + Br' P Br) */
            gemm(VC_NX, VC_NX, VC_NR, P, st->Br, PB);
            for (j = 0; j < VC_NR; ++j)
                for (i = 0; i < VC_NR; ++i) st->L[i + j * VC_NR] = M[i + j * VC_NUX];
            gemm_tn(VC_NR, VC_NX, VC_NR, st->Br, PB, st->L);
            cholesky(VC_NR, st->L);
            if (k == 0) continue;
            /* Su = M_ux + Br' P A, Kt = (L L')^-1 Su, P_k = M_xx + A' P A - Su' Kt */
            memset(PA, 0, sizeof(PA));
            for (c = 0; c < st->sA.n; ++c) { /* PA[:, j] += a_ij P[:, i] */
                const double *column = P + st->sA.row[c] * VC_NX;
                double *target = PA + st->sA.col[c] * VC_NX, value = st->sA.value[c];
                for (i = 0; i < VC_NX; ++i) target[i] += value * column[i];
            }
            for (j = 0; j < VC_NX; ++j)
                for (i = 0; i < VC_NR; ++i) st->Su[i + j * VC_NR] = M[i + (VC_NR + j) * VC_NUX];
            gemm_tn(VC_NR, VC_NX, VC_NX, st->Br, PA, st->Su);
            memcpy(st->Kt, st->Su, VC_NR * VC_NX * sizeof(double));
            for (j = 0; j < VC_NX; ++j) cholesky_solve(VC_NR, st->L, st->Kt + j * VC_NR);
            for (j = 0; j < VC_NX; ++j)
                for (i = 0; i < VC_NX; ++i) {
                    double sum = M[VC_NR + i + (VC_NR + j) * VC_NUX];
                    for (c = 0; c < VC_NR; ++c) sum -= st->Su[c + i * VC_NR] * st->Kt[c + j * VC_NR];
                    st->P[i + j * VC_NX] = sum;
                }
            for (c = 0; c < st->sA.n; ++c) { /* (A' PA)[i, :] += a_ci PA[c, :] */
                int row = st->sA.col[c], from = st->sA.row[c];
                double value = st->sA.value[c];
                for (j = 0; j < VC_NX; ++j) st->P[row + j * VC_NX] += value * PA[from + j * VC_NX];
            }
            for (j = 0; j < VC_NX; ++j)
                for (i = 0; i < j; ++i) {
                    double mean = 0.5 * (st->P[i + j * VC_NX] + st->P[j + i * VC_NX]);
                    st->P[i + j * VC_NX] = mean;
                    st->P[j + i * VC_NX] = mean;
                }
        }
    }
}

/* The Newton step for complementarity targets comp_l = tl ll - target (and comp_h), read
 * from dtl and dth on entry: the backward pass over the gradients, the forward pass, then the
 * eliminated controls and the inequalities' steps. */
static void newton_step(vc_ipm *s) {
    int k, i, j;
    double h[VC_NX], ru[VC_NR];
    for (k = s->n; k >= 0; --k) {
        vc_stage *st = &s->stages[k];
        int nb = st->nbu + st->nbx;
        for (i = 0; i < st->nc; ++i) {
            /* a masked side has zero multiplier, target and residual: it adds nothing */
            st->rho[i] = (st->dtl[i] + st->ll[i] * st->rl[i]) / st->tl[i] -
                         (st->dth[i] + st->lh[i] * st->rh[i]) / st->th[i];
        }
        memcpy(st->g_u, st->rd_u, st->nu * sizeof(double));
        memcpy(st->g_x, st->rd_x, st->nx * sizeof(double));
        constraint_transpose(st, 1.0, st->rho, st->g_u, st->g_x);
        /* eliminated controls: their gradient, and their row's correction to the rest */
        for (j = 0; j < st->ne; ++j) {
            int control = st->e_control[j], row = st->e_row[j];
            st->g_e[j] = st->g_u[control];
            if (row >= 0) {
                double d = st->D[row + control * st->ng];
                double f = -st->sigma[nb + row] * d * st->g_e[j] / st->h_e[j];
                add_row(st, row, f, control, st->g_u, st->g_x);
            }
        }
        if (k == s->n) {
            memcpy(st->p, st->g_x, VC_NX * sizeof(double));
            continue;
        }
        {
            const vc_stage *next = &s->stages[k + 1];
            /* h = P c + p, kff = -(L L')^-1 (g_r + Br' h), p_k = g_x + A' h + Su' kff */
            memcpy(h, next->p, VC_NX * sizeof(double));
            gemv(VC_NX, VC_NX, 1.0, next->P, 0, st->rp, h);
            for (i = 0; i < VC_NR; ++i) ru[i] = st->g_u[st->rest[i]];
            gemv(VC_NX, VC_NR, 1.0, st->Br, 1, h, ru);
            for (i = 0; i < VC_NR; ++i) st->kff[i] = -ru[i];
            cholesky_solve(VC_NR, st->L, st->kff);
            if (k == 0) continue;
            memcpy(st->p, st->g_x, VC_NX * sizeof(double));
            sparse_mtv(&st->sA, 1.0, h, st->p);
            gemv(VC_NR, VC_NX, 1.0, st->Su, 1, st->kff, st->p);
        }
    }
    for (k = 0; k <= s->n; ++k) {
        vc_stage *st = &s->stages[k];
        int nb = st->nbu + st->nbx;
        if (k < s->n) {
            vc_stage *next = &s->stages[k + 1];
            double du_r[VC_NR];
            memcpy(du_r, st->kff, VC_NR * sizeof(double));
            memcpy(next->dx, st->rp, VC_NX * sizeof(double));
            if (k > 0) {
                gemv(VC_NR, VC_NX, -1.0, st->Kt, 0, st->dx, du_r);
                sparse_mv(&st->sA, 1.0, st->dx, next->dx);
            }
            gemv(VC_NX, VC_NR, 1.0, st->Br, 0, du_r, next->dx);
            for (i = 0; i < VC_NR; ++i) st->du[st->rest[i]] = du_r[i];
            /* dpi = P' dx' + p' */
            memcpy(st->dpi, next->p, VC_NX * sizeof(double));
            gemv(VC_NX, VC_NX, 1.0, next->P, 0, next->dx, st->dpi);
        }
        for (j = 0; j < st->ne; ++j) st->du[st->e_control[j]] = 0.0;
        constraint_values(st, st->du, st->dx, st->dv);
        for (j = 0; j < st->ne; ++j) {
            int control = st->e_control[j], row = st->e_row[j];
            double coupling = 0.0;
            if (row >= 0) coupling = st->sigma[nb + row] * st->D[row + control * st->ng];
            st->du[control] = -(st->g_e[j] + coupling * (row >= 0 ? st->dv[nb + row] : 0.0)) /
                              st->h_e[j];
            if (row >= 0) st->dv[nb + row] += st->D[row + control * st->ng] * st->du[control];
            if (st->e_box[j] >= 0) st->dv[st->e_box[j]] = st->du[control];
        }
        for (i = 0; i < st->nc; ++i) {
            double comp_l = st->dtl[i], comp_h = st->dth[i];
            st->dtl[i] = st->mlo[i] * (st->dv[i] + st->rl[i]);
            st->dth[i] = st->mhi[i] * (-st->dv[i] + st->rh[i]);
            st->dll[i] = -(comp_l + st->ll[i] * st->dtl[i]) / st->tl[i];
            st->dlh[i] = -(comp_h + st->lh[i] * st->dth[i]) / st->th[i];
        }
    }
}

/* The largest step in (0, 1] that keeps every slack and multiplier non-negative. */
static double step_to_boundary(const vc_ipm *s) {
    int k, i;
    double alpha = 1.0;
    for (k = 0; k <= s->n; ++k) {
        const vc_stage *st = &s->stages[k];
        for (i = 0; i < st->nc; ++i) {
            if (st->mlo[i]) {
                if (st->dtl[i] < 0.0 && -st->tl[i] / st->dtl[i] < alpha)
                    alpha = -st->tl[i] / st->dtl[i];
                if (st->dll[i] < 0.0 && -st->ll[i] / st->dll[i] < alpha)
                    alpha = -st->ll[i] / st->dll[i];
            }
            if (st->mhi[i]) {
                if (st->dth[i] < 0.0 && -st->th[i] / st->dth[i] < alpha)
                    alpha = -st->th[i] / st->dth[i];
                if (st->dlh[i] < 0.0 && -st->lh[i] / st->dlh[i] < alpha)
                    alpha = -st->lh[i] / st->dlh[i];
            }
        }
    }
    return alpha;
}

static void set_targets(vc_ipm *s, double target, int corrector) {
    int k, i;
    for (k = 0; k <= s->n; ++k) {
        vc_stage *st = &s->stages[k];
        for (i = 0; i < st->nc; ++i) {
            double cl = st->tl[i] * st->ll[i] - target, ch = st->th[i] * st->lh[i] - target;
            if (corrector) {
                cl += st->dtl[i] * st->dll[i];
                ch += st->dth[i] * st->dlh[i];
            }
            st->dtl[i] = st->mlo[i] * cl;
            st->dth[i] = st->mhi[i] * ch;
        }
    }
}

/* Solve the QP of `blocks` (hpipm_qp.c's layout) into `out` (its layout too); info receives
 * the iteration count and the four largest residuals (stationarity, dynamics, inequality,
 * complementarity). Returns 0 converged, 1 at the iteration cap, 2 a vanishing step, 3 NaN. */
int vc_ipm_solve(vc_ipm *s, const double *blocks, double *out, double *info) {
    int k, i, iteration = 0, status = 1, broken = 0;
    double res[4] = {NAN, NAN, NAN, NAN}, mu;
    const double *p = blocks;
    for (k = 0; k <= s->n; ++k) {
        vc_stage *st = &s->stages[k];
        p = read_blocks(st, p, k == s->n, &broken);
        memset(st->u, 0, st->nu * sizeof(double));
        memset(st->x, 0, st->nx * sizeof(double));
        memset(st->pi, 0, st->nx1 * sizeof(double));
        memset(st->dx, 0, st->nx * sizeof(double));
        constraint_values(st, st->u, st->x, st->v);
        for (i = 0; i < st->nc; ++i) {
            double tl = st->v[i] - st->lo[i], th = st->hi[i] - st->v[i];
            st->tl[i] = tl > 1.0 ? tl : 1.0;
            st->th[i] = th > 1.0 ? th : 1.0;
            st->ll[i] = st->mlo[i] * s->mu0 / st->tl[i];
            st->lh[i] = st->mhi[i] * s->mu0 / st->th[i];
        }
    }
    for (;;) {
        double alpha, alpha_aff, mu_aff, sigma;
        if (broken) {
            status = 3;
            break;
        }
        residuals(s, res, &mu);
        if (!(isfinite(res[0]) && isfinite(res[1]) && isfinite(res[2]) && isfinite(mu))) {
            status = 3;
            break;
        }
        if (res[0] <= s->tolerance && res[1] <= s->tolerance && res[2] <= s->tolerance &&
            res[3] <= s->tolerance) {
            status = 0;
            break;
        }
        if (iteration >= s->iter_max) break;
        ++iteration;
        factorise(s);
        /* predictor: the affine step */
        set_targets(s, 0.0, 0);
        newton_step(s);
        alpha_aff = step_to_boundary(s);
        mu_aff = 0.0;
        {
            int active = 0;
            for (k = 0; k <= s->n; ++k) {
                const vc_stage *st = &s->stages[k];
                for (i = 0; i < st->nc; ++i) {
                    if (st->mlo[i]) {
                        mu_aff += (st->tl[i] + alpha_aff * st->dtl[i]) *
                                  (st->ll[i] + alpha_aff * st->dll[i]);
                        ++active;
                    }
                    if (st->mhi[i]) {
                        mu_aff += (st->th[i] + alpha_aff * st->dth[i]) *
                                  (st->lh[i] + alpha_aff * st->dlh[i]);
                        ++active;
                    }
                }
            }
            mu_aff = active > 0 ? mu_aff / active : 0.0;
        }
        sigma = mu > 0.0 ? mu_aff / mu : 0.0;
        sigma = sigma * sigma * sigma;
        if (sigma > 1.0) sigma = 1.0;
        /* corrector: centred, with the affine step's second-order term */
        set_targets(s, sigma * mu, 1);
        newton_step(s);
        alpha = 0.995 * step_to_boundary(s);
        if (alpha < 1e-12) {
            status = 2;
            break;
        }
        for (k = 0; k <= s->n; ++k) {
            vc_stage *st = &s->stages[k];
            for (i = 0; i < st->nu; ++i) st->u[i] += alpha * st->du[i];
            for (i = 0; i < st->nx; ++i) st->x[i] += alpha * st->dx[i];
            for (i = 0; i < st->nx1; ++i) st->pi[i] += alpha * st->dpi[i];
            for (i = 0; i < st->nc; ++i) {
                st->tl[i] += alpha * st->dtl[i];
                st->th[i] += alpha * st->dth[i];
                st->ll[i] += alpha * st->dll[i];
                st->lh[i] += alpha * st->dlh[i];
            }
        }
    }
    info[0] = iteration;
    for (i = 0; i < 4; ++i) info[1 + i] = res[i];
    for (k = 0; k <= s->n; ++k) {
        const vc_stage *st = &s->stages[k];
        int nb = st->nbu + st->nbx;
        memcpy(out, st->u, st->nu * sizeof(double));
        out += st->nu;
        memcpy(out, st->x, st->nx * sizeof(double));
        out += st->nx;
        memcpy(out, st->pi, st->nx1 * sizeof(double));
        out += st->nx1;
        for (i = 0; i < st->nbu; ++i) {
            out[i] = st->mlo[i] * st->ll[i];
            out[st->nbu + i] = st->mhi[i] * st->lh[i];
        }
        out += 2 * st->nbu;
        for (i = st->nbu; i < nb; ++i) {
            out[i - st->nbu] = st->mlo[i] * st->ll[i];
            out[st->nbx + i - st->nbu] = st->mhi[i] * st->lh[i];
        }
        out += 2 * st->nbx;
        for (i = nb; i < st->nc; ++i) {
            out[i - nb] = st->mlo[i] * st->ll[i];
            out[st->ng + i - nb] = st->mhi[i] * st->lh[i];
        }
        out += 2 * st->ng;
    }
    return status;
}
