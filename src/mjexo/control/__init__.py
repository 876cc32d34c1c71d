"""The controller stack of Section 4, one module per algorithm, batched over episodes.

Every per-step array is (nbatch, ndof). Controllers read joint states and model terms handed to
them by the loop (gravity torque, mass-matrix diagonal) and never call into the simulator.

  pd          PD position control with gravity compensation (Eqs. 11-13, 16-18)
  admittance  the admittance filter theta_r, tau_hat -> theta_d (Eqs. 14-15)
  eso         the extended state observer, interaction torque estimate (Eqs. 20-29)
  rls         regularized exponential-forgetting RLS (Eqs. 35-39, in a sound form)
  impedance   fixed and RLS-adaptive impedance (Eqs. 31-34) and the stability monitor (Sec. 4.4)
  hybrid      HAIPC, HIPC and HIPC_SW composed (Eq. 10; Figures 2 and 4)
"""
