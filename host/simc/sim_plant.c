/* Host-only closed-loop plant and sensors: see sim_plant.h. Every expression follows the order
 * of operations of host/sim/plant.py and host/sim/sensors.py (the float64 reference), so with
 * the same inputs the two agree to the last bits of libm's cos/sin. */
#include "sim_plant.h"

#include <math.h>
#include <string.h>

/* IMU sample i from the truth: wz, mean nav acceleration (plane coordinates) and headings.
 * Follows SensorSet.imu's general path (mount, slope, motor field, soft iron): with identity
 * matrices and zero slope/field every extra term is an exact zero or one. */
static void sensor_sample(const sim_plant_t *p, const sim_buffers_t *b, double walk[3],
                          uint32_t i, double c, double s, double wz, double anx, double any,
                          double mid)
{
    const uint32_t n = p->n;
    const double *zg = &p->z[3u * i], *zw = &p->z[3u * (n + i)];
    const double *za = &p->z[3u * (2u * n + i)], *zm = &p->z[3u * (3u * n + i)];
    const double cm = cos(mid), sm = sin(mid);
    const double *M = p->mount, *W = p->mag_lin;
    double ax = anx * cm + any * sm;
    double ay = -anx * sm + any * cm;
    double lvl[3], bx, by, bz, d[3];
    double *o = &b->imu[9u * i];
    const double *w = &b->wheel_rad_s[2u * i];
    int j;

    if (p->level) {             /* SensorSet.imu, level branch: no matrix, no plane terms */
        o[0] = 0.0;
        o[1] = 0.0;
        o[2] = wz;
        o[3] = anx * cm + any * sm;
        o[4] = -anx * sm + any * cm;
        o[5] = p->g_plane[2];
        for (j = 0; j < 3; j++) {
            if (i > 0u) {
                walk[j] = walk[j] + zw[j] * p->walk_step;
            }
            o[j] += (p->gyro_bias[j] + walk[j]) + zg[j] * p->gyro_std;
            o[3 + j] += p->accel_bias[j] + za[j] * p->accel_std;
        }
        o[6] = p->B_plane[0] * c;
        o[7] = -p->B_plane[0] * s;
        o[8] = p->B_plane[2];
        for (j = 0; j < 3; j++) {
            o[6 + j] += p->hard_iron[j] + zm[j] * p->mag_std;
        }
        b->enc[2u * i] = (int64_t)floor(b->wheel_angle[2u * i] * p->cpr_scale);
        b->enc[2u * i + 1u] = (int64_t)floor(b->wheel_angle[2u * i + 1u] * p->cpr_scale);
        return;
    }
    ax = ax + (p->g_plane[0] * cm + p->g_plane[1] * sm);
    ay = ay + (-p->g_plane[0] * sm + p->g_plane[1] * cm);
    lvl[0] = ax;
    lvl[1] = ay;
    lvl[2] = p->g_plane[2];
    for (j = 0; j < 3; j++) {
        o[j] = wz * M[3 * j + 2];
        o[3 + j] = lvl[0] * M[3 * j] + lvl[1] * M[3 * j + 1] + lvl[2] * M[3 * j + 2];
    }
    for (j = 0; j < 3; j++) {     /* the sensor errors of sample i (sim_plant.h) */
        if (i > 0u) {
            walk[j] = walk[j] + zw[j] * p->walk_step;
        }
        o[j] += (p->gyro_bias[j] + walk[j]) + zg[j] * p->gyro_std;
        o[3 + j] += p->accel_bias[j] + za[j] * p->accel_std;
    }
    bx = p->B_plane[0] * c + p->B_plane[1] * s;
    by = -p->B_plane[0] * s + p->B_plane[1] * c;
    bz = p->B_plane[2];
    for (j = 0; j < 3; j++) {
        d[j] = w[0] * p->motor_k[2 * j] + w[1] * p->motor_k[2 * j + 1];
    }
    bx = bx + d[0];
    by = by + d[1];
    bz = bz + d[2];
    for (j = 0; j < 3; j++) {
        o[6 + j] = bx * W[3 * j] + by * W[3 * j + 1] + bz * W[3 * j + 2];
        o[6 + j] += p->hard_iron[j] + zm[j] * p->mag_std;
    }
    b->enc[2u * i] = (int64_t)floor(b->wheel_angle[2u * i] * p->cpr_scale);
    b->enc[2u * i + 1u] = (int64_t)floor(b->wheel_angle[2u * i + 1u] * p->cpr_scale);
}

static void sensors_from_truth(const sim_plant_t *p, const sim_buffers_t *b, double walk[3],
                               uint32_t i)
{
    const double phi = b->pose[3u * i + 2u], prev = b->pose[3u * (i - 1u) + 2u];
    const double *v1 = &b->vel_nav[2u * i], *v0 = &b->vel_nav[2u * (i - 1u)];
    sensor_sample(p, b, walk, i, b->trig[2u * i], b->trig[2u * i + 1u], (phi - prev) / p->dt,
                  (v1[0] - v0[0]) / p->dt,
                  (v1[1] - v0[1]) / p->dt, 0.5 * (phi + prev));
}

/* Plant.advance: the held command c for m samples after sample i0 (closed-form wheel lag,
 * exact mean wheel speed per sub-step, arc chord by its series). */
static void plant_advance(const sim_plant_t *p, const sim_buffers_t *b, const double c[2],
                          uint32_t i0, uint32_t m)
{
    const uint32_t S = p->substeps, j0 = i0 * S;
    const double *w0 = &b->wheel_rad_s[2u * i0];
    const double c0 = c[0], c1 = c[1];
    const double dw[2] = { w0[0] - c0, w0[1] - c1 };
    const double rg0 = p->rgrip[0], rg1 = p->rgrip[1], h = p->h, h_over_L = p->h_over_L;
    const double x0 = b->pose[3u * i0], y0 = b->pose[3u * i0 + 1u], phi0 = b->pose[3u * i0 + 2u];
    const double *wa0 = &b->wheel_angle[2u * i0];
    const double *mean_fac = p->mean_fac;
    /* the disturbance tables from sub-step j0 on (NULL: none in this run) */
    const double *turn = p->any_turn ? &p->turn_inc[j0] : NULL;
    const double *kick = p->any_kick ? &p->kick_inc[2u * j0] : NULL;
    const double *grip = p->any_slip ? &p->grip_sub[2u * j0] : NULL;
    double cs_phi = 0.0, cs_x = 0.0, cs_y = 0.0, phi_end = phi0;
    uint32_t j = 0, q, k;

    for (q = 0; q < m; q++) {
        double *ps = &b->pose[3u * (i0 + 1u + q)];
        for (k = 0; k < S; k++, j++) {
            double rim0 = (c0 + mean_fac[j] * dw[0]) * rg0;
            double rim1 = (c1 + mean_fac[j] * dw[1]) * rg1;
            double v, dphi, phi_mid, chord, dx, dy;
            if (grip != NULL) {         /* Plant.advance: rim * dist.grip (slip windows) */
                rim0 = rim0 * grip[2u * j];
                rim1 = rim1 * grip[2u * j + 1u];
            }
            v = 0.5 * (rim0 + rim1);
            dphi = (rim0 - rim1) * h_over_L;
            if (turn != NULL) {
                dphi = dphi + turn[j];
            }
            cs_phi += dphi;
            phi_end = phi0 + cs_phi;
            phi_mid = phi_end - 0.5 * dphi;
            chord = v * h * (1.0 - dphi * dphi * (1.0 / 24.0));
            dx = chord * cos(phi_mid);
            dy = chord * sin(phi_mid);
            if (kick != NULL) {
                dx = dx + kick[2u * j];
                dy = dy + kick[2u * j + 1u];
            }
            cs_x += dx;
            cs_y += dy;
        }
        ps[0] = x0 + cs_x;              /* the sample at the end of its S sub-steps */
        ps[1] = y0 + cs_y;
        ps[2] = phi_end;
    }
    for (q = 0; q < m; q++) {
        const uint32_t i = i0 + 1u + q;
        double *wa = &b->wheel_angle[2u * i], *ws = &b->wheel_rad_s[2u * i];
        double *vn = &b->vel_nav[2u * i];
        const double phi = b->pose[3u * i + 2u];
        double gv, cp, sp;
        wa[0] = wa0[0] + p->t_smp[q] * c0 + p->ang_fac[q] * dw[0];
        wa[1] = wa0[1] + p->t_smp[q] * c1 + p->ang_fac[q] * dw[1];
        ws[0] = c0 + p->e_smp[q] * dw[0];
        ws[1] = c1 + p->e_smp[q] * dw[1];
        if (p->any_slip) {      /* Plant.advance: sum(wsm * grip * dist.grip_smp) */
            gv = p->half_r * (ws[0] * p->grip[0] * p->grip_smp[2u * i] +
                              ws[1] * p->grip[1] * p->grip_smp[2u * i + 1u]);
        } else {
            gv = p->half_r * (ws[0] * p->grip[0] + ws[1] * p->grip[1]);
        }
        cp = cos(phi);
        sp = sin(phi);
        b->trig[2u * i] = cp;           /* kept for the sensors of sample i */
        b->trig[2u * i + 1u] = sp;
        vn[0] = gv * cp;
        vn[1] = gv * sp;
        if (p->any_kick) {
            vn[0] += p->kick_vel[2u * i];
            vn[1] += p->kick_vel[2u * i + 1u];
        }
    }
}

static void core_step(app_t *app, const sim_plant_t *p, const sim_buffers_t *b, uint32_t i)
{
    imu_sample_t s;
    encoder_sample_t e;
    const double *o = &b->imu[9u * i];
    int j;
    for (j = 0; j < 3; j++) {
        s.gyro_rad_s[j] = (float)o[j];
        s.accel_m_s2[j] = (float)o[3 + j];
        s.mag_uT[j] = (float)o[6 + j];
    }
    e.right_counts = (int32_t)b->enc[2u * i];
    e.left_counts = (int32_t)b->enc[2u * i + 1u];
    if (p->use_truth) {
        const float t[3] = { (float)b->pose[3u * i], (float)b->pose[3u * i + 1u],
                             (float)b->pose[3u * i + 2u] };
        app_set_truth(app, t);
    }
    /* the record zeroed first, as the NumPy plant's np.zeros rows are (app_step writes every
     * field; this keeps the padding bytes 0 too): cheaper here, in cache, than a calloc of
     * the whole run's records up front */
    memset(&b->out[i], 0, sizeof(b->out[i]));
    app_step(app, &s, &e, &b->out[i]);
}

uint32_t sim_closed_loop(app_t *app, const sim_plant_t *p, const sim_buffers_t *b)
{
    const uint32_t n = p->n, D = p->decimation;
    uint32_t k = 0, i;
    double cmd[2], walk[3] = { 0.0, 0.0, 0.0 }, gv0;

    if (n == 0u) {
        return 0u;
    }
    /* row 0: Plant.__init__ with the wheels at rest (wheel0_rad_s = (0, 0)) */
    b->pose[0] = p->pose0[0];
    b->pose[1] = p->pose0[1];
    b->pose[2] = p->pose0[2];
    b->wheel_angle[0] = b->wheel_angle[1] = 0.0;
    b->wheel_rad_s[0] = b->wheel_rad_s[1] = 0.0;
    gv0 = p->half_r * (b->wheel_rad_s[0] * p->grip[0] + b->wheel_rad_s[1] * p->grip[1]);
    b->vel_nav[0] = gv0 * cos(b->pose[2]) + p->kick_vel[0];
    b->vel_nav[1] = gv0 * sin(b->pose[2]) + p->kick_vel[1];
    sensor_sample(p, b, walk, 0u, cos(b->pose[2]), sin(b->pose[2]), 0.0, 0.0, 0.0, b->pose[2]);
    core_step(app, p, b, 0u);
    cmd[0] = (double)b->out[0].ctrl.wheel_rad_s[0];
    cmd[1] = (double)b->out[0].ctrl.wheel_rad_s[1];
    while (k < n - 1u) {
        const uint32_t m = (D < n - 1u - k) ? D : n - 1u - k;
        plant_advance(p, b, cmd, k, m);
        for (i = k + 1u; i <= k + m; i++) {
            sensors_from_truth(p, b, walk, i);
            core_step(app, p, b, i);
        }
        k += m;
        cmd[0] = (double)b->out[k].ctrl.wheel_rad_s[0];
        cmd[1] = (double)b->out[k].ctrl.wheel_rad_s[1];
    }
    return n;
}

/* ---- unit normals: numpy.random.Generator(PCG64).standard_normal, the same stream ----
 * PCG64 (XSL-RR 128/64: step, then output of the new state) and NumPy's 256-layer ziggurat
 * (random_standard_normal: fast path, wedge test against exp, tail from two log1p draws),
 * operation for operation; the three tables are NumPy's own, read from its extension by
 * host/sim/noise.py, which checks this stream against NumPy's once per process. */
static inline uint64_t pcg64_next(sim_pcg64_t *g)
{
    uint64_t x;
    unsigned rot;
#if defined(__SIZEOF_INT128__)
    const unsigned __int128 mult =
        ((unsigned __int128)0x2360ED051FC65DA4ULL << 64) | 0x4385DF649FCCF645ULL;
    unsigned __int128 s = ((unsigned __int128)g->state_hi << 64) | g->state_lo;
    s = s * mult + (((unsigned __int128)g->inc_hi << 64) | g->inc_lo);
    g->state_hi = (uint64_t)(s >> 64);
    g->state_lo = (uint64_t)s;
#else   /* the same product modulo 2^128 from 64-bit halves (MSVC) */
    const uint64_t m_hi = 0x2360ED051FC65DA4ULL, m_lo = 0x4385DF649FCCF645ULL;
    const uint64_t a = g->state_lo, a0 = a & 0xffffffffu, a1 = a >> 32;
    const uint64_t b0 = m_lo & 0xffffffffu, b1 = m_lo >> 32;
    const uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
    const uint64_t mid = (p00 >> 32) + (p01 & 0xffffffffu) + (p10 & 0xffffffffu);
    const uint64_t lo = (mid << 32) | (p00 & 0xffffffffu);
    uint64_t hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
    uint64_t new_lo;
    hi += g->state_hi * m_lo + a * m_hi;
    new_lo = lo + g->inc_lo;
    hi += g->inc_hi + (new_lo < lo ? 1u : 0u);
    g->state_hi = hi;
    g->state_lo = new_lo;
#endif
    x = g->state_hi ^ g->state_lo;
    rot = (unsigned)(g->state_hi >> 58);
    return (x >> rot) | (x << ((64u - rot) & 63u));
}

static inline double pcg64_double(sim_pcg64_t *g)
{
    return (double)(pcg64_next(g) >> 11) * (1.0 / 9007199254740992.0);
}

void sim_standard_normal(sim_pcg64_t *g, const sim_ziggurat_t *t, double *out, uint64_t count)
{
    const double zig_r = 3.6541528853610087963519472518;
    const double zig_inv_r = 0.27366123732975827203338247596;
    sim_pcg64_t st = *g;        /* a local copy: kept in registers (out cannot alias it) */
    uint64_t k;
    for (k = 0; k < count; k++) {
        double x;
        for (;;) {
            uint64_t r = pcg64_next(&st);
            const unsigned idx = (unsigned)(r & 0xffu);
            uint64_t rabs, bits;
            r >>= 8;
            rabs = (r >> 1) & 0x000fffffffffffffULL;
            x = (double)rabs * t->wi[idx];
            /* x = -x when the sign bit of r is set, as a flip of the sign bit (what IEEE
             * negation is, -0.0 included) instead of a branch taken half of the time */
            memcpy(&bits, &x, sizeof bits);
            bits ^= (r & 0x1u) << 63;
            memcpy(&x, &bits, sizeof x);
            if (rabs < t->ki[idx]) {
                break;
            }
            if (idx == 0u) {
                double xx, yy;
                for (;;) {
                    xx = -zig_inv_r * log1p(-pcg64_double(&st));
                    yy = -log1p(-pcg64_double(&st));
                    if (yy + yy > xx * xx) {
                        break;
                    }
                }
                x = ((rabs >> 8) & 0x1u) ? -(zig_r + xx) : zig_r + xx;
                break;
            }
            if (((t->fi[idx - 1u] - t->fi[idx]) * pcg64_double(&st) + t->fi[idx]) <
                exp(-0.5 * x * x)) {
                break;
            }
        }
        out[k] = x;
    }
    *g = st;
}

/* ---- one pass over a run's records for host/sim/metrics.compute ---- */
static int finite_f(const float *v, int k)
{
    int j;
    for (j = 0; j < k; j++) {
        if (!isfinite(v[j])) {
            return 0;
        }
    }
    return 1;
}

uint32_t sim_record_scan(const app_output_t *out, uint32_t n, const double *truth,
                         double *yaw_err, int64_t *ctl, double *cols, uint32_t *faults,
                         uint8_t *nonfinite)
{
    uint32_t i, m = 0, f = 0;
    uint8_t bad = 0;
    for (i = 0; i < n; i++) {
        const app_output_t *o = &out[i];
        const double yt = truth[3u * i + 2u];
        f |= o->faults;
        if (!bad && !(finite_f(o->pose_fb, 3) && finite_f(o->pose_ref, 3) &&
                      finite_f(&o->yaw_rad, 1) && finite_f(o->accel_disp_m, 2) &&
                      finite_f(o->ctrl.wheel_rad_s, 2))) {
            bad = 1;
        }
        yaw_err[i] = (double)o->yaw_rad - yt;
        yaw_err[n + i] = (double)o->gyro_yaw_rad - yt;
        yaw_err[2u * n + i] = (double)o->mag_yaw_rad - yt;
        if (o->control_ran != 0u) {
            const double *t = &truth[3u * i];
            ctl[m] = (int64_t)i;
            cols[m] = hypot(t[0] - (double)o->pose_ref[0], t[1] - (double)o->pose_ref[1]);
            cols[n + m] = hypot(t[0] - (double)o->pose_fb[0], t[1] - (double)o->pose_fb[1]);
            cols[2u * n + m] = (double)o->pose_fb[2] - t[2];
            cols[3u * n + m] = (double)o->pose_odo[2] - t[2];
            cols[4u * n + m] = (double)o->state;
            cols[5u * n + m] = (double)o->ctrl.saturated;
            m++;
        }
    }
    *faults = f;
    *nonfinite = bad;
    return m;
}
