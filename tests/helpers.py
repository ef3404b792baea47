"""Shared test helpers (plain functions and constants; fixtures live in conftest.py)."""
import numpy as np

from engines.lti import tf_q

# maglev loop of ALGORITHMS §5.10 item 1: plant gamma (q^-1 + q^-2) / (1 - beta q^-1 + q^-2),
# controller S/R with R = 1 - 0.11 q^-1, S = 0.1344 - 0.091 q^-1 (written out here, not taken
# from engines.scenarios, so that the tests do not depend on the code they check)
BETA, GAMMA = 2.0203, 0.9217
A_MAG = np.array([1.0, -BETA, 1.0])
B_MAG = np.array([0.0, GAMMA, GAMMA])
R_MAG = np.array([1.0, -0.11])
S_MAG = np.array([0.1344, -0.091])


def maglev():
    """(plant, controller) of the maglev loop as python-control models (Ts = 1)."""
    return tf_q(B_MAG, A_MAG), tf_q(S_MAG, R_MAG)
