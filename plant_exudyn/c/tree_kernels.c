/* Compiled kinematics of the plant's tree (plant_exudyn/kinematics.py, the numpy reference): the frames of
 * every leg link and joint at tree coordinates x, and the point Jacobians of sites on the links.
 *
 * The tree: six virtual base joints (x, y, z prismatic; yaw, pitch, roll revolute) give the body frame
 * R_NB = Rz(yaw) Ry(pitch) Rx(roll) at (x, y, z); each leg is a serial chain of revolute joints about their
 * link's z axis, G_d = G_(d-1) H_d with H_d = [[T_d Rz(q_d), o_d], [0, 1]]. Legs are padded to the longest
 * chain with identity joints (index n). C99, no allocation, no global state.
 */
#include <stdint.h>
#include <math.h>

#if defined(_WIN32)
#define R3PK_API __declspec(dllexport)
#else
#define R3PK_API __attribute__((visibility("default")))
#endif

typedef struct r3pk_tree {
    int64_t n;          /* tree coordinates */
    int64_t legs;       /* L */
    int64_t depth;      /* D */
    const int64_t *index; /* (L, D) tree index of each (leg, depth); n = padding */
    const double *t;    /* (L, D, 3, 3) constant joint transformations T_d */
    const double *off;  /* (L, D, 3) joint offsets o_d */
    double *orig;       /* (n, 3) scratch: the joint origins O_i */
} r3pk_tree;

/* rot (L, D, 3, 3), org (L, D, 3): link frames; w, wxo (n, 3): world joint axes and w x O (O the joint
 * origin); body_rot (3, 3). */
R3PK_API void r3pk_frames(const r3pk_tree *tr, const double *x, double *rot, double *org, double *w, double *wxo,
                          double *body_rot)
{
    const int64_t n = tr->n, L = tr->legs, D = tr->depth;
    const double roll = x[5], pitch = x[4], yaw = x[3];
    const double cr = cos(roll), sr = sin(roll), cp = cos(pitch), sp = sin(pitch), cy = cos(yaw), sy = sin(yaw);
    const double rb[9] = {cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                          sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                          -sp, cp * sr, cp * cr};
    for (int a = 0; a < 9; ++a) body_rot[a] = rb[a];
    for (int64_t i = 0; i < 3 * n; ++i) w[i] = 0.0;
    double *orig = tr->orig;
    for (int64_t i = 0; i < 6; ++i)
        for (int a = 0; a < 3; ++a) orig[3 * i + a] = x[a];
    /* base axes (tree order yaw, pitch, roll): e_z, Rz e_y, Rz Ry e_x */
    w[3 * 3 + 2] = 1.0;
    w[3 * 4 + 0] = -sy;
    w[3 * 4 + 1] = cy;
    w[3 * 5 + 0] = cy * cp;
    w[3 * 5 + 1] = sy * cp;
    w[3 * 5 + 2] = -sp;
    for (int64_t l = 0; l < L; ++l) {
        double pr[9], po[3];
        for (int a = 0; a < 9; ++a) pr[a] = rb[a];
        for (int a = 0; a < 3; ++a) po[a] = x[a];
        for (int64_t d = 0; d < D; ++d) {
            const int64_t e = l * D + d, idx = tr->index[e];
            const double q = idx < n ? x[idx] : 0.0, c = cos(q), s = sin(q);
            const double *t = tr->t + 9 * e, *of = tr->off + 3 * e;
            double h[9]; /* T Rz(q): columns T e_x c + T e_y s, T e_y c - T e_x s, T e_z */
            for (int a = 0; a < 3; ++a) {
                h[3 * a + 0] = t[3 * a + 0] * c + t[3 * a + 1] * s;
                h[3 * a + 1] = t[3 * a + 1] * c - t[3 * a + 0] * s;
                h[3 * a + 2] = t[3 * a + 2];
            }
            double nr[9], no[3];
            for (int a = 0; a < 3; ++a) {
                for (int b = 0; b < 3; ++b)
                    nr[3 * a + b] = pr[3 * a + 0] * h[b] + pr[3 * a + 1] * h[3 + b] + pr[3 * a + 2] * h[6 + b];
                no[a] = pr[3 * a + 0] * of[0] + pr[3 * a + 1] * of[1] + pr[3 * a + 2] * of[2] + po[a];
            }
            for (int a = 0; a < 9; ++a) rot[9 * e + a] = pr[a] = nr[a];
            for (int a = 0; a < 3; ++a) org[3 * e + a] = po[a] = no[a];
            if (idx < n) {
                for (int a = 0; a < 3; ++a) {
                    w[3 * idx + a] = nr[3 * a + 2]; /* the link's z axis */
                    orig[3 * idx + a] = no[a];
                }
            }
        }
    }
    double tmp[3];
    for (int64_t i = 0; i < n; ++i) {
        const double *wi = w + 3 * i, *oi = orig + 3 * i;
        tmp[0] = wi[1] * oi[2] - wi[2] * oi[1];
        tmp[1] = wi[2] * oi[0] - wi[0] * oi[2];
        tmp[2] = wi[0] * oi[1] - wi[1] * oi[0];
        for (int a = 0; a < 3; ++a) wxo[3 * i + a] = tmp[a];
    }
}

/* J_v, J_w (k, 3, n) of k points at world positions pos (k, 3), each fixed on a link moved by the joints
 * support (k, n; 1 or 0): J_v[:, i] = w_i x (s - O_i) = w_i x s - w_i x O_i on revolute joints, e_i on the
 * prismatic ones (0, 1, 2); J_w[:, i] = w_i. */
R3PK_API void r3pk_jacobians(const r3pk_tree *tr, const double *w, const double *wxo, int64_t k, const double *pos,
                             const double *support, double *jv, double *jw)
{
    const int64_t n = tr->n;
    for (int64_t p = 0; p < k; ++p) {
        const double *s = pos + 3 * p, *m = support + n * p;
        double *v = jv + 3 * n * p, *u = jw + 3 * n * p;
        for (int64_t i = 0; i < n; ++i) {
            const double *wi = w + 3 * i, *c = wxo + 3 * i, mi = m[i];
            v[i] = (-(-s[2] * wi[1] + s[1] * wi[2]) - c[0]) * mi;
            v[n + i] = (-(s[2] * wi[0] - s[0] * wi[2]) - c[1]) * mi;
            v[2 * n + i] = (-(-s[1] * wi[0] + s[0] * wi[1]) - c[2]) * mi;
            u[i] = wi[0] * mi;
            u[n + i] = wi[1] * mi;
            u[2 * n + i] = wi[2] * mi;
        }
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) v[a * n + b] = a == b ? 1.0 : 0.0;
    }
}
