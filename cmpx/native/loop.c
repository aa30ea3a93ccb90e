/* The 1 kHz loop of cmpx.execution in C, run by MuJoCo itself.
 *
 * cmpx_control is installed as MuJoCo's control callback (mjcb_control) while
 * a mujoco.batch.Batch steps a whole execution: MuJoCo calls it inside every
 * mj_step of every simulation, on the batch's worker threads, after the
 * position and velocity stages, i.e. on exactly the state the Python loop of
 * cmpx.execution reads after each step. Per call (one simulation, one step)
 * it does what one iteration of that loop does for that simulation: the task
 * Jacobian and inertia from MuJoCo's own cdof / subtree_com / sparse M, the
 * pose and velocity errors (with the sensor noise), the torque primitive's
 * tau_f (eq 12), the impedance law (eq 11) in the same algebra as
 * cmpx.control.impedance.impedance_torque, the online update of eqs 13-15
 * (with the optional orientation channel of eq 15's feedback error),
 * the torque limits, and the per-step records; it writes d->ctrl.
 *
 * Why here and not in numpy: numpy's per-call cost (a few microseconds, about
 * forty calls per step) and LAPACK's per-matrix cost for 6 x 6 and 14 x 14
 * factorisations are several times MuJoCo's own ~5 us per simulation-step of
 * this scene. The numpy loop stays the reference (engine=numpy), and the
 * tests hold the two to each other.
 *
 * The one algorithmic difference: the eigen-decomposition of the 6 x 6
 * S Lambda^-1 S (for the critically damped K_d) is a cyclic Jacobi iteration
 * warm-started from the previous step's eigenvectors, run to convergence
 * (relative off-diagonal mass below 1e-30), instead of LAPACK's dsyevd; both
 * give the eigen-decomposition to rounding.
 *
 * Every simulation only reads shared inputs and writes its own slots, so the
 * results do not depend on the thread count. Compiled with -ffp-contract=off
 * so that no fused multiply-add changes the rounding from machine to machine.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define NMAX 16   /* joints */
#define NT 6      /* task dimensions: position, then orientation */

enum { FAIL_NONE = 0, FAIL_TORQUE = 1, FAIL_UNSTABLE = 2 };

/* The loop's parameters and records, declared here and nowhere else: the
 * Python side (cmpx.native.Loop) is generated from this text, and the library
 * is built with a table of every field's offset, size and kind that is checked
 * against it field by field. So keep each declaration to the plain form
 * "[const] <type> <name>[, ...];", with a type of double, int, int32_t,
 * int64_t or uint8_t, and names that are plain, pointers (*name) or arrays
 * (name[N], N a number or one of the #defines above). */
typedef struct {
  double cookie;          /* userdata[1] of this execution's simulations */
  int32_t nsim, nv, nsteps, nkernels, log_stride, nlog;
  int32_t tip_site, depth_site, root_body, sensor_adr;  /* depth_site < 0: none */
  int32_t learn;          /* update the TP online (eqs 13-15) */
  int32_t has_cap;
  double kp[NT], root[NT], damping[NT];  /* K_p's diagonal k, sqrt(k), 2 zeta sqrt(k) */
  double kn;
  double tau_limit[NMAX];
  double orient_map[36];  /* (9, 4): R flattened -> [vee, trace / 2], see OrientationError */
  double forgetting, cap; /* eq 14 and max_covariance */
  const double* alpha;    /* (B, 3) alpha_t of eq 15, per simulation and axis */
  const double* beta;     /* (B, 3) beta_t */
  const double* alpha_r;  /* (B, 3) alpha_r on the orientation error, or NULL: position only */
  const double* beta_r;   /* (B, 3) beta_r on the angular-velocity error (with alpha_r) */
  const double* ref_p;    /* (T, B, 3) desired position */
  const double* ref_v;    /* (T, B, 3) desired linear velocity */
  const double* noise_p;  /* (T, B, 3) or NULL */
  const double* noise_v;  /* (T, B, 3) or NULL */
  const double* psi_n;    /* (T, K) normalised kernels at the held phase, or NULL: no TP */
  const uint8_t* active;  /* (T,) not in the hold */
  const double* gain;     /* (T, K) psi_i P_i of eq 13 run ahead, or NULL */
  const double* psi;      /* (T, K) kernels of eq 5 (for the per-element eq 14) */
  double* weights;        /* (B, K, n) */
  double* covariance;     /* (B, K, n) */
  double* errors;         /* (T, B, 6) measured pose errors */
  double* force;          /* (T, B) contact force */
  int64_t* saturated;     /* (B, n) */
  double *log_q, *log_qd, *log_tau_u, *log_tau_f;  /* (B, L, n) */
  double *log_p;          /* (B, L, 3) */
  double *log_force, *log_depth;  /* (B, L) */
  int32_t* step;          /* (B,) the next step of each simulation */
  double* expected_time;  /* (B,) its time at the next call */
  int32_t* fail_kind;     /* (B,) FAIL_* */
  int32_t* fail_step;     /* (B,) */
  int32_t* warnings;      /* (B,) MuJoCo's instability warning count at step 0 */
  double* basis;          /* (B, 6, 6) last eigenvectors (warm start) */
} cmpx_loop;

static cmpx_loop* volatile current = 0;

void cmpx_set_loop(cmpx_loop* loop) { current = loop; }

/* The struct's size, checked with the layout table before any call. */
int cmpx_abi(void) { return (int)sizeof(cmpx_loop); }

static int instability_warnings(const mjData* d) {
  return d->warning[mjWARN_BADQPOS].number + d->warning[mjWARN_BADQVEL].number +
         d->warning[mjWARN_BADQACC].number;
}

/* Make the columns of W (6 x 6, row-major) orthonormal again (modified
 * Gram-Schmidt): a warm start accumulates rotations over thousands of steps. */
static void orthonormalise(double W[36]) {
  for (int c = 0; c < NT; c++) {
    for (int p = 0; p < c; p++) {
      double dot = 0;
      for (int r = 0; r < NT; r++) dot += W[r * NT + p] * W[r * NT + c];
      for (int r = 0; r < NT; r++) W[r * NT + c] -= dot * W[r * NT + p];
    }
    double norm = 0;
    for (int r = 0; r < NT; r++) norm += W[r * NT + c] * W[r * NT + c];
    norm = 1.0 / sqrt(norm);
    for (int r = 0; r < NT; r++) W[r * NT + c] *= norm;
  }
}

/* The last sweep of a converging Jacobi iteration, when every rotation left
 * is tiny (|t| < 1e-8): to first order the rotations commute, so they are
 * applied at once, W <- W (I + T) with T antisymmetric, T_pq = A_pq / h_pq,
 * and the diagonal moves by -+ t A_pq; what is dropped is O(t^2) < 1e-16.
 * Returns 0 (and changes nothing) if some rotation is not tiny. */
static int first_order(double A[36], double W[36]) {
  double T[36] = {0};
  for (int p = 0; p < NT - 1; p++)
    for (int q = p + 1; q < NT; q++) {
      double apq = A[p * NT + q], h = A[q * NT + q] - A[p * NT + p];
      if (!(fabs(apq) < 1e-8 * fabs(h))) return 0;
      T[p * NT + q] = apq / h;
      T[q * NT + p] = -T[p * NT + q];
    }
  for (int p = 0; p < NT - 1; p++)
    for (int q = p + 1; q < NT; q++) {
      double shift = T[p * NT + q] * A[p * NT + q];
      A[p * NT + p] -= shift;
      A[q * NT + q] += shift;
    }
  double Wn[36];
  for (int r = 0; r < NT; r++)
    for (int c = 0; c < NT; c++) {
      double x = W[r * NT + c];
      for (int k = 0; k < NT; k++) x += W[r * NT + k] * T[k * NT + c];
      Wn[r * NT + c] = x;
    }
  memcpy(W, Wn, sizeof(Wn));
  return 1;
}

/* Eigen-decomposition A = W diag(mu) W^T of a symmetric 6 x 6 A by cyclic
 * Jacobi rotations, starting from the basis in W (warm) or the identity. */
static void eigh6(const double A_in[36], double W[36], double mu[NT], int warm) {
  double A[36], tmp[36];
  if (warm) {
    orthonormalise(W);
    for (int r = 0; r < NT; r++)
      for (int c = 0; c < NT; c++) {
        double s = 0;
        for (int k = 0; k < NT; k++) s += A_in[r * NT + k] * W[k * NT + c];
        tmp[r * NT + c] = s;
      }
    for (int r = 0; r < NT; r++)
      for (int c = r; c < NT; c++) {
        double s = 0;
        for (int k = 0; k < NT; k++) s += W[k * NT + r] * tmp[k * NT + c];
        A[r * NT + c] = A[c * NT + r] = s;
      }
  } else {
    memcpy(A, A_in, sizeof(A));
    for (int k = 0; k < 36; k++) W[k] = (k % (NT + 1)) == 0 ? 1.0 : 0.0;
  }
  for (int sweep = 0; sweep < 50; sweep++) {
    double off = 0, diag = 0;
    for (int p = 0; p < NT; p++) {
      diag += A[p * NT + p] * A[p * NT + p];
      for (int q = p + 1; q < NT; q++) off += A[p * NT + q] * A[p * NT + q];
    }
    if (!(off > 1e-30 * diag)) break;  /* also ends on NaN */
    if (sweep > 0 && first_order(A, W)) break;
    for (int p = 0; p < NT - 1; p++)
      for (int q = p + 1; q < NT; q++) {
        double apq = A[p * NT + q];
        if (apq == 0.0) continue;
        /* the rotation zeroing A[p][q] (Rutishauser's form, as in Numerical
         * Recipes), t = tan of its angle, c = cos. A small angle, as in a warm
         * start, needs no square root: with x = apq / h, t = x (1 - x^2 +
         * 2 x^4) and c = 1 - t^2 / 2 + 3 t^4 / 8, both exact to below 1e-17
         * relative for |x| < 1e-3 (the next terms are x^7 and t^6). */
        double h = A[q * NT + q] - A[p * NT + p], t, c;
        if (fabs(apq) < 1e-3 * fabs(h)) {
          double x = apq / h, x2 = x * x;
          t = x * (1.0 - x2 + 2.0 * x2 * x2);
          double t2 = t * t;
          c = 1.0 - 0.5 * t2 + 0.375 * t2 * t2;
        } else {
          double theta = 0.5 * h / apq;
          t = 1.0 / (fabs(theta) + sqrt(theta * theta + 1.0));
          if (theta < 0) t = -t;
          c = 1.0 / sqrt(t * t + 1.0);
        }
        double s = t * c, tau = s / (1.0 + c);
        A[p * NT + p] -= t * apq;
        A[q * NT + q] += t * apq;
        A[p * NT + q] = A[q * NT + p] = 0.0;
        for (int r = 0; r < NT; r++) {
          if (r == p || r == q) continue;
          double arp = A[r * NT + p], arq = A[r * NT + q];
          double np_ = arp - s * (arq + tau * arp), nq_ = arq + s * (arp - tau * arq);
          A[r * NT + p] = A[p * NT + r] = np_;
          A[r * NT + q] = A[q * NT + r] = nq_;
        }
        for (int r = 0; r < NT; r++) {  /* W <- W G */
          double wrp = W[r * NT + p], wrq = W[r * NT + q];
          W[r * NT + p] = wrp - s * (wrq + tau * wrp);
          W[r * NT + q] = wrq + s * (wrp - tau * wrq);
        }
      }
  }
  for (int p = 0; p < NT; p++) mu[p] = A[p * NT + p];
}

void cmpx_control(const mjModel* m, mjData* d) {
  cmpx_loop* L = current;
  if (!L || m->nuserdata < 2 || d->userdata[1] != L->cookie) return;
  const int b = (int)d->userdata[0];
  if (b < 0 || b >= L->nsim) return;
  /* n comes from the model; a model of another size than the buffers were
   * made for is left uncontrolled, which the caller sees (step < nsteps). */
  if (m->nv > NMAX || m->nv != L->nv || m->nu != m->nv) return;
  const int j = L->step[b];
  if (j >= L->nsteps) return;  /* a call after the execution's last step */
  L->step[b] = j + 1;
  const int n = m->nv, B = L->nsim, K = L->nkernels;

  /* Instability: MuJoCo resets a simulation whose state it finds bad; its
   * time then falls back and its warning counters rise. */
  int warn = instability_warnings(d);
  if (j == 0) {
    L->warnings[b] = warn;
  } else if (L->fail_kind[b] == FAIL_NONE &&
             (d->time != L->expected_time[b] || warn != L->warnings[b])) {
    L->fail_kind[b] = FAIL_UNSTABLE;
    L->fail_step[b] = j;
  }
  L->expected_time[b] = d->time + m->opt.timestep;

  /* J^T (n x 6): each dof's cdof (angular a, linear l) gives the linear
   * column l + a x o, o the tip's offset from the arm's subtree centre of
   * mass, and the angular column a (as mj_jac). */
  const double* tip = d->site_xpos + 3 * L->tip_site;
  const double* com = d->subtree_com + 3 * L->root_body;
  const double o[3] = {tip[0] - com[0], tip[1] - com[1], tip[2] - com[2]};
  double Jt[NMAX][NT];
  for (int i = 0; i < n; i++) {
    const double* a = d->cdof + 6 * i;
    const double* l = a + 3;
    Jt[i][0] = l[0] + (a[1] * o[2] - a[2] * o[1]);
    Jt[i][1] = l[1] + (a[2] * o[0] - a[0] * o[2]);
    Jt[i][2] = l[2] + (a[0] * o[1] - a[1] * o[0]);
    Jt[i][3] = a[0];
    Jt[i][4] = a[1];
    Jt[i][5] = a[2];
  }
  const double* qd = d->qvel;
  double v[NT];
  for (int c = 0; c < NT; c++) {
    double s = 0;
    for (int i = 0; i < n; i++) s += qd[i] * Jt[i][c];
    v[c] = s;
  }

  /* Errors: position and orientation (the log map through the 9 x 4 map),
   * velocity [dp_d - v, -omega]; the measurement noise enters both. */
  double* e = L->errors + ((size_t)j * B + b) * NT;
  const double* pd = L->ref_p + ((size_t)j * B + b) * 3;
  const double* vd = L->ref_v + ((size_t)j * B + b) * 3;
  double e_dot[NT];
  for (int k = 0; k < 3; k++) {
    e[k] = pd[k] - tip[k];
    e_dot[k] = vd[k] - v[k];
    e_dot[3 + k] = 0.0 - v[3 + k];
  }
  {
    const double* R = d->site_xmat + 9 * L->tip_site;
    double vt[4];
    for (int c = 0; c < 4; c++) {
      double s = 0;
      for (int r = 0; r < 9; r++) s += R[r] * L->orient_map[r * 4 + c];
      vt[c] = s;
    }
    double sn = sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2]);
    double angle = atan2(sn, vt[3] - 0.5);
    double scale = sn > 1e-12 ? angle / sn : 1.0;
    for (int k = 0; k < 3; k++) e[3 + k] = vt[k] * scale;
  }
  if (L->noise_p) {
    const double* np_ = L->noise_p + ((size_t)j * B + b) * 3;
    const double* nv_ = L->noise_v + ((size_t)j * B + b) * 3;
    for (int k = 0; k < 3; k++) {
      e[k] -= np_[k];
      e_dot[k] -= nv_[k];
    }
  }

  /* tau_f of eq 12, from the weights before this step's update. */
  double tau_f[NMAX] = {0};
  double* w = L->weights + (size_t)b * K * n;
  if (L->psi_n) {
    const double* psi_n = L->psi_n + (size_t)j * K;
    for (int k = 0; k < K; k++) {
      double pk = psi_n[k];
      for (int i = 0; i < n; i++) tau_f[i] += pk * w[k * n + i];
    }
  }

  /* Eq 11. C C^T = M (Cholesky of the dense inertia from MuJoCo's sparse lower
   * triangle); X = C^-1 [J^T S, q_dot]; X^T X = [S Lambda^-1 S, S J M^-1 q_dot]. */
  double Mat[NMAX][NMAX];
  for (int r = 0; r < n; r++) {
    for (int c = 0; c <= r; c++) Mat[r][c] = 0.0;  /* structural zeros of a tree */
    int adr = m->M_rowadr[r];
    for (int k = 0; k < m->M_rownnz[r]; k++) Mat[r][m->M_colind[adr + k]] = d->M[adr + k];
  }
  double C[NMAX][NMAX], inv_diag[NMAX];
  for (int r = 0; r < n; r++) {
    for (int c = 0; c < r; c++) {
      double s = Mat[r][c];
      for (int k = 0; k < c; k++) s -= C[r][k] * C[c][k];
      C[r][c] = s * inv_diag[c];
    }
    double s = Mat[r][r];
    for (int k = 0; k < r; k++) s -= C[r][k] * C[r][k];
    C[r][r] = sqrt(s);
    inv_diag[r] = 1.0 / C[r][r];
  }
  double X[NMAX][NT + 1];
  for (int r = 0; r < n; r++) {
    for (int c = 0; c <= NT; c++) {
      double s = c < NT ? L->root[c] * Jt[r][c] : qd[r];
      for (int k = 0; k < r; k++) s -= C[r][k] * X[k][c];
      X[r][c] = s * inv_diag[r];
    }
  }
  double A[36], sjmq[NT];
  for (int p = 0; p < NT; p++) {
    for (int q = p; q < NT; q++) {
      double s = 0;
      for (int k = 0; k < n; k++) s += X[k][p] * X[k][q];
      A[p * NT + q] = A[q * NT + p] = s;
    }
    double s = 0;
    for (int k = 0; k < n; k++) s += X[k][p] * X[k][NT];
    sjmq[p] = s;
  }
  double* W = L->basis + (size_t)b * 36;
  double mu[NT];
  eigh6(A, W, mu, j);  /* warm from step 1 on */
  /* [K_d e_dot, Lambda J M^-1 q_dot] through the eigenbasis, scaled by
   * [1 / sqrt(mu), 1 / mu], then S; plus K_p e: the task force in V0. */
  double Z0[NT], Z1[NT];
  for (int c = 0; c < NT; c++) {
    double s0 = 0, s1 = 0;
    for (int r = 0; r < NT; r++) {
      s0 += W[r * NT + c] * (e_dot[r] * L->damping[r]);
      s1 += W[r * NT + c] * sjmq[r];
    }
    double inv = 1.0 / mu[c];
    Z0[c] = s0 * sqrt(inv);
    Z1[c] = s1 * inv;
  }
  double V0[NT], V1[NT];
  for (int r = 0; r < NT; r++) {
    double s0 = 0, s1 = 0;
    for (int c = 0; c < NT; c++) {
      s0 += W[r * NT + c] * Z0[c];
      s1 += W[r * NT + c] * Z1[c];
    }
    V0[r] = s0 * L->root[r] + L->kp[r] * e[r];
    V1[r] = s1 * L->root[r];
  }
  double tau[NMAX], tau_u[NMAX];
  int finite = 1;
  int64_t* sat = L->saturated + (size_t)b * n;
  for (int i = 0; i < n; i++) {
    double t0 = 0, t1 = 0;
    for (int c = 0; c < NT; c++) {
      t0 += Jt[i][c] * V0[c];
      t1 += Jt[i][c] * V1[c];
    }
    double tau_null = t1 - qd[i];
    if (L->kn != 1.0) tau_null *= L->kn;
    tau[i] = t0 + tau_null + tau_f[i];
    double lim = L->tau_limit[i];
    /* comparisons rather than fmin / fmax, so that NaN passes as in numpy */
    tau_u[i] = tau[i] < -lim ? -lim : (tau[i] > lim ? lim : tau[i]);
    if (fabs(tau[i]) > lim) sat[i] += 1;
    if (!isfinite(tau_u[i])) finite = 0;
  }
  if (!finite && L->fail_kind[b] == FAIL_NONE) {
    L->fail_kind[b] = FAIL_TORQUE;
    L->fail_step[b] = j;
  }
  for (int i = 0; i < n; i++) d->ctrl[i] = isfinite(tau_u[i]) ? tau_u[i] : 0.0;

  /* Eqs 13-15: epsilon = J_p^T (alpha_t (p_d - p) + beta_t (dp_d - dp)), from
   * the measured errors, plus J_o^T (alpha_r e_o + beta_r (0 - omega)) when
   * the orientation channel is on; w += psi P epsilon. */
  if (L->learn && L->active[j]) {
    double wrench[3], eps[NMAX];
    const double *alpha = L->alpha + 3 * b, *beta = L->beta + 3 * b;
    for (int k = 0; k < 3; k++) wrench[k] = e[k] * alpha[k] + beta[k] * e_dot[k];
    for (int i = 0; i < n; i++)
      eps[i] = Jt[i][0] * wrench[0] + Jt[i][1] * wrench[1] + Jt[i][2] * wrench[2];
    if (L->alpha_r) {
      double wr[3];
      const double *ar = L->alpha_r + 3 * b, *br = L->beta_r + 3 * b;
      for (int k = 0; k < 3; k++) wr[k] = e[3 + k] * ar[k] + br[k] * e_dot[3 + k];
      for (int i = 0; i < n; i++)
        eps[i] += Jt[i][3] * wr[0] + Jt[i][4] * wr[1] + Jt[i][5] * wr[2];
    }
    if (L->gain) {
      const double* g = L->gain + (size_t)j * K;
      for (int k = 0; k < K; k++)
        for (int i = 0; i < n; i++) w[k * n + i] += g[k] * eps[i];
    } else {
      const double* psi = L->psi + (size_t)j * K;
      double* P = L->covariance + (size_t)b * K * n;
      for (int k = 0; k < K; k++)
        for (int i = 0; i < n; i++) {
          double Pk = P[k * n + i] / (psi[k] * P[k * n + i] + L->forgetting);
          if (L->has_cap && Pk > L->cap) Pk = L->cap;
          P[k * n + i] = Pk;
          w[k * n + i] += psi[k] * Pk * eps[i];
        }
    }
  }

  double contact = d->sensordata[L->sensor_adr];
  L->force[(size_t)j * B + b] = contact;
  if (j % L->log_stride == 0) {
    size_t k = (size_t)b * L->nlog + j / L->log_stride;
    for (int i = 0; i < n; i++) {
      L->log_q[k * n + i] = d->qpos[i];
      L->log_qd[k * n + i] = qd[i];
      L->log_tau_u[k * n + i] = tau_u[i];
      L->log_tau_f[k * n + i] = tau_f[i];
    }
    for (int c = 0; c < 3; c++) L->log_p[k * 3 + c] = tip[c];
    L->log_force[k] = contact;
    /* the tip below the task's depth site (the hole's top), 0 without one */
    L->log_depth[k] = L->depth_site >= 0
        ? d->site_xpos[3 * L->depth_site + 2] - tip[2] : 0.0;
  }
}
