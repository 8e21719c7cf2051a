/* qkf.h - 3-D attitude and heading estimator ("qkf"): the thesis's steady-state Kalman filters
 * (5.19, 5.21) carried as a quaternion. Design and reasoning: qkf.c; gains: codegen/attitude.py
 * rendered into firmware/generated/qkf_params.h. */
#ifndef QKF_H
#define QKF_H

#include <stdint.h>

typedef struct {
    float dt_s;
    float gravity_m_s2;
    /* Per navigation axis x = [angle error, gyro bias], A = [[1, -dt], [0, 1]] (codegen). */
    float q_angle;                     /* angle process noise per sample at zero rate, rad^2 */
    float rate_gain;                   /* q_angle grows by (1 + rate_gain |w|), s/rad: the
                                        * scale-factor error adds up coherently over a turn */
    float q_bias;                      /* bias process noise per sample, (rad/s)^2 */
    float r_acc, r_acc_rest;           /* inclination measurement variance (moving, at rest) */
    float r_mag;                       /* heading measurement variance, rad^2 */
    float p0_bias;                     /* initial bias variance, (rad/s)^2 */
    float acc_lp_alpha;                /* 1st-order low-pass coefficient of R(q) a per sample */
    float acc_gate_m_s2;               /* skip the accel update while | |lp| - g | > this */
    uint32_t acc_recover_samples;      /* ... but not for longer than this many samples */
    float rest_gyro_rad_s;             /* rest: |w - lp(w)| and |lp(w)| below this */
    float rest_accel_m_s2;             /* rest: |a - lp(a)| below this */
    float rest_lp_alpha;               /* low-pass of the rest detector */
    uint32_t rest_samples;             /* rest declared after this many quiet samples */
    float r_rest_bias;                 /* still: a gyro sample measures the bias with this
                                        * variance (its white noise), (rad/s)^2 */
    float bias_max_rad_s;              /* |bias| clamp per axis */
    float mag_lp_alpha;                /* low-pass of the field norm and dip */
    float mag_norm_tol;                /* field accepted while | |m| / ref - 1 | <= this */
    float mag_dip_tol_rad;             /* and | dip - ref | <= this */
    float mag_sample_tol;              /* and the raw sample's norm within this x its tolerance */
    float mag_ref_alpha;               /* reference low-pass while the field is accepted */
    uint32_t mag_new_samples;          /* a steady new field is adopted after this many samples */
    float heading_offset_rad;          /* magnetic north relative to the navigation X axis */
    float gyro_clip_rad_s;             /* a rate axis at or above this is clipped (0: no check) */
    float gyro_beyond_rad_s;           /* a reading above this: the range is not this gyro's */
    float q_clip;                      /* angle variance added per clipped sample, rad^2 */
    float k_hard_iron;                 /* hard-iron offset learning per rejected sample (0: off) */
    float hard_iron_turn_rad;          /* ... adopted after the sensor turned this far */
    float ref_var_alpha;               /* low-pass of the references' measured spread */
    float acc_var_gain;                /* inclination variance per (m/s^2)^2 of the spread of
                                        * R(q) a about its low-pass, rad^2 (0: off) */
    float mag_var_gain;                /* heading variance per unit of the spread of the
                                        * horizontal R(q) (m - h) about its low-pass over its
                                        * squared norm, rad^2 (0: off) */
} qkf_params_t;

typedef struct {
    qkf_params_t prm;
    float q[4];                 /* body -> navigation (NWU, z up), [w, x, y, z] */
    float bias[3];              /* gyro bias, body frame, rad/s */
    float P_acc[3];             /* covariance [P00, P01, P11] of a horizontal axis */
    float P_mag[3];             /* covariance of the vertical (heading) axis */
    float acc_lp[3];            /* low-pass of R(q) a, navigation frame */
    float rest_gyr_lp[3], rest_acc_lp[3];
    float mag_norm_lp, mag_sdip_lp;         /* low-passed field shape: norm, sine of the dip */
    float mag_ref_norm, mag_ref_sdip;       /* learned field reference */
    float mag_cand_norm, mag_cand_sdip;     /* candidate new field while disturbed */
    float north[2];             /* cos, sin of -heading_offset: the field's nav heading */
    float mag_north[2];         /* last horizontal field in north's frame: |h| [cos, sin] of the
                                 * heading correction it asks for (also while rejected) */
    float hard_iron[3];         /* adopted change of the magnetometer's offset, body frame */
    float hi_cand[3];           /* candidate offset, learnt while the field is rejected */
    float hi_turn;              /* rotation angle turned while learning it, rad */
    float acc_var;              /* low-passed |R(q) a - lp|^2, horizontal part, (m/s^2)^2 */
    float mag_lp[2];            /* low-pass of the horizontal R(q) (m - h), field unit */
    float mag_var;              /* low-passed product of consecutive deviations of the
                                 * horizontal R(q) (m - h) from mag_lp (white noise: ~0) */
    float mag_dev[2];           /* the last deviation */
    float mag_lp_a;             /* mag_lp's coefficient: 1 / n (the mean) until ref_var_alpha */
    float known_rate_z;         /* set by the caller with rate_known: the body z rate it measures
                                 * (wheel encoders; body x, y rates zero), rad/s */
    uint32_t acc_rejected;      /* consecutive gated accel samples */
    uint32_t rest_count;        /* consecutive quiet samples */
    uint32_t mag_cand_count;    /* consecutive samples matching the candidate */
    uint32_t mag_ref_count;     /* accepted samples in the reference (start-up: their mean) */
    uint8_t initialised;
    uint8_t moving;             /* set by the caller (e.g. wheel encoders): no rest while 1 */
    uint8_t rest;               /* 1 while at rest */
    uint8_t mag_disturbed;      /* 1 while the magnetometer is rejected */
    uint8_t acc_gated;          /* 1 when the last accel sample was gated */
    uint8_t rate_known;         /* set by the caller: known_rate_z is valid, so while moving the
                                 * gyro's steady agreement with it still teaches the bias */
    uint8_t still;              /* 1 while the gyro agrees with the known rate (rest or moving) */
    uint8_t gyro_clipped;       /* 1 when the last gyro sample was at its range (propagation
                                 * unreliable: the angle variances grew by q_clip) */
    uint8_t clip_off;           /* 1 once a reading exceeded gyro_beyond_rad_s: the configured
                                 * range is not this gyro's, so the clip check is off */
    uint8_t hi_learning;        /* 1 while hi_cand has been learnt since the field was accepted */
} qkf_t;

/* Parameters from the generated header (the config's design at RATE_IMU_DT_S). */
void qkf_default_params(qkf_params_t *prm);
/* Resets the state; the first qkf_step initialises the attitude from its accel and mag. */
void qkf_init(qkf_t *f, const qkf_params_t *prm);
/* One sample: calibrated gyro (rad/s), specific force (m/s^2), field (any unit). */
void qkf_step(qkf_t *f, const float gyro_rad_s[3], const float accel_m_s2[3],
              const float mag[3]);
/* Z-Y-X roll, pitch, yaw (rad) of q. */
void qkf_euler(const float q[4], float *roll_rad, float *pitch_rad, float *yaw_rad);
/* q = q_z(yaw) (x) q_y(pitch) (x) q_x(roll). */
void qkf_from_euler(float roll_rad, float pitch_rad, float yaw_rad, float q[4]);
/* Rotation matrix of q, row-major: v_nav = R v_body. */
void qkf_rotation(const float q[4], float R[9]);

/* Accessors (the caller's view of the estimator's state). */
/* The motion the caller measures for the next qkf_step: moving 1 (e.g. wheels turning) forbids
 * rest; rate_known 1 says known_rate_z_rad_s is the body z rate (body x, y rates zero), so the
 * gyro's steady agreement with it still teaches the bias while moving. */
static inline void qkf_set_motion(qkf_t *f, uint8_t moving, uint8_t rate_known,
                                  float known_rate_z_rad_s)
{
    f->moving = moving;
    f->known_rate_z = known_rate_z_rad_s;
    f->rate_known = rate_known;
}
/* The attitude q, body -> navigation (NWU), [w, x, y, z]. */
static inline const float *qkf_quaternion(const qkf_t *f)
{
    return f->q;
}
/* The last horizontal field in north's frame, [cos, sin] scaled by |h|: atan2 of it is the
 * heading correction the magnetometer asks for. */
static inline const float *qkf_mag_north(const qkf_t *f)
{
    return f->mag_north;
}
/* The gyro bias estimate of body axis i (0 x, 1 y, 2 z), rad/s. */
static inline float qkf_gyro_bias(const qkf_t *f, int axis)
{
    return f->bias[axis];
}

#endif
