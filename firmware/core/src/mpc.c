/* mpc.c - LTV model-predictive tracking control by ADMM with a per-step Riccati pass (mpc.h).
 * Every loop has a fixed trip count (the horizon and the iteration cap), so the work of a
 * control step is bounded: bench/bench_firmware.py traces its worst case on the emulated M4. */
#include <string.h>
#include "mpc.h"
#include "fw_math.h"

#define NX MPC_NX
#define NU MPC_NU

void mpc_default_params(mpc_params_t *prm)
{
    static const float P[MPC_TERM_NV * NX * NX] = MPC_TERM_P_INIT;
    static const float q[3] = MPC_Q_DIAG_INIT;
    static const float r[2] = MPC_R_DIAG_INIT;
    memset(prm, 0, sizeof(*prm));
    prm->n = MPC_N;
    prm->max_iter = MPC_MAX_ITER;
    prm->dt_s = MPC_DT_S;
    prm->lag_a = MPC_LAG_A;
    prm->lag_beta = MPC_LAG_BETA;
    memcpy(prm->q, q, sizeof(q));
    memcpy(prm->r, r, sizeof(r));
    prm->rho = MPC_RHO;
    prm->tol = MPC_TOL;
    prm->wheel_max_m_s = MPC_WHEEL_MAX_M_S;
    prm->nv = MPC_TERM_NV;
    prm->v0_m_s = MPC_TERM_V0_M_S;
    prm->inv_dv_s_m = MPC_TERM_INV_DV_S_M;
    memcpy(prm->P, P, sizeof(P));
}

void mpc_reset(mpc_state_t *st)
{
    /* the warm start only: the lag model follows the commands in every state */
    memset(st->z, 0, sizeof(st->z));
    memset(st->y, 0, sizeof(st->y));
    memset(st->s, 0, sizeof(st->s));
    memset(st->w, 0, sizeof(st->w));
    st->iterations = 0u;
    st->converged = 0u;
}

void mpc_advance_lag(const mpc_params_t *prm, mpc_state_t *st, float v_c_m_s, float w_c_rad_s)
{
    const float a = prm->lag_a;
    st->v_a_m_s = a * st->v_a_m_s + (1.0f - a) * v_c_m_s;
    st->w_a_rad_s = a * st->w_a_rad_s + (1.0f - a) * w_c_rad_s;
}

/* Stage matrices (mpc.h), linearised at the predicted point of the stage: error eb (3) and
 * mean lag state db (2) of the warm start's rollout. With M = A_e T, A_e = [[0, w + db_w,
 * -v sin eb_phi], [-(w + db_w), 0, v cos eb_phi], [0, 0, 0]], B_e = [[-1, eb_y], [0, -eb_x],
 * [0, -1]] (the Jacobians of (2.12)) and Gm = T (I + M / 2): F = I + M + M^2 / 2, G = Gm B_e,
 * A = [[F, G beta], [0, a I]], B = [[G (1 - beta)], [(1 - a) I]], c = [Gm r, v_k - v_{k+1},
 * w_k - w_{k+1}], r = f(eb, db) - A_e eb - B_e db (r_phi = 0). At eb = db = 0: the model
 * at the reference. The stage's weight on e_phi, q_phi = q[2] (1 - cos eb_phi) (mpc.h). */
static void stage_model(const mpc_params_t *prm, float v, float w, float v1, float w1,
                        const float eb[3], const float db[2], mpc_stage_t *s)
{
    const float T = prm->dt_s, a = prm->lag_a, be = prm->lag_beta, ht = 0.5f * T;
    float sn, cs, G[6];
    int i, j;
    fw_sincosf_inline(eb[2], &sn, &cs);
    {
        const float wa = w + db[1];
        const float m01 = wa * T, m02 = -v * sn * T, m10 = -wa * T, m12 = v * cs * T;
        const float rx = (wa * eb[1] - (v + db[0]) + v * cs) - (wa * eb[1] + (-v * sn) * eb[2])
                         - (-db[0] + eb[1] * db[1]);
        const float ry = (-wa * eb[0] + v * sn) - (-wa * eb[0] + v * cs * eb[2]) + eb[0] * db[1];
        memset(s->A, 0, sizeof(s->A));
        memset(s->B, 0, sizeof(s->B));
        s->A[0] = 1.0f + 0.5f * m01 * m10;
        s->A[1] = m01;
        s->A[2] = m02 + 0.5f * m01 * m12;
        s->A[NX] = m10;
        s->A[NX + 1] = 1.0f + 0.5f * m10 * m01;
        s->A[NX + 2] = m12 + 0.5f * m10 * m02;
        s->A[2 * NX + 2] = 1.0f;
        s->q_phi = prm->q[2] * (1.0f - cs);
        G[0] = -T;
        G[1] = T * eb[1] + ht * m01 * (-eb[0]) - ht * m02;
        G[2] = -ht * m10;
        G[3] = ht * m10 * eb[1] + T * (-eb[0]) - ht * m12;
        G[4] = 0.0f;
        G[5] = -T;
        s->c[0] = T * rx + ht * m01 * ry;
        s->c[1] = ht * m10 * rx + T * ry;
    }
    for (i = 0; i < 3; i++) {
        for (j = 0; j < NU; j++) {
            s->A[i * NX + 3 + j] = G[i * NU + j] * be;
            s->B[i * NU + j] = G[i * NU + j] * (1.0f - be);
        }
    }
    s->A[3 * NX + 3] = a;
    s->A[4 * NX + 4] = a;
    s->B[3 * NU] = 1.0f - a;
    s->B[4 * NU + 1] = 1.0f - a;
    s->c[2] = 0.0f;
    s->c[3] = v - v1;
    s->c[4] = w - w1;
}

/* Bounds of u = command - reference: the speed and turn-rate box, and the rim speeds
 * M (u + r), M = [[1, L/2], [1, -L/2]], within +-wheel_max. */
static void stage_bounds(const mpc_params_t *prm, float v, float w, float v_max, float w_max,
                         float half_l, mpc_stage_t *s)
{
    const float rim_r = v + half_l * w, rim_l = v - half_l * w;
    const float rim_max = (v_max > 0.0f) ? prm->wheel_max_m_s : 0.0f;
    s->lo[0] = -v_max - v;
    s->hi[0] = v_max - v;
    s->lo[1] = -w_max - w;
    s->hi[1] = w_max - w;
    s->slo[0] = -rim_max - rim_r;
    s->shi[0] = rim_max - rim_r;
    s->slo[1] = -rim_max - rim_l;
    s->shi[1] = rim_max - rim_l;
}

/* P_N(v): linear in the table's cell, clamped into it (v below v0: the v0 design). */
static void terminal_cost(const mpc_params_t *prm, float v, float P[NX * NX])
{
    const float top = (float)(prm->nv - 1u);
    float f = (v - prm->v0_m_s) * prm->inv_dv_s_m;
    uint32_t i, j;
    if (!(f > 0.0f)) {
        f = 0.0f;
    } else if (f > top) {
        f = top;
    }
    i = (uint32_t)f;
    if (i + 1u > (uint32_t)prm->nv - 1u) {
        i = (prm->nv >= 2u) ? (uint32_t)prm->nv - 2u : 0u;
    }
    f -= (float)i;
    for (j = 0; j < NX * NX; j++) {
        const float p0 = prm->P[i * NX * NX + j];
        const float p1 = (prm->nv >= 2u) ? prm->P[(i + 1u) * NX * NX + j] : p0;
        P[j] = p0 + f * (p1 - p0);
    }
}

/* The stage matrices' structural zeros (stage_model): A = [[F, beta G], [0, a I]] with F's
 * last row [0, 0, 1] and G's [0, -T], B = [[(1 - beta) G], [(1 - a) I]].
 * The products below skip them (the same sums as the dense ones, less exact zero terms:
 * tests/test_mpc.py checks the C solver against the dense float64 transcription). */
static inline void a_mul(const float *A, const float x[NX], float y[NX])
{
    y[0] = A[0] * x[0] + A[1] * x[1] + A[2] * x[2] + A[3] * x[3] + A[4] * x[4];
    y[1] = A[5] * x[0] + A[6] * x[1] + A[7] * x[2] + A[8] * x[3] + A[9] * x[4];
    y[2] = A[12] * x[2] + A[14] * x[4];
    y[3] = A[18] * x[3];
    y[4] = A[24] * x[4];
}

/* y = A' x */
static inline void at_mul(const float *A, const float x[NX], float y[NX])
{
    y[0] = A[0] * x[0] + A[5] * x[1];
    y[1] = A[1] * x[0] + A[6] * x[1];
    y[2] = A[2] * x[0] + A[7] * x[1] + A[12] * x[2];
    y[3] = A[3] * x[0] + A[8] * x[1] + A[18] * x[3];
    y[4] = A[4] * x[0] + A[9] * x[1] + A[14] * x[2] + A[24] * x[4];
}

/* y = B' x (2 values) */
static inline void bt_mul(const float *B, const float x[NX], float y[NU])
{
    y[0] = B[0] * x[0] + B[2] * x[1] + B[6] * x[3];
    y[1] = B[1] * x[0] + B[3] * x[1] + B[5] * x[2] + B[9] * x[4];
}

/* x = xn + B u + c (B's structure; c_phi = 0): the step after xn = A x. */
static inline void step_rest(const mpc_stage_t *s, const float u[NU], const float xn[NX],
                             float x[NX])
{
    x[0] = xn[0] + (s->B[0] * u[0] + s->B[1] * u[1]) + s->c[0];
    x[1] = xn[1] + (s->B[2] * u[0] + s->B[3] * u[1]) + s->c[1];
    x[2] = xn[2] + s->B[5] * u[1];
    x[3] = xn[3] + s->B[6] * u[0] + s->c[3];
    x[4] = xn[4] + s->B[9] * u[1] + s->c[4];
}

/* For the stage (P = P_{k+1}, symmetric): PB = P B (as its two columns, pb[j][i]),
 * Qux = B' P A = (P B)' A, Quu's B' P B and h = P c (c_phi = 0). */
static void riccati_products(const mpc_stage_t *s, const float P[NX * NX], float pb[NU][NX],
                             float Qux[NU * NX], float bpb[4], float h[NX])
{
    float row[NX], y[NU];
    int i, k;
    for (i = 0; i < NX; i++) {
        for (k = 0; k < NX; k++) {
            row[k] = P[i * NX + k];
        }
        bt_mul(s->B, row, y);                      /* row i of P B */
        pb[0][i] = y[0];
        pb[1][i] = y[1];
        h[i] = P[i * NX] * s->c[0] + P[i * NX + 1] * s->c[1] + P[i * NX + 3] * s->c[3]
               + P[i * NX + 4] * s->c[4];
    }
    for (i = 0; i < NU; i++) {
        at_mul(s->A, pb[i], &Qux[i * NX]);
        bt_mul(s->B, pb[i], y);
        bpb[i * 2] = y[0];
        bpb[i * 2 + 1] = y[1];
    }
}

/* Quu^-1 of the stage and K = Quu^-1 Qux. */
static void riccati_gain(mpc_stage_t *s, const float q[4], const float Qux[NU * NX])
{
    const float det = q[0] * q[3] - q[1] * q[2];
    int j;
    s->Quu_inv[0] = q[3] / det;
    s->Quu_inv[1] = -q[1] / det;
    s->Quu_inv[2] = -q[2] / det;
    s->Quu_inv[3] = q[0] / det;
    for (j = 0; j < NX; j++) {
        s->K[j] = s->Quu_inv[0] * Qux[j] + s->Quu_inv[1] * Qux[NX + j];
        s->K[NX + j] = s->Quu_inv[2] * Qux[j] + s->Quu_inv[3] * Qux[NX + j];
    }
}

/* One backward Riccati step: from P = P_{k+1} the stage's K = Quu^-1 Qux, Quu^-1 and h = P c;
 * then P <- P_k = Q_k + A' P A - Qux' K (symmetrised), Q_k = diag(q[0], q[1], q_phi, 0, 0).
 * Quu = R~ + B' P B with R~ = R + rho (I + M'M), M'M = [[2, 0], [0, L^2 / 2]]; Qux = B' P A. */
static void riccati_step(const mpc_params_t *prm, float half_l, mpc_stage_t *s, float P[NX * NX])
{
    float pb[NU][NX], Qux[NU * NX], q[4], W[NX * NX], col[NX], y[NX];
    int i, j;
    riccati_products(s, P, pb, Qux, q, s->h);
    q[0] += prm->r[0] + 3.0f * prm->rho;
    q[3] += prm->r[1] + prm->rho * (1.0f + 2.0f * half_l * half_l);
    riccati_gain(s, q, Qux);
    /* W = A' (P A): P A's column j is P times A's column j; A' P A = (A' P) A, row i of
     * A' P is at_mul of P's column i (P symmetric: its row i) */
    for (i = 0; i < NX; i++) {
        at_mul(s->A, &P[i * NX], col);             /* column i of A' P = row i of P A */
        for (j = 0; j < NX; j++) {
            W[j * NX + i] = col[j];                /* W = A' P for now */
        }
    }
    for (i = 0; i < NX; i++) {
        at_mul(s->A, &W[i * NX], y);               /* row i of (A' P) A */
        for (j = 0; j < NX; j++) {
            W[i * NX + j] = y[j];
        }
    }
    for (i = 0; i < NX; i++) {
        for (j = i; j < NX; j++) {
            const float qd = (i != j) ? 0.0f : (i < 2) ? prm->q[i] : (i == 2) ? s->q_phi : 0.0f;
            const float a = W[i * NX + j] - (Qux[i] * s->K[j] + Qux[NX + i] * s->K[NX + j]);
            const float b = W[j * NX + i] - (Qux[j] * s->K[i] + Qux[NX + j] * s->K[NX + i]);
            P[i * NX + j] = P[j * NX + i] = qd + 0.5f * (a + b);
        }
    }
}

/* ADMM primal step, backward: the affine terms d_k of u_k = -K_k x_k - d_k for the splitting's
 * linear cost on u, r_k = rho (y_k - z_k) + rho M' (w_k - s_k); value p_k' x (p_N = g of
 * terminal_tail, zero in the lag states). */
static void admm_backward(const mpc_params_t *prm, mpc_state_t *st, uint32_t n, float half_l,
                          const float g[3])
{
    float p[NX] = {g[0], g[1], g[2], 0.0f, 0.0f}, t[NX];
    uint32_t kk;
    for (kk = n; kk-- > 0u;) {
        mpc_stage_t *s = &st->st[kk];
        const float dw0 = st->w[kk][0] - st->s[kk][0], dw1 = st->w[kk][1] - st->s[kk][1];
        float qu0 = prm->rho * ((st->y[kk][0] - st->z[kk][0]) + (dw0 + dw1));
        float qu1 = prm->rho * ((st->y[kk][1] - st->z[kk][1]) + half_l * (dw0 - dw1));
        float bt[NU];
        int i;
        for (i = 0; i < NX; i++) {
            t[i] = s->h[i] + p[i];
        }
        bt_mul(s->B, t, bt);
        qu0 += bt[0];
        qu1 += bt[1];
        s->d[0] = s->Quu_inv[0] * qu0 + s->Quu_inv[1] * qu1;
        s->d[1] = s->Quu_inv[2] * qu0 + s->Quu_inv[3] * qu1;
        at_mul(s->A, t, p);
        for (i = 0; i < NX; i++) {
            p[i] -= s->K[i] * qu0 + s->K[NX + i] * qu1;
        }
    }
}

/* ADMM primal step, forward: the rollout u_k = -K_k x_k - d_k, x_{k+1} = A x + B u + c. */
static void admm_forward(mpc_state_t *st, uint32_t n, const float x0[NX])
{
    float x[NX], xn[NX];
    uint32_t kk;
    memcpy(x, x0, sizeof(x));
    for (kk = 0u; kk < n; kk++) {
        mpc_stage_t *s = &st->st[kk];
        int i, k;
        for (i = 0; i < NU; i++) {
            float acc = -s->d[i];
            for (k = 0; k < NX; k++) {
                acc -= s->K[i * NX + k] * x[k];
            }
            s->u[i] = acc;
        }
        a_mul(s->A, x, xn);
        step_rest(s, s->u, xn, x);
    }
}

static float absmax(float m, float x)
{
    const float a = fw_fabsf_inline(x);
    return (a > m) ? a : m;
}

/* ADMM splitting and dual steps: z = clamp(u + y), s = clamp(M u + w), y += u - z,
 * w += M u - s. Returns max(primal residual, dual residual rho |change of z, s|). */
static float admm_project(const mpc_params_t *prm, mpc_state_t *st, uint32_t n, float half_l)
{
    float prim = 0.0f, dual = 0.0f;
    uint32_t kk;
    int j;
    for (kk = 0u; kk < n; kk++) {
        const mpc_stage_t *s = &st->st[kk];
        const float mu[2] = {s->u[0] + half_l * s->u[1], s->u[0] - half_l * s->u[1]};
        for (j = 0; j < 2; j++) {
            const float z = fw_clampf_inline(s->u[j] + st->y[kk][j], s->lo[j], s->hi[j]);
            const float sv = fw_clampf_inline(mu[j] + st->w[kk][j], s->slo[j], s->shi[j]);
            dual = absmax(absmax(dual, z - st->z[kk][j]), sv - st->s[kk][j]);
            st->z[kk][j] = z;
            st->s[kk][j] = sv;
            st->y[kk][j] += s->u[j] - z;
            st->w[kk][j] += mu[j] - sv;
            prim = absmax(absmax(prim, s->u[j] - z), mu[j] - sv);
        }
    }
    dual *= prm->rho;
    return (prim > dual) ? prim : dual;
}

/* The previous solution one stage on: the warm start of this step (the last stage repeated). */
static void warm_shift(mpc_state_t *st, uint32_t n)
{
    uint32_t kk;
    for (kk = 0u; kk + 1u < n; kk++) {
        memcpy(st->z[kk], st->z[kk + 1u], sizeof(st->z[kk]));
        memcpy(st->y[kk], st->y[kk + 1u], sizeof(st->y[kk]));
        memcpy(st->s[kk], st->s[kk + 1u], sizeof(st->s[kk]));
        memcpy(st->w[kk], st->w[kk + 1u], sizeof(st->w[kk]));
    }
}

/* The stages' models along the warm start's prediction: from x0 the shifted commands z
 * through each stage's model in turn, each linearised where the previous one leads
 * (stage_model; the real-time iteration of a nonlinear MPC: one linearisation per step).
 * x: the predicted terminal state x_N. */
static void build_stages(const mpc_params_t *prm, mpc_state_t *st, uint32_t n,
                         const float x0[NX], const float *v_ref, const float *w_ref,
                         float x[NX])
{
    float xn[NX];
    uint32_t kk;
    memcpy(x, x0, NX * sizeof(float));
    for (kk = 0u; kk < n; kk++) {
        mpc_stage_t *s = &st->st[kk];
        const float *u = st->z[kk];
        const float db[2] = {prm->lag_beta * x[3] + (1.0f - prm->lag_beta) * u[0],
                             prm->lag_beta * x[4] + (1.0f - prm->lag_beta) * u[1]};
        stage_model(prm, v_ref[kk], w_ref[kk], v_ref[kk + 1u], w_ref[kk + 1u], x, db, s);
        a_mul(s->A, x, xn);
        step_rest(s, u, xn, x);
    }
}

/* The reference beyond the horizon goes on along the arc of (v_n, w_n); seen from the robot at
 * the horizon's end (error e, mpc.h), it is at a(t) = e + R(e_phi) arc(t) after t. The earliest
 * t* with |a(t*)| = v_max t* (bisection; |a(t)| <= |e| + v_n t bounds it by |e| / (v_max - v_n))
 * is when a robot at the speed limit can meet it. Returns t* and writes a(t*) (pa) and the
 * partial derivative of h = |a|^2 - v_max^2 t^2 in t* and e_phi (dh). */
static float tail_meet(float v_n, float w_n, float v_max, const float e[NX], float pa[2],
                       float dh[2])
{
    const float gap = v_max - v_n;
    float sp, cp, sw = 0.0f, cw = 1.0f, lo = 0.0f, hi, t = 0.0f, ax = 0.0f, ay = 0.0f;
    int i;
    fw_sincosf_inline(e[2], &sp, &cp);
    hi = fw_sqrtf(e[0] * e[0] + e[1] * e[1]) / ((gap > MPC_TAIL_MIN_GAP_M_S) ? gap
                                                 : MPC_TAIL_MIN_GAP_M_S);
    for (i = 0; i <= MPC_TAIL_BISECTIONS; i++) {
        t = (i < MPC_TAIL_BISECTIONS) ? 0.5f * (lo + hi) : hi;
        fw_sincosf_inline(w_n * t, &sw, &cw);
        if (fw_fabsf_inline(w_n * t) > 1e-4f) {
            ax = v_n * sw / w_n;
            ay = v_n * (1.0f - cw) / w_n;
        } else {
            ax = v_n * t;
            ay = 0.5f * v_n * w_n * t * t;
        }
        pa[0] = e[0] + cp * ax - sp * ay;
        pa[1] = e[1] + sp * ax + cp * ay;
        if (pa[0] * pa[0] + pa[1] * pa[1] > v_max * v_max * t * t) {
            lo = t;
        } else {
            hi = t;
        }
    }
    dh[0] = 2.0f * (pa[0] * v_n * (cp * cw - sp * sw) + pa[1] * v_n * (sp * cw + cp * sw))
            - 2.0f * v_max * v_max * t;
    dh[1] = 2.0f * (pa[0] * (-sp * ax - cp * ay) + pa[1] * (cp * ax - sp * ay));
    return t;
}

/* The cost beyond the horizon at the speed limit (mpc.h): from the predicted terminal error
 * e_b, the robot heads for where it meets the reference (tail_meet, m = t* / T stages), its
 * distance rho falling about linearly to zero: sum_k q rho^2 (1 - k / m)^2 / 2 =
 * V = q rho^2 G(m) / 2, G = m / 3 - 1 / 2 + 1 / (6 m). Where q G(m) exceeds the DARE's weight
 * on e_x or e_y, P_N's weights on them are the larger of the two (the cost-to-go under the
 * limits is at least the unconstrained one), their coupling dropped, and the linear term g
 * makes diag(P_00, P_11) e_b + g and g_phi V's gradient at e_b (m's by the implicit function
 * theorem on h = 0); P_N's other entries stay the DARE's. Else P_N is the DARE's, g = 0. */
static void terminal_tail(const mpc_params_t *prm, float v_n, float w_n, float v_max,
                          const float e_b[NX], float P[NX * NX], float g[3])
{
    const float q = prm->q[0], rho2 = e_b[0] * e_b[0] + e_b[1] * e_b[1];
    float pa[2], dh[2], m, pt, c;
    if (!(v_max > 0.0f) || !(rho2 > 0.0f) || !(q > 0.0f)) {
        return;
    }
    m = tail_meet(v_n, w_n, v_max, e_b, pa, dh) / prm->dt_s;
    pt = (m >= 1.0f) ? q * (m / 3.0f - 0.5f + 1.0f / (6.0f * m)) : 0.0f;
    if (!(pt > P[0]) && !(pt > P[NX + 1])) {
        return;
    }
    if (!(dh[0] < 0.0f)) {
        return;                     /* no crossing found (h not falling): keep the DARE */
    }
    /* dV/de = q e G + q rho^2 G'(m) dm/de / 2, dm/de = -(dh/de) / (dh/dt) / T */
    c = -0.5f * q * rho2 * (1.0f / 3.0f - 1.0f / (6.0f * m * m)) / (dh[0] * prm->dt_s);
    {
        const float p00 = (pt > P[0]) ? pt : P[0], p11 = (pt > P[NX + 1]) ? pt : P[NX + 1];
        g[0] = c * 2.0f * pa[0] + (pt - p00) * e_b[0];
        g[1] = c * 2.0f * pa[1] + (pt - p11) * e_b[1];
        g[2] = c * dh[1];
        P[0] = p00;
        P[NX + 1] = p11;
        P[1] = P[NX] = 0.0f;
    }
}

void mpc_solve(const mpc_params_t *prm, mpc_state_t *st, const float e[3], const float *v_ref,
               const float *w_ref, uint32_t n_run, float v_max_m_s, float w_max_rad_s,
               float wheel_base_m, float *v_c_m_s, float *w_c_rad_s)
{
    const uint32_t n = (prm->n < 1u) ? 1u : (prm->n > MPC_MAX_N) ? MPC_MAX_N : prm->n;
    const uint32_t iters = (prm->max_iter < 1u) ? 1u : prm->max_iter;
    const float half_l = 0.5f * wheel_base_m;
    const float x0[NX] = {e[0], e[1], e[2], st->v_a_m_s - v_ref[0], st->w_a_rad_s - w_ref[0]};
    float P[NX * NX], xN[NX], g[3] = {0.0f, 0.0f, 0.0f};
    uint32_t kk, it;
    warm_shift(st, n);
    build_stages(prm, st, n, x0, v_ref, w_ref, xN);
    for (kk = 0u; kk < n; kk++) {
        /* from stage n_run on the app commands zero (the trajectory has ended): v_c = w_c = 0 */
        const float vm = (kk < n_run) ? v_max_m_s : 0.0f, wm = (kk < n_run) ? w_max_rad_s : 0.0f;
        stage_bounds(prm, v_ref[kk], w_ref[kk], vm, wm, half_l, &st->st[kk]);
    }
    terminal_cost(prm, v_ref[n], P);
    /* the tail where the reference runs past the horizon and the warm start ends at the
     * speed limit (the case it models: the limit binds beyond the horizon too) */
    if (n_run >= n && (st->z[n - 1u][0] >= st->st[n - 1u].hi[0] - MPC_TAIL_AT_LIMIT_M_S
                       || st->z[n - 1u][0] <= st->st[n - 1u].lo[0] + MPC_TAIL_AT_LIMIT_M_S)) {
        terminal_tail(prm, v_ref[n], w_ref[n], v_max_m_s, xN, P, g);
    }
    for (kk = n; kk-- > 0u;) {
        riccati_step(prm, half_l, &st->st[kk], P);
    }
    st->converged = 0u;
    for (it = 0u; it < iters; it++) {
        admm_backward(prm, st, n, half_l, g);
        admm_forward(st, n, x0);
        if (admm_project(prm, st, n, half_l) < prm->tol) {
            st->converged = 1u;
            it++;
            break;
        }
    }
    st->iterations = (uint16_t)it;
    *v_c_m_s = v_ref[0] + st->z[0][0];
    *w_c_rad_s = w_ref[0] + st->z[0][1];
}
