/* The Panda environments' control loop, compiled: the 1 kHz control steps of one
 * policy step in one call from Python (spd_policy_step).
 *
 * It does the arithmetic of the Python loop (PandaTaskEnv._control_loop,
 * CartesianImpedance.torque and ._update_model, PandaTaskEnv._filter_wrench) with
 * the same MuJoCo routines and the same LAPACK routine (dsyevd, from SciPy's
 * LAPACK, the one scipy.linalg.lapack.dsyevd calls) in the same order, so both
 * give the same trajectory; the Python loop stays the reference the tests compare
 * with. Built by spd_envs/robot/compiled_loop.py against the mujoco wheel's
 * headers and library. Compile without -ffast-math and with -ffp-contract=off:
 * fused multiply-adds would round differently from numpy.
 */
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define SPD_LOOP_ABI 4
#define SPD_SENSOR_DIM 9

/* Pointers to arrays owned by Python (numpy arrays that never move, or are
 * re-pointed by Python when they are replaced), and the sizes. */
/* LAPACK's dsyevd, as scipy.linalg.cython_lapack exports it */
typedef void (*spd_dsyevd)(char* jobz, char* uplo, int* n, double* a, int* lda, double* w,
                           double* work, int* lwork, int* iwork, int* liwork, int* info);

typedef struct {
  const mjModel* m;
  mjData* d;
  int nv;            /* model's degrees of freedom */
  int narm;          /* the arm's joints (the first narm dofs and actuators) */
  int nz;            /* length of the controller's state z */
  int site;          /* tip site */
  int body;          /* the tip site's body */
  int sensor_adr;    /* first value of the tool's contact sensors in sensordata */
  int sensor_width;  /* SPD_SENSOR_DIM per tool geom */
  int filter_n;      /* control steps in the force filter's window */
  double dt;
  /* controller */
  double* gains;         /* W^T, nz x nv */
  double* state;         /* z, nz */
  const double* q_des;   /* desired quaternion of the tip body, 4 */
  const double* q_null;  /* posture, narm */
  double* tau;           /* W^T z, nv (scratch) */
  double* jac;           /* J of the last model update, 6 x nv */
  double* damping;       /* D of the last model update, 6 x 6 */
  const double* torque_limit; /* narm */
  /* the episode's reference, n_control x 3 */
  const double* ref_x;
  const double* ref_v;
  /* logs of the policy step (row i: its control step i) */
  double* states;        /* control_steps x nz */
  double* torques;       /* control_steps x narm */
  double* sensor_log;    /* control_steps x sensor_width */
  double* filtered;      /* control_steps x 6: the filtered wrench */
  /* the force filter, over the episode */
  double* raw;           /* (filter_n + n_control) x 6, filter_n zero rows first */
  double* buffer_sum;    /* 6: the sum of the last filter_n raw wrenches */
  const double* inverse_counts; /* n_control: 1 / min(k + 1, filter_n) */
  /* the controller's model update (CartesianImpedance._update_model) */
  double* jminv;         /* J M^-1, 6 x nv */
  double* inverse_inertia; /* J M^-1 J^T, 6 x 6 */
  double* ct_a;          /* C^T J M^-1 J^T, 6 x 6 */
  double* t;             /* C^T J M^-1 J^T C, 6 x 6 */
  const double* c;       /* K_6 = C C^T, 6 x 6 */
  const double* ct;      /* C^T */
  const double* k6;      /* K_6 */
  double* pt;            /* P^T = U^T C^T */
  double* kappa;         /* 6 */
  double* modal;         /* 6 */
  double* inertia;       /* Lambda, 6 x 6 */
  double* damping_jac;   /* D J, 6 x nv */
  double* inertia_jac;   /* Lambda J, 6 x nv */
  double* projected;     /* X^T, narm x nv */
  double* jminv_arm;     /* J M^-1 on the arm's columns, 6 x narm (when nv > narm) */
  const double* joint_terms; /* the state-independent part of W^T, nz x nv */
  double damping_ratio;
  double nullspace_stiffness;
  double nullspace_damping;
  int posture;
  spd_dsyevd dsyevd;
} spd_loop;

int spd_loop_abi(void) { return SPD_LOOP_ABI; }

int spd_loop_size(void) { return (int)sizeof(spd_loop); }

/* z = [x_d - x; e_o; xdot_d; qdot; q - q_n], tau = W^T z + bias into ctrl. */
static void control(const spd_loop* c, int k) {
  mjData* d = c->d;
  double* z = c->state;
  const double* x = d->site_xpos + 3 * c->site;
  const double* xd = c->ref_x + 3 * k;
  const double* vd = c->ref_v + 3 * k;
  double e_local[3];
  int j;
  for (j = 0; j < 3; j++) z[j] = xd[j] - x[j];
  /* e_o = R_b (R_b^T R_d R_s^T as a rotation vector), MuJoCo's quaternion difference */
  mju_subQuat(e_local, c->q_des, d->xquat + 4 * c->body);
  mju_mulMatVec3(z + 3, d->xmat + 9 * c->body, e_local);
  for (j = 0; j < 3; j++) z[6 + j] = vd[j];
  memcpy(z + 9, d->qvel, sizeof(double) * c->nv);
  for (j = 0; j < c->narm; j++) z[9 + c->nv + j] = d->qpos[j] - c->q_null[j];
  mju_mulMatTVec(c->tau, c->gains, z, c->nz, c->nv);
  for (j = 0; j < c->narm; j++) d->ctrl[j] = c->tau[j] + d->qfrc_bias[j];
}

/* The contact wrench on the tool about the tip (minus what the sensors report on
 * the world), pushed through the running sum of the filter. */
static void filter(const spd_loop* c, int i, int k) {
  const double* s = c->sensor_log + (size_t)i * c->sensor_width;
  const double* z = c->states + (size_t)i * c->nz;
  const double* xd = c->ref_x + 3 * k;
  double* w = c->raw + (size_t)(c->filter_n + k) * 6;
  const double* old = c->raw + (size_t)k * 6;
  double* sum = c->buffer_sum;
  double* out = c->filtered + (size_t)i * 6;
  double tip[3], r[3];
  int g, j;
  /* x as the controller read it: x_d + (-(x_d - x)), as the Python loop computes it */
  for (j = 0; j < 3; j++) tip[j] = xd[j] + (-z[j]);
  for (j = 0; j < 6; j++) w[j] = 0.0;
  for (g = 0; g < c->sensor_width; g += SPD_SENSOR_DIM) {
    const double* f = s + g;
    for (j = 0; j < 3; j++) {
      w[j] -= f[j];
      w[3 + j] -= f[3 + j];
      r[j] = f[6 + j] - tip[j];
    }
    w[3] -= r[1] * f[2] - r[2] * f[1];
    w[4] -= r[2] * f[0] - r[0] * f[2];
    w[5] -= r[0] * f[1] - r[1] * f[0];
  }
  for (j = 0; j < 6; j++) {
    sum[j] = (sum[j] + w[j]) + (-old[j]);
    out[j] = sum[j] * c->inverse_counts[k];
  }
}

/* v^T D v with v = [xdot_d; 0] - J qdot, from the state z of a control step. */
static double damper_power(const spd_loop* c, const double* z) {
  double v[6], p = 0.0;
  int r, j;
  for (r = 0; r < 6; r++) {
    double acc = 0.0;
    for (j = 0; j < c->nv; j++) acc += c->jac[r * c->nv + j] * z[9 + j];
    v[r] = -acc;
  }
  for (r = 0; r < 3; r++) v[r] += z[6 + r];
  for (r = 0; r < 6; r++) {
    double row = 0.0;
    for (j = 0; j < 6; j++) row += v[j] * c->damping[j * 6 + r];
    p += row * v[r];
  }
  return p;
}

/* Control steps first .. last - 1 of the policy step starting at control step k0;
 * mj_step1 of step `first` already done by the caller (which updated the
 * controller's model at that state). Returns the number of steps done in all
 * (first + those done here): fewer than last when MuJoCo reset a bad state
 * (time went back) at an mj_step1. Adds the steps' damper power to *power and
 * the steps with a torque beyond its limit to *saturated. */
static int loop_block(const spd_loop* c, int k0, int first, int last, double* power,
                      int* saturated) {
  const mjModel* m = c->m;
  mjData* d = c->d;
  int i, j;
  for (i = first; i < last; i++) {
    int k = k0 + i;
    if (i > first) {
      mj_step1(m, d);
      if (d->time < (k - 0.5) * c->dt) return i;
    }
    control(c, k);
    memcpy(c->states + (size_t)i * c->nz, c->state, sizeof(double) * c->nz);
    memcpy(c->torques + (size_t)i * c->narm, d->ctrl, sizeof(double) * c->narm);
    for (j = 0; j < c->narm; j++) {
      if (fabs(d->ctrl[j]) > c->torque_limit[j]) {
        (*saturated)++;
        break;
      }
    }
    mj_step2(m, d);
    memcpy(c->sensor_log + (size_t)i * c->sensor_width, d->sensordata + c->sensor_adr,
           sizeof(double) * c->sensor_width);
    filter(c, i, k);
    *power += damper_power(c, c->states + (size_t)i * c->nz);
  }
  return last;
}

/* The products of the model update before its eigendecomposition (done by the
 * caller): J, J M^-1, C^T (J M^-1 J^T) C into t. */
static void model_products(const spd_loop* c) {
  const mjModel* m = c->m;
  mjData* d = c->d;
  double* jac = c->jac;
  int nv = c->nv;
  mj_jacSite(m, d, jac, jac + 3 * nv, c->site);
  mj_solveM(m, d, c->jminv, jac, 6);
  mju_mulMatMatT(c->inverse_inertia, jac, c->jminv, 6, nv, 6);
  mju_mulMatTMat(c->ct_a, c->c, c->inverse_inertia, 6, 6, 6);
  mju_mulMatMat(c->t, c->ct_a, c->c, 6, 6, 6);
}

/* The rest of the model update from the eigenvalues t and ut = U^T (row-major):
 * Lambda, D and the gains W^T. */
static void model_gains(const spd_loop* c, const double* t, const double* ut) {
  const double* jac = c->jac;
  double* gains = c->gains;
  double* damping = c->damping;
  int nv = c->nv, narm = c->narm, iv = 9, i, j;
  mju_mulMatMat(c->pt, ut, c->ct, 6, 6, 6);
  for (i = 0; i < 6; i++) {
    c->kappa[i] = 1.0 / t[i];
    c->modal[i] = sqrt(c->kappa[i]) * (2.0 * c->damping_ratio);
  }
  mju_sqrMatTD(c->inertia, c->pt, c->kappa, 6, 6);
  mju_sqrMatTD(damping, c->pt, c->modal, 6, 6);
  /* W^T, row blocks: K_6 J | (D J)_xyz | -J^T D J + d_n X^T | k_n X^T */
  mju_mulMatMat(gains, c->k6, jac, 6, 6, nv);
  mju_mulMatMat(c->damping_jac, damping, jac, 6, 6, nv);
  memcpy(gains + 6 * nv, c->damping_jac, sizeof(double) * 3 * nv);
  mju_mulMatTMat(gains + iv * nv, jac, c->damping_jac, 6, nv, nv);
  mju_scl(gains + iv * nv, gains + iv * nv, -1.0, nv * nv);
  if (c->posture) {
    const double* arm = c->jminv;
    mju_mulMatMat(c->inertia_jac, c->inertia, jac, 6, 6, nv);
    if (nv != narm) {
      for (i = 0; i < 6; i++)
        for (j = 0; j < narm; j++) c->jminv_arm[i * narm + j] = c->jminv[i * nv + j];
      arm = c->jminv_arm;
    }
    mju_mulMatTMat(c->projected, arm, c->inertia_jac, 6, narm, nv);
    mju_addToScl(gains + iv * nv, c->projected, c->nullspace_damping, narm * nv);
    mju_scl(gains + (iv + nv) * nv, c->projected, c->nullspace_stiffness, narm * nv);
  }
  for (i = 0; i < c->nz * nv; i++) gains[i] += c->joint_terms[i];
}

/* The model update: 0, or 1 when C^T J M^-1 J^T C is not positive definite (the
 * Python loop's LinAlgError: a singular Cartesian inertia). */
static int model_update(const spd_loop* c) {
  /* dsyevd's work sizes as scipy.linalg.lapack.dsyevd chooses them for n = 6 */
  double a[36], w[6], work[1 + 6 * 6 + 2 * 6 * 6];
  int iwork[3 + 5 * 6];
  int n = 6, lwork = 1 + 6 * 6 + 2 * 6 * 6, liwork = 3 + 5 * 6, info = 0, i, j;
  char jobz = 'V', uplo = 'L';
  model_products(c);
  for (i = 0; i < 6; i++)
    for (j = 0; j < 6; j++) a[i + 6 * j] = c->t[6 * i + j]; /* column-major, as f2py copies it */
  c->dsyevd(&jobz, &uplo, &n, a, &n, w, work, &lwork, iwork, &liwork, &info);
  if (info != 0 || !(w[0] > 0.0)) return 1;
  model_gains(c, w, a); /* U column-major: U^T row-major */
  return 0;
}

static const int BAD_WARNINGS[3] = {mjWARN_BADQACC, mjWARN_BADQVEL, mjWARN_BADQPOS};

/* The control steps of one policy step from control step k0: n steps in blocks
 * of `every`, the controller's model updated at the start of each block (after
 * its mj_step1). Returns the number of steps done: fewer than n when MuJoCo reset
 * a bad state (time went back) or, with *fault = 1, when the Cartesian inertia
 * was singular at a model update. Adds the damper's dissipated energy (J, per
 * block: dt times the block's summed power) to *dissipated and the steps with a
 * saturated torque to *saturated; *unstable = 1 when MuJoCo warned of a bad
 * qpos/qvel/qacc meanwhile or the state is not finite (the Python loop's check). */
int spd_policy_step(const spd_loop* c, int k0, int n, int every, double* dissipated,
                    int* saturated, int* fault, int* unstable) {
  int first, done = 0, i, before[3];
  for (i = 0; i < 3; i++) before[i] = c->d->warning[BAD_WARNINGS[i]].number;
  *fault = 0;
  for (first = 0; first < n; first += every) {
    int last = first + every < n ? first + every : n;
    double power = 0.0;
    mj_step1(c->m, c->d);
    if (c->d->time < (k0 + first - 0.5) * c->dt) break;
    if (model_update(c)) {
      *fault = 1;
      break;
    }
    done = loop_block(c, k0, first, last, &power, saturated);
    *dissipated += c->dt * power;
    if (done < last) break;
  }
  *unstable = 0;
  for (i = 0; i < 3; i++) *unstable |= c->d->warning[BAD_WARNINGS[i]].number != before[i];
  for (i = 0; i < c->m->nq; i++) *unstable |= !isfinite(c->d->qpos[i]);
  for (i = 0; i < c->nv; i++) *unstable |= !isfinite(c->d->qvel[i]);
  return done;
}
