/* SPD-DMP's 2x2 rollout compiled: methods.dmp.numerics._rollout2 (one rollout)
 * and _rollout2_batched (a batch), the same operations in the same order, in
 * the Pauli coordinates (c0, cz, cx) of c0 I + cz sz + cx sx.
 *
 * Built by methods.dmp.compiled_rollout with -O2 -ffp-contract=off and without
 * -ffast-math, so that every operation rounds as Python's floats and numpy do;
 * the only function that differs is hypot (libm's here and in numpy, Python's
 * own correctly rounded one in _rollout2).
 *
 * The checked form (one rollout) stops where the Python loop raises
 * (math.sqrt or math.log out of their domain, math.atanh of |x| >= 1,
 * math.exp overflowing, a division by zero) and returns the 1-based index of
 * that step; NaN passes as in Python. The batched form runs IEEE arithmetic
 * throughout, as numpy does under np.errstate(ignore), and leaves NaN or inf
 * for the caller's check. */
#include <math.h>

#define SPD_ROLLOUT2_ABI 2

int spd_rollout2_abi(void) { return SPD_ROLLOUT2_ABI; }

/* One step (numerics._step_pauli): y and z updated in place; 1 where Python raises. */
static inline int step(double *y, double *z, const double *g, const double *f, double sl,
                       double az, double azbz, int checked) {
    const double y0 = y[0], yz = y[1], yx = y[2];
    const double g0 = g[0], gz = g[1], gx = g[2];
    /* whitened log of the goal (spd2.whitened_log_pauli) */
    const double r = hypot(yz, yx);
    double cu = 1.0, su = 0.0;
    if (r > 0.0) {
        cu = yz / r;
        su = yx / r;
    }
    const double det = (y0 + r) * (y0 - r);
    if (checked && det <= 0.0) return 1; /* sqrt of a negative, or 1 / 0 */
    const double sq = sqrt(det);
    const double ug = cu * gz + su * gx;
    const double inv_det = 1.0 / det;
    const double m0 = (y0 * g0 - r * ug) * inv_det;
    const double tm = ((y0 - sq) * ug - r * g0) * inv_det;
    const double mz = gz / sq + tm * cu;
    const double mx = gx / sq + tm * su;
    const double rm = hypot(mz, mx);
    const double lo = m0 - rm, hi = m0 + rm;
    if (checked && (hi <= 0.0 || lo <= 0.0)) return 1;
    const double h = 0.5 * (log(hi) + log(lo));
    double kr;
    if (rm > 0.0) {
        if (checked && m0 == 0.0) return 1;
        const double q = rm / m0;
        if (checked && fabs(q) >= 1.0) return 1;
        kr = atanh(q) / rm;
    } else {
        if (checked && m0 == 0.0) return 1;
        kr = 1.0 / m0;
    }
    /* transformation system */
    const double z0 = z[0] + sl * (azbz * h - az * z[0] + f[0]);
    const double zz = z[1] + sl * (azbz * (kr * mz) - az * z[1] + f[1]);
    const double zx = z[2] + sl * (azbz * (kr * mx) - az * z[2] + f[2]);
    z[0] = z0;
    z[1] = zz;
    z[2] = zx;
    const double w0 = sl * z0, wz = sl * zz, wx = sl * zx;
    /* Y^{1/2} expm(W) Y^{1/2} (spd2.sqrt_congruence_exp_pauli) */
    const double re = hypot(wz, wx);
    const double ah = w0 + re, al = w0 - re;
    const double xh = exp(ah), xl = exp(al);
    if (checked && ((isinf(xh) && isfinite(ah)) || (isinf(xl) && isfinite(al)))) return 1;
    const double e0 = 0.5 * (xh + xl);
    const double ke = re > 0.0 ? 0.5 * (xh - xl) / re : xh;
    const double ez = ke * wz, ex = ke * wx;
    const double ue = cu * ez + su * ex;
    const double tp = r * e0 + (y0 - sq) * ue;
    y[0] = y0 * e0 + r * ue;
    y[1] = sq * ez + tp * cu;
    y[2] = sq * ex + tp * su;
    return 0;
}

/* spd2.pauli of the symmetric 2x2 matrix m (row-major). */
static inline void to_pauli(const double *m, double *c) {
    const double a = m[0], b = m[1], d = m[3];
    c[0] = 0.5 * (a + d);
    c[1] = 0.5 * (a - d);
    c[2] = b;
}

/* spd2.from_pauli of c, then, if root is given, spd2.congruence(root, .): the
 * state mapped back from the base frame (numerics.from_frame). */
static inline void to_matrix(const double *c, const double *root, double *out) {
    const double x11 = c[0] + c[1], x22 = c[0] - c[1], x12 = c[2];
    if (!root) {
        out[0] = x11;
        out[1] = out[2] = x12;
        out[3] = x22;
        return;
    }
    const double p = root[0], q = root[1], r = root[2], s = root[3];
    const double u11 = p * x11 + q * x12, u12 = p * x12 + q * x22;
    const double u21 = r * x11 + s * x12, u22 = r * x12 + s * x22;
    out[0] = u11 * p + u12 * q;
    out[1] = out[2] = u11 * r + u12 * s;
    out[3] = u21 * r + u22 * s;
}

/* One rollout of k steps on 2x2 matrices (row-major). y0: (2, 2) start; goals:
 * step j reads the (2, 2) goal at goals + j * goal_step (4: one per step, 0: one
 * for all); forcing: (k, 3) Pauli coordinates; s: (k,); z: (3,) Pauli
 * coordinates, updated in place; root: (2, 2) or NULL; out: (k + 1, 2, 2), each
 * state mapped back by root when given. Returns 0, or the 1-based index of the
 * step at which the Python loop raises (out is then filled up to it). */
int spd_rollout2(int k, const double *y0, const double *goals, long goal_step,
                 const double *forcing, const double *s, double az, double azbz, double *z,
                 const double *root, double *out) {
    double y[3], g[3];
    to_pauli(y0, y);
    to_matrix(y, root, out);
    for (int j = 0; j < k; j++) {
        to_pauli(goals + j * goal_step, g);
        if (step(y, z, g, forcing + 3 * j, s[j], az, azbz, 1)) return j + 1;
        to_matrix(y, root, out + 4 * (j + 1));
    }
    return 0;
}

/* A batch of b rollouts of k steps. y0, z: (b, 3), z updated in place; the goal
 * of rollout i at step j at goals + j * goal_step + i * goal_rollout, its forcing
 * term at forcing + j * forcing_step + i * forcing_rollout (strides in doubles,
 * 0 for a shared one); s: (k,); out: (b, k + 1, 3). */
void spd_rollout2_batch(int b, int k, const double *y0, const double *goals, long goal_step,
                        long goal_rollout, const double *forcing, long forcing_step,
                        long forcing_rollout, const double *s, double az, double azbz,
                        double *z, double *out) {
    for (int i = 0; i < b; i++) {
        double y[3] = {y0[3 * i], y0[3 * i + 1], y0[3 * i + 2]};
        double *row = out + (long)i * 3 * (k + 1);
        double *zi = z + 3 * i;
        row[0] = y[0];
        row[1] = y[1];
        row[2] = y[2];
        for (int j = 0; j < k; j++) {
            step(y, zi, goals + j * goal_step + i * goal_rollout,
                 forcing + j * forcing_step + i * forcing_rollout, s[j], az, azbz, 0);
            row[3 * j + 3] = y[0];
            row[3 * j + 4] = y[1];
            row[3 * j + 5] = y[2];
        }
    }
}
