"""Parameter sets of the paper's figure 4 (rescaled units of the spring-block model)."""

import numpy as np

#: Figure 4a: drive frequency omega / omega0 and the six vibration amplitudes gamma.
FIGURE4A_OMEGA = 10.0
FIGURE4A_GAMMAS = (0.28, 0.4, 0.7, 1.4, 2.8, 7.0)
#: 40 rescaled block velocities, log-spaced so both the threshold and the sliding end show.
FIGURE4A_VELOCITIES = np.logspace(-3.0, 0.5, 40)

#: Figure 4b: the low-velocity threshold against gamma for these drive frequencies.
FIGURE4B_OMEGAS = (1.0, 2.0, 10.0)
