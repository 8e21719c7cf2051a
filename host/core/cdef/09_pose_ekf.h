/* cdef of firmware/core/include/pose_ekf.h: the fused pose filter (feedback "ekf"). */
#define POSE_EKF_N ...
#define POSE_EKF_M ...
typedef struct {
    float dt_s; float q_vel_m2_s2; float q_head_rad2; float q_bias_rad2_s2; float q_accel_bias_m2_s4;
    float r_speed_m2_s2; float r_head_rad2; float slip_var; float r_mag_rad2;
    float r_mag_field_rad2;
    float gate_chi2; float suspect_chi2; float quiet_chi2;
    float r_accel_m2_s4; float r_rate_rad2_s2; float still_imu_chi2; float still_v_chi2;
    float r_still_m2_s2;
    float half_base_m; float p0_diag[...]; uint16_t end_updates; uint16_t max_event_updates;
    uint16_t mag_steps;
} pose_ekf_params_t;
typedef struct { uint32_t start_tick; uint32_t end_tick; float disp_m[2]; } pose_ekf_event_t;
typedef struct {
    pose_ekf_params_t prm; float x[...]; float P[...]; uint8_t event; float d2;
    uint32_t n_events; uint32_t n_rest; pose_ekf_event_t last; ...;
} pose_ekf_t;
void pose_ekf_default_params(pose_ekf_params_t *prm);
void pose_ekf_init(pose_ekf_t *ekf, const pose_ekf_params_t *prm, const float pose0[3]);
void pose_ekf_predict(pose_ekf_t *ekf, float gyro_z_rad_s, const float accel_body_m_s2[2],
                      float mag_yaw_rad);
int pose_ekf_update(pose_ekf_t *ekf, float v_m_s, float w_rad_s, float dt_s, uint32_t tick);
void pose_ekf_pose(const pose_ekf_t *ekf, float pose[3]);
