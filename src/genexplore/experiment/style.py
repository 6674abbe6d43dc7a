"""How reward settings look in figures and tables: their legend names and line colours."""

from __future__ import annotations

from typing import Sequence

REWARD_COLOURS = {"constant": "tab:gray", "visible": "tab:blue", "generative": "tab:red",
                  "generative-paper": "tab:orange"}
REWARD_LABELS = {"constant": "Constant", "visible": "Visible Entropy", "generative": "Generative Entropy",
                 "generative-paper": "Generative Entropy (paper's belief)"}
#: Colours for rewards without a fixed one (any name registered in genexplore.allocation.rewards).
_SPARE_COLOURS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                  "tab:cyan", "black")


def reward_label(reward: str) -> str:
    """The legend label of a reward: the paper's name, or the registered name itself."""
    return REWARD_LABELS.get(reward, reward)


def reward_colours(rewards: Sequence[str]) -> dict[str, str]:
    """A colour per reward: the fixed ones of :data:`REWARD_COLOURS`, then unused spare colours
    in the order given, so two new rewards in one figure never share a colour (line and band
    must also share one, which matplotlib's automatic cycle would not give)."""
    out = {r: REWARD_COLOURS[r] for r in rewards if r in REWARD_COLOURS}
    spare = [c for c in _SPARE_COLOURS if c not in out.values()]
    for i, r in enumerate([r for r in dict.fromkeys(rewards) if r not in out]):
        out[r] = spare[i % len(spare)]
    return out
