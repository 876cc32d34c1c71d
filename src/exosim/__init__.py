"""exosim: MuJoCo simulation of hybrid adaptive impedance/admittance control of exoskeletons.

Layout (one module per concept):
  arm            the loaded MJCF model: validation, joint limits, batched gravity and inertia terms
  analytic       the paper's corrected Eqs. 2-4 for the 2-DOF arm (a reference for the tests)
  control/       the controller stack: pd, admittance, eso, rls, impedance, hybrid
  scenarios      Case I (isotonic) and Case II (active-assistive): references and human torque
  simulate       the batched 1 kHz closed loop on MuJoCo
  metrics        MAE/MAV metrics of Tables 3 and 4
  paper          the paper's comparison: Tables 3 and 4 beside exosim's
  figures        matplotlib figures of the kinds of the paper's Figures 5-16
  cli            the `exosim` command
"""

__version__ = "0.1.0"
