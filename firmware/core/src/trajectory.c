/* trajectory.c - reference pose and feedforward velocities (2.9, 2.10) from a segment list of
 * lines, arcs and instantaneous heading changes, evaluated in closed form (no accumulated
 * integration error, the same on every target). */
#include <string.h>
#include "trajectory.h"
#include "fw_math.h"
#include "trajectories.h"

/* Pose after moving tau seconds at (v, w) from p0: the exact unicycle solution written with
 * sin(a)/a so that w -> 0 is continuous: chord length v tau sinc(w tau / 2) along phi0 + w tau / 2. */
static void advance(const float p0[3], float v, float w, float tau, float p[3])
{
    const float half = 0.5f * w * tau;
    float sinc, s, c;
    if (fw_fabsf_inline(half) < 1.0e-3f) {
        const float h2 = half * half;
        sinc = 1.0f - h2 * (1.0f / 6.0f) * (1.0f - h2 * (1.0f / 20.0f));
    } else {
        sinc = fw_sinf(half) / half;
    }
    fw_sincosf_inline(p0[2] + half, &s, &c);
    p[0] = p0[0] + v * tau * sinc * c;
    p[1] = p0[1] + v * tau * sinc * s;
    p[2] = p0[2] + w * tau;
}

int trajectory_init(trajectory_t *tr, const float start_pose[3], const traj_segment_t *seg,
                    uint16_t n)
{
    float p[3];
    float t = 0.0f;
    uint16_t i;
    if (n > TRAJ_MAX_SEGMENTS) {
        return -1;
    }
    for (i = 0; i < n; i++) {
        if (!fw_isfinite(seg[i].turn_rad) || !fw_isfinite(seg[i].duration_s) ||
            !fw_isfinite(seg[i].v_m_s) || !fw_isfinite(seg[i].w_rad_s) || seg[i].duration_s < 0.0f) {
            return -1;
        }
    }
    memset(tr, 0, sizeof(*tr));
    tr->n_segments = n;
    memcpy(tr->start_pose, start_pose, sizeof(tr->start_pose));
    memcpy(p, start_pose, sizeof(p));
    for (i = 0; i < n; i++) {
        tr->seg[i] = seg[i];
        p[2] += seg[i].turn_rad;
        memcpy(tr->seg_start_pose[i], p, sizeof(p));
        tr->seg_start_t_s[i] = t;
        advance(tr->seg_start_pose[i], seg[i].v_m_s, seg[i].w_rad_s, seg[i].duration_s, p);
        t += seg[i].duration_s;
    }
    tr->total_s = t;
    memcpy(tr->end_pose, p, sizeof(p));
    return 0;
}

int trajectory_load_builtin(trajectory_t *tr, uint16_t id)
{
#define TRAJ_LOAD_CASE(NAME, STR)                                                   \
    case TRAJ_ID_##NAME: {                                                          \
        static const float start[3] = TRAJ_##NAME##_START_INIT;                     \
        static const traj_segment_t seg[TRAJ_##NAME##_N_SEGMENTS] =                 \
            TRAJ_##NAME##_SEGMENTS_INIT;                                            \
        return trajectory_init(tr, start, seg, TRAJ_##NAME##_N_SEGMENTS);           \
    }
    switch (id) {
        TRAJ_LIST(TRAJ_LOAD_CASE)
    default:
        return -1;
    }
#undef TRAJ_LOAD_CASE
}

void trajectory_eval(const trajectory_t *tr, float t_s, traj_point_t *pt)
{
    uint16_t i;
    if (tr->n_segments == 0u || !(t_s < tr->total_s)) {
        memcpy(pt->pose, (tr->n_segments == 0u) ? tr->start_pose : tr->end_pose, sizeof(pt->pose));
        pt->v_m_s = 0.0f;
        pt->w_rad_s = 0.0f;
        pt->done = 1u;
        return;
    }
    if (t_s < 0.0f) {
        t_s = 0.0f;
    }
    /* Last segment whose start is not after t; zero-duration segments are skipped over. */
    i = 0u;
    while ((uint16_t)(i + 1u) < tr->n_segments && !(t_s < tr->seg_start_t_s[i + 1u])) {
        i++;
    }
    advance(tr->seg_start_pose[i], tr->seg[i].v_m_s, tr->seg[i].w_rad_s,
            t_s - tr->seg_start_t_s[i], pt->pose);
    pt->v_m_s = tr->seg[i].v_m_s;
    pt->w_rad_s = tr->seg[i].w_rad_s;
    pt->done = 0u;
}
