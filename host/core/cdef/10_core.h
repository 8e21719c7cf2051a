/* cdef of the core modules (firmware/core/include): sample types, KF, fusion, odometry,
 * control, trajectory and the app. Array lengths and struct layouts come from the compiler. */
#define KF_MAX_N ...
#define KF_MAX_M ...
#define KF_MAX_P ...

typedef struct { float gyro_rad_s[3]; float accel_m_s2[3]; float mag_uT[3]; } imu_sample_t;
typedef struct { int32_t right_counts; int32_t left_counts; } encoder_sample_t;
int32_t encoder_extend16(int32_t prev32, uint16_t raw16);

typedef struct {
    float accel_offset_m_s2[3]; float gyro_offset_rad_s[3];
    float mag_hard_iron[3]; float mag_soft_iron_inv[9];
} imu_calib_t;
void imu_calib_default(imu_calib_t *cal);
void imu_calib_apply(const imu_calib_t *cal, const imu_sample_t *in, imu_sample_t *out);

void attitude_from_accel(const float accel[3], float *roll_rad, float *pitch_rad);
float attitude_mag_yaw(const float mag[3], float roll_rad, float pitch_rad);
void attitude_level_accel(const float accel[3], float roll_rad, float pitch_rad, float g_m_s2,
                          float level[3]);

typedef struct {
    uint16_t n, m, p;
    float A[...]; float B[...]; float C[...]; float Q[...]; float R[...]; float P0[...];
    float K_ss[...];
    uint8_t steady;
} kf_model_t;
typedef struct {
    kf_model_t model; float x[...]; float P[...]; float K[...]; arm_status status;
} kf_t;
void kf_model_set(kf_model_t *model, uint16_t n, uint16_t m, uint16_t p, const float *A,
                  const float *B, const float *C, const float *Q, const float *R,
                  const float *P0, const float *K_ss, uint8_t steady);
arm_status kf_init(kf_t *kf, const kf_model_t *model, const float *x0);
void kf_predict(kf_t *kf, const float *u);
void kf_innovation(const kf_t *kf, const float *y, float *innovation);
arm_status kf_update(kf_t *kf, const float *innovation);

typedef struct { kf_t kf; float gyro_only_rad; float mag_yaw_rad; uint8_t closed_form; } yaw_fusion_t;
void yaw_fusion_default_model(kf_model_t *model);
arm_status yaw_fusion_init(yaw_fusion_t *yf, const kf_model_t *model, float yaw0_rad);
float yaw_fusion_step(yaw_fusion_t *yf, float gyro_z_rad_s, float mag_yaw_rad);

typedef struct {
    kf_t kf; float gravity_m_s2; float reject_m_s2; uint32_t rejected; uint32_t recovery_samples;
    uint32_t reject_run; float norm_lo_sq; float norm_hi_sq; uint8_t recovering; uint8_t primed;
    uint8_t closed_form;
} tilt_fusion_t;
void tilt_fusion_default_model(kf_model_t *model);
arm_status tilt_fusion_init(tilt_fusion_t *tf, const kf_model_t *model, float gravity_m_s2,
                            float reject_m_s2, float recovery_s);
void tilt_fusion_step(tilt_fusion_t *tf, const float gyro_rad_s[3], const float accel_m_s2[3],
                      float *roll_rad, float *pitch_rad);

typedef struct {
    float dt_s; float gravity_m_s2; float q_angle; float rate_gain; float q_bias;
    float r_acc, r_acc_rest; float r_mag; float p0_bias; float acc_lp_alpha;
    float acc_gate_m_s2; uint32_t acc_recover_samples; float rest_gyro_rad_s;
    float rest_accel_m_s2; float rest_lp_alpha; uint32_t rest_samples;
    float r_rest_bias;
    float bias_max_rad_s; float mag_lp_alpha; float mag_norm_tol; float mag_dip_tol_rad;
    float mag_sample_tol;    float mag_ref_alpha; uint32_t mag_new_samples; float heading_offset_rad;
    float gyro_clip_rad_s; float gyro_beyond_rad_s; float q_clip; float k_hard_iron;
    float hard_iron_turn_rad; float ref_var_alpha; float acc_var_gain; float mag_var_gain;
} qkf_params_t;
typedef struct {
    qkf_params_t prm; float q[4]; float bias[3]; float P_acc[3]; float P_mag[3];
    float acc_lp[3]; float rest_gyr_lp[3], rest_acc_lp[3]; float mag_norm_lp, mag_sdip_lp;
    float mag_ref_norm, mag_ref_sdip; float mag_cand_norm, mag_cand_sdip;
    float north[2]; float mag_north[2]; float hard_iron[3]; float hi_cand[3]; float hi_turn;
    float acc_var; float mag_lp[2]; float mag_var; float mag_dev[2]; float mag_lp_a;
    float known_rate_z;
    uint32_t acc_rejected; uint32_t rest_count; uint32_t mag_cand_count; uint32_t mag_ref_count;
    uint8_t initialised; uint8_t moving; uint8_t rest; uint8_t mag_disturbed; uint8_t acc_gated;
    uint8_t rate_known; uint8_t still; uint8_t gyro_clipped; uint8_t clip_off;
    uint8_t hi_learning;
} qkf_t;
void qkf_default_params(qkf_params_t *prm);
void qkf_init(qkf_t *f, const qkf_params_t *prm);
void qkf_step(qkf_t *f, const float gyro_rad_s[3], const float accel_m_s2[3], const float mag[3]);
void qkf_euler(const float q[4], float *roll_rad, float *pitch_rad, float *yaw_rad);
void qkf_from_euler(float roll_rad, float pitch_rad, float yaw_rad, float q[4]);
void qkf_rotation(const float q[4], float R[9]);

typedef struct { float discriminator_m_s2; uint16_t zvu_buffer; } accel_conditioner_t;
typedef struct { kf_t kf; accel_conditioner_t cond; uint16_t zero_run; uint8_t structured; } accel_axis_t;
typedef struct { accel_axis_t axis[2]; } accel_integrator_t;
void accel_integrator_default_model(kf_model_t *model, accel_conditioner_t *cond);
arm_status accel_integrator_init(accel_integrator_t *ai, const kf_model_t *model,
                                 const accel_conditioner_t *cond);
void accel_integrator_step(accel_integrator_t *ai, const float a_nav_m_s2[2], float disp_m[2]);

typedef struct { float wheel_base_m; float wheel_radius_m; float counts_per_rev; } odometry_params_t;
typedef struct {
    odometry_params_t prm; float pose[3]; float v_m_s; float w_rad_s;
    encoder_sample_t last; uint8_t primed;
} odometry_t;
void odometry_default_params(odometry_params_t *prm);
void odometry_init(odometry_t *od, const odometry_params_t *prm, const float pose0[3]);
void odometry_step(odometry_t *od, const encoder_sample_t *enc, float dt_s,
                   const float *heading_end_rad);
void odometry_step_pair(odometry_t *od, odometry_t *od_h, const encoder_sample_t *enc,
                        float dt_s, const float *heading_end_rad);

typedef struct {
    uint8_t enabled; uint8_t nv; uint8_t nw;
    float v0_m_s; float inv_dv_s_m; float w0_rad_s; float inv_dw_s_rad; float K[...];
} lqr_schedule_t;
#define MPC_MAX_N ...
#define MPC_TERM_NV ...
typedef struct {
    uint8_t n; uint16_t max_iter; float dt_s; float lag_a; float lag_beta; float q[3]; float r[2];
    float rho; float tol; float wheel_max_m_s; uint8_t nv; float v0_m_s; float inv_dv_s_m;
    float P[...];
} mpc_params_t;
typedef struct {
    float v_a_m_s; float w_a_rad_s; ...;
    uint16_t iterations; uint8_t converged;
} mpc_state_t;
void mpc_default_params(mpc_params_t *prm);
void mpc_reset(mpc_state_t *st);
void mpc_advance_lag(const mpc_params_t *prm, mpc_state_t *st, float v_c_m_s, float w_c_rad_s);
void mpc_solve(const mpc_params_t *prm, mpc_state_t *st, const float e[3], const float *v_ref,
               const float *w_ref, uint32_t n_run, float v_max_m_s, float w_max_rad_s,
               float wheel_base_m, float *v_c_m_s, float *w_c_rad_s);
typedef struct {
    controller_kind_t kind; float K[6]; lqr_schedule_t sched; float zeta; float g;
    float ff_preview_s; float v_max_m_s; float w_max_rad_s; float wheel_base_m; float wheel_radius_m;
    mpc_params_t mpc;
} control_params_t;
typedef struct {
    float e[3]; float v_ff_m_s; float w_ff_rad_s; float v_m_s; float w_rad_s;
    float wheel_rad_s[2]; uint8_t saturated;
} control_output_t;
void control_default_params(control_params_t *prm);
void control_scheduled_gain(const lqr_schedule_t *s, float v_r_m_s, float w_r_rad_s,
                            float K[6]);
void control_error(const float pose_ref[3], const float pose[3], float e[3]);
void control_step(const control_params_t *prm, const float pose_ref[3], float v_r_m_s,
                  float w_r_rad_s, const float pose[3], control_output_t *out);
void control_step_ff(const control_params_t *prm, const float pose_ref[3], float v_r_m_s,
                     float w_r_rad_s, float v_ff_m_s, float w_ff_rad_s, const float pose[3],
                     control_output_t *out);
void control_wheel_speeds(float v_m_s, float w_rad_s, float wheel_base_m, float wheel_radius_m,
                          float wheel_rad_s[2]);

typedef struct { float turn_rad; float duration_s; float v_m_s; float w_rad_s; } traj_segment_t;
typedef struct {
    uint16_t n_segments; float start_pose[3]; traj_segment_t seg[...];
    float seg_start_t_s[...]; float end_pose[3]; float total_s; ...;
} trajectory_t;
typedef struct { float pose[3]; float v_m_s; float w_rad_s; uint8_t done; } traj_point_t;
int trajectory_init(trajectory_t *tr, const float start_pose[3], const traj_segment_t *seg,
                    uint16_t n);
int trajectory_load_builtin(trajectory_t *tr, uint16_t id);
void trajectory_eval(const trajectory_t *tr, float t_s, traj_point_t *pt);
void trajectory_velocity(const trajectory_t *tr, float t_s, float *v_m_s, float *w_rad_s);
uint32_t trajectory_eval_preview(const trajectory_t *tr, float t_s, float t_ff_s,
                                 traj_point_t *pt, float *v_ff_m_s, float *w_ff_rad_s);
void control_track(const control_params_t *prm, mpc_state_t *mpc, const trajectory_t *tr,
                   float t_s, const float pose[3], traj_point_t *pt, control_output_t *out);
#define CONTROL_ROW_KX ...
#define CONTROL_ROW_GV ...
#define CONTROL_ROW_LEN ...
typedef struct { uint8_t valid; uint16_t n_segments; float K[...]; } control_gains_t;
void control_prepare_gains(const control_params_t *prm, const trajectory_t *tr,
                           control_gains_t *g);
void control_track_gains(const control_params_t *prm, mpc_state_t *mpc, const trajectory_t *tr,
                         const control_gains_t *g, float t_s, const float pose[3],
                         traj_point_t *pt, control_output_t *out);


typedef struct {
    feedback_mode_t feedback;
    kf_model_t yaw_model; kf_model_t tilt_model; kf_model_t accel_model;
    accel_conditioner_t accel_cond; imu_calib_t calib; odometry_params_t odo;
    control_params_t ctrl;
    float mag_heading_offset_rad; float gravity_m_s2; float tilt_reject_m_s2; float tilt_recovery_s;
    float imu_dt_s;
    uint16_t decimation;
    pose_ekf_params_t ekf;
    estimator_kind_t estimator; qkf_params_t qkf;
} app_params_t;

typedef struct {
    uint32_t tick; float t_s; uint8_t control_ran; uint8_t state; uint8_t feedback;
    uint8_t controller; uint32_t faults;
    float roll_rad; float pitch_rad; float yaw_rad; float quat[4]; float gyro_bias_rad_s;
    float mag_yaw_rad;
    float gyro_yaw_rad; float gyro_cal_rad_s[3]; float accel_cal_m_s2[3]; float mag_cal[3];
    float accel_nav_m_s2[2]; float accel_disp_m[2];
    float pose_odo[3]; float pose_gm[3]; float pose_agm[3]; float pose_fb[3]; float pose_ref[3];
    float v_ref_m_s; float w_ref_rad_s;
    control_output_t ctrl;
    float pose_ekf[3]; uint8_t ekf_event; uint32_t ekf_events;
    uint32_t ekf_event_start_tick; uint32_t ekf_event_end_tick; float ekf_event_disp_m[2];
} app_output_t;

typedef struct {
    app_params_t prm; trajectory_t traj; yaw_fusion_t yaw; tilt_fusion_t tilt;
    accel_integrator_t accel; qkf_t qkf; float fused_yaw_rad; odometry_t odo; odometry_t odo_gm;
    pose_ekf_t ekf; float truth_pose[3];
    uint32_t tick; uint32_t start_tick; uint32_t faults; app_state_t state;
    control_output_t cmd; mpc_state_t mpc; control_gains_t gains; ...;
} app_t;

void app_default_params(app_params_t *prm);
app_status_t app_init(app_t *app, const app_params_t *prm, const float pose0[3]);
int app_load_trajectory(app_t *app, const float start_pose[3], const traj_segment_t *seg, uint16_t n);
int app_load_builtin_trajectory(app_t *app, uint16_t id);
void app_start(app_t *app);
void app_stop(app_t *app);
void app_reset_fault(app_t *app);
void app_report_fault(app_t *app, uint32_t fault_bits);
void app_set_feedback(app_t *app, feedback_mode_t mode);
void app_set_controller(app_t *app, controller_kind_t kind);
void app_set_truth(app_t *app, const float pose[3]);
void app_set_calibration(app_t *app, const imu_calib_t *cal);
void app_step(app_t *app, const imu_sample_t *imu, const encoder_sample_t *enc, app_output_t *out);
void app_run(app_t *app, const imu_sample_t *imu, const encoder_sample_t *enc, const float *truth,
             uint32_t n, app_output_t *out);
