/* c_limit.c: the C limit of benchmarks/bench_speed.py (issue 19; dynalab's, MIT).
   Built by the benchmark with cc -O2 -ffp-contract=off -fPIC -shared c_limit.c -lm.
   Only the paper's SCARA run (forward, no explicit times, no MaxSteps/MaxRows, no
   monitor); its rows are checked equal to the Python loop's before it is timed. */
/* A C Dormand-Prince 5(4) loop with Octave's step control (the same operations as
   dynalab's generated loop: pre-multiplied coefficients, Kahan time update, Octave's
   error norm, factor = fac*(1/err)^(1/6) clipped to [0.8, 1.5]), SCARA's kernel in it.
   Written for the issue-19 prototype from dynalab's own generated Python. */
#include <math.h>
#include <string.h>
#include <stdlib.h>
#define N 8
static const double a[7][7] = {{0},{0.2},{0.075,0.225},
 {0.9777777777777777,-3.7333333333333334,3.5555555555555554},
 {2.9525986892242035,-11.595793324188385,9.822892851699436,-0.2908093278463649},
 {2.8462752525252526,-10.757575757575758,8.906422717743473,0.2784090909090909,-0.2735313036020583},
 {0.09114583333333333,0.0,0.44923629829290207,0.6510416666666666,-0.322376179245283,0.13095238095238096}};
static const double c[7] = {0, 0.2, 0.3, 0.8, 0.8888888888888888, 1.0, 1.0};
static const double bb[6] = {0.09114583333333333,0.0,0.44923629829290207,0.6510416666666666,-0.322376179245283,0.13095238095238096};
static const double bh[7] = {0.08991319444444444,0.0,0.4534890685834082,0.6140625,-0.2715123820754717,0.08904761904761904,0.025};

static void kernel(const double *x, const double *u, const double *k, double *d) {
  double a11=k[0],a22=k[1],a33=k[2],a2233=k[3],b=k[4],m4=k[5],weight=k[6],B1=k[7],B2=k[8],B3=k[9],B4=k[10];
  double q2=x[1], dq1=x[4], dq2=x[5], dq3=x[6], dq4=x[7];
  double bc=b*cos(q2), h=b*sin(q2), m11=a11+2.0*bc, m12=a22+bc;
  double f1=u[0]-(-h*dq2*dq1-h*(dq1+dq2)*dq2)-B1*dq1, f2=u[1]-h*dq1*dq1-B2*dq2;
  double f3=u[2]-B3*dq3, f4=u[3]-B4*dq4-weight;
  double g12=f1-f2, g23=f2-f3, p11=m11-m12, p21=m12-a33, det=p11*a2233-bc*p21;
  double z1=(g12*a2233-bc*g23)/det, z2=(p11*g23-p21*g12)/det, z3=f3/a33-z1-z2;
  d[0]=dq1; d[1]=dq2; d[2]=dq3; d[3]=dq4; d[4]=z1; d[5]=z2; d[6]=z3; d[7]=f4/m4;
}

/* returns accepted steps; rows (t_new, x_new) written to out (cap rows), attempts in *att */
long dp5(double t0, double tf, const double *x0, const double *k00, double dt, double rtol,
         const double *atol, double maxstep, const double *u, const double *kc,
         double *out, long cap, long *att, double *xend) {
  double x[N], ax[N], k[7][N], y[N], xn[N], an[N], A[7][7], B[6], E[7];
  double t_old = t0, comp = 0.0, exponent = 1.0/6.0, fac = pow(0.38, 1.0/6.0);
  long attempts = 0, accepted = 0, rejected = 0;
  memcpy(x, x0, sizeof x); memcpy(k[0], k00, sizeof x);
  for (int m = 0; m < N; m++) ax[m] = fabs(x[m]);
  while (t_old < tf) {
    double y_ = dt - comp, t_new = t_old + y_; comp = (t_new - t_old) - y_;
    for (int i = 1; i < 7; i++) for (int j = 0; j < i; j++) A[i][j] = dt * a[i][j];
    for (int j = 0; j < 6; j++) B[j] = dt * bb[j];
    for (int j = 0; j < 7; j++) E[j] = dt * bh[j];
    for (int i = 1; i < 6; i++) {
      for (int m = 0; m < N; m++) {
        double s = k[0][m] * A[i][0];
        for (int j = 1; j < i; j++) if (a[i][j] != 0.0) s += k[j][m] * A[i][j];
        y[m] = x[m] + s;
      }
      kernel(y, u, kc, k[i]);
    }
    for (int m = 0; m < N; m++) {
      double s = k[0][m] * B[0];
      for (int j = 2; j < 6; j++) s += k[j][m] * B[j];
      xn[m] = x[m] + s;
    }
    kernel(xn, u, kc, k[6]);
    double err = 0.0;
    for (int m = 0; m < N; m++) {
      double s = k[0][m] * E[0];
      for (int j = 2; j < 7; j++) s += k[j][m] * E[j];
      double e = x[m] + s;
      an[m] = fabs(xn[m]);
      double sc = rtol * (an[m] > ax[m] ? an[m] : ax[m]);
      double q = fabs(xn[m] - e) / (sc > atol[m] ? sc : atol[m]);
      if (q > err || q != q) err = q;
    }
    attempts++;
    if (err <= 1.0) {
      accepted++; rejected = 0;
      if (accepted <= cap) { out[(accepted-1)*(N+1)] = t_new; memcpy(out + (accepted-1)*(N+1) + 1, xn, sizeof xn); }
      t_old = t_new;
      memcpy(x, xn, sizeof x); memcpy(ax, an, sizeof x); memcpy(k[0], k[6], sizeof x);
    } else if (++rejected >= 5000) break;
    err += 2.220446049250313e-16;
    double factor = fac * pow(1.0 / err, exponent);
    if (!(factor > 0.8)) factor = 0.8;
    if (factor > 1.5) factor = 1.5;
    dt = dt * factor;
    double adt = fabs(dt);
    if (adt > maxstep) adt = maxstep;
    dt = adt;
    if (!(adt > nextafter(fabs(t_old), INFINITY) - fabs(t_old))) break;
    double rest = fabs(tf - t_old);
    if (adt > rest) dt = rest;
  }
  *att = attempts; memcpy(xend, x, sizeof x);
  return accepted;
}
#include <time.h>
double dp5_repeat(long reps, double t0, double tf, const double *x0, const double *k00, double dt, double rtol,
         const double *atol, double maxstep, const double *u, const double *kc,
         double *out, long cap, long *att, double *xend) {
  struct timespec a, b; clock_gettime(CLOCK_MONOTONIC, &a);
  for (long r = 0; r < reps; r++) dp5(t0, tf, x0, k00, dt, rtol, atol, maxstep, u, kc, out, cap, att, xend);
  clock_gettime(CLOCK_MONOTONIC, &b);
  return ((b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec)) / reps;
}
