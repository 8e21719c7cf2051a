/* Closed-loop simulation plant and sensors for the host build only (host/sim/fast.py).
 *
 * NOT part of the portable firmware core (firmware/core): this file uses double precision and
 * libm and is compiled only into the host cffi extension (host/core/build.py). It is the C twin
 * of host/sim/plant.py (Plant.advance) and host/sim/sensors.py (SensorSet.imu, encoders),
 * operation for operation, so its truth and sensor streams equal the float64 Python reference
 * to rounding; the noise, bias walk and disturbance increments are drawn in NumPy up front and
 * passed in, so a seed means the same noise on both paths. */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

#include <stdint.h>
#include "app.h"

typedef struct {
    uint32_t n;                 /* samples of the run */
    uint32_t substeps;          /* plant sub-steps per IMU sample */
    uint32_t decimation;        /* IMU samples per control period */
    uint8_t use_truth;          /* feedback "truth": app_set_truth before each step */
    uint8_t any_turn, any_kick, any_slip;
    uint8_t level;              /* no slope, no mount tilt, plain magnetometer, no motor field:
                                 * SensorSet.imu's level branch (its operations exactly) */
    double dt, h, h_over_L;     /* s, s, s/m */
    double half_r;              /* 0.5 * wheel radius, m */
    double grip[2], rgrip[2];   /* 1 - slip, r (1 - slip): right, left */
    double cpr_scale;           /* counts per rad: counts_per_rev / (2 pi) */
    double mount[9];            /* M_f (4.7), row-major */
    double mag_lin[9];          /* W M_f, row-major */
    double g_plane[3];          /* gravity (specific force at rest) in plane coordinates */
    double B_plane[3];          /* Earth field in plane coordinates, uT */
    double motor_k[6];          /* 3 x 2 row-major, uT per rad/s: rows body x, y, z; cols right, left */
    /* tables of one full control period (a shorter last period uses their prefix) */
    const double *mean_fac;     /* decimation * substeps */
    const double *t_smp, *e_smp, *ang_fac;  /* decimation */
    const double *turn_inc;     /* (n - 1) * substeps, rad (NULL if !any_turn) */
    const double *kick_inc;     /* (n - 1) * substeps x 2, m (NULL if !any_kick) */
    const double *kick_vel;     /* n x 2, m/s */
    const double *grip_sub;     /* (n - 1) * substeps x 2: slip windows' grip per sub-step (NULL if !any_slip) */
    const double *grip_smp;     /* n x 2: the same at the samples (NULL if !any_slip) */
    /* sensor errors, from unit normals drawn up front (z: 4 x n x 3 in the draw order of
     * host/sim/sensors.SensorSet: gyro noise, gyro bias walk, accelerometer noise,
     * magnetometer noise), with SensorSet's operations, sample by sample inside the loop:
     * gyro = (b_g + cumsum(walk)) + z0 s_g with walk[0] = 0, accel = b_a + z2 s_a,
     * mag = hard + z3 s_m */
    const double *z;
    double gyro_std, walk_step, accel_std, mag_std;
    double gyro_bias[3], accel_bias[3], hard_iron[3];
    double pose0[3];            /* the true start pose (row 0 of the truth) */
} sim_plant_t;

typedef struct {
    double *pose;               /* n x 3: x_m, y_m, phi_rad */
    double *wheel_angle;        /* n x 2 */
    double *wheel_rad_s;        /* n x 2 */
    double *vel_nav;            /* n x 2 */
    double *imu;                /* n x 9 */
    double *trig;               /* n x 2: cos, sin of the true heading (scratch) */
    int64_t *enc;               /* n x 2 */
    app_output_t *out;          /* n */
} sim_buffers_t;

/* The whole closed loop of host/sim/runner.simulate: app must be initialised, loaded and
 * started. Writes every row of every buffer (row 0 as Plant.__init__ with the wheels at rest).
 * Returns the number of samples written (n). */
uint32_t sim_closed_loop(app_t *app, const sim_plant_t *p, const sim_buffers_t *b);

/* numpy.random.Generator(PCG64(...)).standard_normal(count) into out, from the bit
 * generator's state (its 128-bit state and increment, as bit_generator.state gives them) and
 * NumPy's ziggurat tables (host/sim/noise.py reads them from NumPy); advances the state. */
typedef struct {
    uint64_t state_hi, state_lo, inc_hi, inc_lo;
} sim_pcg64_t;

typedef struct {
    uint64_t ki[256];
    double wi[256];
    double fi[256];
} sim_ziggurat_t;

/* One pass over a run's n records (and its n x 3 truth) for host/sim/metrics.compute, the
 * same values NumPy computes from the record fields: yaw_err (3 x n) = fused, gyro-only and
 * magnetometer yaw (as double) minus the true heading; for the m control ticks (returned):
 * ctl[m] their indices and cols (6 x n, first m of each row): the tracking error
 * hypot(truth - pose_ref) and the estimate error hypot(truth - pose_fb) in x, y, the heading
 * errors pose_fb phi - truth phi and pose_odo phi - truth phi, state and ctrl.saturated as
 * doubles; faults the OR of every record's faults,
 * nonfinite 1 when pose_fb, pose_ref, yaw_rad, accel_disp_m or ctrl.wheel_rad_s holds a NaN
 * or an infinity in any record. */
uint32_t sim_record_scan(const app_output_t *out, uint32_t n, const double *truth,
                         double *yaw_err, int64_t *ctl, double *cols, uint32_t *faults,
                         uint8_t *nonfinite);

void sim_standard_normal(sim_pcg64_t *g, const sim_ziggurat_t *t, double *out, uint64_t count);

#endif
