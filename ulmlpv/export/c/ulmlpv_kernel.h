/* ulmlpv's run-time controller in C (ulmlpv_kernel.c): parameter vectors as the exporter writes them. */
#ifndef ULMLPV_KERNEL_H
#define ULMLPV_KERNEL_H

/* Controller state and scratch sizes, in doubles, of the parameter vector p. */
long ulmlpv_state_size(const double *p);
long ulmlpv_work_size(const double *p);
/* The state at the start of a run from speed v0 (m/s). */
void ulmlpv_initial_state(double *cs, const double *p, double v0);
/* One controller sample: meas laid out as ulmlpv.boundary (meas[M_EXTRA] = u_nomref, %);
 * out[0] the pedal command (%), out[1..7] u_lpv, u_ulm, u_ff (%), rho_b (N/%), rho_pd (m/s),
 * delta_hat (m/s^2), ulm_hold (1). */
void ulmlpv_controller_step(double *cs, const double *p, const double *meas, double *out, double *work);
/* The actuation layer: the applied pedal (%) for the command u_c (%), h the sample time (s). */
void ulmlpv_actuation_initial_state(double *st);
double ulmlpv_actuation_step(double *st, const double *ap, double u_c, double h);
/* The nominal reference pedal (%) of the reference speed, acceleration and jerk. */
double ulmlpv_u_nomref(const double *nom, double v_ref, double a_ref, double jerk_ref);

#endif
