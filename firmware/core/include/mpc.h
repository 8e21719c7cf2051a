/* mpc.h - linear time-varying model-predictive tracking control (issue 24; not in the thesis):
 * the error model (2.12) with the wheels' first-order lag as two more states, linearised per
 * stage along the warm start's prediction (the previous step's commands, shifted, rolled out
 * from the current state: one real-time iteration of a nonlinear MPC), and the speed,
 * turn-rate and wheel-speed limits as constraints; solved by ADMM (TinyMPC's splitting) with
 * one Riccati pass per control step. The terminal cost (the DARE of the lagged model at the
 * reference over v_r) and the sizes come from codegen/mpc.py (mpc_params.h). No malloc,
 * fixed-size state.
 *
 * Model, stage k of length T (rates.control_dt_s), reference (v_k, w_k) = (v_r, w_r) at the
 * stage's middle, x = [e_x, e_y, e_phi, v_a - v_k, w_a - w_k] (v_a, w_a: the wheels' actual
 * speed and turn rate), u = [v_c - v_k, w_c - w_k] (the command minus the reference):
 *   lag: d_{k+1} = a d_k + (1 - a) u_k + (r_k - r_{k+1}), a = exp(-T / tau), its mean over the
 *        stage beta d_k + (1 - beta) u_k, beta = tau (1 - a) / T (exact for the held command);
 *   error: e_{k+1} = F e_k + G (mean d) + c_e, F = I + A_e T + (A_e T)^2 / 2,
 *        G = T (I + A_e T / 2) B_e, c_e = T (I + A_e T / 2) r, with A_e, B_e the Jacobians of
 *        (2.12) at the stage's predicted error and mean lag state and r its remainder there
 *        (mpc.c stage_model); at e = d = 0: A_e = [[0, w, 0], [-w, 0, v], [0, 0, 0]],
 *        B_e = [[-1, 0], [0, 0], [0, -1]], r = 0.
 * Cost sum_k x_k' Q_k x_k + u_k' R u_k + x_N' P_N x_N + 2 g' x_N: Q_k on e_x, e_y alike
 * (q[0] = q[1]: the squared distance that rms_tracking_error_m and
 * host/tools/recovery_bound.py score) and on e_phi q[2] (1 - cos eb_phi) at the stage's
 * predicted heading error eb_phi: nothing near the forward pose (the recovery bound weighs
 * no heading), q[2] at +-pi/2 and 2 q[2] driving the path backwards, which makes the forward
 * pose the only minimum (P_N: the DARE with q[2]). Beyond the horizon, while the reference
 * runs on and the warm start ends at the speed limit: the cost of meeting it at that limit
 * (the reference on the arc of (v_N, w_N), the distance falling linearly until the robot at
 * v_max meets it), modelled at the predicted terminal error where it exceeds the DARE's
 * (mpc.c terminal_tail; a 2 s horizon does not see the end of a recovery that the limits
 * make longer);
 * |v_c| <= v_max, |w_c| <= w_max, |v_c +- w_c L / 2| <= wheel_max_m_s (rim speeds).
 * host/reference/mpc.py is the same in float64; tests/test_mpc.py solves the same QP with
 * SciPy. */
#ifndef MPC_H
#define MPC_H

#include <stdint.h>

#include "mpc_params.h"

#define MPC_NX 5
#define MPC_NU 2
/* The cost beyond the horizon (mpc.c terminal_tail): the least closing speed taken for a
 * reference at the speed limit (m/s), and the bisection steps of the meeting time. */
#define MPC_TAIL_MIN_GAP_M_S 0.01f
#define MPC_TAIL_BISECTIONS 20
/* The tail holds only when the warm start's last speed command is within this of a limit of
 * the box, m/s (mpc.c mpc_solve). */
#define MPC_TAIL_AT_LIMIT_M_S 1e-3f

typedef struct {
    uint8_t n;                  /* horizon steps in use, 1..MPC_MAX_N */
    uint16_t max_iter;          /* ADMM iterations at most per control step (>= 1) */
    float dt_s;                 /* T */
    float lag_a, lag_beta;      /* a = exp(-T / tau), beta = tau (1 - a) / T */
    float q[3], r[2];           /* diagonal weights on e (m, m, rad) and u (m/s, rad/s) */
    float rho, tol;             /* ADMM penalty; stop when primal and dual residuals < tol */
    float wheel_max_m_s;        /* rim speed limit of each wheel, m/s */
    uint8_t nv;                 /* terminal cost table: P_N(v_r) at v0 + i / inv_dv, i < nv */
    float v0_m_s, inv_dv_s_m;
    float P[MPC_TERM_NV * MPC_NX * MPC_NX];
} mpc_params_t;

/* One stage of the control step's problem (Riccati pass) and of the warm start. */
typedef struct {
    float A[MPC_NX * MPC_NX], B[MPC_NX * MPC_NU], c[MPC_NX];
    float K[MPC_NU * MPC_NX], Quu_inv[4], h[MPC_NX];   /* h = P_{k+1} c */
    float lo[MPC_NU], hi[MPC_NU], slo[2], shi[2];       /* bounds on u and on M u (rims) */
    float u[MPC_NU], d[MPC_NU];
    float q_phi;                /* weight on e_phi, q[2] (1 - cos eb_phi) (stage_model) */
} mpc_stage_t;

typedef struct {
    float v_a_m_s, w_a_rad_s;   /* the lag model's actual speed and turn rate (from commands) */
    float z[MPC_MAX_N][MPC_NU], y[MPC_MAX_N][MPC_NU];  /* ADMM: u split, scaled dual */
    float s[MPC_MAX_N][2], w[MPC_MAX_N][2];            /* rim speed split, scaled dual */
    mpc_stage_t st[MPC_MAX_N];
    uint16_t iterations;        /* of the last solve */
    uint8_t converged;          /* 1: the last solve met tol before max_iter */
} mpc_state_t;

void mpc_default_params(mpc_params_t *prm);
/* The warm start to zero (app_start; app_init zeroes the whole state). */
void mpc_reset(mpc_state_t *st);
/* The lag model one control period on with the command held during it (v_c, w_c). */
void mpc_advance_lag(const mpc_params_t *prm, mpc_state_t *st, float v_c_m_s, float w_c_rad_s);
/* Solve from error e (2.12) with the stage references v_ref[k], w_ref[k], k = 0..n (n + 1
 * values, the stage middles); limits as in control_params_t; stages k >= n_run are held at a
 * zero command (the app stops the motors when the trajectory ends). Writes the command
 * (v_c, w_c) before saturation. */
void mpc_solve(const mpc_params_t *prm, mpc_state_t *st, const float e[3], const float *v_ref,
               const float *w_ref, uint32_t n_run, float v_max_m_s, float w_max_rad_s,
               float wheel_base_m, float *v_c_m_s, float *w_c_rad_s);

#endif
