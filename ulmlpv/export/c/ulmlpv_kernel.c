/* The run-time controller of ulmlpv in C: the scheduled LPV controller with the error-based
 * ultra-local model (ulmlpv.design.scheduled.controller_kernel), the actuation layer
 * (ulmlpv.simulation.actuation.actuation_step) and the nominal inverse of the reference
 * (ulmlpv.vehicle.nominal.NominalModel.u_nomref).
 *
 * Every function keeps the operation order of its Python original, so that compiled without
 * floating-point contraction (-ffp-contract=off, no -ffast-math) it gives the same doubles,
 * bit for bit. The parameter and state layouts come from ulmlpv_layout.h, which the exporter
 * writes from the Python constants. No allocation, no global state: every buffer is passed in.
 */
#include <math.h>
#include <stddef.h>

#include "ulmlpv_kernel.h"
#include "ulmlpv_layout.h"

/* Python's max(a, b) and min(a, b): the first argument unless the second compares greater
 * (smaller); equal values (0.0 and -0.0) keep the first, as numba's builtins do. */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

static const double *block(const double *p, int slot) { return p + (long)p[H_OFF + slot]; }

/* ------------------------------------------------------------------ tables (vehicle.numerics) */
static long segment(const double *xs, long n, double x) {
    long i = 0;
    while (i < n - 2 && x >= xs[i + 1]) i++;
    return i;
}

static void bracket(const double *xs, long n, double x, long *i, double *t) {
    if (x <= xs[0]) { *i = 0; *t = 0.0; return; }
    if (x >= xs[n - 1]) { *i = n - 2; *t = 1.0; return; }
    *i = segment(xs, n, x);
    *t = (x - xs[*i]) / (xs[*i + 1] - xs[*i]);
}

static double gain1(const double *grid, const double *table, long n, double x) {
    long i; double t;
    bracket(grid, n, x, &i, &t);
    return (1.0 - t) * table[i] + t * table[i + 1];
}

static double gain2(const double *ugrid, const double *vgrid, const double *table, long nu, long nv,
                    double u, double v) {
    long i, j; double tu, tv;
    bracket(ugrid, nu, u, &i, &tu);
    bracket(vgrid, nv, v, &j, &tv);
    return (1.0 - tu) * (1.0 - tv) * table[i * nv + j] + tu * (1.0 - tv) * table[(i + 1) * nv + j]
           + (1.0 - tu) * tv * table[i * nv + j + 1] + tu * tv * table[(i + 1) * nv + j + 1];
}

/* ------------------------------------------------------------------ scheduling */
static void scheduling_point(double *cs, const double *p, double u_prev, double v_m, double *rho) {
    long nx = (long)p[H_NX], npar = (long)p[H_NP];
    double band = p[H_BAND], mode = cs[nx + S_MODE], b;
    const double *bounds = block(p, O_BOUNDS);
    double ufloor = p[H_UFLOOR];
    long ntg_u = (long)p[H_NTG_U], ntg_v = (long)p[H_NTG_V], nbg = (long)p[H_NBG];
    if (u_prev > band) mode = 1.0;
    else if (u_prev < -band) mode = -1.0;
    cs[nx + S_MODE] = mode;
    if (mode >= 0.0) {
        const double *tgrid = block(p, O_TGRID);
        b = gain2(tgrid, tgrid + ntg_u, block(p, O_TG), ntg_u, ntg_v, py_max(u_prev, ufloor), v_m);
    } else {
        b = gain1(block(p, O_BGRID), block(p, O_BG), nbg, py_max(-u_prev, ufloor));
    }
    rho[0] = b;
    rho[1] = v_m;
    if (npar > 2) rho[2] = block(p, O_RHO_EXTRA)[0];
    for (long j = 0; j < npar; j++) rho[j] = py_min(py_max(rho[j], bounds[2 * j]), bounds[2 * j + 1]);
}

static void lpv_schedule(double *cs, const double *p, const double *rho, double *out) {
    long nx = (long)p[H_NX], npar = (long)p[H_NP];
    double c = p[H_GAIN_SMOOTH], bf;
    for (long j = 0; j < npar; j++) out[j] = rho[j];
    if (c <= 0.0 || c >= 1.0) return;
    bf = cs[nx + S_B_LPV];
    bf = (bf <= 0.0 || rho[0] >= bf) ? rho[0] : bf + c * (rho[0] - bf);
    cs[nx + S_B_LPV] = bf;
    out[0] = bf;
}

static void table_weights(const double *rho, long npar, const double *tab, double *lam, long nlam) {
    long cell[ULMLPV_MAX_PAR], stride[ULMLPV_MAX_PAR], off = npar, st = 1;
    double frac[ULMLPV_MAX_PAR];
    for (long i = 0; i < nlam; i++) lam[i] = 0.0;
    for (long j = 0; j < npar; j++) {
        long n = (long)tab[j], k = 0;
        double lo = tab[off], hi = tab[off + n - 1];
        double x = py_min(py_max(rho[j], lo), hi), a0, a1;
        while (k < n - 2 && tab[off + k + 1] <= x) k++;
        a0 = tab[off + k];
        a1 = tab[off + k + 1];
        cell[j] = k;
        frac[j] = a1 <= a0 ? 0.0 : (x - a0) / (a1 - a0);
        off += n;
    }
    for (long j = npar - 1; j >= 0; j--) {
        stride[j] = st;
        st *= (long)tab[j];
    }
    for (long c = 0; c < (1L << npar); c++) {
        double w = 1.0;
        long idx = 0;
        for (long j = 0; j < npar; j++) {
            if ((c >> (npar - 1 - j)) & 1) { w *= frac[j]; idx += (cell[j] + 1) * stride[j]; }
            else { w *= 1.0 - frac[j]; idx += cell[j] * stride[j]; }
        }
        lam[idx] += w;
    }
}

static void frozen_controller(const double *p, const double *rho, double *lam, double *A, double *B, double *C,
                              double *D) {
    long nx = (long)p[H_NX], nv = (long)p[H_NV], npar = (long)p[H_NP];
    long ny = (long)p[H_NY] > 1 ? (long)p[H_NY] : 1;
    const double *Af = block(p, O_A), *Bf = block(p, O_B), *Cf = block(p, O_C), *Df = block(p, O_D);
    table_weights(rho, npar, block(p, O_TABLE), lam, nv);
    for (long e = 0; e < nx * nx; e++) A[e] = 0.0;
    for (long e = 0; e < nx * ny; e++) B[e] = 0.0;
    for (long e = 0; e < nx; e++) C[e] = 0.0;
    for (long e = 0; e < ny; e++) D[e] = 0.0;
    for (long i = 0; i < nv; i++) {
        double li = lam[i];
        if (li == 0.0) continue;
        for (long e = 0; e < nx * nx; e++) A[e] += li * Af[i * nx * nx + e];
        for (long e = 0; e < nx * ny; e++) B[e] += li * Bf[i * nx * ny + e];
        for (long e = 0; e < nx; e++) C[e] += li * Cf[i * nx + e];
        for (long e = 0; e < ny; e++) D[e] += li * Df[i * ny + e];
    }
}

/* Gaussian elimination with partial pivoting of a x = b (n x n, row-major), x in b. */
static void eliminate(double *a, double *b, long n) {
    for (long k = 0; k < n; k++) {
        long piv_row = k;
        double big = fabs(a[k * n + k]), piv, t;
        for (long i = k + 1; i < n; i++) {
            if (fabs(a[i * n + k]) > big) { big = fabs(a[i * n + k]); piv_row = i; }
        }
        if (piv_row != k) {
            for (long j = 0; j < n; j++) { t = a[k * n + j]; a[k * n + j] = a[piv_row * n + j]; a[piv_row * n + j] = t; }
            t = b[k]; b[k] = b[piv_row]; b[piv_row] = t;
        }
        piv = a[k * n + k];
        for (long i = k + 1; i < n; i++) {
            double f = a[i * n + k] / piv;
            if (f != 0.0) {
                for (long j = k; j < n; j++) a[i * n + j] -= f * a[k * n + j];
                b[i] -= f * b[k];
            }
        }
    }
    for (long k = n - 1; k >= 0; k--) {
        double s = b[k];
        for (long j = k + 1; j < n; j++) s -= a[k * n + j] * b[j];
        b[k] = s / a[k * n + k];
    }
}

static void trapezoid_step(double *A, const double *B, double *x, const double *y, long nx, long ny, double h,
                           double *rhs) {
    double hh = 0.5 * h;
    for (long r = 0; r < nx; r++) {
        double ax = 0.0, by = 0.0;
        for (long c = 0; c < nx; c++) ax += A[r * nx + c] * x[c];
        for (long c = 0; c < ny; c++) by += B[r * ny + c] * y[c];
        rhs[r] = x[r] + hh * ax + h * by;
    }
    for (long r = 0; r < nx; r++)
        for (long c = 0; c < nx; c++) A[r * nx + c] = (r == c ? 1.0 : 0.0) - hh * A[r * nx + c];
    eliminate(A, rhs, nx);
    for (long r = 0; r < nx; r++) x[r] = rhs[r];
}

/* ------------------------------------------------------------------ the ULM (ulmlpv.ulm) */
static void filter_step(double *cs, long i0, long i1, const double *F, double s_in, double *lp, double *der) {
    double z0 = cs[i0], z1 = cs[i1];
    double n0 = F[0] * z0 + F[1] * z1 + F[4] * s_in;
    double n1 = F[2] * z0 + F[3] * z1 + F[5] * s_in;
    cs[i0] = n0;
    cs[i1] = n1;
    *lp = F[6] * n0 + F[7] * n1;
    *der = F[8] * n0 + F[9] * n1;
}

static void split_step(double *p_t, double *p_b, double u_prev, double c_t, double c_b) {
    double t = *p_t + c_t * (py_max(u_prev, 0.0) - *p_t);
    double b = *p_b + c_b * (py_min(u_prev, 0.0) - *p_b);
    *p_t = t;
    *p_b = b;
}

static void pedal_model_step(double *cs, const double *p, double u_prev, double *u_in, double *n_in) {
    long nx = (long)p[H_NX];
    double n_prev = cs[nx + S_UNOM_PREV], c_t = p[H_PEDAL_CT], c_b;
    if (c_t <= 0.0) { *u_in = u_prev; *n_in = n_prev; return; }
    c_b = p[H_PEDAL_CB];
    *u_in = cs[nx + S_PU_T] + cs[nx + S_PU_B];
    *n_in = cs[nx + S_PN_T] + cs[nx + S_PN_B];
    split_step(&cs[nx + S_PU_T], &cs[nx + S_PU_B], u_prev, c_t, c_b);
    split_step(&cs[nx + S_PN_T], &cs[nx + S_PN_B], n_prev, c_t, c_b);
}

static double delta_hat(double a_m, double a_ref, double g_u, double g_nom, double alpha_pct) {
    return (a_m - a_ref) - alpha_pct * (g_u - g_nom);
}

/* Delta_hat held through a shift, then ramped back (ulmlpv.ulm.law.held_estimate). */
static double held_estimate(double dh, double *dh_used, double *timer, int shifting, double hold_after,
                            double release, double h, double *hold) {
    double tm = *timer;
    if (shifting) tm = hold_after + release + h;
    if (tm > release + 0.5 * h) {
        *timer = py_max(tm - h, 0.0);
        *hold = 1.0;
        return *dh_used;
    }
    if (tm > 0.5 * h) {
        double used = *dh_used + (h / tm) * (dh - *dh_used);
        *timer = py_max(tm - h, 0.0);
        *dh_used = used;
        *hold = (tm - h) / py_max(release, h);
        return used;
    }
    *timer = 0.0;
    *dh_used = dh;
    *hold = 0.0;
    return dh;
}

static double ulm_step(double *cs, const double *p, const double *meas, double rho0, double u_nomref, double *dh_out,
                       double *hold) {
    long nx = (long)p[H_NX];
    double h = p[H_H], a_ref = meas[M_AREF], v_m = meas[M_VM], a_m = meas[M_AM], u_prev = meas[M_UPREV];
    double ap = p[H_AP], u_in, n_in, g, gn, unused, dh;
    const double *F = block(p, O_FILT);
    long acc = (long)p[H_ACC_MODE];
    *hold = 0.0;
    if (p[H_ALPHA_RATIO] > 0.0) ap = p[H_ALPHA_RATIO] * rho0 / p[H_MASS];
    pedal_model_step(cs, p, u_prev, &u_in, &n_in);
    filter_step(cs, nx + S_ZU0, nx + S_ZU1, F, u_in, &g, &unused);
    filter_step(cs, nx + S_ZN0, nx + S_ZN1, F, n_in, &gn, &unused);
    if (acc == 0) {
        dh = delta_hat(a_m, a_ref, g, gn, ap);
    } else {
        double ya_lp, ya_der, yr;
        filter_step(cs, nx + S_ZA0, nx + S_ZA1, F, cs[nx + S_SA_PREV], &ya_lp, &ya_der);
        filter_step(cs, nx + S_ZR0, nx + S_ZR1, F, cs[nx + S_AREF_PREV], &yr, &unused);
        dh = delta_hat(acc == 1 ? ya_lp : ya_der, yr, g, gn, ap);
        cs[nx + S_SA_PREV] = acc == 1 ? a_m : v_m;
        cs[nx + S_AREF_PREV] = a_ref;
    }
    if (p[H_SHIFT_HOLD] >= 0.0) {
        int shifting = meas[M_SHIFT] > 0.5
                       || (cs[nx + S_GEAR_PREV] > 0.0 && meas[M_GEAR] != cs[nx + S_GEAR_PREV]);
        dh = held_estimate(dh, &cs[nx + S_DH_HELD], &cs[nx + S_HOLD_TIMER], shifting, p[H_SHIFT_HOLD],
                           p[H_SHIFT_RELEASE], h, hold);
    }
    cs[nx + S_GEAR_PREV] = meas[M_GEAR];
    *dh_out = dh;
    return p[H_CFF] * u_nomref - dh / ap;
}

/* ------------------------------------------------------------------ public */
long ulmlpv_state_size(const double *p) { return (long)p[H_NX] + N_CSTATE_EXTRA; }

long ulmlpv_work_size(const double *p) {
    long nx = (long)p[H_NX], nv = (long)p[H_NV], npar = (long)p[H_NP];
    long ny = (long)p[H_NY] > 1 ? (long)p[H_NY] : 1;
    return 2 * npar + nv + nx * nx + nx * ny + nx + 2 * ny + nx;
}

void ulmlpv_initial_state(double *cs, const double *p, double v0) {
    long nx = (long)p[H_NX], n = ulmlpv_state_size(p);
    for (long i = 0; i < n; i++) cs[i] = 0.0;
    cs[nx + S_MODE] = 1.0;
    if ((long)p[H_ACC_MODE] == ACC_ESTIMATED) {
        /* G_f's speed filter at rest at v0: (I - A_d) z = B_d v0, by Cramer's rule */
        const double *F = block(p, O_FILT);
        double a = 1.0 - F[0], b = -F[1], c = -F[2], d = 1.0 - F[3];
        double r0 = F[4] * v0, r1 = F[5] * v0, det = a * d - b * c;
        cs[nx + S_ZA0] = (d * r0 - b * r1) / det;
        cs[nx + S_ZA1] = (a * r1 - c * r0) / det;
        cs[nx + S_SA_PREV] = v0;
    }
}

void ulmlpv_controller_step(double *cs, const double *p, const double *meas, double *out, double *work) {
    long nx = (long)p[H_NX], npar = (long)p[H_NP];
    long ny = (long)p[H_NY] > 1 ? (long)p[H_NY] : 1, nv = (long)p[H_NV];
    double *rho = work, *rho_lpv = rho + npar, *lam = rho_lpv + npar, *A = lam + nv, *B = A + nx * nx;
    double *C = B + nx * ny, *D = C + nx, *yv = D + ny, *rhs = yv + ny;
    double h = p[H_H], v_ref = meas[M_VREF], a_ref = meas[M_AREF], v_m = meas[M_VM], a_m = meas[M_AM];
    double u_prev = meas[M_UPREV], u_nomref = meas[M_EXTRA], y, u_lpv = 0.0, u_ulm = 0.0, dh = 0.0, hold = 0.0;
    double u_ff, u, *x = cs;
    scheduling_point(cs, p, u_prev, v_m, rho);
    lpv_schedule(cs, p, rho, rho_lpv);
    frozen_controller(p, rho_lpv, lam, A, B, C, D);
    yv[0] = v_ref - v_m;
    if (ny > 1) yv[1] = a_ref - a_m;
    y = yv[0];
    for (long j = 0; j < ny; j++) u_lpv += D[j] * yv[j];
    for (long i = 0; i < nx; i++) u_lpv += C[i] * x[i];
    if (p[H_USE_ULM] > 0.0) u_ulm = ulm_step(cs, p, meas, rho[0], u_nomref, &dh, &hold);
    cs[nx + S_UNOM_PREV] = u_nomref;
    u_ff = p[H_CADD] * u_nomref;
    u = u_lpv + u_ulm + u_ff;
    if (!((u > PEDAL_LIMIT_PCT && y > 0.0) || (u < -PEDAL_LIMIT_PCT && y < 0.0)))
        trapezoid_step(A, B, x, yv, nx, ny, h, rhs);
    out[0] = u;
    out[1] = u_lpv;
    out[2] = u_ulm;
    out[3] = u_ff;
    out[4] = rho_lpv[0];
    out[5] = rho[1];
    out[6] = dh;
    out[7] = hold;
}

/* ------------------------------------------------------------------ actuation (ulmlpv.simulation.actuation) */
static double arbitrate(double u_f, double *mode, double brk_on, double brk_off, double thr_on, double thr_off) {
    double m = *mode;
    if (m < 0.0) {
        if (u_f > -brk_off) m = u_f > thr_on ? 1.0 : 0.0;
    } else if (m > 0.0) {
        if (u_f < thr_off) m = u_f < -brk_on ? -1.0 : 0.0;
    } else {
        if (u_f < -brk_on) m = -1.0;
        else if (u_f > thr_on) m = 1.0;
    }
    *mode = m;
    if (m < 0.0) return py_min(u_f, 0.0);
    if (m > 0.0) return py_max(u_f, 0.0);
    return 0.0;
}

static double rate_limit(double u_a, double target, double h, double thr_up, double thr_dn, double brk_up,
                         double brk_dn) {
    double lo, hi, un;
    if (u_a > 0.0 || (u_a == 0.0 && target > 0.0)) { lo = -thr_dn * h; hi = thr_up * h; }
    else { lo = -brk_up * h; hi = brk_dn * h; }
    un = u_a + py_min(py_max(target - u_a, lo), hi);
    if ((u_a > 0.0 && un < 0.0) || (u_a < 0.0 && un > 0.0)) return 0.0;
    return un;
}

void ulmlpv_actuation_initial_state(double *st) {
    for (int i = 0; i < N_ASTATE; i++) st[i] = 0.0;
    st[AS_TOFF] = LONG_AGO_S;
}

double ulmlpv_actuation_step(double *st, const double *ap, double u_c, double h) {
    double mode, target;
    u_c = py_min(py_max(u_c, -PEDAL_LIMIT_PCT), PEDAL_LIMIT_PCT);
    if (ap[A_ON] <= 0.0) {
        st[AS_UF] = u_c;
        st[AS_UA] = u_c;
        return u_c;
    }
    if (ap[A_TAU] > 0.0) st[AS_UF] += (1.0 - exp(-h / ap[A_TAU])) * (u_c - st[AS_UF]);
    else st[AS_UF] = u_c;
    mode = st[AS_MODE];
    target = arbitrate(st[AS_UF], &mode, ap[A_BRK_ON], ap[A_BRK_OFF], ap[A_THR_ON], ap[A_THR_OFF]);
    if (ap[A_TIPOUT] > 0.0) {
        /* ulmlpv.simulation.actuation.tip_out_interlock */
        double u_a_prev = st[AS_UA], delay = ap[A_TIPOUT];
        double t_off = u_a_prev > 0.0 ? 0.0 : st[AS_TOFF] + h;
        if (mode < 0.0 && u_a_prev >= 0.0 && t_off < delay - 0.5 * h) mode = 0.0;
        st[AS_TOFF] = t_off;
        if (mode == 0.0) target = 0.0;
    }
    st[AS_MODE] = mode;
    st[AS_UA] = rate_limit(st[AS_UA], target, h, ap[A_THR_UP], ap[A_THR_DN], ap[A_BRK_UP], ap[A_BRK_DN]);
    return st[AS_UA];
}

/* ------------------------------------------------------------------ nominal inverse (ulmlpv.vehicle.nominal) */
/* numpy.clip(x, lo, hi) = minimum(maximum(x, lo), hi), numpy's comparisons (the second operand on ties) */
static double np_clip(double x, double lo, double hi) {
    double m = x > lo ? x : lo;
    return m < hi ? m : hi;
}

static double resistance(const double *nom, double v) {
    double drag = 0.5 * nom[NOM_RHO] * nom[NOM_CD] * nom[NOM_AREA] * fabs(v) * v;
    return drag + nom[NOM_CRR] * nom[NOM_MASS] * nom[NOM_G] * tanh(v / 0.1);
}

double ulmlpv_u_nomref(const double *nom, double v_ref, double a_ref, double jerk_ref) {
    long nu = (long)nom[NOM_NUT], nvs = (long)nom[NOM_NV], nb = (long)nom[NOM_NUB];
    const double *u_t = nom + NOM_DATA, *vs = u_t + nu, *tab = vs + nvs, *u_b = tab + nu * nvs, *f_b = u_b + nb;
    double mass = nom[NOM_MASS], T = nom[NOM_T];
    double f_req = mass * a_ref + resistance(nom, v_ref);
    double slope = nom[NOM_RHO] * nom[NOM_CD] * nom[NOM_AREA] * fabs(v_ref);
    double df = mass * jerk_ref + slope * a_ref;
    double F = f_req + T * df;
    /* the throttle column F_t(u_t[:], v) at the speed v clipped to the grid */
    double v = np_clip(v_ref, vs[0], vs[nvs - 1]), w, f0, lo, hi, span, frac, u_thr, u_brk, fb;
    long j = 0, below = 0, k;
    while (j < nvs && vs[j] <= v) j++;
    j -= 1;
    if (j < 0) j = 0;
    if (j > nvs - 2) j = nvs - 2;
    w = (v - vs[j]) / (vs[j + 1] - vs[j]);
#define COL(i) ((1.0 - w) * tab[(i) * nvs + j] + w * tab[(i) * nvs + j + 1])
    f0 = COL(0);
    for (long i = 0; i < nu; i++) below += COL(i) < F;
    k = below - 1;
    if (k < 0) k = 0;
    if (k > nu - 2) k = nu - 2;
    lo = COL(k);
    hi = COL(k + 1);
    span = hi - lo;
    frac = span > 0.0 ? (F - lo) / span : 1.0;
    u_thr = np_clip(u_t[k] + np_clip(frac, 0.0, 1.0) * (u_t[k + 1] - u_t[k]), 0.0, PEDAL_LIMIT_PCT);
    if (F >= COL(nu - 1)) u_thr = PEDAL_LIMIT_PCT;
#undef COL
    if (F >= f0) return u_thr;
    fb = F - f0;
    {
        /* numpy.interp(-fb, -F_b_table, u_b): the negated table, read in place */
        double x = -fb, slope_b, r;
        long i = 0;
        if (x < -f_b[0]) return -u_b[0];
        if (x > -f_b[nb - 1]) return -u_b[nb - 1];
        while (i < nb && -f_b[i] <= x) i++;
        i -= 1;
        if (i == nb - 1 || -f_b[i] == x) return -u_b[i];
        slope_b = (u_b[i + 1] - u_b[i]) / (-f_b[i + 1] - -f_b[i]);
        r = slope_b * (x - -f_b[i]) + u_b[i];
        if (isnan(r)) {
            r = slope_b * (x - -f_b[i + 1]) + u_b[i + 1];
            if (isnan(r) && u_b[i] == u_b[i + 1]) r = u_b[i];
        }
        u_brk = r;
    }
    return -u_brk;
}
