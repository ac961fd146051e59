"""Detection delay against the first contact, the one rule for simulate, reproduce and tune.

A detection can only be caused by a contact that has begun: a detection before the first
contact (or in a run without any contact) is a false alarm, never a negative delay. The delay
is that of the first detection at or after the first contact.
"""

from __future__ import annotations

from typing import Iterable, Optional


def detection_delay(t_detections: Iterable[float], t_first_contact: Optional[float]) -> dict:
    """t_detections: the times [s] at which the detector raised its flag, in any order;
    t_first_contact: the first contact's time [s], None when nothing touched. Returns

      false_alarms          detections before the first contact (all of them without contact)
      first_false_alarm_s   the earliest of those, None when there is none
      detection_s           the first detection at or after the first contact, None: missed / no contact
      delay_s               detection_s - t_first_contact (>= 0), None when detection_s is None
    """
    times = sorted(float(t) for t in t_detections)
    if t_first_contact is None:
        early, late = times, []
    else:
        early = [t for t in times if t < t_first_contact]
        late = [t for t in times if t >= t_first_contact]
    detection = late[0] if late else None
    return {"false_alarms": len(early), "first_false_alarm_s": early[0] if early else None,
            "detection_s": detection,
            "delay_s": None if detection is None else detection - float(t_first_contact)}
