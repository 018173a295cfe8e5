"""smart_common.reasons mirrors smart_msgs/msg/Reason.msg exactly."""

from pathlib import Path
import re

from smart_common.reasons import Reason

MSG = Path(__file__).resolve().parents[2] / 'smart_msgs' / 'msg' / 'Reason.msg'


def test_reason_values_equal_the_message_constants():
    constants = {m.group(1): int(m.group(2))
                 for m in re.finditer(r'^uint8 ([A-Z_]+)=(\d+)$', MSG.read_text(), re.MULTILINE)}
    assert constants, 'no constants found in Reason.msg'
    assert constants == {r.name: r.value for r in Reason}
