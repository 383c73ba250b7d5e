"""The phantom's camera options: off by default, deterministic per seed and image, each doing what it says."""

import h5py
import numpy as np

from facemodes.capture import camera_effects as ce


def _image():
    rng = np.random.default_rng(0)
    return np.clip(128 + 40 * rng.standard_normal((96, 128)), 0, 255).astype(np.uint8)


def test_off_by_default_and_deterministic():
    image = _image()
    assert ce.CameraEffects().off and ce.apply(image, ce.CameraEffects(), 3, "a.png") is image
    a = ce.apply(image, ce.REALISTIC, 3, "actors/actor1/neutral/left.png")
    assert np.array_equal(a, ce.apply(image, ce.REALISTIC, 3, "actors/actor1/neutral/left.png"))
    assert not np.array_equal(a, ce.apply(image, ce.REALISTIC, 4, "actors/actor1/neutral/left.png"))
    assert not np.array_equal(a, ce.apply(image, ce.REALISTIC, 3, "actors/actor1/neutral/right.png"))


def test_each_effect():
    flat = np.full((96, 128), 128, np.uint8)
    v = ce.apply(flat, ce.CameraEffects(vignetting=0.3), 0, "x").astype(float)
    assert v[48, 64] > 126 and abs(v[0, 0] - 0.7 * 128) < 2  # the corners lose 30 %
    image = _image().astype(float)
    c = ce.apply(image.astype(np.uint8), ce.CameraEffects(contrast=0.7), 0, "x").astype(float)
    assert np.isclose(c.std() / image.std(), 0.7, atol=0.03)
    g = ce.apply(np.full((8, 8), 64, np.uint8), ce.CameraEffects(gamma=2.2), 0, "x")
    assert abs(int(g[0, 0]) - round(255 * (64 / 255) ** (1 / 2.2))) <= 1
    n = ce.apply(flat, ce.CameraEffects(noise=3.0), 0, "x").astype(float)
    assert np.isclose(n.std(), 3.0, atol=0.3)
    b = ce.apply(image.astype(np.uint8), ce.CameraEffects(lens_blur_px=0.8), 0, "x").astype(float)
    assert b.std() < 0.8 * image.std()
    j = ce.apply(image.astype(np.uint8), ce.CameraEffects(jpeg_quality=50), 0, "x")
    assert 0 < np.abs(j.astype(float) - image).mean() < 20


def test_from_config_and_the_session(tmp_path):
    assert ce.from_config({}).off and ce.from_config({"camera": None}).off
    assert ce.from_config({"camera": "realistic"}) == ce.REALISTIC
    assert ce.from_config({"camera": "realistic", "gamma": 1.8}, jpeg_quality=70) == ce.CameraEffects(
        vignetting=0.3, gamma=1.8, contrast=0.7, lens_blur_px=0.7, noise=3.0, jpeg_quality=70)
    from facemodes.cli import main

    out = tmp_path / "s"
    config = tmp_path / "config.yaml"
    config.write_text("phantom: {expressions: [smile], boards: 3}\n")
    assert main(["phantom", "--out", str(out), "--actors", "1", "--takes", "1", "--size", "256x200", "--jpeg", "80",
                 "--config", str(config)]) == 0
    with h5py.File(out / "truth.h5") as f:
        assert f.attrs["camera_jpeg_quality"] == 80 and f.attrs["camera_gamma"] == 1.0


def test_a_flag_at_its_default_switches_the_presets_effect_off(tmp_path):
    """--camera realistic --vignetting 0: the flag wins over the preset even at the option's default value."""
    from facemodes.cli import main

    out = tmp_path / "s"
    config = tmp_path / "config.yaml"
    config.write_text("phantom: {expressions: [smile], boards: 3}\n")
    assert main(["phantom", "--out", str(out), "--actors", "1", "--takes", "1", "--size", "256x200", "--camera",
                 "realistic", "--vignetting", "0", "--gamma", "1", "--jpeg", "off", "--config", str(config)]) == 0
    with h5py.File(out / "truth.h5") as f:
        assert f.attrs["camera_vignetting"] == 0.0 and f.attrs["camera_gamma"] == 1.0
        assert f.attrs["camera_jpeg_quality"] == -1  # lossless
        assert f.attrs["camera_contrast"] == ce.REALISTIC.contrast  # the preset's others stay
        assert f.attrs["camera_lens_blur_px"] == ce.REALISTIC.lens_blur_px


def test_the_preset_as_a_config_key(tmp_path):
    """phantom.camera in the config (as a workflow run sets it): the preset, with the config's options over it; an
    unknown preset is refused naming the key."""
    from facemodes.cli import main
    from facemodes.config import ConfigError, load

    out = tmp_path / "s"
    config = tmp_path / "config.yaml"
    config.write_text("phantom: {expressions: [smile], boards: 3, camera: realistic, contrast: 0.9}\n")
    assert main(["phantom", "--out", str(out), "--actors", "1", "--takes", "1", "--size", "256x200",
                 "--config", str(config)]) == 0
    with h5py.File(out / "truth.h5") as f:
        assert f.attrs["camera_contrast"] == 0.9 and f.attrs["camera_gamma"] == ce.REALISTIC.gamma
        assert f.attrs["camera_jpeg_quality"] == ce.REALISTIC.jpeg_quality
    assert ce.from_config(load(config)["phantom"]) == ce.CameraEffects(**{**ce.REALISTIC.as_dict(), "contrast": 0.9})
    config.write_text("phantom: {camera: phone}\n")
    try:
        load(config)
    except ConfigError as exc:
        assert "phantom.camera" in str(exc) and "\n" not in str(exc)
    else:
        raise AssertionError("phantom.camera: phone was accepted")
