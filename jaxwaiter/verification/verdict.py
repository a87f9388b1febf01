"""Whether the cups held: a verification's figures against thresholds, per case and in one line.

A case holds when no cup fell and every cup's largest slip, tilt and twist stay within the
thresholds. Otherwise its verdict is "falls" where a cup fell, else the figure furthest past its
threshold (as a ratio): "slips", "tips" (tilt) or "twists".
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import field_error


@dataclasses.dataclass(frozen=True)
class Thresholds:
    """Largest motion of a cup on the tray that still counts as held."""

    slip_mm: float = 1.0
    """Largest distance (mm) the footprint centre may move on the tray."""
    tilt_deg: float = 1.0
    """Largest tilt (deg) of the cup axis from the tray normal."""
    twist_deg: float = 1.0
    """Largest rotation (deg) about the tray normal relative to the tray."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise field_error(f"threshold {f.name}", v, "a positive finite number")


@dataclasses.dataclass(frozen=True)
class CaseVerdict:
    """The verdict of one simulated case."""

    case: int
    """Index of the case in the verification."""
    word: str
    """'holds', 'falls', 'tips', 'slips' or 'twists'."""
    text: str
    """One line: the worst figure of each kind, its cup and the threshold."""

    @property
    def holds(self) -> bool:
        """True when every cup held."""
        return self.word == "holds"


def case_verdict(res, b: int, th: Thresholds = Thresholds()) -> CaseVerdict:
    """The verdict of case ``b`` of a ``Verification``."""
    names = res.cup_names
    fig = {key: np.asarray(getattr(res, key)[b], dtype=float) for key in ("slip_mm", "tilt_deg", "twist_deg")}
    fallen = np.asarray(res.fallen[b], dtype=bool)

    def worst(key, unit, limit):
        i = int(np.argmax(fig[key]))
        v = fig[key][i]
        return v > limit, f"{key.split('_')[0]} {v:.3g} {unit} ({names[i]}) {'>' if v > limit else '<='} {limit:g} {unit}"

    slip_bad, slip = worst("slip_mm", "mm", th.slip_mm)
    tilt_bad, tilt = worst("tilt_deg", "deg", th.tilt_deg)
    twist_bad, twist = worst("twist_deg", "deg", th.twist_deg)
    fell = f"fallen: {', '.join(n for n, f in zip(names, fallen) if f)}" if fallen.any() else "none fallen"
    ratios = {"slips": np.max(fig["slip_mm"]) / th.slip_mm, "tips": np.max(fig["tilt_deg"]) / th.tilt_deg,
              "twists": np.max(fig["twist_deg"]) / th.twist_deg}
    worst_word = max(ratios, key=ratios.get)
    word = "falls" if fallen.any() else worst_word if (slip_bad or tilt_bad or twist_bad) else "holds"
    return CaseVerdict(b, word, f"{word} — worst {slip}, {tilt}, {twist}, {fell}")


def verdict(res, th: Thresholds = Thresholds()) -> tuple[bool, str]:
    """(every case holds, one line) for a ``Verification``: the nominal case's verdict, or for a
    sweep how many cases hold and the verdict of the worst (largest slip) failing case."""
    cases = [case_verdict(res, b, th) for b in range(res.cases.n_cases)]
    if len(cases) == 1:
        return cases[0].holds, f"verdict: {cases[0].text}"
    bad = [c for c in cases if not c.holds]
    if not bad:
        b = int(np.argmax(np.max(np.asarray(res.slip_mm), axis=1)))
        return True, f"verdict: holds in all {len(cases)} cases — case {b}: {cases[b].text.split(' — ', 1)[1]}"
    worst = max(bad, key=lambda c: float(np.max(np.asarray(res.slip_mm)[c.case])))
    return False, (f"verdict: does not hold in {len(bad)} of {len(cases)} cases (cases {', '.join(str(c.case) for c in bad)}); "
                   f"case {worst.case} {worst.text}")
