"""A simulated still hold is one scene (``simulate --trajectory still``): the socket, its inlet's make
and the light stay for the hold's 30 frames, only each frame's noise changes; the next hold is the
next scene. Averaging frames over a hold whose chamfer or lamp changed every frame would measure
nothing a robot sees."""

from __future__ import annotations

import json

import numpy as np

from ccs_pose.sim import simulate_dataset
from ccs_pose.sim.simulate import STILL_HOLD


def test_a_still_hold_keeps_its_lighting_and_make_and_the_next_hold_changes_them(tmp_path):
    names = simulate_dataset(tmp_path, STILL_HOLD + 2, seed=4203, conditions=["led", "dark"], trajectory="still",
                             families=["housing"], boxes_always=True)
    truths = [json.loads((tmp_path / "gt" / f"{n}.json").read_text()) for n in names]
    hold, after = truths[:STILL_HOLD], truths[STILL_HOLD:]
    assert {t["condition"] for t in hold} == {"led"} and {t["condition"] for t in after} == {"dark"}
    assert all(t["variant"] == hold[0]["variant"] and t["R"] == hold[0]["R"] for t in hold)
    assert after[0]["variant"] != hold[0]["variant"]  # another inlet of the family
    a, b = (np.load(tmp_path / f"{n}_depth.npy") for n in names[:2])
    assert not np.array_equal(a, b)  # each frame its own noise
