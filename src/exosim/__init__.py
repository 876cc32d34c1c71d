"""exosim: MuJoCo simulation of hybrid adaptive impedance/admittance control of exoskeletons.

Layout (one module per concept; the loop's stages and each kind of plug-in have their own):
  arm            the loaded MJCF model: validation, the motorized joints mapped by name
  terms          the controller's model terms from MuJoCo (gravity, M, M^-1), compiled
  control/       the compiled blocks of Section 4: pd, admittance, eso, rls, impedance
  controllers/   controller plug-ins: spec (what a controller is), hybrid (HAIPC, HIPC, HIPC_SW)
  references     reference plug-ins: the paper's profiles, CSV tables
  humans         human plug-ins: torque windows, a spring toward an intended pose, CSV tables
  scenarios      Case I (isotonic) and Case II (active-assistive); CSV profile files
  faults         sensing and actuation faults (a loop stage)
  safety         the supervisor and the protective stop (a loop stage)
  metrics        MAE/MAV metrics of Tables 3 and 4 (a loop stage)
  loop           the one compiled 1 kHz loop on MuJoCo's split step
  simulate       packing a batch of episodes into the loop and collecting the results
  paper          the paper's comparison: Tables 3 and 4 beside exosim's
  figures, recording   matplotlib figures, Rerun recordings
  sweep, tune, distributed, gains, bench, anthropometry, cli

The Python API is `exosim.api` (README, "Python API"):

    from exosim.api import ControllerConfig, Episode, load_arm, paper_scenario, simulate
    arm = load_arm()
    result = simulate([Episode(arm, paper_scenario("isotonic"), ControllerConfig(), "isotonic/haipc")])
    result.metrics["control_mav_nm"]      # (nbatch, ndof)
    result.traces["tau_hat"]              # (nbatch, nstep, ndof)
"""

__version__ = "0.2.0"
