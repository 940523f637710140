"""Change a gain and compare: `python -m usps.examples.change_a_gain`.

Fig. 2(a) with (18) at the paper's k_c1 = 2 and at k_c1 = 4: the stiffer position loop settles sooner and
swings the payload further.
"""

from usps import sim
from usps.analysis import metrics


def compare(kc1_values: tuple[float, ...] = (2.0, 4.0), duration: float = 30.0) -> dict[float, tuple[float, float]]:
    """{k_c1: (settling time of the slowest axis (s), max swing (deg))}."""
    out = {}
    for kc1 in kc1_values:
        r = sim.simulate("fig2a", "pd", gains={"kc1": kc1}, duration=duration)
        m = metrics.summary(r)
        out[kc1] = (max(m["settling_time_s"]), m["max_swing_deg"])
    return out


if __name__ == "__main__":
    for kc1, (ts, swing) in compare().items():
        print(f"k_c1 = {kc1:g}: settles in {ts:.1f} s, max swing {swing:.2f} deg")
