"""The identities' side-by-side table (docs/identities.md, from ``autopilot.shell.counterparts``) holds: every core
mode has a number in an identity or a stated absence, and an absent one is refused there through the command
handler; every command the handler serves has its row, and the generated page shows every mode of both tables."""

from __future__ import annotations

import pytest

from autopilot.core.mode_table import ARDUCOPTER_MODES, PX4_MODES
from autopilot.core.records import Mode
from autopilot.shell import counterparts
from autopilot.shell.identity import Identity
from autopilot.wire.dialect import MAV

from .shell_rig import Rig

pytestmark = pytest.mark.unit

CUSTOM = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_every_core_mode_has_a_number_or_a_stated_absence_in_each_identity():
    for table in counterparts.TABLES:
        for mode in Mode:
            assert mode in table or (table.identity, mode) in counterparts.NOT_IN, (table.identity, mode)
    assert set(counterparts.BEHAVIOUR) == set(Mode)


@pytest.mark.parametrize("identity, other", [(Identity.ARDUCOPTER, PX4_MODES), (Identity.PX4, ARDUCOPTER_MODES)])
def test_a_mode_of_the_other_identity_missing_here_is_refused_with_the_stated_text(identity, other):
    rig = Rig(identity=identity).ready()
    here = identity.modes
    for entry in other.entries:
        if entry.mode in here:
            continue
        rig.send(rig.gcs_mav.set_mode_encode(1, CUSTOM, entry.number))
        assert rig.core.mode == Mode.GUIDED  # unchanged
        texts = [t for _, t in rig.core.drain_events()]
        assert not any(entry.name in t for t in texts)
    # and by DO_SET_MODE, with the refusal text the page states
    number = max(e.number for e in other.entries if e.mode not in here)
    p2, p3 = (number, 0) if identity is Identity.ARDUCOPTER else ((number >> 16) & 0xFF, number >> 24)
    result, reason = rig.command(MAV.MAV_CMD_DO_SET_MODE, CUSTOM, p2, p3)
    assert result == MAV.MAV_RESULT_DENIED and reason.startswith("Mode: ") and "unknown" in reason


def test_every_served_command_has_its_row():
    for identity in (Identity.ARDUCOPTER, Identity.PX4):
        assert set(Rig(identity=identity).commands.table) == set(counterparts.COMMANDS)


def test_the_page_shows_every_mode_of_both_tables():
    page = counterparts.markdown()
    for table in counterparts.TABLES:
        for e in table.entries:
            assert f"{e.name} ({e.number})" in page
