/* qkf.c - 3-D attitude and heading estimator: the thesis's [angle, gyro bias] Kalman filters
 * carried as a quaternion ("qkf", [fusion] estimator = "qkf").
 *
 * Why this structure. The thesis fuses with Kalman filters of [angle, gyro bias] per axis
 * (5.19, 5.21). Kept here: per navigation axis the same two-state model and the same KF
 * recursion, applied to innovations formed about the navigation axes (codegen/attitude.py
 * designs its noise figures from the sensor noise densities, the bias instability and the
 * sample rate; its steady-state gains are the DARE's). Changed: the attitude is a quaternion
 * propagated with the full bias-corrected body rate (no small-angle or Euler-rate model), the
 * bias is a 3-vector in the body frame (the bias rows of the per-axis gains act through R^T),
 * and the bias has its own process noise (the bias instability) instead of
 * Q = q diag(Ts^2/2, Ts). The per-axis covariance is propagated (3 numbers per loop, two loops:
 * the horizontal axes share one, the vertical has one), so the filter starts with the right
 * transient (heading from the first field samples, bias from its initial uncertainty), opens its
 * gain while the gyro turns fast (scale-factor noise), while the field was rejected, and at
 * rest (accelerometer noise only), and settles on the DARE gains otherwise. A full recursive
 * 6-state error-state KF with the same measurements scores the same on the real recordings at
 * several times the cost (shared notes); this keeps the cost of the steady-state filter. Its
 * figures are written by the programs that measure them: `python -m host evaluate` (BROAD
 * recordings with optical truth), bench/bench_sim_yaw.py (simulated yaw), `make bench`
 * (instructions per sample on the M4).
 *
 * One sample:
 *  0. rest detection: gyro near zero and steady, accelerometer steady, for rest_samples, and
 *     the caller's motion flag clear (the robot's encoders). "Still" is the same test on the
 *     gyro minus the body rate the caller knows (rate_known: the encoders' yaw rate, x and y
 *     zero for a ground robot): rest, or moving with the gyro steadily agreeing with the
 *     encoders (driving straight or turning smoothly), so the bias is learnt while driving too.
 *  1. q <- q (x) exp(dt (w - b) / 2)  (2nd-order series of the exponential, then normalised).
 *     A sample at the gyro's range (gyro_clip_rad_s) marks this unreliable: the angle
 *     variances grow (q_clip) so both loops lean on the accelerometer and magnetometer.
 *  2. Inclination: a_n = R(q) a, low-passed (lp); innovation e = lp/|lp| x z (a rotation about
 *     a horizontal axis only, so the accelerometer cannot move the heading). The gate is on
 *     | |lp| - g |, which does not involve the estimate, and it gives up after
 *     acc_recover_samples consecutive rejections, so it always recovers.
 *  3. Heading: m_n = R(q) m; innovation = the sine of the angle about the vertical between the
 *     horizontal part of m_n and magnetic north (2 - sine beyond 90 deg), a rotation about z
 *     only, so the magnetometer can never tilt the estimate. The field is accepted while the
 *     sample's norm is within mag_sample_tol x its tolerance and the low-passed norm and dip
 *     agree with a reference learned from the first samples and low-passed while accepted;
 *     otherwise heading and bias ride on the gyro. A disturbed field that stays steady (within
 *     the same tolerances of a candidate) for mag_new_samples becomes the new reference.
 *  4. Still, each gyro reading minus the known rate is a measurement of the bias, with the
 *     variance of the gyro's white noise (r_rest_bias): a Kalman update of the bias rows, so
 *     the bias is the average of every still sample (the first ones count most while the bias
 *     is uncertain, later ones less), and the heading and inclination loops stop spending the
 *     noisy field on the bias. Only at rest (not moving) does the inclination use r_acc_rest.
 *     Each loop's measurement variance grows with its reference's measured spread about a
 *     vector fixed in the world (a vector fixed in the nav frame keeps R(q) v still): the
 *     inclination's with the horizontal spread of R(q) a about its low-pass, as each sample's
 *     own variance (acc_var_gain; at rest the sensor's noise alone), the heading's with the
 *     correlated part of the horizontal R(q) (m - h) spread (the low-passed product of
 *     consecutive deviations; white noise gives none), per axis, as an error lasting
 *     [fusion] mag_spread_corr_s (mag_var_gain). A clipped sample resets both (they are
 *     measured through a propagation known wrong).
 *  5. Corrections: q <- exp(d / 2) (x) q with d = [K_a e_x, K_a e_y, K_m e_z] (nav frame),
 *     b <- b + R^T [K_ab e_x, K_ab e_y, K_mb e_z]; lp is rotated with q.
 * Initialisation: roll/pitch from the first accelerometer sample (4.11, 4.13), yaw from the
 * tilt-compensated magnetometer (4.23), bias zero (the calibration removed the known part) with
 * variance p0_bias, angle variances those of one measurement. */
#include <string.h>
#include "qkf.h"
#include "attitude.h"
#include "fw_math.h"
#include "qkf_params.h"

void qkf_default_params(qkf_params_t *prm)
{
    memset(prm, 0, sizeof(*prm));
    prm->dt_s = QKF_DT_S;
    prm->gravity_m_s2 = QKF_GRAVITY_M_S2;
    prm->q_angle = QKF_Q_ANGLE;
    prm->rate_gain = QKF_RATE_GAIN;
    prm->q_bias = QKF_Q_BIAS;
    prm->r_acc = QKF_R_ACC;
    prm->r_acc_rest = QKF_R_ACC_REST;
    prm->r_mag = QKF_R_MAG;
    prm->p0_bias = QKF_P0_BIAS;
    prm->acc_lp_alpha = QKF_ACC_LP_ALPHA;
    prm->acc_gate_m_s2 = QKF_ACC_GATE_M_S2;
    prm->acc_recover_samples = QKF_ACC_RECOVER_SAMPLES;
    prm->rest_gyro_rad_s = QKF_REST_GYRO_RAD_S;
    prm->rest_accel_m_s2 = QKF_REST_ACCEL_M_S2;
    prm->rest_lp_alpha = QKF_REST_LP_ALPHA;
    prm->rest_samples = QKF_REST_SAMPLES;
    prm->r_rest_bias = QKF_R_REST_BIAS;
    prm->bias_max_rad_s = QKF_BIAS_MAX_RAD_S;
    prm->mag_lp_alpha = QKF_MAG_LP_ALPHA;
    prm->mag_norm_tol = QKF_MAG_NORM_TOL;
    prm->mag_dip_tol_rad = QKF_MAG_DIP_TOL_RAD;
    prm->mag_sample_tol = QKF_MAG_SAMPLE_TOL;
    prm->mag_ref_alpha = QKF_MAG_REF_ALPHA;
    prm->mag_new_samples = QKF_MAG_NEW_SAMPLES;
    prm->heading_offset_rad = 0.0f;
    prm->gyro_clip_rad_s = QKF_GYRO_CLIP_RAD_S;
    prm->gyro_beyond_rad_s = QKF_GYRO_BEYOND_RAD_S;
    prm->q_clip = QKF_Q_CLIP;
    prm->k_hard_iron = QKF_K_HARD_IRON;
    prm->hard_iron_turn_rad = QKF_HARD_IRON_TURN_RAD;
    prm->ref_var_alpha = QKF_REF_VAR_ALPHA;
    prm->acc_var_gain = QKF_ACC_VAR_GAIN;
    prm->mag_var_gain = QKF_MAG_VAR_GAIN;
}

void qkf_init(qkf_t *f, const qkf_params_t *prm)
{
    memset(f, 0, sizeof(*f));
    f->prm = *prm;
    f->q[0] = 1.0f;
    fw_sincosf(-prm->heading_offset_rad, &f->north[1], &f->north[0]);
}

void qkf_rotation(const float q[4], float R[9])
{
    const float w = q[0], x = q[1], y = q[2], z = q[3];
    const float xx = x * x, yy = y * y, zz = z * z;
    const float xy = x * y, xz = x * z, yz = y * z, wx = w * x, wy = w * y, wz = w * z;
    R[0] = 1.0f - 2.0f * (yy + zz);
    R[1] = 2.0f * (xy - wz);
    R[2] = 2.0f * (xz + wy);
    R[3] = 2.0f * (xy + wz);
    R[4] = 1.0f - 2.0f * (xx + zz);
    R[5] = 2.0f * (yz - wx);
    R[6] = 2.0f * (xz - wy);
    R[7] = 2.0f * (yz + wx);
    R[8] = 1.0f - 2.0f * (xx + yy);
}

void qkf_euler(const float q[4], float *roll_rad, float *pitch_rad, float *yaw_rad)
{
    const float w = q[0], x = q[1], y = q[2], z = q[3];
    float s = 2.0f * (w * y - z * x);
    s = fw_clampf(s, -1.0f, 1.0f);
    *roll_rad = fw_atan2f(2.0f * (w * x + y * z), 1.0f - 2.0f * (x * x + y * y));
    *pitch_rad = fw_atan2f(s, fw_sqrtf(1.0f - s * s));
    *yaw_rad = fw_atan2f(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z));
}

/* fw_sqrtf with its usual case (x >= 0) inline: the same bits, without the call. */
static inline float sqrt_inline(float x)
{
#if defined(__GNUC__)
    return (x >= 0.0f) ? __builtin_sqrtf(x) : fw_sqrtf(x);
#else
    return fw_sqrtf(x);
#endif
}

static inline void rot_vec(const float R[9], const float v[3], float o[3])
{
    o[0] = R[0] * v[0] + R[1] * v[1] + R[2] * v[2];
    o[1] = R[3] * v[0] + R[4] * v[1] + R[5] * v[2];
    o[2] = R[6] * v[0] + R[7] * v[1] + R[8] * v[2];
}

static inline void normalise4(float q[4])
{
    const float n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    const float inv = 1.0f / sqrt_inline(n2);
    q[0] *= inv;
    q[1] *= inv;
    q[2] *= inv;
    q[3] *= inv;
}

/* Field norm and sine of the dip (positive up) of a navigation-frame vector. */
static inline void field_shape(const float mn[3], float *norm, float *sdip)
{
    *norm = sqrt_inline(mn[0] * mn[0] + mn[1] * mn[1] + mn[2] * mn[2]);
    *sdip = (*norm > 0.0f) ? mn[2] / *norm : 0.0f;
}

void qkf_from_euler(float roll_rad, float pitch_rad, float yaw_rad, float q[4])
{
    float sr, cr, sp, cp, sy, cy;
    fw_sincosf(0.5f * roll_rad, &sr, &cr);
    fw_sincosf(0.5f * pitch_rad, &sp, &cp);
    fw_sincosf(0.5f * yaw_rad, &sy, &cy);
    q[0] = cy * cp * cr + sy * sp * sr;
    q[1] = cy * cp * sr - sy * sp * cr;
    q[2] = cy * sp * cr + sy * cp * sr;
    q[3] = sy * cp * cr - cy * sp * sr;
}

static void initialise(qkf_t *f, const float a[3], const float m[3])
{
    float roll, pitch, yaw, R[9], mn[3];
    int i;
    attitude_from_accel(a, &roll, &pitch);
    yaw = fw_wrap_pi(attitude_mag_yaw(m, roll, pitch) - f->prm.heading_offset_rad);
    qkf_from_euler(roll, pitch, yaw, f->q);
    normalise4(f->q);
    qkf_rotation(f->q, R);
    rot_vec(R, a, f->acc_lp);
    rot_vec(R, m, mn);
    field_shape(mn, &f->mag_ref_norm, &f->mag_ref_sdip);
    f->mag_lp[0] = mn[0];
    f->mag_lp[1] = mn[1];
    f->mag_lp_a = 1.0f;
    f->mag_norm_lp = f->mag_ref_norm;
    f->mag_sdip_lp = f->mag_ref_sdip;
    f->mag_cand_norm = f->mag_ref_norm;
    f->mag_cand_sdip = f->mag_ref_sdip;
    for (i = 0; i < 3; i++) {
        f->rest_gyr_lp[i] = 0.0f;
        f->rest_acc_lp[i] = a[i];
    }
    /* the angles are one measurement each; the bias is the calibration's residual */
    f->P_acc[0] = f->prm.r_acc;
    f->P_acc[1] = 0.0f;
    f->P_acc[2] = f->prm.p0_bias;
    f->P_mag[0] = f->prm.r_mag;
    f->P_mag[1] = 0.0f;
    f->P_mag[2] = f->prm.p0_bias;
    f->initialised = 1u;
}

/* 1 when (norm, dip) matches the reference within scale x the tolerances; dips as sines, their
 * difference against the dip tolerance by the midpoint rule, d sin = cos(mean dip) d dip. */
static inline int field_matches(const qkf_params_t *p, float norm, float sdip,
                                float ref_norm, float ref_sdip, float scale)
{
    const float mid = 0.5f * (sdip + ref_sdip);
    const float dn = norm - ref_norm, ds = sdip - ref_sdip;
    const float tn = scale * p->mag_norm_tol * ref_norm;
    float ts;
    if (!(norm > 0.0f) || dn > tn || dn < -tn) {
        return 0;
    }
    ts = scale * p->mag_dip_tol_rad * sqrt_inline(1.0f - mid * mid);
    return ds <= ts && ds >= -ts;
}

/* Heading innovation: the rotation about nav z that takes the horizontal field to north, as
 * its sine up to 90 deg and 2 - sine beyond (monotonic over the whole circle, no atan2).
 * Stores the horizontal field in north's frame (mag_north), whether or not it is accepted. */
static float heading_error(qkf_t *f, const float mn[3])
{
    float h_norm, e;
    /* horizontal field in the frame of north: [cos, sin] x |h| of the heading error */
    f->mag_north[0] = f->north[0] * mn[0] + f->north[1] * mn[1];
    f->mag_north[1] = f->north[1] * mn[0] - f->north[0] * mn[1];
    h_norm = sqrt_inline(f->mag_north[0] * f->mag_north[0] + f->mag_north[1] * f->mag_north[1]);
    e = (h_norm > 0.0f) ? f->mag_north[1] / h_norm : 0.0f;
    if (f->mag_north[0] < 0.0f) {
        e = (e >= 0.0f) ? 2.0f - e : -2.0f - e;
    }
    return e;
}

/* The field was accepted: it teaches the reference, which is the mean of the accepted field
 * until that is slower than its low-pass (one noisy first sample does not lock the gate). */
static void mag_accept(qkf_t *f, float norm, float sdip)
{
    float a = f->prm.mag_ref_alpha;
    f->mag_disturbed = 0u;
    f->mag_cand_count = 0u;
    if (f->mag_ref_count * a < 1.0f) {
        f->mag_ref_count++;
        a = fw_clampf_inline(1.0f / (float)f->mag_ref_count, a, 1.0f);
    }
    f->mag_ref_norm += a * (norm - f->mag_ref_norm);
    f->mag_ref_sdip += a * (sdip - f->mag_ref_sdip);
}

/* The field was rejected: a disturbed field that stays steady (within the tolerances of a
 * candidate) for mag_new_samples becomes the new reference (corrects from the next sample). */
static void mag_reject(qkf_t *f, float norm, float sdip)
{
    const qkf_params_t *p = &f->prm;
    f->mag_disturbed = 1u;
    if (field_matches(p, norm, sdip, f->mag_cand_norm, f->mag_cand_sdip, 1.0f)) {
        f->mag_cand_norm += p->mag_ref_alpha * (norm - f->mag_cand_norm);
        f->mag_cand_sdip += p->mag_ref_alpha * (sdip - f->mag_cand_sdip);
        if (++f->mag_cand_count >= p->mag_new_samples) {
            f->mag_ref_norm = f->mag_cand_norm;
            f->mag_ref_sdip = f->mag_cand_sdip;
        }
    } else {
        f->mag_cand_norm = norm;
        f->mag_cand_sdip = sdip;
        f->mag_cand_count = 0u;
    }
}

/* The heading innovation of mn = R(q) m, or 0 while the field is rejected. Accepted while the
 * sample's norm is within mag_sample_tol x its tolerance (catches a step at once) and the
 * low-passed norm and dip are within the tolerances of the reference. */
static float mag_innovation(qkf_t *f, const float mn[3])
{
    const qkf_params_t *p = &f->prm;
    float norm, sdip, dev, tol, e;
    int sample_ok;
    field_shape(mn, &norm, &sdip);
    dev = norm - f->mag_ref_norm;
    tol = p->mag_sample_tol * p->mag_norm_tol * f->mag_ref_norm;
    sample_ok = dev <= tol && dev >= -tol;
    f->mag_norm_lp += p->mag_lp_alpha * (norm - f->mag_norm_lp);
    f->mag_sdip_lp += p->mag_lp_alpha * (sdip - f->mag_sdip_lp);
    e = heading_error(f, mn);
    if (sample_ok && field_matches(p, f->mag_norm_lp, f->mag_sdip_lp, f->mag_ref_norm,
                                   f->mag_ref_sdip, 1.0f)) {
        mag_accept(f, f->mag_norm_lp, f->mag_sdip_lp);
        return e;
    }
    mag_reject(f, f->mag_norm_lp, f->mag_sdip_lp);
    return 0.0f;
}

/* g: the gyro minus the known body rate (the raw gyro when none is known) */
static void rest_update(qkf_t *f, const float g[3], const float a[3])
{
    const qkf_params_t *p = &f->prm;
    const float al = p->rest_lp_alpha;     /* locals: the stores below may alias f->prm */
    const float gyro_tol2 = p->rest_gyro_rad_s * p->rest_gyro_rad_s;
    float dg2 = 0.0f, dl2 = 0.0f, da2 = 0.0f, dev, lg, la, known;
    int i, quiet;
    for (i = 0; i < 3; i++) {
        lg = f->rest_gyr_lp[i] + al * (g[i] - f->rest_gyr_lp[i]);
        la = f->rest_acc_lp[i] + al * (a[i] - f->rest_acc_lp[i]);
        f->rest_gyr_lp[i] = lg;
        f->rest_acc_lp[i] = la;
        dev = g[i] - lg;
        dg2 += dev * dev;
        dl2 += lg * lg;
        dev = a[i] - la;
        da2 += dev * dev;
    }
    known = f->known_rate_z;
    if ((!f->moving || (f->rate_known && known * known < gyro_tol2)) && dg2 < gyro_tol2 &&
        dl2 < gyro_tol2 && da2 < p->rest_accel_m_s2 * p->rest_accel_m_s2) {
        if (f->rest_count < p->rest_samples) {
            f->rest_count++;
        }
    } else {
        f->rest_count = 0u;
    }
    quiet = f->rest_count >= p->rest_samples;
    f->still = (uint8_t)quiet;
    f->rest = (uint8_t)(quiet && !f->moving);
}

/* One sample of the per-axis KF covariance: predict with angle noise qa, then (when
 * measured) update with variance r; the update gains [K0, K1] go to k (zero if not measured).
 * still: the gyro measures the bias itself (rest_bias), so the measurement corrects the angle
 * only, gain [K0, 0]: by the Joseph form the angle variance and the angle-bias covariance
 * scale by 1 - K0 and the bias variance stays. (An accelerating platform that looks still, or
 * a field the gate let through, then cannot write its angle innovation into the bias.) */
static inline void axis_kf(float P[3], float dt, float qa, float qb, int measured, int still,
                           float r, float k[2])
{
    float s;
    P[0] += dt * (dt * P[2] - 2.0f * P[1]) + qa;
    P[1] -= dt * P[2];
    P[2] += qb;
    k[0] = 0.0f;
    k[1] = 0.0f;
    if (measured) {
        s = 1.0f / (P[0] + r);
        k[0] = P[0] * s;
        if (still) {
            s *= r;             /* 1 - K0 */
            P[0] *= s;
            P[1] *= s;
            return;
        }
        k[1] = P[1] * s;
        P[2] -= k[1] * P[1];
        P[0] -= k[0] * P[0];
        P[1] -= k[0] * P[1];
    }
}

/* While still each gyro sample (less the known rate) is a measurement of the bias with the
 * variance r of the gyro's white noise (H = [0, 1]). Only the bias is corrected, with the gain
 * [0, k], k = P11 / (P11 + r): by the Joseph form the angle variance stays and the angle-bias
 * covariance and the bias variance scale by 1 - k (P stays positive semi-definite). Returns k. */
static inline float bias_measured(float P[3], float r)
{
    const float k = P[2] / (P[2] + r);
    const float keep = 1.0f - k;
    P[1] *= keep;
    P[2] *= keep;
    return k;
}

/* The quaternion exponential by its 2nd-order series, exp(h v) = [1 - th2 / 8,
 * h (1 - th2 / 24) v] with th2 = |2 h v|^2 given by the caller, multiplied onto q:
 * q <- q (x) exp(h v) (right: a body-frame rotation) or exp(h v) (x) q (a nav-frame one). */
static inline void quat_mul_exp(float q[4], const float v[3], float th2, float h, int right)
{
    const float c = 1.0f - th2 * (1.0f / 8.0f);
    const float s = h * (1.0f - th2 * (1.0f / 24.0f));
    const float q0 = q[0], q1 = q[1], q2 = q[2], q3 = q[3];
    /* the two products of each component of q_vec x v, in the order that side adds them */
    const float x1 = q2 * v[2], x2 = q3 * v[1];
    const float y1 = q3 * v[0], y2 = q1 * v[2];
    const float z1 = q1 * v[1], z2 = q2 * v[0];
    q[0] = c * q0 - s * (q1 * v[0] + q2 * v[1] + q3 * v[2]);
    q[1] = c * q1 + s * (q0 * v[0] + (right ? x1 : x2) - (right ? x2 : x1));
    q[2] = c * q2 + s * (q0 * v[1] + (right ? y1 : y2) - (right ? y2 : y1));
    q[3] = c * q3 + s * (q0 * v[2] + (right ? z1 : z2) - (right ? z2 : z1));
}

/* A gyro at its range under-reports the rate by an unknown amount: the propagation of that
 * sample is unreliable, so both loops' angle variances grow by q_clip (the square of the angle
 * the unknown rate beyond the range turns in one sample, codegen/attitude.py) and their gains
 * open to the accelerometer and the magnetometer until the covariance has settled again. A
 * reading beyond the range shows that the configured range is not this gyro's (a log of
 * another sensor): the check turns off. */
static void clip_check(qkf_t *f, const float gyro_rad_s[3])
{
    const qkf_params_t *p = &f->prm;
    const float lim = p->gyro_clip_rad_s, beyond = p->gyro_beyond_rad_s;
    const float m0 = fw_fabsf_inline(gyro_rad_s[0]), m1 = fw_fabsf_inline(gyro_rad_s[1]);
    const float m2 = fw_fabsf_inline(gyro_rad_s[2]);
    f->gyro_clipped = 0u;
    if ((m0 < lim && m1 < lim && m2 < lim) || !(lim > 0.0f) || f->clip_off) {
        return;
    }
    if (m0 > beyond || m1 > beyond || m2 > beyond) {
        f->clip_off = 1u;
        return;
    }
    f->gyro_clipped = 1u;
    f->P_acc[0] += p->q_clip;
    f->P_mag[0] += p->q_clip;
    f->acc_var = 0.0f;
    f->mag_var = 0.0f;
}

/* Step 1: q <- q (x) exp(dt (w - b) / 2); w - b to w; returns |w - b|^2 (rad/s)^2. */
static float propagate(qkf_t *f, const float gyro_rad_s[3], float w[3])
{
    const float dt = f->prm.dt_s;
    float wn2;
    w[0] = gyro_rad_s[0] - f->bias[0];
    w[1] = gyro_rad_s[1] - f->bias[1];
    w[2] = gyro_rad_s[2] - f->bias[2];
    wn2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    quat_mul_exp(f->q, w, wn2 * dt * dt, 0.5f * dt, 1);
    return wn2;
}

/* Step 2: the inclination innovation [ex, ey] from the low-passed R(q) a; the gate looks at
 * |lp| - g only and gives up after acc_recover_samples consecutive rejections. */
static void acc_innovation(qkf_t *f, const float R[9], const float accel_m_s2[3], float e[2])
{
    const qkf_params_t *p = &f->prm;
    const float alpha = p->acc_lp_alpha;
    float an[3], lp_norm, dev, inv_norm;
    float dx, dy, dz;
    uint8_t off;
    rot_vec(R, accel_m_s2, an);
    dx = an[0] - f->acc_lp[0];
    dy = an[1] - f->acc_lp[1];
    dz = an[2] - f->acc_lp[2];
    f->acc_lp[0] += alpha * dx;
    f->acc_lp[1] += alpha * dy;
    f->acc_lp[2] += alpha * dz;
    /* the spread of the horizontal specific force about its low-pass (see qkf_step) */
    if (!f->gyro_clipped) {
        f->acc_var += p->ref_var_alpha * (dx * dx + dy * dy - f->acc_var);
    }
    lp_norm = sqrt_inline(f->acc_lp[0] * f->acc_lp[0] + f->acc_lp[1] * f->acc_lp[1] +
                       f->acc_lp[2] * f->acc_lp[2]);
    dev = lp_norm - p->gravity_m_s2;
    off = (uint8_t)(dev > p->acc_gate_m_s2 || dev < -p->acc_gate_m_s2);
    f->acc_gated = (uint8_t)(off && f->acc_rejected < p->acc_recover_samples);
    e[0] = 0.0f;
    e[1] = 0.0f;
    if (f->acc_gated) {
        f->acc_rejected++;
        return;
    }
    if (!off) {
        f->acc_rejected = 0u;   /* a recovery pass keeps the count until the gate clears */
    }
    if (lp_norm > 0.0f) {
        inv_norm = 1.0f / lp_norm;
        e[0] = f->acc_lp[1] * inv_norm;      /* (lp / |lp|) x [0, 0, 1] */
        e[1] = -f->acc_lp[0] * inv_norm;
    }
}

/* b <- b + R^T bn, clamped to bias_max_rad_s per axis (it rarely acts). */
static inline void bias_add(qkf_t *f, const float R[9], const float bn[3])
{
    const float bmax = f->prm.bias_max_rad_s;
    int i;
    for (i = 0; i < 3; i++) {
        const float b = f->bias[i] + (R[i] * bn[0] + R[3 + i] * bn[1] + R[6 + i] * bn[2]);
        f->bias[i] = fw_clamp_absf_inline(b, bmax);
    }
}

/* Step 4: still, the gyro less the known rate gk measures the bias: a Kalman update of the
 * bias per nav axis (the horizontal axes with the inclination loop's covariance, the vertical
 * with the heading's), its innovation R (gk - b) turned back to the body by R^T. */
static void rest_bias(qkf_t *f, const float R[9], const float gk[3])
{
    const float kh = bias_measured(f->P_acc, f->prm.r_rest_bias);
    const float kz = bias_measured(f->P_mag, f->prm.r_rest_bias);
    float nu[3], nn[3];
    nu[0] = gk[0] - f->bias[0];
    nu[1] = gk[1] - f->bias[1];
    nu[2] = gk[2] - f->bias[2];
    rot_vec(R, nu, nn);
    nn[0] *= kh;
    nn[1] *= kh;
    nn[2] *= kz;
    bias_add(f, R, nn);
}

/* A magnet moving with the sensor is a change of the magnetometer's offset, not a disturbance
 * to wait out. While the field is rejected the attitude rides on the gyro: the body-frame part
 * of the field (less the candidate offset) that the reference (norm, dip, north) does not
 * explain, R^T (R (m - c) - m_ref), is low-passed into the candidate c. Once the sensor has
 * turned hard_iron_turn_rad meanwhile (a field fixed in the room would not stay explained in
 * the body frame) and c explains the field within the norm tolerance, c is adopted as the
 * offset every later sample has removed (NXP's online magnetic calibration fits the same
 * offset from a rotation). While the field is accepted the candidate restarts from it. */
static void hard_iron_learn(qkf_t *f, const float R[9], const float mag[3], float w_norm)
{
    const float k = f->prm.k_hard_iron, n = f->mag_ref_norm;
    const float h = n * sqrt_inline(1.0f - f->mag_ref_sdip * f->mag_ref_sdip);
    float mc[3], mn[3], r[3], r2, tol;
    int i;
    for (i = 0; i < 3; i++) {
        mc[i] = mag[i] - f->hi_cand[i];
    }
    rot_vec(R, mc, mn);
    r[0] = mn[0] - h * f->north[0];
    r[1] = mn[1] - h * f->north[1];
    r[2] = mn[2] - n * f->mag_ref_sdip;
    for (i = 0; i < 3; i++) {
        f->hi_cand[i] += k * (R[i] * r[0] + R[3 + i] * r[1] + R[6 + i] * r[2]);
    }
    f->hi_learning = 1u;
    f->hi_turn += w_norm * f->prm.dt_s;
    r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    tol = f->prm.mag_norm_tol * n;
    if (f->hi_turn >= f->prm.hard_iron_turn_rad && r2 <= tol * tol) {
        memcpy(f->hard_iron, f->hi_cand, sizeof(f->hard_iron));
        f->hi_turn = 0.0f;
        /* the field the spread is measured on changed: its low-pass restarts (the mean of
         * the samples from the next one on) and so does the spread */
        f->mag_lp_a = 1e9f;
        f->mag_var = 0.0f;
        f->mag_dev[0] = 0.0f;
        f->mag_dev[1] = 0.0f;
    }
}

/* The field accepted: the candidate offset restarts from the adopted one (once: only
 * learning changes it). */
static inline void hard_iron_keep(qkf_t *f)
{
    if (!f->hi_learning) {
        return;
    }
    memcpy(f->hi_cand, f->hard_iron, sizeof(f->hi_cand));
    f->hi_turn = 0.0f;
    f->hi_learning = 0u;
}

/* The spread of the horizontal nav-frame field about its low-pass: a field fixed in the world
 * and an attitude that follows it keep it at the sensor's noise; a magnet moving with the
 * sensor, or a field gradient the sensor moves through, widens it. */
static inline void mag_spread(qkf_t *f, const float mn[3])
{
    const float a = f->prm.ref_var_alpha;
    const float dx = mn[0] - f->mag_lp[0], dy = mn[1] - f->mag_lp[1];
    float al = f->mag_lp_a;
    if (al > a) {           /* the mean of the samples so far, until that is slower than a */
        al = al / (1.0f + al);
        al = (al > a) ? al : a;
        f->mag_lp_a = al;
    }
    f->mag_lp[0] += al * dx;
    f->mag_lp[1] += al * dy;
    f->mag_var += a * (dx * f->mag_dev[0] + dy * f->mag_dev[1] - f->mag_var);
    f->mag_dev[0] = dx;
    f->mag_dev[1] = dy;
}

/* Step 3: the heading innovation of the field less the adopted hard-iron offset (0 while the
 * field is rejected), and the hard-iron learning; wn2: |w - b|^2. */
static float heading_step(qkf_t *f, const float R[9], const float mag[3], float wn2)
{
    float mc[3], mn[3], ez;
    mc[0] = mag[0] - f->hard_iron[0];
    mc[1] = mag[1] - f->hard_iron[1];
    mc[2] = mag[2] - f->hard_iron[2];
    rot_vec(R, mc, mn);
    if (!f->gyro_clipped) {
        mag_spread(f, mn);
    }
    ez = mag_innovation(f, mn);
    if (f->prm.k_hard_iron > 0.0f) {
        if (f->mag_disturbed) {
            hard_iron_learn(f, R, mag, sqrt_inline(wn2));
        } else {
            hard_iron_keep(f);
        }
    }
    return ez;
}

/* Angle process noise of the two loops: the gyro's scale-factor error adds up coherently over a
 * turn, so the angle variance grows in proportion to the rate about the loop's axes, q_angle
 * (1 + rate_gain |w|): the heading with the nav-vertical part of w (= R(q) (w - b)), the
 * inclination with the horizontal part. */
static inline void rate_noise(const qkf_params_t *p, const float R[9], const float w[3],
                              float wn2, float *qa_h, float *qa_z)
{
    const float wz = R[6] * w[0] + R[7] * w[1] + R[8] * w[2];
    float wh2 = wn2 - wz * wz;
    if (wh2 < 0.0f) {
        wh2 = 0.0f;
    }
    *qa_z = p->q_angle * (1.0f + p->rate_gain * fw_fabsf_inline(wz));
    *qa_h = p->q_angle * (1.0f + p->rate_gain * sqrt_inline(wh2));
}

void qkf_step(qkf_t *f, const float gyro_rad_s[3], const float accel_m_s2[3], const float mag[3])
{
    const qkf_params_t *p = &f->prm;
    float R[9], an[3], d[3], bn[3], gk[3], ea[2], ez, ka[2], km[2], w[3], wn2, qa_h, qa_z;
    float h2, r_mag;

    if (!f->initialised) {
        initialise(f, accel_m_s2, mag);
        return;
    }
    /* 0. rest detection (calibrated samples less the known rate; used by steps 2 and 5) */
    gk[0] = gyro_rad_s[0];
    gk[1] = gyro_rad_s[1];
    gk[2] = f->rate_known ? gyro_rad_s[2] - f->known_rate_z : gyro_rad_s[2];
    rest_update(f, gk, accel_m_s2);
    clip_check(f, gyro_rad_s);
    /* 1. propagation with the bias-corrected rate */
    wn2 = propagate(f, gyro_rad_s, w);
    qkf_rotation(f->q, R);
    /* 2. inclination; 3. heading from the magnetometer, norm/dip disturbance gate */
    acc_innovation(f, R, accel_m_s2, ea);
    ez = heading_step(f, R, mag, wn2);
    /* 4, 5. per-axis KF: the gyro's scale-factor error adds up coherently over a turn, so its
     * angle variance grows in proportion to the rate about that loop's axes (codegen/
     * attitude.py): the heading's with the turn about the vertical, the inclination's with the
     * horizontal rate; corrections: angle rows rotate q about the nav axes, bias rows act
     * through R^T */
    rate_noise(p, R, w, wn2, &qa_h, &qa_z);
    h2 = f->mag_lp[0] * f->mag_lp[0] + f->mag_lp[1] * f->mag_lp[1];
    r_mag = p->r_mag + (f->mag_var > 0.0f && h2 > 0.0f ? p->mag_var_gain * f->mag_var / h2 : 0.0f);
    axis_kf(f->P_acc, p->dt_s, qa_h, p->q_bias, !f->acc_gated, f->still,
            f->rest ? p->r_acc_rest : p->r_acc + p->acc_var_gain * f->acc_var, ka);
    axis_kf(f->P_mag, p->dt_s, qa_z, p->q_bias, !f->mag_disturbed, f->still, r_mag, km);
    d[0] = ka[0] * ea[0];
    d[1] = ka[0] * ea[1];
    d[2] = km[0] * ez;
    bn[0] = ka[1] * ea[0];
    bn[1] = ka[1] * ea[1];
    bn[2] = km[1] * ez;
    if (f->still) {
        rest_bias(f, R, gk);        /* (the loops' bias rows are zero) */
    } else {
        bias_add(f, R, bn);
    }
    quat_mul_exp(f->q, d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 0.5f, 0);
    normalise4(f->q);
    /* lp <- lp + d x lp: the filtered gravity turns with the correction */
    an[0] = d[1] * f->acc_lp[2] - d[2] * f->acc_lp[1];
    an[1] = d[2] * f->acc_lp[0] - d[0] * f->acc_lp[2];
    an[2] = d[0] * f->acc_lp[1] - d[1] * f->acc_lp[0];
    f->acc_lp[0] += an[0];
    f->acc_lp[1] += an[1];
    f->acc_lp[2] += an[2];
}
