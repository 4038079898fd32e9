"""Character presets: the paper's standard character, the shipped presets, and refusal of bad ones."""
import dataclasses
import json
import math

import pytest

from assimilate.engine.parts import PART_NAMES, PRESET_DIR, PartParameters, PresetError, list_presets, \
    load_preset, preset_from_json, proportions_note, standard_preset

# METHOD.md, Fig. 4 of the paper: part -> (kg, share, length m). Limb rows are per side.
FIG4 = {"head": (7.8, 0.130, 0.18), "thoracic": (14.40, 0.240, 0.27), "lumbar": (7.44, 0.124, 0.13),
        "pelvis": (6.60, 0.110, 0.24), "upperarm": (1.80, 0.030, 0.29), "forearm": (0.60, 0.010, 0.29),
        "hand": (0.48, 0.008, 0.11), "thigh": (6.00, 0.100, 0.43), "calf": (2.40, 0.040, 0.52),
        "foot": (0.60, 0.010, 0.14)}


def row(part):
    return FIG4[part[:-2] if part.endswith(("_l", "_r")) else part]


def test_the_part_names_are_the_papers_16_parts():
    sided = [f"{k}_{s}" for k in ("upperarm", "forearm", "hand", "thigh", "calf", "foot") for s in "lr"]
    assert sorted(PART_NAMES) == sorted(["head", "thoracic", "lumbar", "pelvis"] + sided)


@pytest.mark.parametrize("preset", [standard_preset(), load_preset("standard")], ids=["built-in", "file"])
def test_standard_preset_is_fig4(preset):
    assert preset.mass == 60.0
    assert preset.height == 1.85
    assert set(preset.parts) == set(PART_NAMES)
    for part, p in preset.parts.items():
        kg, share, length = row(part)
        assert preset.part_mass(part) == pytest.approx(kg, abs=1e-12), part
        assert p.mass_share == pytest.approx(share, abs=1e-12), part
        assert p.length == pytest.approx(length, abs=1e-12), part
        assert p.C_m == 1.0 and p.C_b == 1.0
    assert math.fsum(p.mass_share for p in preset.parts.values()) == pytest.approx(1.0, abs=1e-12)
    assert math.fsum(preset.part_mass(part) for part in PART_NAMES) == pytest.approx(60.0, abs=1e-12)


def test_shipped_presets_load():
    assert {"standard", "strong-muscles", "weak-segments"} <= set(list_presets())
    for name in list_presets():
        preset = load_preset(name)
        assert preset.name == name
    for name in ("standard", "strong-muscles", "weak-segments"):  # the paper's three: its 60 kg, 1.85 m body
        preset = load_preset(name)
        assert preset.mass == 60.0 and preset.height == 1.85
    strong = load_preset("strong-muscles")
    weak = load_preset("weak-segments")
    assert all(p.C_m == 2.0 and p.C_b == 1.0 for p in strong.parts.values())
    assert all(p.C_m == 1.0 and p.C_b == 0.5 for p in weak.parts.values())
    standard = standard_preset()
    for preset in (strong, weak):  # only the strengths differ from the standard character
        for part in PART_NAMES:
            assert preset.parts[part].mass_share == pytest.approx(standard.parts[part].mass_share, abs=1e-9)
            assert preset.parts[part].length == standard.parts[part].length


def test_load_by_path_and_round_trip(tmp_path):
    data = standard_preset().with_strengths(C_m={"thigh_l": 1.5}).to_json()
    data["name"] = "custom"
    path = tmp_path / "custom.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    preset = load_preset(path)
    assert preset.name == "custom" and preset.parts["thigh_l"].C_m == 1.5
    assert load_preset(str(path)).parts["thigh_r"].C_m == 1.0


def test_an_exact_document_reads_back_as_an_equal_preset():
    """to_json rounds mass shares for people (0.24000000000000002 -> 0.24); exact keeps them."""
    preset = standard_preset().with_strengths(C_m={"thigh_l": 1.5})
    assert preset_from_json(preset.to_json()) != preset  # the built-in shares are 14.4 / 60 ...
    assert preset_from_json(json.loads(json.dumps(preset.to_json(exact=True)))) == preset
    panel = preset_from_json({"name": "odd", "height_m": None, "parts": {"head": {"mass_share": 0.13 + 1e-7},
                                                                         "thoracic": {"mass_share": 0.24 - 1e-7}}})
    assert preset_from_json(json.loads(json.dumps(panel.to_json(exact=True)))) == panel


def test_missing_fields_take_the_standard_values():
    preset = preset_from_json({"name": "light", "mass_kg": 45, "height_m": None,
                               "parts": {"hand_l": {"C_b": 0.7}}})
    assert preset.mass == 45.0 and preset.height is None
    assert preset.parts["hand_l"].C_b == 0.7 and preset.parts["hand_l"].C_m == 1.0
    assert preset.parts["hand_l"].mass_share == pytest.approx(0.008)
    assert preset.part_mass("thoracic") == pytest.approx(45 * 0.24)


def write(tmp_path, text, name="bad.json"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("text", [
    "{'name': 'x'}",
    '{"name": "x",}',
    "",
    "import os\nos.system('touch PWNED')\n",
    "__import__('os').system('touch PWNED')",
    '{"name": "x", "mass_kg": 60 + 1}',
])
def test_invalid_json_is_refused_and_never_executed(tmp_path, monkeypatch, text):
    monkeypatch.chdir(tmp_path)
    path = write(tmp_path, text)
    with pytest.raises(PresetError, match="bad.json: not a valid JSON preset"):
        load_preset(path)
    assert not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("text", ["[1, 2]", '"standard"', "60", "null"])
def test_a_json_that_is_not_an_object_is_refused(tmp_path, text):
    with pytest.raises(PresetError, match="bad.json: a preset must be a JSON object"):
        load_preset(write(tmp_path, text))


@pytest.mark.parametrize("doc, message", [
    ({"name": "x", "parts": {"tail": {"C_m": 1.0}}}, "unknown part 'tail'"),
    ({"name": "x", "parts": {"upperarm": {"C_m": 1.0}}}, "unknown part 'upperarm'"),  # needs a side
    ({"name": "x", "weight": 60}, "unknown key(s) 'weight'"),
    ({"name": "x", "parts": {"head": {"C_m": 1.0, "strength": 2}}}, "part head has unknown key(s) 'strength'"),
    ({"name": "x", "parts": {"head": {"C_m": 0.0}}}, "head.C_m must be a number from 0.01 to 100, got 0.0"),
    ({"name": "x", "parts": {"head": {"C_b": -1}}}, "head.C_b must be a number from 0.01 to 100, got -1"),
    ({"name": "x", "parts": {"head": {"C_m": "2"}}}, "head.C_m must be a number, got '2'"),
    ({"name": "x", "parts": {"head": {"C_m": True}}}, "head.C_m must be a number, got True"),
    ({"name": "x", "parts": {"head": {"C_m": None}}}, "head.C_m must be a number, got None"),
    ({"name": "x", "mass_kg": "60"}, "mass_kg must be a number"),
    ({"name": "x", "mass_kg": 0}, "mass_kg must be a number from 1 to 1000"),
    ({"name": "x", "height_m": -1.8}, "height_m must be a number from 0.3 to 3"),
    ({"name": "x", "parts": []}, "'parts' must be an object"),
    ({"name": "x", "parts": {"head": 1.0}}, "part head must be an object"),
    ({"name": "", "mass_kg": 60}, "'name' must be a non-empty string"),
    ({"name": 3}, "'name' must be a non-empty string"),
    ({"name": "x", "description": 5}, "'description' must be a string"),
])
def test_bad_values_are_refused_with_a_clear_message(doc, message):
    with pytest.raises(PresetError) as error:
        preset_from_json(doc, origin="my.json")
    assert message in str(error.value)
    assert str(error.value).startswith("my.json: ")
    assert "\n" not in str(error.value)


def test_unknown_part_message_lists_the_parts():
    with pytest.raises(PresetError) as error:
        preset_from_json({"name": "x", "parts": {"wing_l": {}}})
    for part in PART_NAMES:
        assert part in str(error.value)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
@pytest.mark.parametrize("where", ["mass", "C_m", "share"])
def test_nan_and_infinity_are_refused(tmp_path, literal, where):
    # Python's json accepts these literals, so the check has to be ours.
    part = {"C_m": f"@{literal}@"} if where == "C_m" else {"mass_share": f"@{literal}@"}
    doc = {"name": "x", "parts": {"head": part}} if where != "mass" else {"name": "x", "mass_kg": f"@{literal}@"}
    text = json.dumps(doc).replace(f'"@{literal}@"', literal)
    assert not isinstance(json.loads(text), str)  # the literal really parses
    with pytest.raises(PresetError, match="must be a number from"):
        load_preset(write(tmp_path, text))


def test_shares_must_add_up_to_one():
    with pytest.raises(PresetError, match=r"mass shares add up to 1\.0200, not 1"):
        preset_from_json({"name": "x", "parts": {"head": {"mass_share": 0.15}}})
    with pytest.raises(PresetError, match=r"mass shares add up to 0\.9900, not 1"):
        preset_from_json({"name": "x", "parts": {"thigh_l": {"mass_share": 0.09}}})
    # moving mass between parts keeps the total
    preset = preset_from_json({"name": "x", "parts": {"head": {"mass_share": 0.12}, "thoracic": {"mass_share": 0.25}}})
    assert preset.part_mass("head") == pytest.approx(7.2)


def test_unknown_preset_name_lists_the_known_ones():
    with pytest.raises(PresetError) as error:
        load_preset("olympic-sprinter")
    message = str(error.value)
    assert "unknown preset 'olympic-sprinter'" in message
    for name in ("standard", "strong-muscles", "weak-segments"):
        assert name in message


def test_missing_preset_file(tmp_path):
    with pytest.raises(PresetError, match="preset file not found"):
        load_preset(tmp_path / "nowhere.json")


def test_with_strengths_replaces_and_validates():
    base = standard_preset()
    changed = base.with_strengths(C_m={"thigh_l": 2.0, "thigh_r": 2}, C_b={"pelvis": 0.5})
    assert changed.parts["thigh_l"].C_m == 2.0 and changed.parts["thigh_r"].C_m == 2.0
    assert changed.parts["pelvis"].C_b == 0.5 and changed.parts["pelvis"].C_m == 1.0
    assert changed.parts["head"] == base.parts["head"]
    assert base.parts["thigh_l"].C_m == 1.0  # the original is untouched
    with pytest.raises(PresetError, match="unknown part 'knee_l'"):
        base.with_strengths(C_m={"knee_l": 2.0})
    for bad in (0.0, -2.0, float("nan"), float("inf"), "2", None, True):
        with pytest.raises(PresetError, match="C_b of hand_r must be"):
            base.with_strengths(C_b={"hand_r": bad})


def test_shipped_preset_files_are_plain_json_objects():
    for path in sorted(PRESET_DIR.glob("*.json")):
        data = json.loads(path.read_text(encoding="utf-8"))
        assert isinstance(data, dict) and data["name"] == path.stem
        preset_from_json(data, origin=path.name)


def test_only_a_preset_of_other_proportions_gets_a_note_naming_its_odd_parts():
    note = proportions_note(load_preset("child"), "Hero")
    assert "calf 0.91, thigh 0.91" in note and "the bones of Hero" in note  # legs x0.62, the rest x0.68
    for name in set(list_presets()) - {"child"}:  # the others are the standard's shape at their own size
        assert proportions_note(load_preset(name), "Hero") is None, name
    standard = standard_preset()
    parts = dict(standard.parts)
    parts["upperarm_l"] = PartParameters(parts["upperarm_l"].mass_share, parts["upperarm_l"].length * 1.1)
    note = proportions_note(dataclasses.replace(standard, name="long arm", parts=parts), "Hero")
    assert note.startswith("long arm: its proportions (upperarm 1.10 x")


@pytest.mark.parametrize("text, message", [
    ('{"name": "x", "mass_kg": 1e308}', "mass_kg must be a number from 1 to 1000, got 1e+308"),
    ('{"name": "x", "mass_kg": 0.5}', "mass_kg must be a number from 1 to 1000"),
    ('{"name": "x", "height_m": 4}', "height_m must be a number from 0.3 to 3"),
    ('{"name": "x", "parts": {"head": {"C_m": 1e308}}}', "head.C_m must be a number from 0.01 to 100"),
    ('{"name": "x", "parts": {"head": {"C_b": 1e-308}}}', "head.C_b must be a number from 0.01 to 100"),
    ('{"name": "x", "parts": {"head": {"length_m": 30}}}', "head.length_m must be a number from 0.001 to 3"),
    ('{"name": "x", "mass_kg": ' + "9" * 400 + "}", "mass_kg must be a number from 1 to 1000"),  # no float holds it
    ('{"name": "x", "mass_kg": ' + "9" * 5000 + "}", "not a valid JSON preset (Exceeds the limit"),
    ('{"name": "x", "parts": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested more than 8 levels deep"),
    ('{"name": "' + "n" * 64 + '"}', "'name' must be a non-empty string of at most 63 characters"),
])
def test_a_preset_outside_a_persons_bounds_is_refused(tmp_path, text, message):
    with pytest.raises(PresetError) as error:
        load_preset(write(tmp_path, text))
    assert message in str(error.value) and len(str(error.value)) < 250


def test_a_preset_larger_than_1_mb_is_refused_unread_and_a_message_quotes_little(tmp_path):
    big = write(tmp_path, '{"name": "x", "description": "' + "d" * (1 << 20) + '"}')
    with pytest.raises(PresetError, match="larger than 1 MB"):
        load_preset(big)
    huge = [1.5] * 2_000_000
    with pytest.raises(PresetError) as error:
        preset_from_json({"name": "x", "mass_kg": huge}, origin="list.json")
    assert str(error.value).startswith("list.json: mass_kg must be a number, got [1.5, 1.5")
    assert len(str(error.value)) < 120  # the 2-million-element list made a 16.9 MB line
    with pytest.raises(PresetError) as error:
        preset_from_json({"name": "x", **{f"key{n}": 1 for n in range(100_000)}}, origin="keys.json")
    assert len(str(error.value)) < 120
