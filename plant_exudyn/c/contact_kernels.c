/* Compiled per-step kernels of the plant's contact model (plant_exudyn/contact.py, docs/plant.md "Contact").
 *
 * The same arithmetic as the numpy reference in plant_exudyn/contact.py, for one linearisation bound in a
 * r3pk_contact record (plant_exudyn/kernels.py builds it once per linearisation; every pointer is a numpy
 * buffer that outlives the record):
 *   r3pk_evaluate  the linear law at the state (x, v): gap, normal force, stick-law tangential force,
 *                  tangential velocity and deflection of the candidate sites, and the feet's motion;
 *   r3pk_check     the active-set check after a converged step (separate, touch down, slip, stick);
 *   r3pk_outputs   foot centres and velocities, contact points and site forces for the sensors;
 *   r3pk_moved     the re-linearisation test of a step start;
 *   r3pk_consistent  the set made consistent with the law at a step start;
 *   r3pk_linear    K, D and F of the linear element for the current set (a linearisation's matrices);
 *   r3pk_sensors_fill  the state part of the sensor sample (joints, body, IMU without noise, payload).
 * C99, no allocation, no global state; only these seven symbols are exported.
 */
#include <math.h>
#include <stdint.h>
#include <stddef.h>

#if defined(_WIN32)
#define R3PK_API __declspec(dllexport)
#else
#define R3PK_API __attribute__((visibility("default")))
#endif

typedef struct r3pk_contact {
    int64_t k;            /* candidate sites of this linearisation */
    int64_t nf;           /* feet (the first nf sites and candidates) */
    int64_t n;            /* tree coordinates */
    int64_t n_sites;      /* all sites */
    int64_t max_switches; /* state changes of a site within one step */
    double kn, dn, kt, dt, mu, touch_tol, relin_dx;
    const double *stacked; /* (k + nf, 3, n): site Jacobians, then foot-centre Jacobians */
    const double *xl;      /* (n) linearisation point */
    const double *normal;  /* (k, 3) */
    const double *gap0;    /* (k) */
    const double *delta0;  /* (k, 3) */
    const double *centres; /* (>= nf, 3) site centres at xl, feet first */
    const double *radius;  /* (n_sites) */
    const int64_t *sites;  /* (k) candidate site indices */
    uint8_t *active;       /* (n_sites) numpy bool */
    uint8_t *slip;         /* (n_sites) numpy bool */
    double *slip_dir;      /* (n_sites, 3) */
    int8_t *switched;      /* (n_sites) */
    const double *x;       /* (n) state being evaluated */
    const double *v;       /* (n) */
    double *dx;            /* (n) scratch: x - xl */
    double *motion;        /* ((k + nf) * 3, 2) scratch: displacement and velocity of each row */
    double *gap, *fn;      /* (k) */
    double *ft, *vt, *delta; /* (k, 3) */
    double *feet;          /* (nf, 3, 2) foot-centre displacement and velocity */
    double *out;           /* foot_pos (nf, 3), foot_vel (nf, 3), contact_point (nf, 3), forces (n_sites, 3) */
    int64_t pending;       /* set by r3pk_check: a change was wanted that the step did not solve for */
    /* the sensor sample r3pk_outputs_sample also writes (plant_exudyn/sensor_buffer.py), or NULL: */
    double *sample_feet;   /* foot_pos, foot_vel, contact_point: the first 9 nf values of out */
    double *sample_body;   /* (3) the sum of the forces on the sites after the feet (the body's contact force) */
    uint8_t *in_contact;   /* (nf) numpy bool: the foot's site is active */
    uint8_t *foot_slip;    /* (nf) numpy bool: active and sliding */
} r3pk_contact;

R3PK_API void r3pk_evaluate(r3pk_contact *m)
{
    const int64_t n = m->n, k = m->k, rows = (m->k + m->nf) * 3;
    for (int64_t j = 0; j < n; ++j) m->dx[j] = m->x[j] - m->xl[j];
    for (int64_t r = 0; r < rows; ++r) {
        const double *s = m->stacked + r * n;
        double d = 0.0, w = 0.0;
        for (int64_t j = 0; j < n; ++j) {
            d += s[j] * m->dx[j];
            w += s[j] * m->v[j];
        }
        m->motion[2 * r] = d;
        m->motion[2 * r + 1] = w;
    }
    for (int64_t i = 0; i < k; ++i) {
        const double *b = m->motion + 6 * i, *nn = m->normal + 3 * i;
        const double dn = b[0] * nn[0] + b[2] * nn[1] + b[4] * nn[2];
        const double vn = b[1] * nn[0] + b[3] * nn[1] + b[5] * nn[2];
        m->gap[i] = m->gap0[i] + dn;
        m->fn[i] = -m->kn * m->gap[i] - m->dn * vn;
        for (int a = 0; a < 3; ++a) {
            const double vt = b[2 * a + 1] - nn[a] * vn;
            const double dl = m->delta0[3 * i + a] + (b[2 * a] - nn[a] * dn);
            m->vt[3 * i + a] = vt;
            m->delta[3 * i + a] = dl;
            m->ft[3 * i + a] = -m->kt * dl - m->dt * vt;
        }
    }
    for (int64_t r = 0; r < 6 * m->nf; ++r) m->feet[r] = m->motion[6 * k + r];
}

static double norm3(const double *f) { return sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]); }

/* 1 if the state (x, v) of n coordinates is finite, judged as math.isfinite(x.sum()) and
 * math.isfinite(v.sum()) judge it: a NaN or inf anywhere makes a sum non-finite */
static int finite_state(const double *x, const double *v, int64_t n)
{
    double sx = 0.0, sv = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        sx += x[i];
        sv += v[i];
    }
    return isfinite(sx) && isfinite(sv);
}

R3PK_API int64_t r3pk_check(r3pk_contact *m)
{
    if (!finite_state(m->x, m->v, m->n)) return -1; /* nothing changed for a state that is not finite */
    const int64_t k = m->k;
    const double mu = m->mu, tol = m->touch_tol;
    int all_ok = 1;
    for (int64_t i = 0; i < k && all_ok; ++i) {
        const int64_t s = m->sites[i];
        if (!m->active[s] || m->slip[s] || !(norm3(m->ft + 3 * i) <= mu * m->fn[i])) all_ok = 0;
    }
    if (all_ok) { /* all sticking and pressing: nothing to do */
        m->pending = 0;
        return 0;
    }
    int64_t changes = 0, blocked = 0;
    for (int64_t i = 0; i < k; ++i) {
        const int64_t s = m->sites[i];
        const int act = m->active[s], sl = m->slip[s], free_ = m->switched[s] < m->max_switches;
        const double fn = m->fn[i], gap = m->gap[i], *ft = m->ft + 3 * i, *vt = m->vt + 3 * i;
        double *dir = m->slip_dir + 3 * s;
        const double mag = norm3(ft);
        const int separate = free_ && act && fn < 0.0;
        const int touch = free_ && !act && gap < -tol && fn > 0.0;
        const int to_slip = free_ && act && !sl && !separate && mag > mu * fn * (1.0 + 1e-9) + 1e-12;
        const int to_stick = free_ && act && sl && !separate && (vt[0] * dir[0] + vt[1] * dir[1] + vt[2] * dir[2]) < 0.0;
        if (!free_ && ((act && fn < 0.0) || (!act && gap < -tol && fn > 0.0))) blocked = 1;
        if (!(separate || touch || to_slip || to_stick)) continue;
        ++changes;
        if (separate) m->active[s] = 0;
        if (touch) m->active[s] = 1;
        if (separate || touch || to_stick) m->slip[s] = 0;
        if (to_slip) {
            m->slip[s] = 1;
            for (int a = 0; a < 3; ++a) dir[a] = -ft[a] / mag;
        }
        m->switched[s] = (int8_t)(m->switched[s] + 1);
    }
    m->pending = (changes > 0 || blocked) ? 1 : 0;
    return changes;
}

R3PK_API void r3pk_outputs(r3pk_contact *m)
{
    const int64_t nf = m->nf, k = m->k;
    double *pos = m->out, *vel = m->out + 3 * nf, *point = m->out + 6 * nf, *forces = m->out + 9 * nf;
    for (int64_t l = 0; l < nf; ++l) {
        for (int a = 0; a < 3; ++a) {
            pos[3 * l + a] = m->centres[3 * l + a] + m->feet[6 * l + 2 * a];
            vel[3 * l + a] = m->feet[6 * l + 2 * a + 1];
        }
    }
    for (int64_t r = 0; r < 3 * m->n_sites; ++r) forces[r] = 0.0;
    for (int64_t i = 0; i < k; ++i) {
        const int64_t s = m->sites[i];
        const double on = m->active[s] ? 1.0 : 0.0, fn = m->fn[i], *nn = m->normal + 3 * i;
        const int sliding = m->slip[s] && m->active[s];
        for (int a = 0; a < 3; ++a) {
            const double f = sliding ? fn * (nn[a] - m->mu * m->slip_dir[3 * s + a]) : fn * nn[a] + m->ft[3 * i + a];
            forces[3 * s + a] = f * on;
        }
    }
    for (int64_t l = 0; l < nf; ++l) { /* the feet are the first nf candidates */
        const double depth = m->gap[l] + m->radius[l];
        for (int a = 0; a < 3; ++a) point[3 * l + a] = pos[3 * l + a] - depth * m->normal[3 * l + a];
    }
}

/* r3pk_outputs, then the contact part of the bound sensor sample (write_sample; nothing without one) */
R3PK_API void r3pk_outputs_sample(r3pk_contact *m)
{
    r3pk_outputs(m);
    const int64_t nf = m->nf;
    const double *forces = m->out + 9 * nf;
    if (m->sample_feet != NULL) {
        for (int64_t r = 0; r < 12 * nf; ++r) m->sample_feet[r] = m->out[r];
        /* summed site by site, as numpy's reshape(-1, 3).sum(axis=0) adds the rows */
        double b[3] = {0.0, 0.0, 0.0};
        for (int64_t s = nf; s < m->n_sites; ++s)
            for (int a = 0; a < 3; ++a) b[a] += forces[3 * s + a];
        for (int a = 0; a < 3; ++a) m->sample_body[a] = b[a];
        for (int64_t l = 0; l < nf; ++l) {
            m->in_contact[l] = m->active[l] ? 1 : 0;
            m->foot_slip[l] = (m->active[l] && m->slip[l]) ? 1 : 0;
        }
    }
}

R3PK_API int64_t r3pk_moved(const r3pk_contact *m)
{
    for (int64_t j = 0; j < m->n; ++j)
        if (fabs(m->x[j] - m->xl[j]) > m->relin_dx) return 1;
    for (int64_t s = 0; s < m->n_sites; ++s)
        if (m->slip[s] && m->active[s]) return 1;
    return 0;
}

/* After r3pk_evaluate at the step start: no pulling normal force, no free site inside the terrain (and
 * pressing), no sticking force outside the cone. Returns 1 if the set changed. */
R3PK_API int64_t r3pk_consistent(r3pk_contact *m)
{
    int64_t changed = 0;
    for (int64_t i = 0; i < m->k; ++i) {
        const int64_t s = m->sites[i];
        const int act = m->active[s];
        const double fn = m->fn[i], *ft = m->ft + 3 * i, mag = norm3(ft);
        const int off = act && fn < 0.0;
        const int on = !act && m->gap[i] < -m->touch_tol && fn > 0.0;
        const int slide = act && !off && !m->slip[s] && mag > m->mu * fn;
        if (off) m->active[s] = 0;
        if (on) m->active[s] = 1;
        if (off || on) m->slip[s] = 0;
        if (slide) {
            m->slip[s] = 1;
            for (int a = 0; a < 3; ++a) m->slip_dir[3 * s + a] = -ft[a] / mag;
        }
        if (off || on || slide) changed = 1;
    }
    m->pending = 0;
    return changed;
}

/* K, D (n x n, row-major) and F (n) of the linear element M xdd + D xd + K x = F for the sites in contact:
 * per site with force direction e = n (sticking) or n - mu s (slipping) per unit normal force,
 * kc = k e n^T + k_t P (P = I - n n^T, sticking only), dc likewise with d, d_t,
 * f0 = -k g_L e - k_t delta_L (sticking), K += J^T kc J, D += J^T dc J, F += J^T (f0 + kc J x_L). */
R3PK_API void r3pk_linear(const r3pk_contact *m, double *K, double *D, double *F, double *scratch)
{
    const int64_t n = m->n;
    double *kj = scratch, *dj = scratch + 3 * n; /* (3, n) each */
    for (int64_t r = 0; r < n * n; ++r) K[r] = D[r] = 0.0;
    for (int64_t r = 0; r < n; ++r) F[r] = 0.0;
    for (int64_t i = 0; i < m->k; ++i) {
        const int64_t s = m->sites[i];
        if (!m->active[s]) continue;
        const double *J = m->stacked + 3 * n * i, *nn = m->normal + 3 * i;
        const int sl = m->slip[s];
        double e[3], kc[3][3], dc[3][3], g[3];
        for (int a = 0; a < 3; ++a) e[a] = sl ? nn[a] - m->mu * m->slip_dir[3 * s + a] : nn[a];
        for (int a = 0; a < 3; ++a) {
            for (int b = 0; b < 3; ++b) {
                const double en = e[a] * nn[b], p = sl ? 0.0 : (a == b ? 1.0 : 0.0) - nn[a] * nn[b];
                kc[a][b] = m->kn * en + m->kt * p;
                dc[a][b] = m->dn * en + m->dt * p;
            }
            g[a] = -m->kn * m->gap0[i] * e[a] - (sl ? 0.0 : m->kt * m->delta0[3 * i + a]);
        }
        for (int a = 0; a < 3; ++a) {
            for (int64_t c = 0; c < n; ++c) {
                kj[a * n + c] = kc[a][0] * J[c] + kc[a][1] * J[n + c] + kc[a][2] * J[2 * n + c];
                dj[a * n + c] = dc[a][0] * J[c] + dc[a][1] * J[n + c] + dc[a][2] * J[2 * n + c];
            }
            double acc = 0.0;
            for (int64_t c = 0; c < n; ++c) acc += kj[a * n + c] * m->xl[c];
            g[a] += acc;
        }
        for (int64_t r = 0; r < n; ++r) {
            const double j0 = J[r], j1 = J[n + r], j2 = J[2 * n + r];
            if (j0 == 0.0 && j1 == 0.0 && j2 == 0.0) continue; /* a coordinate this site does not depend on */
            double *kr = K + r * n, *dr = D + r * n;
            for (int64_t c = 0; c < n; ++c) {
                kr[c] += j0 * kj[c] + j1 * kj[n + c] + j2 * kj[2 * n + c];
                dr[c] += j0 * dj[c] + j1 * dj[n + c] + j2 * dj[2 * n + c];
            }
            F[r] += j0 * g[0] + j1 * g[1] + j2 * g[2];
        }
    }
}

/* ------------------------------------------------------------------ the sensor sample's state part */
typedef struct r3pk_sensors {
    int64_t n_tree;      /* tree coordinates: x y z yaw pitch roll, then the joints */
    int64_t nj;          /* joints */
    int64_t has_payload; /* the payload's coordinates follow the tree's */
    const double *x, *v; /* system coordinates and velocities */
    double *values;      /* the sample's float buffer (plant_exudyn/sensor_buffer.py) */
    int64_t o_q, o_qd, o_pos, o_rpy, o_vel, o_omega, o_imu_rpy, o_imu_omega, o_pay_pos, o_pay_vel;
    const double *bias_rpy, *bias_omega; /* (3) each */
} r3pk_sensors;

/* q, qd, body pose and velocity, the world angular velocity omega = E(rpy) rpy' (plant_exudyn/tree.py
 * body_omega), the IMU without its noise: rpy + bias, R^T omega + bias with R = Rz(yaw) Ry(pitch) Rx(roll)
 * (the description's rotation), and the payload's position and velocity (NaN without a payload). */
R3PK_API void r3pk_sensors_fill(const r3pk_sensors *m)
{
    const double *x = m->x, *v = m->v;
    double *o = m->values;
    const int64_t n0 = m->n_tree - m->nj;
    for (int64_t j = 0; j < m->nj; ++j) {
        o[m->o_q + j] = x[n0 + j];
        o[m->o_qd + j] = v[n0 + j];
    }
    const double rpy[3] = {x[5], x[4], x[3]}, rd = v[5], pd = v[4], yd = v[3];
    for (int a = 0; a < 3; ++a) {
        o[m->o_pos + a] = x[a];
        o[m->o_rpy + a] = rpy[a];
        o[m->o_vel + a] = v[a];
    }
    const double cr = cos(rpy[0]), sr = sin(rpy[0]), cp = cos(rpy[1]), sp = sin(rpy[1]);
    const double cy = cos(rpy[2]), sy = sin(rpy[2]);
    const double w[3] = {cy * cp * rd + -sy * pd + 0.0 * yd, sy * cp * rd + cy * pd + 0.0 * yd,
                         -sp * rd + 0.0 * pd + 1.0 * yd};
    const double r[3][3] = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
                            {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
                            {-sp, cp * sr, cp * cr}};
    for (int a = 0; a < 3; ++a) {
        o[m->o_omega + a] = w[a];
        o[m->o_imu_rpy + a] = rpy[a] + m->bias_rpy[a];
        o[m->o_imu_omega + a] = (r[0][a] * w[0] + r[1][a] * w[1] + r[2][a] * w[2]) + m->bias_omega[a];
        o[m->o_pay_pos + a] = m->has_payload ? x[m->n_tree + a] : NAN;
        o[m->o_pay_vel + a] = m->has_payload ? v[m->n_tree + a] : NAN;
    }
}

/* The checks at the start of every solver step (plant_exudyn/plant.py, the pre-step function): the state
 * finite (finite_state) and any joint beyond its limits. */
typedef struct r3pk_step {
    int64_t n_system;      /* coordinates of x and v */
    int64_t n0, nj;        /* the joints: x[n0 .. n0 + nj) */
    const double *x, *v;   /* (n_system) the step's start state */
    const double *lower, *upper; /* (nj) joint limits */
} r3pk_step;

/* 1: x or v not finite (nothing else looked at); else 2 if a joint is beyond a limit, else 0 */
R3PK_API int64_t r3pk_step_flags(const r3pk_step *s)
{
    if (!finite_state(s->x, s->v, s->n_system)) return 1;
    for (int64_t j = 0; j < s->nj; ++j) {
        const double q = s->x[s->n0 + j];
        if (q > s->upper[j] || q < s->lower[j]) return 2;
    }
    return 0;
}
