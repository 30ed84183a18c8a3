/* Manipulability tracking of the translation ellipsoid, compiled: the control step
 * of spd_envs.robot.manipulability.track (spd_track_step), and whole runs of steps
 * with the arm's kinematics from MuJoCo (spd_track_run).
 *
 * The law of ManipulabilityController._step for the translation ellipsoid and the
 * translation tip task with damped inverses (lambda > 0): the ellipsoid M and the
 * manipulability Jacobian J_m by the product rule summed over the joints, the
 * affine-invariant logarithm from LAPACK's dsygv (SciPy's, the routine
 * scipy.linalg.lapack.dsygv calls), the damped least-squares and null-space solves
 * by MuJoCo's Cholesky routines. A step the general (numpy) step has to take -- a
 * joint about to cross its limit (clamping), a Gram matrix that is not positive
 * definite, a logarithm LAPACK refuses -- is not taken: the call returns its index
 * and Python takes it. The products sum in another order than numpy's, so the two
 * agree to round-off, not to the bit; the numpy step stays the reference the tests
 * compare with. Compile without -ffast-math and with -ffp-contract=off.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define SPD_TRACK_ABI 1
#define SPD_TRACK_MAX_JOINTS 32

enum { MODE_MAIN = 0, MODE_SECONDARY = 1, MODE_POSTURE = 2 };

/* LAPACK's dsygv, as scipy.linalg.cython_lapack exports it */
typedef void (*spd_dsygv)(int* itype, char* jobz, char* uplo, int* n, double* a, int* lda,
                          double* b, int* ldb, double* w, double* work, int* lwork, int* info);

/* Arrays owned by Python; per-step inputs with a stride of 0 are held constant. */
typedef struct {
  const mjModel* m;     /* the arm's model and data, for spd_track_run (else NULL) */
  mjData* d;
  int site;             /* tip site */
  int n;                /* joints: the first n dofs */
  int n_steps;
  int mode;
  int geometric;        /* Log_M(M_d), else M_d - M */
  int task_priority;    /* secondary task: (J_m N)^+, else N J_m^+ */
  double gain;          /* K_m */
  double position_gain; /* K_p */
  double posture_gain;  /* K_q */
  double damping2;      /* lambda^2 of J_m's inverse */
  double position_damping2; /* lambda^2 of the tip Jacobian's inverse */
  double dt;
  const double* ww;     /* diagonal of W W^T, n (NULL: identity) */
  const double* rest;   /* posture, n */
  const double* lower;  /* joint limits, n (NULL: none) */
  const double* upper;
  const double* desired; /* M_d, 3 x 3 per step */
  int desired_stride;
  const double* target;  /* x_d, 3 per step */
  int target_stride;
  const double* velocity; /* xdot_d, 3 per step (NULL: none) */
  int velocity_stride;
  double* qs;           /* n_steps x n: the joints before each step */
  double* xs;           /* n_steps x 3: the tip */
  double* ms;           /* n_steps x 9: M */
  double* jac;          /* 6 x n: the step's geometric Jacobian */
  double* qdot;         /* n: the step's joint velocity */
  double* next;         /* n: q + qdot dt */
  spd_dsygv dsygv;
} spd_track;

int spd_track_abi(void) { return SPD_TRACK_ABI; }

int spd_track_size(void) { return (int)sizeof(spd_track); }

/* res = [u]_x a for the 3 x 3 a (row-major), [u]_x[a, b] = sum_k eps_akb u_k */
static void cross_mat(double res[9], const double u[3], const double a[9]) {
  int c;
  for (c = 0; c < 3; c++) {
    res[c] = u[1] * a[6 + c] - u[2] * a[3 + c];
    res[3 + c] = u[2] * a[c] - u[0] * a[6 + c];
    res[6 + c] = u[0] * a[3 + c] - u[1] * a[c];
  }
}

/* M = (S_1 + S_1^T) / 2 and J_m^T (n x 6, Mandel), with
 * dM/dq_j / 2 = [w_j]_x S_j - [v_j]_x P_j, S_j = sum_{i >= j} w_i^2 v_i v_i^T,
 * P_j = sum_{i < j} w_i^2 w_i v_i^T (v_i, w_i: linear and angular columns). */
static void ellipsoid(const spd_track* c, double m[9], double* jm_t) {
  const int n = c->n;
  const double* jac = c->jac;
  const double sqrt2 = sqrt(2.0);
  double s[SPD_TRACK_MAX_JOINTS][9];
  double p[9], a[9], b[9], h[9], v[3], w[3], scaled[3];
  int i, r, col;
  memset(p, 0, sizeof(p));
  for (i = n - 1; i >= 0; i--) {
    for (r = 0; r < 3; r++) v[r] = jac[r * n + i];
    for (r = 0; r < 3; r++) scaled[r] = c->ww ? v[r] * c->ww[i] : v[r];
    for (r = 0; r < 3; r++)
      for (col = 0; col < 3; col++)
        s[i][3 * r + col] = (i == n - 1 ? 0.0 : s[i + 1][3 * r + col]) + v[r] * scaled[col];
  }
  for (i = 0; i < n; i++) {
    for (r = 0; r < 3; r++) {
      v[r] = jac[r * n + i];
      w[r] = jac[(3 + r) * n + i];
    }
    cross_mat(a, w, s[i]);
    cross_mat(b, v, p);
    for (r = 0; r < 9; r++) h[r] = a[r] - b[r];
    jm_t[6 * i + 0] = 2.0 * h[0];
    jm_t[6 * i + 1] = 2.0 * h[4];
    jm_t[6 * i + 2] = 2.0 * h[8];
    jm_t[6 * i + 3] = sqrt2 * (h[1] + h[3]);
    jm_t[6 * i + 4] = sqrt2 * (h[5] + h[7]);
    jm_t[6 * i + 5] = sqrt2 * (h[2] + h[6]);
    for (r = 0; r < 3; r++) scaled[r] = c->ww ? v[r] * c->ww[i] : v[r];
    for (r = 0; r < 3; r++)
      for (col = 0; col < 3; col++) p[3 * r + col] += w[r] * scaled[col];
  }
  for (r = 0; r < 3; r++)
    for (col = 0; col < 3; col++) m[3 * r + col] = (s[0][3 * r + col] + s[0][3 * col + r]) * 0.5;
}

/* M = J W W^T J^T of the translation rows (the posture mode: no J_m) */
static void ellipsoid_only(const spd_track* c, double m[9]) {
  const int n = c->n;
  const double* jac = c->jac;
  double raw[9];
  int i, r, col;
  if (!c->ww) {
    mju_mulMatMatT(m, jac, jac, 3, n, 3);
    return;
  }
  for (r = 0; r < 3; r++)
    for (col = 0; col < 3; col++) {
      double sum = 0.0;
      for (i = 0; i < n; i++) sum += jac[r * n + i] * c->ww[i] * jac[col * n + i];
      raw[3 * r + col] = sum;
    }
  for (r = 0; r < 3; r++)
    for (col = 0; col < 3; col++) m[3 * r + col] = (raw[3 * r + col] + raw[3 * col + r]) * 0.5;
}

/* diff = Log_M(M_d) = (M V) log(Lambda) (M V)^T with M_d V = M V Lambda (dsygv);
 * 1 where LAPACK refuses or an eigenvalue is not positive (Python raises there). */
static int log_map(const spd_track* c, const double m[9], const double* desired,
                   double diff[9]) {
  double a[9], b[9], lam[3], work[64], mv[9], logw[3];
  int itype = 1, n = 3, lda = 3, lwork = 64, info = 0, r, col, k;
  char jobz = 'V', uplo = 'L';
  for (r = 0; r < 3; r++)
    for (col = 0; col < 3; col++) {
      a[r + 3 * col] = desired[3 * r + col]; /* column-major, as LAPACK reads it */
      b[r + 3 * col] = m[3 * r + col];
    }
  c->dsygv(&itype, &jobz, &uplo, &n, a, &lda, b, &lda, lam, work, &lwork, &info);
  if (info || !(lam[0] > 0)) return 1;
  for (k = 0; k < 3; k++) logw[k] = log(lam[k]);
  for (r = 0; r < 3; r++)
    for (k = 0; k < 3; k++)
      mv[3 * r + k] = m[3 * r] * a[3 * k] + m[3 * r + 1] * a[3 * k + 1] + m[3 * r + 2] * a[3 * k + 2];
  for (r = 0; r < 3; r++)
    for (col = 0; col < 3; col++) {
      double sum = 0.0;
      for (k = 0; k < 3; k++) sum += mv[3 * r + k] * logw[k] * mv[3 * col + k];
      diff[3 * r + col] = sum;
    }
  return 0;
}

/* Cholesky factors below take DBL_MIN as mju_cholFactor's mindiag: at 0 it would accept
 * an exactly zero pivot (LAPACK's dposv, the numpy step's, refuses pivots <= 0). */

/* out (n) = A^T (A A^T + lambda^2 I)^-1 b for A = a_t^T (a_t n x 6); 1 if not definite */
static int dls_t(const spd_track* c, const double* a_t, const double b[6], double* out) {
  double gram[36], x[6];
  int i;
  mju_mulMatTMat(gram, a_t, a_t, c->n, 6, 6);
  for (i = 0; i < 6; i++) gram[7 * i] += c->damping2;
  if (mju_cholFactor(gram, 6, DBL_MIN) < 6) return 1;
  mju_cholSolve(x, gram, b, 6);
  mju_mulMatVec(out, a_t, x, c->n, 6);
  return 0;
}

/* qdot += (I - J^+ J) z with J^+ = J^T (J J^T)^-1, gram the Cholesky factor of J J^T */
static void project_add(const spd_track* c, const double* gram, double* z, double* qdot) {
  double w3[3], x3[3];
  int i;
  mju_mulMatVec(w3, c->jac, z, 3, c->n);
  mju_cholSolve(x3, gram, w3, 3);
  for (i = 0; i < c->n; i++) qdot[i] += z[i];
  mju_mulMatTVec(z, c->jac, x3, 3, c->n);
  for (i = 0; i < c->n; i++) qdot[i] -= z[i];
}

/* The tip task J^+ x_r (damped) and the law below it; 1 where a Gram matrix is singular */
static int secondary(const spd_track* c, int k, const double* jm_t, double em[6],
                     double* qdot) {
  const int n = c->n;
  const double* q = c->qs + (size_t)k * n;
  const double* x = c->xs + (size_t)k * 3;
  const double* target = c->target + (size_t)k * c->target_stride;
  double xr[3], raw[9], chol[9], gram[9], x3[3], x6[6], gram6[36];
  double z[SPD_TRACK_MAX_JOINTS], proj[SPD_TRACK_MAX_JOINTS * SPD_TRACK_MAX_JOINTS];
  double a[6 * SPD_TRACK_MAX_JOINTS], y[3 * SPD_TRACK_MAX_JOINTS], col[3], sol[3];
  int i, j;
  for (i = 0; i < 3; i++) xr[i] = (target[i] - x[i]) * c->position_gain;
  if (c->velocity) {
    const double* v = c->velocity + (size_t)k * c->velocity_stride;
    for (i = 0; i < 3; i++) xr[i] += v[i];
  }
  mju_mulMatMatT(raw, c->jac, c->jac, 3, n, 3);
  memcpy(chol, raw, sizeof(raw));
  memcpy(gram, raw, sizeof(raw));
  for (i = 0; i < 3; i++) chol[4 * i] += c->position_damping2;
  if (mju_cholFactor(chol, 3, DBL_MIN) < 3 || mju_cholFactor(gram, 3, DBL_MIN) < 3) return 1;
  mju_cholSolve(x3, chol, xr, 3);
  mju_mulMatTVec(qdot, c->jac, x3, 3, n); /* J^+ x_r, damped */
  if (c->mode == MODE_POSTURE) {
    for (i = 0; i < n; i++) z[i] = (c->rest[i] - q[i]) * c->posture_gain;
    project_add(c, gram, z, qdot);
    return 0;
  }
  if (!c->task_priority) {
    if (dls_t(c, jm_t, em, z)) return 1;
    project_add(c, gram, z, qdot);
    return 0;
  }
  /* task priority: A = J_m N, N = I - J^T (J J^T)^-1 J formed explicitly */
  for (j = 0; j < n; j++) {
    for (i = 0; i < 3; i++) col[i] = c->jac[i * n + j];
    mju_cholSolve(sol, gram, col, 3);
    for (i = 0; i < 3; i++) y[i * n + j] = sol[i];
  }
  mju_mulMatTMat(proj, c->jac, y, 3, n, n);
  for (i = 0; i < n * n; i++) proj[i] = -proj[i];
  for (i = 0; i < n; i++) proj[i * (n + 1)] += 1.0;
  mju_mulMatTMat(a, jm_t, proj, n, 6, n);
  mju_mulMatTVec(x6, jm_t, qdot, n, 6);
  for (i = 0; i < 6; i++) em[i] -= x6[i];
  mju_mulMatMatT(gram6, a, a, 6, n, 6);
  for (i = 0; i < 6; i++) gram6[7 * i] += c->damping2;
  if (mju_cholFactor(gram6, 6, DBL_MIN) < 6) return 1;
  mju_cholSolve(x6, gram6, em, 6);
  mju_mulMatTVec(z, a, x6, 6, n);
  for (i = 0; i < n; i++) qdot[i] += z[i];
  return 0;
}

/* Step k from qs[k], xs[k] and jac: M into ms[k], qdot and next; 0 done, 1 not taken
 * (M is written either way: the general step starts from it). */
int spd_track_step(const spd_track* c, int k) {
  const int n = c->n;
  const double* q = c->qs + (size_t)k * n;
  double* m = c->ms + (size_t)k * 9;
  double jm_t[6 * SPD_TRACK_MAX_JOINTS], diff[9], em[6];
  int i;
  if (c->mode == MODE_POSTURE) {
    ellipsoid_only(c, m);
  } else {
    const double* desired = c->desired + (size_t)k * c->desired_stride;
    const double g2 = c->gain * sqrt(2.0);
    ellipsoid(c, m, jm_t);
    if (c->geometric) {
      if (log_map(c, m, desired, diff)) return 1;
    } else {
      for (i = 0; i < 9; i++) diff[i] = desired[i] - m[i];
    }
    em[0] = diff[0] * c->gain;
    em[1] = diff[4] * c->gain;
    em[2] = diff[8] * c->gain;
    em[3] = diff[1] * g2;
    em[4] = diff[5] * g2;
    em[5] = diff[2] * g2;
  }
  if (c->mode == MODE_MAIN) {
    if (dls_t(c, jm_t, em, c->qdot)) return 1;
  } else if (secondary(c, k, jm_t, em, c->qdot)) {
    return 1;
  }
  for (i = 0; i < n; i++) {
    const double nxt = q[i] + c->qdot[i] * c->dt;
    if (c->lower && (nxt > c->upper[i] || nxt < c->lower[i])) return 1;
    c->next[i] = nxt;
  }
  return 0;
}

/* Steps start, start + 1, ... with the tip and the Jacobian from MuJoCo (qpos of the
 * first n joints, mj_kinematics, mj_comPos, mj_jacSite, as PandaModel.tip_kinematics),
 * q of step k + 1 into qs; returns the first step not taken, or n_steps. */
int spd_track_run(const spd_track* c, int start, double* jacp, double* jacr) {
  const int n = c->n, nv = c->m->nv;
  int k, i, r;
  for (k = start; k < c->n_steps; k++) {
    const double* q = c->qs + (size_t)k * n;
    memcpy(c->d->qpos, q, sizeof(double) * n);
    mj_kinematics(c->m, c->d);
    mj_comPos(c->m, c->d);
    mj_jacSite(c->m, c->d, jacp, jacr, c->site);
    for (r = 0; r < 3; r++)
      for (i = 0; i < n; i++) {
        c->jac[r * n + i] = jacp[r * nv + i];
        c->jac[(3 + r) * n + i] = jacr[r * nv + i];
      }
    memcpy(c->xs + (size_t)k * 3, c->d->site_xpos + 3 * c->site, sizeof(double) * 3);
    if (spd_track_step(c, k)) return k;
    if (k + 1 < c->n_steps) memcpy(c->qs + (size_t)(k + 1) * n, c->next, sizeof(double) * n);
  }
  return c->n_steps;
}
