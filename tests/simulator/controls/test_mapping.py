"""Mappings: dead zones, inversion, response curves, sources, TOML files and their errors."""

from __future__ import annotations

import pytest

from simulator.controls.mapping import (
    AxisBinding,
    Mapping,
    MappingError,
    RawInput,
    Source,
    default_mapping,
    load_mapping,
    mapping_for_device,
    parse_mapping,
    save_mapping,
)


def test_dead_zone_hides_centre_noise_without_a_jump_at_its_edge():
    binding = AxisBinding(Source("channel", 0), minimum=0, center=32768, maximum=65535, dead_zone=0.1)
    assert binding.shape(32768 + 0.09 * 32767) == 0.0
    assert binding.shape(32768 - 0.09 * 32768) == 0.0
    just_outside = binding.shape(32768 + 0.11 * 32767)
    assert 0.0 < just_outside < 0.02
    assert binding.shape(65535) == 1.0 and binding.shape(0) == -1.0


def test_expo_gives_fine_control_near_the_centre_and_full_speed_at_the_end():
    linear = AxisBinding(Source("axis", 0))
    curved = AxisBinding(Source("axis", 0), expo=0.8)
    assert curved.shape(0.3) < 0.5 * linear.shape(0.3)
    assert curved.shape(1.0) == linear.shape(1.0) == 1.0
    assert curved.shape(-0.3) == -curved.shape(0.3)


def test_inversion_and_asymmetric_calibration():
    binding = AxisBinding(Source("channel", 2), minimum=1000, center=2000, maximum=4000, invert=True)
    mapping = Mapping("serial", axes={"boom_lift": binding})
    assert mapping.apply(RawInput(channels=[0, 0, 4000])).axis("boom_lift") == -1.0
    assert mapping.apply(RawInput(channels=[0, 0, 1500])).axis("boom_lift") == pytest.approx(0.5, abs=1e-4)
    assert mapping.apply(RawInput(channels=[0, 0, 99999])).axis("boom_lift") == -1.0  # clamped


def test_digital_pairs_thresholds_and_hats():
    doc = {
        "device": "gamepad",
        "axes": {"drive": {"positive": "button:0", "negative": "button:1"},
                 "boom2_fold": {"source": "hat:0:y"}},
        "buttons": {"spray": "axis:5>0.5", "lights": "hat:0:left"},
    }
    mapping = parse_mapping(doc)
    state = mapping.apply(RawInput(axes=[0, 0, 0, 0, 0, 0.9], buttons=[True, False], hats=[(-1, 1)]))
    assert state.axis("drive") == 1.0 and state.axis("boom2_fold") == 1.0
    assert state.button("spray") and state.button("lights")
    state = mapping.apply(RawInput(axes=[0] * 6, buttons=[True, True], hats=[(0, 0)]))
    assert state.axis("drive") == 0.0 and not state.button("spray") and not state.button("lights")


def test_a_channel_the_frames_lack_reads_as_its_lever_at_rest():
    mapping = default_mapping("serial")  # nine machine axes on channels 0..8
    eight = mapping.apply(RawInput(channels=[32768] * 8, bits=1))  # an 8-channel remote
    assert eight.axis("nozzle_tilt") == 0.0 and eight.button("spray")
    one = mapping.apply(RawInput(channels=[65535]))  # a 1-channel frame
    assert one.axis("drive") == 1.0
    assert all(value == 0.0 for name, value in one.axes.items() if name != "drive")
    assert mapping.absent(RawInput(channels=[32768] * 8)) == ["nozzle_tilt"]
    # an analog input used as a button is released when the frames lack it
    low = parse_mapping({"device": "serial", "buttons": {"spray": "channel:12<1000"}})
    assert not low.apply(RawInput(channels=[0] * 12)).button("spray")
    assert low.apply(RawInput(channels=[0] * 13)).button("spray")
    assert low.absent(RawInput(channels=[0] * 12)) == ["spray"]


def test_toml_round_trip(tmp_path):
    for device in ("serial", "gamepad", "keyboard"):
        mapping = default_mapping(device)
        path = tmp_path / f"{device}.toml"
        save_mapping(mapping, path)
        again = load_mapping(path)
        assert again.axes == mapping.axes and again.buttons == mapping.buttons
        assert again.device == device


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"device": "joystick"}, "device"),
        ({"device": "serial", "axes": {"boom_lfit": {"source": "channel:0"}}}, "unknown axis 'boom_lfit'"),
        ({"device": "serial", "axes": {"drive": {"source": "axis:0"}}}, "analog input of a serial"),
        ({"device": "serial", "axes": {"drive": {"source": "channel:0", "min": 5, "max": 1}}}, "min <= center"),
        ({"device": "serial", "axes": {"drive": {"source": "channel:0", "dead_zone": 0.95}}}, "dead_zone"),
        ({"device": "serial", "axes": {"drive": {"source": "channel:x"}}}, "not a number"),
        ({"device": "serial", "axes": {"drive": {}}}, "needs 'source'"),
        ({"device": "keyboard", "buttons": {"spray": "bit:0"}}, "button input of a keyboard"),
        ({"device": "serial", "buttons": {"spary": "bit:0"}}, "unknown button"),
        ({"device": "serial", "colour": "red"}, "unknown keys colour"),
    ],
)
def test_bad_mappings_get_a_clear_error(doc, message):
    with pytest.raises(MappingError, match=message):
        parse_mapping(doc)


def test_unreadable_files_get_a_clear_error(tmp_path):
    with pytest.raises(MappingError, match="not found"):
        load_mapping(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("device = \n")
    with pytest.raises(MappingError, match="cannot read"):
        load_mapping(broken)


def test_shipped_defaults_cover_the_machine():
    for device in ("serial", "keyboard"):
        mapping = default_mapping(device)
        assert {"drive", "steer", "boom_slew", "boom_lift", "boom_telescope", "nozzle_rotate",
                "nozzle_tilt"} <= set(mapping.axes)
        assert "spray" in mapping.buttons and "end" in mapping.buttons
    assert "spray" in default_mapping("gamepad").buttons


def test_serial_channel_thresholds_and_bit_pairs():
    mapping = parse_mapping({
        "device": "serial",
        "axes": {"boom_telescope": {"positive": "bit:4", "negative": "bit:5"}},
        "buttons": {"spray": "channel:9>40000"},
    })
    channels = [0] * 10
    channels[9] = 50000
    state = mapping.apply(RawInput(channels=channels, bits=1 << 5))
    assert state.button("spray") and state.axis("boom_telescope") == -1.0


def test_a_mapping_file_is_taken_only_for_the_device_it_maps(tmp_path):
    learned = default_mapping("serial")
    learned.name = "bay 1 remote"
    path = tmp_path / "remote.toml"
    save_mapping(learned, path)
    assert mapping_for_device(path, "serial:/dev/ttyUSB0").name == "bay 1 remote"
    # a serial remote's file given to a gamepad, or to an operator, is refused by name
    with pytest.raises(MappingError, match="is a serial remote mapping, and this runs with a gamepad"):
        mapping_for_device(path, "gamepad")
    with pytest.raises(MappingError, match="for a control device"):
        mapping_for_device(path, "autopilot")
    with pytest.raises(MappingError, match="not found"):
        mapping_for_device(tmp_path / "missing.toml", "keyboard")
