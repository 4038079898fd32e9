"""Broken BVH texts and presets for the fuzz tests (engine and Blender): a valid document, then
truncations, swapped and deleted tokens, random bytes and extreme numbers, from a seeded generator."""
from __future__ import annotations

import json
import random
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"

EXTREME = ["1e308", "-1e308", "1e-308", "1e400", "-1e400", "nan", "NaN", "inf", "-Infinity", "0", "-0", "1" * 400,
           "9" * 5000, "1e6", "1000001", "0x10", "1_0", "1,5", "", "--1", "1e", ".", "\u0661\u0662"]


def small_bvh(frames: int = 12) -> str:
    """A valid five-joint BVH (Y up, cm) of ``frames`` frames."""
    rows = []
    for f in range(frames):
        rows.append(" ".join(f"{v:.3f}" for v in (0.5 * f, 90.0, 0.0, f, 2.0 * f, 0.0, 5.0, 0.0, f, 0.0, -f, 0.0,
                                                    1.0, 2.0, 3.0)))
    return "\n".join([
        "HIERARCHY", "ROOT Hips", "{", "\tOFFSET 0.0 0.0 0.0",
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "\tJOINT Spine", "\t{", "\t\tOFFSET 0.0 10.0 0.0", "\t\tCHANNELS 3 Zrotation Xrotation Yrotation",
        "\t\tJOINT Head", "\t\t{", "\t\t\tOFFSET 0.0 40.0 0.0", "\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation",
        "\t\t\tEnd Site", "\t\t\t{", "\t\t\t\tOFFSET 0.0 20.0 0.0", "\t\t\t}", "\t\t}", "\t}",
        "\tJOINT LeftUpLeg", "\t{", "\t\tOFFSET 10.0 0.0 0.0", "\t\tCHANNELS 3 Zrotation Xrotation Yrotation",
        "\t\tEnd Site", "\t\t{", "\t\t\tOFFSET 0.0 -80.0 0.0", "\t\t}", "\t}",
        "\tJOINT RightUpLeg", "\t{", "\t\tOFFSET -10.0 0.0 0.0", "\t\tCHANNELS 0",
        "\t\tEnd Site", "\t\t{", "\t\t\tOFFSET 0.0 -80.0 0.0", "\t\t}", "\t}",
        "}", "MOTION", f"Frames: {frames}", "Frame Time: 0.033333", *rows]) + "\n"


def walk_bvh(frames: int = 40) -> str:
    """The bundled walk cut to its first ``frames`` frames (a real capture's header)."""
    text = WALK.read_text().replace("\r\n", "\n")
    head, motion = text.split("MOTION\n", 1)
    rows = motion.splitlines()[2:2 + frames]
    return head + f"MOTION\nFrames: {frames}\nFrame Time: 0.008333\n" + "\n".join(rows) + "\n"


def _tokens(text: str) -> list:
    return text.split(" ")


def broken_bvh(rng: random.Random, base: str) -> bytes:
    """One broken (or, by chance, still valid) variant of the BVH text ``base``."""
    kind = rng.randrange(12)
    data = base.encode()
    lines = base.split("\n")
    if kind == 0:  # cut anywhere
        return data[:rng.randrange(len(data))]
    if kind == 1:  # two words swapped
        words = _tokens(base)
        i, j = rng.randrange(len(words)), rng.randrange(len(words))
        words[i], words[j] = words[j], words[i]
        return " ".join(words).encode()
    if kind == 2:  # a line deleted or repeated
        n = rng.randrange(len(lines))
        lines[n:n + 1] = [] if rng.random() < 0.5 else [lines[n], lines[n]]
        return "\n".join(lines).encode()
    if kind == 3:  # random bytes in place of some
        at = rng.randrange(len(data))
        return data[:at] + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8))) + data[at + rng.randrange(8):]
    if kind == 4:  # an extreme number in place of one
        words = _tokens(base)
        numbers = [i for i, w in enumerate(words) if w.strip().replace(".", "", 1).replace("-", "", 1).isdigit()]
        words[rng.choice(numbers)] = rng.choice(EXTREME)
        return " ".join(words).encode()
    if kind == 5:  # the Frames: count off
        return base.replace("Frames: ", f"Frames: {rng.choice(['-', '+', '', '1', '0', '00'])}", 1).encode() \
            if rng.random() < 0.5 else base.replace("\nFrame Time", f"\n{lines[-2]}\nFrame Time", 1).encode()
    if kind == 6:  # a keyword changed
        words = ["ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "MOTION", "{", "}", "Frames:", "Xrotation",
                 "Yposition", "HIERARCHY"]
        old, new = rng.choice(words), rng.choice(words + ["root", "joint", "offset", "Wrotation", ""])
        return base.replace(old, new, 1).encode()
    if kind == 7:  # a byte-order mark, or another encoding's bytes
        return rng.choice([b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff", b"\x00"]) + data
    if kind == 8:  # nothing but noise
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 400)))
    if kind == 9:  # a row too short or too long
        rows = [i for i, line in enumerate(lines) if line and line[0] in "-0123456789"]
        n = rng.choice(rows)
        values = lines[n].split()
        lines[n] = " ".join(values[:-1] if rng.random() < 0.5 else values + ["0.0"])
        return "\n".join(lines).encode()
    if kind == 10:  # other line endings, tabs, control characters
        return base.replace("\n", rng.choice(["\r\n", "\r", "\n\n", "\x0b", "\x85", "\u2028"]), rng.choice([1, -1])
                            ).encode()
    deep = rng.choice([3, 200, 2000])  # joints nested deep, or a joint's channels doubled
    if rng.random() < 0.5:
        return base.replace("CHANNELS 3 Zrotation Xrotation Yrotation",
                            rng.choice(["CHANNELS 2 Zrotation Xrotation", "CHANNELS 4 Zrotation Xrotation Yrotation "
                                        "Xrotation", "CHANNELS 1 Zrotation", "CHANNELS 3 Zrotation Xrotation"]),
                            1).encode()
    chain = "".join(f"JOINT j{n}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n" for n in range(deep)) + "}\n" * deep
    return base.replace("\tJOINT Spine", chain + "\tJOINT Spine", 1).encode()


def broken_preset(rng: random.Random) -> bytes:
    """One broken (or, by chance, still valid) preset document."""
    base = json.loads((REPO / "presets" / rng.choice(["heavy.json", "child.json", "strong-muscles.json"])).read_text())
    kind = rng.randrange(9)
    text = json.dumps(base)
    if kind == 0:
        return text.encode()[:rng.randrange(len(text))]
    if kind == 1:
        words = text.split(" ")
        i, j = rng.randrange(len(words)), rng.randrange(len(words))
        words[i], words[j] = words[j], words[i]
        return " ".join(words).encode()
    if kind == 2:
        at = rng.randrange(len(text))
        return text.encode()[:at] + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 6))) + text.encode()[at:]
    if kind in (3, 4):  # an extreme number for a value
        part = rng.choice(list(base["parts"]))
        key = rng.choice(["mass_kg", "height_m", "C_m", "C_b", "mass_share", "length_m"])
        literal = rng.choice(["1e308", "-1e308", "1e-308", "1e400", "NaN", "Infinity", "-Infinity", "0", "-0.0",
                              "1" * 5000, "1e-3", "1e3", "true", "null", '"2"', "[1]", "{}"])
        if key in ("mass_kg", "height_m"):
            base[key] = "@@"
        else:
            base["parts"][part][key] = "@@"
        return json.dumps(base).replace('"@@"', literal).encode()
    if kind == 5:  # nesting far deeper than a preset
        depth = rng.choice([9, 100, 100_000])
        return ("[" * depth + "]" * depth).encode() if rng.random() < 0.5 else \
            text.replace('"parts": ', '"parts": ' + '{"a": ' * depth, 1).encode() + b"}" * depth
    if kind == 6:  # a long list or string where a number goes
        base["mass_kg"] = [1.5] * rng.choice([10, 50_000]) if rng.random() < 0.5 else "x" * 50_000
        return json.dumps(base).encode()
    if kind == 7:  # unknown names and types
        base["parts"][rng.choice(["wing_l", "head"])] = rng.choice([{"C_m": 1.0}, {"strength": 2}, 1.0, None])
        base[rng.choice(["weight", "Name", "parts"])] = rng.choice([[], "", {"tail": {}}, None, 3])
        return json.dumps(base).encode()
    return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200)))
