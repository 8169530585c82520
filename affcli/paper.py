"""The paper's published numbers (Aktas et al., Tables I-IV), as data, so that reports can print them
next to ours. Keys use our channel names: the paper's "action" of insert is the ur10 channel."""

from __future__ import annotations

# Table I (insert): input configuration -> output channel -> RMS (image: pixels, effect: N, action: rad)
INSERT = {
    "object+effect+ur10": {"object": 0.107, "effect": 2.195, "ur10": 0.00544},
    "object+effect": {"object": 0.105, "effect": 2.119, "ur10": 0.0057},
    "object+ur10": {"object": 0.106, "effect": 2.086, "ur10": 0.00504},
    "effect+ur10": {"object": 0.106, "effect": 2.812, "ur10": 0.00611},
    "object": {"object": 0.1051, "effect": 2.212, "ur10": 0.00613},
    "effect": {"object": 0.106, "effect": 2.754, "ur10": 0.006},
    "ur10": {"object": 0.151, "effect": 4.635, "ur10": 0.0206},
}

# Table II-a (grasp, graspable inputs; effect in m)
GRASP_GRASPED = {
    "object+effect+ur10": {"object": 0.0754, "effect": 5.94e-4, "ur10": 0.0184, "baxter": 0.0145},
    "object+effect+baxter": {"object": 0.0849, "effect": 6.19e-4, "ur10": 0.0160, "baxter": 0.0134},
    "object+effect": {"object": 0.0755, "effect": 8.12e-4, "ur10": 0.0228, "baxter": 0.0195},
    "object+ur10": {"object": 0.0817, "effect": 8.69e-4, "ur10": 0.0168, "baxter": 0.0179},
    "object+baxter": {"object": 0.0737, "effect": 9.46e-4, "ur10": 0.0219, "baxter": 0.0202},
    "effect+ur10": {"object": 0.195, "effect": 6.14e-4, "ur10": 0.0163, "baxter": 0.0130},
    "effect+baxter": {"object": 0.226, "effect": 0.0906, "ur10": 0.0173, "baxter": 0.0139},
    "object": {"object": 0.0732, "effect": 1.35e-3, "ur10": 0.0278, "baxter": 0.0262},
    "effect": {"object": 0.199, "effect": 0.0912, "ur10": 0.0159, "baxter": 0.0132},
    "ur10": {"object": 0.229, "effect": 6.29e-4, "ur10": 0.0244, "baxter": 0.0136},
    "baxter": {"object": 0.231, "effect": 0.0898, "ur10": 0.0195, "baxter": 0.0168},
}

# Table II-b (grasp, non-graspable inputs)
GRASP_NOT_GRASPED = {
    "object+effect+baxter": {"object": 0.102, "effect": 4.14e-4, "ur10": 0.0164, "baxter": 0.0129},
    "object+effect": {"object": 0.102, "effect": 4.36e-4, "ur10": 0.0179, "baxter": 0.0149},
    "object+baxter": {"object": 0.1, "effect": 8.43e-4, "ur10": 0.0181, "baxter": 0.0168},
    "effect+baxter": {"object": 0.103, "effect": 3.84e-4, "ur10": 0.0173, "baxter": 0.0139},
    "object": {"object": 0.0991, "effect": 7.2e-4, "ur10": 0.0187, "baxter": 0.0186},
    "effect": {"object": 0.132, "effect": 8.24e-4, "ur10": 0.0159, "baxter": 0.0132},
    "baxter": {"object": 0.101, "effect": 9.94e-4, "ur10": 0.0195, "baxter": 0.0168},
}

# Table IV (insert): model -> output channel -> RMS
BASELINES = {
    "blended-cnmp": {"object": 0.11, "effect": 2.68, "ur10": 0.007},
    "concat-nll-notime": {"object": 0.12, "effect": 6.30, "ur10": 0.084},
    "concat-mse-notime": {"object": 0.12, "effect": 6.424, "ur10": 0.104},
    "concat-nll-time": {"object": 0.15, "effect": 6.09, "ur10": 0.034},
    "concat-mse-time": {"object": 0.12, "effect": 5.38, "ur10": 0.0277},
}

# Table III (roll): initial training objects, new demonstration, (robot-to-robot transfer, direction generalisation)
TRANSFER = [
    (("cuboid", "cylinder", "sphere"), "cone", (True, False)),  # "all objects except cone"
    (("cuboid", "cylinder"), "cone", (True, True)),
    (("cuboid", "cylinder"), "sphere", (False, False)),
    (("cuboid", "cylinder", "sphere"), "cone", (True, True)),
    (("cuboid", "sphere"), "cylinder", (True, True)),
    (("sphere",), "cone", (False, False)),
]
TRANSFER_LABELS = ["all objects except cone", "cuboid, cylinder", "cuboid, cylinder", "cuboid, cylinder, sphere",
                   "cuboid, sphere", "sphere"]

# Paper outcome names -> the paper table of each of our outcome groups
BY_GROUP = {
    "insert": {"all": INSERT},
    "grasp": {"outcome=lifted": GRASP_GRASPED, "outcome=not_lifted": GRASP_NOT_GRASPED},
}
