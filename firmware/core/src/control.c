/* control.c - error transform (2.12), LQR feedback with feedforward (2.18, 3.5), Klancar's
 * scheduled nonlinear controller (2.17, 3.12-3.20), saturation and wheel speeds (3.10, 3.11). */
#include "control.h"
#include "fw_math.h"
#include "lqr_gain.h"
#include "klancar_params.h"
#include "robot_params.h"
#include "trajectories.h"

void control_default_params(control_params_t *prm)
{
    static const float K[6] = LQR_K_INIT;
    int i;
    prm->kind = (FIRMWARE_DEFAULT_CONTROLLER == 1) ? CONTROLLER_KLANCAR : CONTROLLER_LQR;
    for (i = 0; i < 6; i++) {
        prm->K[i] = K[i];
    }
    prm->zeta = KLANCAR_ZETA;
    prm->g = KLANCAR_G;
    prm->v_max_m_s = LIMIT_V_MAX_M_S;
    prm->w_max_rad_s = LIMIT_W_MAX_RAD_S;
    prm->wheel_base_m = ROBOT_WHEEL_BASE_M;
    prm->wheel_radius_m = ROBOT_WHEEL_RADIUS_M;
}

void control_error(const float pose_ref[3], const float pose[3], float e[3])
{
    float s, c;
    const float dx = pose_ref[0] - pose[0];
    const float dy = pose_ref[1] - pose[1];
    fw_sincosf(pose[2], &s, &c);
    e[0] = c * dx + s * dy;
    e[1] = -s * dx + c * dy;
    e[2] = fw_wrap_pi(pose_ref[2] - pose[2]);
}

void control_wheel_speeds(float v_m_s, float w_rad_s, float wheel_base_m, float wheel_radius_m,
                          float wheel_rad_s[2])
{
    const float half = 0.5f * w_rad_s * wheel_base_m;
    wheel_rad_s[0] = (v_m_s + half) / wheel_radius_m;   /* right */
    wheel_rad_s[1] = (v_m_s - half) / wheel_radius_m;   /* left */
}

void control_step(const control_params_t *prm, const float pose_ref[3], float v_r_m_s,
                  float w_r_rad_s, const float pose[3], control_output_t *out)
{
    float v, w, v_sat, w_sat;
    const float *e = out->e;

    control_error(pose_ref, pose, out->e);
    /* Feedforward u_r = [v_r cos(e_phi), w_r] (2.18). */
    out->v_ff_m_s = v_r_m_s * fw_cosf(e[2]);
    out->w_ff_rad_s = w_r_rad_s;

    if (prm->kind == CONTROLLER_KLANCAR) {
        /* w_n = sqrt(w_r^2 + g v_r^2) (3.20), K_x = K_phi = 2 zeta w_n, gain on e_y = g v_r:
         * matching (3.12) to (3.13) needs K_22 v_r = w_n^2 - w_r^2 = g v_r^2. */
        const float wn = fw_sqrtf(w_r_rad_s * w_r_rad_s + prm->g * v_r_m_s * v_r_m_s);
        const float kx = 2.0f * prm->zeta * wn;
        v = out->v_ff_m_s + kx * e[0];
        w = out->w_ff_rad_s + prm->g * v_r_m_s * e[1] + kx * fw_sinf(e[2]);
    } else {
        /* u = u_r + K e, K = R^-1 B' P from the LQR design of (3.5). */
        v = out->v_ff_m_s + prm->K[0] * e[0] + prm->K[1] * e[1] + prm->K[2] * e[2];
        w = out->w_ff_rad_s + prm->K[3] * e[0] + prm->K[4] * e[1] + prm->K[5] * e[2];
    }

    v_sat = fw_clampf(v, -prm->v_max_m_s, prm->v_max_m_s);
    w_sat = fw_clampf(w, -prm->w_max_rad_s, prm->w_max_rad_s);
    out->saturated = (uint8_t)(((v_sat != v) ? 1u : 0u) | ((w_sat != w) ? 2u : 0u));
    out->v_m_s = v_sat;
    out->w_rad_s = w_sat;
    control_wheel_speeds(v_sat, w_sat, prm->wheel_base_m, prm->wheel_radius_m, out->wheel_rad_s);
}
