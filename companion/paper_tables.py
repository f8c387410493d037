"""The paper's published figures (Li, Li, Zheng, Liu; docs/model.md), which the simulation
reports and the SITL flight tables print beside the measured ones. A neutral home: both the
companion (flight tables) and the simulator (scenario reports) read them."""

#: Paper Table "Simulation Error Analysis": (mean, max, rmse) per controller and axis.
PAPER_SIM_TABLE = {
    "pid": {"x": (0.088891, 0.209327, 0.110359), "y": (0.072511, 0.195585, 0.094819),
            "z": (0.015600, 1.002806, 0.077819), "phi": (0.053729, 0.140313, 0.069754),
            "theta": (0.065027, 0.150169, 0.079837), "psi": (0.000561, 0.002377, 0.000800)},
    "pid_ff": {"x": (0.000407, 0.002070, 0.000559), "y": (0.000547, 0.001267, 0.000670),
               "z": (0.015247, 0.996862, 0.076178), "phi": (0.000069, 0.000682, 0.000099),
               "theta": (0.000196, 0.041667, 0.001278), "psi": (0.000001, 0.000001, 0.000001)},
    "annb": {"x": (0.000008, 0.000212, 0.000024), "y": (0.000004, 0.000032, 0.000006),
             "z": (0.017936, 1.000000, 0.104279), "phi": (0.000004, 0.000130, 0.000009),
             "theta": (0.000031, 0.008098, 0.000305), "psi": (0.000001, 0.000022, 0.000001)},
}
#: Paper Table "Experiment Error Analysis": MAPE of tau_dis per body axis, percent.
PAPER_MAPE_PERCENT = {"x": 10.32, "y": 5.47, "z": 8.69}
