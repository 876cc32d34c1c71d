"""The one compiled closed loop: MuJoCo's split step with plug-in controllers, references, humans.

Per episode and 1 ms tick the loop runs its stages, each a compiled function of the module its
concept lives in, over a few records (`mjexo.loop.records`):

  step1      `mj_step1` on the episode's mjData (kinematics, the mass matrix and its factorization
             at the true state); the straps' torque from the passive forces    mjexo.loop.run
  sense      the measured angles and speeds (sensing faults)                   mjexo.faults
  terms      the controller's model terms, and the interaction torque its
             model defines                                                     mjexo.terms
  plug-ins   the reference, the person, the controller's step; a non-finite
             output ends the episode                                           mjexo.plugins
  supervise  breaches, the latched protective stop and its hold, the torque
             action, saturation, the controller's commit                       mjexo.safety
  own weight the share of the arm's weight the person carries            mjexo.humans
  actuate    actuation faults; the motor torque as `ctrl`, the person's as
             `qfrc_applied`; a non-finite torque ends the episode              mjexo.actuation
  muscles    a muscle-driven person: the wanted torque by static
             optimisation into the muscles' `ctrl`                             mjexo.muscles.stage
  account    metrics, the observed values, traces                             mjexo.metrics,
                                                                                mjexo.loop.record
  step2      `mj_step2` (RK4, which has no split step: `mj_step`)              mjexo.loop.run
  drive,     after the step: the drive's and the muscles' metric sums         mjexo.drive,
  muscles                                                                      mjexo.muscles.stage
  check      a non-finite state or a speed above the limit ends the episode,
             before MuJoCo could warn or reset; the cuffs' sums                mjexo.loop.check

The state stays in the episode's mjData for a whole block of ticks: set once from the batch's
state row, read back once (the row includes MuJoCo's warm start, so this is invisible to the
trajectory: an episode's result does not depend on its chunk, its batch or the thread count).
The column layouts are in `mjexo.loop.columns`; `mjexo.loop.run.run_chunk` is the entry.
"""
