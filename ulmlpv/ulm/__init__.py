"""The error-based ultra-local model (ULM) of the speed loop: law, filters, extended plant.

* :mod:`ulmlpv.ulm.law` -- the ULM law of paper eqs. 7-9 (``Delta_hat``, ``u_ULM``), as
  scalar functions compiled into the closed-loop kernel and as the matrix rows
  ``u = G_x X + G_w w + u_LPV`` the synthesis model substitutes;
* :mod:`ulmlpv.ulm.filters` -- the one causal filter G (delay, lag, or the paper's
  eqs. 18-19 low-pass and derivative filter), discrete at the controller sample time and
  continuous with the same mean delay; the exact ZOH discretisation;
* :mod:`ulmlpv.ulm.extended` -- the extended plant of paper §3 (eq. 20): the nominal
  longitudinal model closed by the law, continuous for synthesis and discrete as the
  run-time code computes it.

Nothing is imported here; import the modules.
"""
