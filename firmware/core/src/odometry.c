/* odometry.c - differential-drive dead reckoning from wheel encoder counts (2.5, 2.6). */
#include <string.h>
#include "odometry.h"
#include "fw_math.h"
#include "robot_params.h"

int32_t encoder_extend16(int32_t prev32, uint16_t raw16)
{
    /* Modular difference of the low 16 bits, read as signed: the counter moved by less than
     * half its range since the last call (see imu_types.h). */
    int16_t delta = (int16_t)(uint16_t)(raw16 - (uint16_t)prev32);
    return (int32_t)((uint32_t)prev32 + (uint32_t)(int32_t)delta);
}

void odometry_default_params(odometry_params_t *prm)
{
    prm->wheel_base_m = ROBOT_WHEEL_BASE_M;
    prm->wheel_radius_m = ROBOT_WHEEL_RADIUS_M;
    prm->counts_per_rev = ROBOT_ENCODER_COUNTS_PER_REV;
}

void odometry_init(odometry_t *od, const odometry_params_t *prm, const float pose0[3])
{
    memset(od, 0, sizeof(*od));
    od->prm = *prm;
    if (pose0 != NULL) {
        memcpy(od->pose, pose0, sizeof(od->pose));
    }
}

void odometry_step(odometry_t *od, const encoder_sample_t *enc, float dt_s,
                   const float *heading_end_rad)
{
    const float rad_per_count = 6.28318531f / od->prm.counts_per_rev;
    int32_t dr_counts, dl_counts;
    float dr_m, dl_m, d_m, dphi, phi_mid, s, c;

    if (!od->primed) {
        od->last = *enc;
        od->primed = 1u;
        od->v_m_s = 0.0f;
        od->w_rad_s = 0.0f;
        if (heading_end_rad != NULL) {
            od->pose[2] = *heading_end_rad;
        }
        return;
    }
    /* Unsigned subtraction: cumulative counters may wrap at 2^32 without a wrong delta. */
    dr_counts = (int32_t)((uint32_t)enc->right_counts - (uint32_t)od->last.right_counts);
    dl_counts = (int32_t)((uint32_t)enc->left_counts - (uint32_t)od->last.left_counts);
    od->last = *enc;

    /* Rim distance = r * wheel angle (2.6). */
    dr_m = od->prm.wheel_radius_m * rad_per_count * (float)dr_counts;
    dl_m = od->prm.wheel_radius_m * rad_per_count * (float)dl_counts;
    d_m = 0.5f * (dr_m + dl_m);
    dphi = (dr_m - dl_m) / od->prm.wheel_base_m;
    od->v_m_s = d_m / dt_s;
    od->w_rad_s = dphi / dt_s;

    if (heading_end_rad == NULL) {
        phi_mid = od->pose[2] + 0.5f * dphi;
        od->pose[2] += dphi;
    } else {
        phi_mid = *heading_end_rad - 0.5f * dphi;
        od->pose[2] = *heading_end_rad;
    }
    fw_sincosf_inline(phi_mid, &s, &c);
    od->pose[0] += d_m * c;
    od->pose[1] += d_m * s;
}
