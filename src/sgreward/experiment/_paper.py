"""The paper's published numbers (Tables 4-7), for comparison with a reproduction."""

from __future__ import annotations

__all__ = ["PAPER_EVALUATIONS", "PAPER_REWARDS", "manual2_noise_free"]

#: Tables 4 and 5: reward of each branch action per design.
PAPER_REWARDS: dict[str, dict[str, float]] = {
    "Manual1": {
        "((3,b),up)": -0.65,
        "((5,b),down)": -0.35,
        "((3,f),up)": -0.35,
        "((5,f),down)": -0.65,
    },
    "Manual2": {
        "((3,b),up)": -0.500796,
        "((5,b),down)": -0.341027,
        "((3,f),up)": -0.307131,
        "((5,f),down)": -0.509011,
    },
    "PrevSGR": {
        "((3,b),up)": -0.756178,
        "((5,b),down)": -0.874597,
        "((3,f),up)": -0.639627,
        "((5,f),down)": -0.824031,
    },
    "PropSGR": {
        "((3,b),up)": -1.017360,
        "((5,b),down)": -0.688434,
        "((3,f),up)": -0.635723,
        "((5,f),down)": -0.993790,
    },
}

#: Tables 6 and 7: sensor evaluations M_E (vibration, temperature, collision).
PAPER_EVALUATIONS: dict[str, dict[str, tuple[float, float, float]]] = {
    "PrevSGR": {
        "((3,b),up)": (0.115371, 0.196597, 0.5),
        "((5,b),down)": (0.0877015, 0.5, 0.5),
        "((3,f),up)": (0.5, 0.205187, 0.5),
        "((5,f),down)": (0.0665316, 0.218741, 0.5),
    },
    "PropSGR": {
        "((3,b),up)": (0.155395, 0.213625, 0.5),
        "((5,b),down)": (0.106486, 0.5, 0.5),
        "((3,f),up)": (0.5, 0.203711, 0.5),
        "((5,f),down)": (0.129237, 0.301062, 0.5),
    },
}


def manual2_noise_free(uneven: bool, hot: bool, r_step: float = -0.05) -> float:
    """Eqs. 26-28 with the noise of Eq. 20 at its mean: vibration 8 or 2, temperature 70 or 20."""
    vib = 8.0 if uneven else 2.0
    temp = 70.0 if hot else 20.0
    return r_step - 0.3 * vib / 10.0 - 0.3 * temp / 100.0
