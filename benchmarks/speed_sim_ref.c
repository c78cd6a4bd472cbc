/* Plain C reference of the sampled-data PID loop of benchmarks/speed_sim.py: the same
 * maths as stagectl.sim's compiled loop (exact ZOH substeps, stick/slip Stribeck friction
 * held per substep with 3 Gauss-Seidel sweeps, encoder quantisation, discrete PID with
 * clamping anti-windup, input limits), in the same order of operations.
 *
 * Sizes are compile-time constants: -DN=states -DNF=friction elements -DNY=outputs
 * -DIMEAS=measured output.  Usage: ref IN OUT.  IN holds float64: nt, nsub, reps, 0, Ad,
 * Bu, Bf, C, Cv, W, fr, PID params (12), PID state (6), quantum, u_lo, u_hi, reference.
 * OUT: best wall and best thread-CPU time of reps runs [s], then y (nt x NY), ym, u,
 * x (nt x N). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define V_STICK 1e-9

static double Ad[N][N], Bu[N], Bf[N][NF], C[NY][N], Cv[NF][N], W[NF][NF], fr[NF][3];
static double P[12], S0[6], quant, ulo, uhi, r;

static double stribeck(double v, double Fc, double Fst, double vs)
{
    double q = v / vs;
    return Fc + (Fst - Fc) * exp(-q * q);
}

static void friction(const double *v0, const double *vfree, double *f)
{
    double fmag[NF];
    for (int j = 0; j < NF; j++) {
        if (fabs(v0[j]) > V_STICK) {
            fmag[j] = stribeck(fabs(v0[j]), fr[j][0], fr[j][1], fr[j][2]);
            f[j] = -copysign(fmag[j], v0[j]);
        } else {
            fmag[j] = 0.0;
            f[j] = 0.0;
        }
    }
    for (int sweep = 0; sweep < 3; sweep++) {
        for (int j = 0; j < NF; j++) {
            double vw = vfree[j], fmax;
            for (int l = 0; l < NF; l++)
                if (l != j) vw += W[j][l] * f[l];
            double wjj = W[j][j];
            if (fabs(v0[j]) > V_STICK) {
                double fs = -copysign(fmag[j], v0[j]);
                if ((vw + wjj * fs) * v0[j] > 0.0 || wjj <= 0.0) { f[j] = fs; continue; }
                fmax = fr[j][1] >= fmag[j] ? fr[j][1] : fmag[j];
            } else {
                fmax = fr[j][1];
            }
            double f0 = -vw / wjj;
            f[j] = fabs(f0) <= fmax ? f0 : -copysign(fmax, vw);
        }
    }
}

/* parallel PID with filtered derivative and anti-windup (automatic mode) */
static double pid_step(double *s, double r, double y)
{
    double h = P[10], ed = P[5] * r - y;
    if (s[3] != 0.0) { s[2] = ed; s[3] = 0.0; }
    double tf = P[3];
    double d = (tf * s[1] + P[2] * (ed - s[2])) / (tf + h);
    double p = P[0] * (P[4] * r - y);
    s[1] = d;
    s[2] = ed;
    double u = p + s[0] + d;
    double us = u > P[6] ? u : P[6];
    us = us < P[7] ? us : P[7];
    double e = r - y, ei = P[11];      /* the integrator's input, clipped to +-ei */
    e = e > -ei ? e : -ei;
    e = e < ei ? e : ei;
    double di = h * P[1] * e;
    if (P[8] == 1.0) {
        if ((u > P[7] && di > 0.0) || (u < P[6] && di < 0.0)) di = 0.0;
    } else if (P[8] == 2.0) {
        di += h * P[9] * (us - u);
    }
    s[0] += di;
    s[5] = us;
    return us;
}

static void run(int nt, int nsub, double *oy, double *oym, double *ou, double *ox)
{
    double x[N] = {0}, xn[N], y[NY], v0[NF], vfree[NF], f[NF], ud[N], s[6];
    for (int i = 0; i < 6; i++) s[i] = S0[i];
    for (int k = 0; k < nt; k++) {
        for (int i = 0; i < NY; i++) {
            double a = 0.0;
            for (int j = 0; j < N; j++) a += C[i][j] * x[j];
            y[i] = a;
        }
        double ym = quant > 0.0 ? rint(y[IMEAS] / quant) * quant : y[IMEAS];
        double u = pid_step(s, r, ym);
        u = u > ulo ? u : ulo;
        u = u < uhi ? u : uhi;
        for (int i = 0; i < NY; i++) oy[k * NY + i] = y[i];
        oym[k] = ym;
        ou[k] = u;
        for (int i = 0; i < N; i++) ox[k * N + i] = x[i];
        for (int i = 0; i < N; i++) { double a = 0.0; a += Bu[i] * u; ud[i] = a; }
        for (int st = 0; st < nsub; st++) {
            for (int i = 0; i < N; i++) {
                double a = 0.0;
                for (int j = 0; j < N; j++) a += Ad[i][j] * x[j];
                xn[i] = a + ud[i];
            }
            for (int j = 0; j < NF; j++) {
                double a = 0.0, b = 0.0;
                for (int l = 0; l < N; l++) a += Cv[j][l] * x[l];
                for (int l = 0; l < N; l++) b += Cv[j][l] * xn[l];
                v0[j] = a;
                vfree[j] = b;
            }
            friction(v0, vfree, f);
            for (int i = 0; i < N; i++)
                for (int j = 0; j < NF; j++) xn[i] += Bf[i][j] * f[j];
            for (int i = 0; i < N; i++) x[i] = xn[i];
        }
    }
}

static void rd(FILE *fp, double *a, size_t n)
{
    if (fread(a, sizeof(double), n, fp) != n) { fprintf(stderr, "short input\n"); exit(1); }
}

int main(int argc, char **argv)
{
    if (argc != 3) { fprintf(stderr, "usage: ref IN OUT\n"); return 1; }
    FILE *fp = fopen(argv[1], "rb");
    double hdr[4];
    rd(fp, hdr, 4);
    int nt = (int)hdr[0], nsub = (int)hdr[1], reps = (int)hdr[2];
    rd(fp, &Ad[0][0], N * N); rd(fp, Bu, N); rd(fp, &Bf[0][0], N * NF); rd(fp, &C[0][0], NY * N);
    rd(fp, &Cv[0][0], NF * N); rd(fp, &W[0][0], NF * NF); rd(fp, &fr[0][0], NF * 3);
    rd(fp, P, 12); rd(fp, S0, 6); rd(fp, &quant, 1); rd(fp, &ulo, 1); rd(fp, &uhi, 1); rd(fp, &r, 1);
    fclose(fp);
    double *oy = malloc(sizeof(double) * nt * NY), *oym = malloc(sizeof(double) * nt);
    double *ou = malloc(sizeof(double) * nt), *ox = malloc(sizeof(double) * nt * N);
    double best = 1e300, best_cpu = 1e300;
    for (int rep = 0; rep < reps; rep++) {
        struct timespec t0, t1, c0, c1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
        run(nt, nsub, oy, oym, ou, ox);
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double dt = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        double dc = (c1.tv_sec - c0.tv_sec) + 1e-9 * (c1.tv_nsec - c0.tv_nsec);
        if (dt < best) best = dt;
        if (dc < best_cpu) best_cpu = dc;
    }
    FILE *fo = fopen(argv[2], "wb");
    fwrite(&best, sizeof(double), 1, fo);
    fwrite(&best_cpu, sizeof(double), 1, fo);
    fwrite(oy, sizeof(double), nt * NY, fo);
    fwrite(oym, sizeof(double), nt, fo);
    fwrite(ou, sizeof(double), nt, fo);
    fwrite(ox, sizeof(double), nt * N, fo);
    fclose(fo);
    return 0;
}
