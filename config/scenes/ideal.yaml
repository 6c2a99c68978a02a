name: ideal
description: Ideal rig; no coil, robot or camera effects.
seed: 0
