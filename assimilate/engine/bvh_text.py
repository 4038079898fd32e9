"""The text of a BVH file, checked before Blender's importer reads it (pure Python: no Blender).

Blender's importer (``io_anim_bvh``) stops with a traceback on text it does not expect (a
byte-order mark, a missing word, one or two rotation channels), and silently reads text that is
wrong (NaN values as rest poses, rows beyond or short of the ``Frames:`` count). So a file is read
here first, the way that importer reads it (in the locale's text encoding, any line ending, words
split on white space, keywords in any case, a joint name of several words joined by ``_``), but
only in this form::

    HIERARCHY
    ROOT name
    {
        OFFSET x y z
        CHANNELS n name_1 ... name_n     position channels each at most once; rotation channels
                                         none, or Xrotation, Yrotation and Zrotation once each
        JOINT name { ... }  or  End Site { OFFSET x y z }    (any number, in any order)
    }
    MOTION
    Frames: F
    Frame Time: dt
    F rows of one number per channel

Anything else is refused with one line (:class:`BvhError`) naming the line or frame, and so is a
clip too long to read (:func:`motion.check_state_count`). What passes, Blender's importer reads as
written: :meth:`BvhFile.import_text` is the text to give it when the file itself cannot be (a
byte-order mark, or only some frames wanted).
"""
from __future__ import annotations

import io
import math
import os
import re
from dataclasses import dataclass

import numpy as np

from .messages import quote
from .motion import MotionError, check_state_count

MAX_JOINTS = 1000
# Frames x joints Blender's importer may be given: it holds about 1.25 KB for each, so that a run
# of 29,000 frames of 31 joints at 120 Hz (899,000) peaks at 1.93 GB (motion.MAX_STATES: the stages).
MAX_JOINT_FRAMES = 900_000
MAX_LINE = 1 << 20  # characters: a row of 1000 joints' six channels is about 80,000
MAX_OFFSET = 1e5  # file units: a limb this long is not a person's in any unit (100 m in mm)
MAX_VALUE = 1e6  # a channel value, file units or degrees: 1 km in mm, or 2,800 turns
FRAME_TIME = (1e-4, 1.0)  # s: 1 to 10,000 frames per second
POSITIONS = ("xposition", "yposition", "zposition")
ROTATIONS = ("xrotation", "yrotation", "zrotation")
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
_BOM = b"\xef\xbb\xbf"


class BvhError(ValueError):
    """A BVH file that cannot be read; the message is one line meant for the user."""


@dataclass(frozen=True)
class BvhFile:
    """A checked BVH file: its joints, channels, frames (all, or the ones asked for) and text.

    Attributes:
        path: the file.
        joints: joint names as written (several words joined by ``_``), file order.
        channels: ``"joint channel"`` per value of a row, file order.
        frame_count: frames in the file (the ``Frames:`` count, which its rows agree with).
        frame_time: seconds per frame.
        frames: ``(first, last)`` frame read (1-based, inclusive).
        byte_order_mark: whether the file starts with one (Blender's importer cannot read it).
    """

    path: str
    joints: tuple
    channels: tuple
    frame_count: int
    frame_time: float
    frames: tuple
    byte_order_mark: bool
    _header: tuple  # the lines up to MOTION
    _rows: tuple  # the rows of ``frames``

    @property
    def selected(self) -> bool:
        return self.frames != (1, self.frame_count)

    def import_text(self) -> str | None:
        """The text Blender's importer should read instead of the file (the frames asked for, no
        byte-order mark), or None when the file can be read as it is."""
        if not (self.byte_order_mark or self.selected):
            return None
        first, last = self.frames
        return "\n".join((*self._header, "MOTION", f"Frames: {last - first + 1}",
                          f"Frame Time: {self.frame_time!r}", *self._rows)) + "\n"


def read_bvh(path, *, frames: tuple | None = None, rate: float | None = None) -> BvhFile:
    """Check the BVH file ``path`` (:class:`BvhError` when it cannot be read as one) and return it.

    Args:
        frames: ``(first, last)`` 1-based frames to read (None: all).
        rate: the working state rate (Hz); when given, a clip of more states than
            :data:`motion.MAX_STATES` is refused before its rows are parsed (as is, whatever
            the rate, a clip of more frames x joints than :data:`MAX_JOINT_FRAMES`).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise BvhError(f"BVH file not found: {path}")
    encoding = io.text_encoding(None)  # what Blender's importer reads with (``open(path, 'r')``)
    try:
        with open(path, "rb") as raw:
            mark = raw.read(len(_BOM)) == _BOM
            if not mark:
                raw.seek(0)
            with io.TextIOWrapper(raw, encoding=encoding, newline=None) as file:
                return _Reader(path, file, mark).read(frames, rate)
    except UnicodeDecodeError:
        raise BvhError(f"not a BVH file (its bytes are not {encoding} text): {path}") from None
    except OSError as error:
        raise BvhError(f"BVH file cannot be read ({error.strerror or error}): {path}") from None


class _Reader:
    """One pass over a file's lines (:func:`read_bvh`)."""

    def __init__(self, path: str, file, mark: bool):
        self.path, self.file, self.mark = path, file, mark
        self.line_number, self.lines = 0, []

    def fail(self, what: str):
        raise BvhError(f"BVH line {self.line_number}: {what}: {self.path}")

    def next_words(self, needed: str) -> list:
        """The next non-blank line's words (the line is kept for :meth:`BvhFile.import_text`)."""
        while True:
            line = self._line()
            if line is None:
                self.fail(f"the file ends where {needed} should follow")
            words = line.split()
            if words:
                self.lines.append(line)
                return words

    def _line(self) -> str | None:
        line = self.file.readline(MAX_LINE + 1)
        if not line:
            return None
        self.line_number += 1
        if len(line) > MAX_LINE:
            self.fail(f"the line is longer than {MAX_LINE} characters")
        bad = _CONTROL.search(line)
        if bad:
            self.fail(f"control character {bad.group()!r} in the text")
        return line.rstrip("\n")

    def read(self, frames, rate) -> BvhFile:
        try:
            words = self.next_words("HIERARCHY")
        except BvhError:  # an empty file, or bytes that are not text
            raise BvhError(f"not a BVH file (it is empty or not text; expected HIERARCHY): {self.path}") from None
        if words[0].lower() != "hierarchy" or len(words) != 1:
            raise BvhError(f"not a BVH file (first line is {quote(' '.join(words), 40)}, expected HIERARCHY): "
                           f"{self.path}")
        joints, channels = [], []
        words = self.next_words("ROOT")
        if words[0].lower() != "root":
            self.fail(f"expected ROOT, found {quote(words[0])}")
        self.joint(words, joints, channels)
        words = self.next_words("MOTION")
        if [w.lower() for w in words] != ["motion"]:
            self.fail(f"expected MOTION after the ROOT joint's closing brace, found {quote(' '.join(words))}")
        header = tuple(self.lines[:-1])
        count, frame_time = self.motion_header()
        first, last = self.frames_wanted(frames, count)
        self.check_import_size(last - first + 1, len(joints), first)
        if rate is not None:
            try:
                check_state_count(last - first + 1, 1.0 / frame_time, rate, first)
            except MotionError as error:
                raise BvhError(f"{error}: {self.path}") from None
        rows = self.rows(count, first, last)
        self.values(rows, channels, first)
        return BvhFile(self.path, tuple(joints), tuple(channels), count, frame_time, (first, last), self.mark,
                       header, tuple(rows))

    def joint(self, words: list, joints: list, channels: list) -> None:
        """A ROOT or JOINT block, its first line's ``words`` read (iteratively: any depth)."""
        stack = []  # the joints whose closing brace is still to come
        while True:
            keyword = words[0].lower()
            if keyword in ("root", "joint") and (keyword == "joint") == bool(stack):
                if len(words) < 2:
                    self.fail(f"{words[0]} without a name")
                name = "_".join(words[1:])
                joints.append(name)
                if len(joints) > MAX_JOINTS:
                    self.fail(f"more than {MAX_JOINTS} joints")
                self.brace("{")
                self.offset()
                channels += [f"{name} {channel}" for channel in self.channels(name)]
                stack.append(name)
            elif keyword == "end" and len(words) >= 2 and words[1].lower() == "site" and stack:
                self.brace("{")
                self.offset()
                self.brace("}")
            elif words == ["}"] and stack:
                stack.pop()
                if not stack:
                    return
            else:
                self.fail(f"expected JOINT, End Site or '}}' in joint {quote(stack[-1]) if stack else '?'}, found "
                          f"{quote(' '.join(words))}")
            words = self.next_words("a JOINT, End Site or '}'")

    def brace(self, which: str) -> None:
        words = self.next_words(f"'{which}'")
        if words != [which]:
            self.fail(f"expected '{which}' alone on its line, found {quote(' '.join(words))}")

    def numbers(self, words: list, what: str) -> list:
        try:
            values = [float(w) for w in words]
        except ValueError:
            self.fail(f"{what} has a value that is not a number")
        if not all(math.isfinite(v) for v in values):
            self.fail(f"{what} has a NaN or infinite value")
        return values

    def offset(self) -> None:
        words = self.next_words("OFFSET")
        if words[0].lower() != "offset" or len(words) != 4:
            self.fail(f"expected OFFSET x y z, found {quote(' '.join(words))}")
        values = self.numbers(words[1:], "OFFSET")
        if max(abs(v) for v in values) > MAX_OFFSET:
            self.fail(f"OFFSET {quote(max(values, key=abs))} is longer than any body's bone (|offset| <= "
                      f"{MAX_OFFSET:g} in any unit)")

    def channels(self, joint: str) -> list:
        words = self.next_words("CHANNELS")
        if words[0].lower() != "channels" or len(words) < 2:
            self.fail(f"expected CHANNELS n names... in joint {quote(joint)}, found {quote(' '.join(words))}")
        try:
            count = int(words[1])
        except ValueError:
            count = -1
        names = words[2:]
        if count != len(names):
            self.fail(f"CHANNELS says {quote(words[1])} but names {len(names)} channels")
        lowered = [n.lower() for n in names]
        unknown = [n for n, low in zip(names, lowered) if low not in POSITIONS + ROTATIONS]
        if unknown:
            self.fail(f"unknown channel {quote(unknown[0])} (channels are X/Y/Z position and rotation)")
        if len(set(lowered)) != len(lowered):
            self.fail(f"joint {quote(joint)} names a channel twice")
        rotations = [n for n in lowered if n in ROTATIONS]
        if rotations and len(rotations) != 3:
            self.fail(f"joint {quote(joint)} has {len(rotations)} rotation channel(s); Blender reads none or "
                      "all three")
        return names

    def motion_header(self) -> tuple:
        """``(Frames: count, Frame Time: seconds)``, checked."""
        words = self.next_words("Frames:")
        if len(words) != 2 or words[0].lower() != "frames:":
            self.fail(f"expected 'Frames: n' after MOTION, found {quote(' '.join(words))}")
        try:
            count = int(words[1])
        except ValueError:
            count = -1
        if count < 0:
            self.fail(f"'Frames:' takes a whole number, found {quote(words[1])}")
        if count == 0:
            raise BvhError(f"BVH file has no frames (missing or zero 'Frames:'): {self.path}")
        words = self.next_words("Frame Time:")
        if len(words) != 3 or [w.lower() for w in words[:2]] != ["frame", "time:"]:
            self.fail(f"expected 'Frame Time: seconds' after 'Frames:', found {quote(' '.join(words))}")
        (frame_time,) = self.numbers(words[2:], "Frame Time")
        if not FRAME_TIME[0] <= frame_time <= FRAME_TIME[1]:
            self.fail(f"Frame Time {frame_time:g} s is not {FRAME_TIME[0]:g} to {FRAME_TIME[1]:g} s "
                      f"({1 / FRAME_TIME[1]:g} to {1 / FRAME_TIME[0]:g} frames per second)")
        return count, frame_time

    def check_import_size(self, count: int, joints: int, first: int) -> None:
        """Refuse more frames x joints than :data:`MAX_JOINT_FRAMES`, saying how to cut the clip."""
        if count * joints > MAX_JOINT_FRAMES:
            last = first + MAX_JOINT_FRAMES // joints - 1
            raise BvhError(f"the clip has {count} frames of {joints} joints, more than Blender's importer reads in "
                           f"2 GB ({MAX_JOINT_FRAMES:,} frames x joints): use a part of it, e.g. --frames "
                           f"{first}-{last} (in Blender: the action's Manual Frame Range): {self.path}")

    def frames_wanted(self, frames, count: int) -> tuple:
        if frames is None:
            return 1, count
        first, last = frames
        if not (1 <= first < last <= count):
            raise BvhError(f"--frames {first}-{last} is not within the clip's frames 1 to {count} (at least two): "
                           f"{self.path}")
        return int(first), int(last)

    def rows(self, count: int, first: int, last: int) -> list:
        """The rows of frames ``first..last``; every row is counted against ``Frames:``."""
        kept, seen = [], 0
        while (line := self._line()) is not None:
            if not line.strip():
                continue
            seen += 1
            if first <= seen <= last:
                kept.append(line)
        if seen != count:
            raise BvhError(f"BVH file says 'Frames: {count}' but has {seen} frame rows after 'Frame Time:' "
                           f"(cut short, or rows added): {self.path}")
        return kept

    def values(self, rows: list, channels: list, first: int) -> None:
        """Refuse rows of the wrong length, values that are not numbers, NaN, infinite or beyond
        :data:`MAX_VALUE` (naming the frame and the channel)."""
        width = len(channels)
        words = []
        for frame, row in enumerate(rows, start=first):
            row_words = row.split()
            if len(row_words) != width:
                raise BvhError(f"BVH frame {frame} has {len(row_words)} values for {width} channels: {self.path}")
            words += row_words
        try:
            values = np.array(words, dtype=float).reshape(len(rows), width)
        except ValueError:
            for frame, row in enumerate(rows, start=first):
                try:
                    [float(word) for word in row.split()]
                except ValueError:
                    raise BvhError(f"BVH frame {frame} has a value that is not a number: {self.path}") from None
            raise
        bad = ~np.isfinite(values)
        if bad.any():
            frame, channel = np.argwhere(bad)[0]
            raise BvhError(f"BVH frame {first + frame} has a NaN or infinite value ({channels[channel]}): {self.path}")
        large = np.abs(values) > MAX_VALUE
        if large.any():
            frame, channel = np.argwhere(large)[0]
            raise BvhError(f"BVH frame {first + frame}: {channels[channel]} is {values[frame, channel]:.3g}, beyond "
                           f"any capture (|value| <= {MAX_VALUE:g} in any unit): {self.path}")
