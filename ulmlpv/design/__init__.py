"""The vehicle controller designs, from the generalised plant to the run-time controller.

* :mod:`.weights` - SISO weights num(s)/den(s) as state-space blocks.
* :mod:`.generalised` - the generalised plant of paper Fig. 3 (LPV+ULM, LPV-only, 2-DOF)
  at frozen scheduling values; :class:`~.generalised.Weights`, :class:`~.generalised.UlmSetup`.
* :mod:`.lpv` - :class:`~.lpv.DesignSpec`, the pre-check and the polytopic synthesis
  (:func:`~.lpv.design`) returning a :class:`~.lpv.DesignResult`; storage (npz, .mat); the
  frozen controller and closed loop at any rho (:func:`~.lpv.controller_at`,
  :func:`~.lpv.closed_loop_at`).
* :mod:`.scheduled` - the compiled run-time kernel (LPV part, ULM, scheduling from measured
  signals, anti-windup) and its packed parameters.
* :mod:`.runtime` - the controller boundary: :func:`~.runtime.runtime_controller` builds the
  run-time controller from a design result, with h and alpha taken from (or checked against) it.
* :mod:`.vehicle` - the composition of a vehicle design from a scenario: the gain box, the
  design specifications, the synthesis options, and the comparison's run-time controllers
  (:func:`~.vehicle.runtime_controllers`).
"""
