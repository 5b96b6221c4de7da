"""Hand-written C kernels compiled beside the generated ones.

They do the numerical linear algebra that sits on top of the generated expressions
in the two hot paths, so that neither builds Python objects per call:

``hybrid_full(q, qd, F, Fdot, p, K) -> out (92,)``
    The controller's model terms of eqs (11)–(15), exactly as
    :func:`zerodyn.control.flexible.hybrid_terms` defines them (which is the
    reference the tests compare against): J_F (2,2), J_P (2,6), J̃_P (2,6), v1 (2),
    J̃_P M0⁻¹ D (2,2), w (6), g (2), r⃛2 (2), M0⁻¹ (6,6), J0 (2,6).
``plant_line(q, qd, tau, p, env) -> out (16,)``
    ẍ of eq (7) with the push-only spring–damper contact behind a straight line
    p(r) = g·r + p0 (|g| = 1): env = [K (36), C_d (36), gx, gy, p0, k, c];
    out = [ẍ (6), F (2), r2 (2), ṙ2 (2), J̇ẋ (2), f_n, p].

M and M0 are symmetric positive definite; both are factorised by Cholesky.
"""

from __future__ import annotations

__all__ = ["NATIVE_LAYOUT", "NATIVE_SOURCE"]

NATIVE_LAYOUT = {
    "hybrid_full": ((("q", 6), ("qd", 6), ("F", 2), ("Fdot", 2), ("p", 16), ("K", 36)),
                    (("J_F", (2, 2)), ("J_P", (2, 6)), ("J_tilde", (2, 6)), ("v1", (2,)),
                     ("decoupling", (2, 2)), ("w", (6,)), ("g", (2,)), ("r3", (2,)),
                     ("M0_inv", (6, 6)), ("J0", (2, 6)))),
    "plant_line": ((("q", 6), ("qd", 6), ("tau", 2), ("p", 16), ("env", 77)),
                   (("qdd", (6,)), ("F", (2,)), ("r2", (2,)), ("r2dot", (2,)),
                    ("Jdot_qd", (2,)), ("fn", (1,)), ("pen", (1,)))),
}

NATIVE_SOURCE = r"""
/* ---- hand-written numerics on top of the generated kernels ---- */
void dynamics(const double *restrict q, const double *restrict qd,
              const double *restrict p, double *restrict out);
void hybrid(const double *restrict q, const double *restrict p, double *restrict out);

/* Cholesky factor L (lower, row-major) of a 6x6 SPD matrix; returns 0 on failure. */
static int chol6(const double *A, double *L) {
  for (int i = 0; i < 36; ++i) L[i] = 0.0;
  for (int j = 0; j < 6; ++j) {
    double d = A[j * 6 + j];
    for (int k = 0; k < j; ++k) d -= L[j * 6 + k] * L[j * 6 + k];
    if (!(d > 0.0)) return 0;
    d = sqrt(d);
    L[j * 6 + j] = d;
    for (int i = j + 1; i < 6; ++i) {
      double s = A[i * 6 + j];
      for (int k = 0; k < j; ++k) s -= L[i * 6 + k] * L[j * 6 + k];
      L[i * 6 + j] = s / d;
    }
  }
  return 1;
}

static void chol6_solve(const double *L, double *b) {
  for (int i = 0; i < 6; ++i) {
    double s = b[i];
    for (int k = 0; k < i; ++k) s -= L[i * 6 + k] * b[k];
    b[i] = s / L[i * 6 + i];
  }
  for (int i = 5; i >= 0; --i) {
    double s = b[i];
    for (int k = i + 1; k < 6; ++k) s -= L[k * 6 + i] * b[k];
    b[i] = s / L[i * 6 + i];
  }
}

static void mv6(const double *A, const double *x, double *y) {   /* y = A x, A 6x6 */
  for (int i = 0; i < 6; ++i) {
    double s = 0.0;
    for (int j = 0; j < 6; ++j) s += A[i * 6 + j] * x[j];
    y[i] = s;
  }
}

static void jv(const double *J, const double *x, double *y) {    /* y = J x, J 2x6 */
  for (int i = 0; i < 2; ++i) {
    double s = 0.0;
    for (int j = 0; j < 6; ++j) s += J[i * 6 + j] * x[j];
    y[i] = s;
  }
}

static void jtv(const double *J, const double *f, double *y) {   /* y = J^T f */
  for (int j = 0; j < 6; ++j) y[j] = J[j] * f[0] + J[6 + j] * f[1];
}

void hybrid_full(const double *restrict q, const double *restrict qd,
                 const double *restrict F, const double *restrict Fd,
                 const double *restrict p, const double *restrict K,
                 double *restrict out) {
  double hk[336], L[36], Minv[36];
  hybrid(q, p, hk);
  const double *M0 = hk, *dM0 = hk + 36, *ddM0 = hk + 108, *J0 = hk + 252,
               *dJ0 = hk + 264, *ddJ0 = hk + 288;
  double *J_F = out, *J_P = out + 4, *Jt = out + 16, *v1 = out + 28, *dec = out + 30,
         *w = out + 34, *g = out + 40, *r3 = out + 42, *Mi = out + 44, *J0o = out + 80;
  const double a = qd[0], c = qd[1];
  if (!chol6(M0, L)) { for (int i = 0; i < 92; ++i) out[i] = NAN; return; }
  for (int j = 0; j < 6; ++j) {                 /* M0^-1 column by column */
    double e[6] = {0, 0, 0, 0, 0, 0};
    e[j] = 1.0;
    chol6_solve(L, e);
    for (int i = 0; i < 6; ++i) Minv[i * 6 + j] = e[i];
  }
  double dM[36], ddM[36], dJ[12], ddJ[12];
  for (int i = 0; i < 36; ++i) {
    dM[i] = a * dM0[i] + c * dM0[36 + i];
    ddM[i] = a * a * ddM0[i] + a * c * (ddM0[36 + i] + ddM0[72 + i]) + c * c * ddM0[108 + i];
  }
  for (int i = 0; i < 12; ++i) {
    dJ[i] = a * dJ0[i] + c * dJ0[12 + i];
    ddJ[i] = a * a * ddJ0[i] + a * c * (ddJ0[12 + i] + ddJ0[24 + i]) + c * c * ddJ0[36 + i];
  }
  double J0M[12];                               /* J0 M0^-1 (2x6) */
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 6; ++j) {
      double s = 0.0;
      for (int k = 0; k < 6; ++k) s += J0[i * 6 + k] * Minv[k * 6 + j];
      J0M[i * 6 + j] = s;
    }
  double b[6], Kq[6], t6[6];
  jtv(J0, F, b);
  mv6(K, q, Kq);
  for (int i = 0; i < 6; ++i) b[i] += Kq[i];
  mv6(Minv, b, w);
  jv(J0, w, g);
  g[0] = -g[0]; g[1] = -g[1];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) {
      double s = 0.0;
      for (int k = 0; k < 6; ++k) s += J0M[i * 6 + k] * J0[j * 6 + k];
      J_F[i * 2 + j] = -s;
    }
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 6; ++j) {
      double s = 0.0;
      for (int k = 0; k < 6; ++k) s += J0M[i * 6 + k] * K[k * 6 + j];
      J_P[i * 6 + j] = -s;
      Jt[i * 6 + j] = -s;
    }
  for (int jc = 0; jc < 2; ++jc) {              /* the θ columns of J~_P */
    const double *dJk = dJ0 + 12 * jc, *dMk = dM0 + 36 * jc;
    double u[6], dMw[6], dJw[2], r[2];
    jtv(dJk, F, u);
    mv6(dMk, w, dMw);
    for (int i = 0; i < 6; ++i) u[i] -= dMw[i];
    jv(dJk, w, dJw);
    jv(J0M, u, r);
    Jt[jc] -= dJw[0] + r[0];
    Jt[6 + jc] -= dJw[1] + r[1];
  }
  double wd[6], wdd[6], u6[6], dMw[6], ddMw[6], dMwd[6], Kqd[6];
  jtv(dJ, F, u6);
  jtv(J0, Fd, t6);
  mv6(K, qd, Kqd);
  mv6(dM, w, dMw);
  for (int i = 0; i < 6; ++i) u6[i] += t6[i] + Kqd[i] - dMw[i];
  mv6(Minv, u6, wd);
  jtv(ddJ, F, u6);
  jtv(dJ, Fd, t6);
  mv6(dM, wd, dMwd);
  mv6(ddM, w, ddMw);
  for (int i = 0; i < 6; ++i) u6[i] += 2.0 * t6[i] - 2.0 * dMwd[i] - ddMw[i];
  mv6(Minv, u6, wdd);
  double x1[2], x2[2], x3[2];
  jv(ddJ, w, x1);
  jv(dJ, wd, x2);
  jv(J0, wdd, x3);
  for (int i = 0; i < 2; ++i) v1[i] = -x1[i] - 2.0 * x2[i] - x3[i];
  jv(dJ, w, x1);
  jv(J0, wd, x2);
  for (int i = 0; i < 2; ++i) r3[i] = -x1[i] - x2[i];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) {
      double s = 0.0;
      for (int k = 0; k < 6; ++k) s += Jt[i * 6 + k] * Minv[k * 6 + j];
      dec[i * 2 + j] = s;
    }
  for (int i = 0; i < 36; ++i) Mi[i] = Minv[i];
  for (int i = 0; i < 12; ++i) J0o[i] = J0[i];
}

void plant_line(const double *restrict q, const double *restrict qd,
                const double *restrict tau, const double *restrict p,
                const double *restrict env, double *restrict out) {
  double d[58], L[36], rhs[6], Kq[6], Cqd[6], JtF[6];
  dynamics(q, qd, p, d);
  const double *M = d, *h = d + 36, *J = d + 42, *r2 = d + 54, *Jdqd = d + 56;
  const double *K = env, *C = env + 36;
  const double gx = env[72], gy = env[73], p0 = env[74], k = env[75], c = env[76];
  double v[2];
  jv(J, qd, v);
  const double pen = gx * r2[0] + gy * r2[1] + p0;
  const double rate = gx * v[0] + gy * v[1];
  double fn = 0.0;
  if (pen > 0.0) {
    fn = k * pen + c * rate;
    if (fn < 0.0) fn = 0.0;
  }
  const double Fv[2] = {fn * gx, fn * gy};
  mv6(K, q, Kq);
  mv6(C, qd, Cqd);
  jtv(J, Fv, JtF);
  for (int i = 0; i < 6; ++i) rhs[i] = -h[i] - Kq[i] - Cqd[i] - JtF[i];
  rhs[0] += tau[0];
  rhs[1] += tau[1];
  if (!chol6(M, L)) { for (int i = 0; i < 16; ++i) out[i] = NAN; return; }
  chol6_solve(L, rhs);
  for (int i = 0; i < 6; ++i) out[i] = rhs[i];
  out[6] = Fv[0]; out[7] = Fv[1];
  out[8] = r2[0]; out[9] = r2[1];
  out[10] = v[0]; out[11] = v[1];
  out[12] = Jdqd[0]; out[13] = Jdqd[1];
  out[14] = fn; out[15] = pen;
}
"""
