"""--modality rgbd end to end: collection stores each image's height beside it and changes no
episode, training stacks the height as a fourth channel, and the policies crop it as
collection does."""

import json

import numpy as np
import pytest
import torch

from pushgrasp.collect.cli import CollectConfig, run
from pushgrasp.dataset import schema as S
from pushgrasp.dataset.reader import DatasetError, load_task
from pushgrasp.episodes.scene import crop_height
from pushgrasp.learn.checkpoint import load, save
from pushgrasp.learn.model import MultiTaskNet, with_height
from pushgrasp.learn.policy import GraspChooser
from pushgrasp.learn.train import TrainConfig, load_training_data
from tests.learn.conftest import overhead

COUNTS = {"grasp": 12, "push": 8, "poke": 8}


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """The same episodes of every task collected twice: as the paper's RGB, and with heights."""
    out = {}
    for modality in S.MODALITIES:
        d = tmp_path_factory.mktemp(modality)
        for task, n in COUNTS.items():
            for split in ("train", "test"):
                run(CollectConfig(task=task, n=n, out=str(d), split=split, workers=1, shard_size=4, modality=modality))
        out[modality] = d
    return out


@pytest.mark.parametrize("task", S.TASKS)
def test_heights_are_stored_beside_the_same_episodes(folders, task):
    rgb, rgbd = (load_task([folders[m]], task, "train") for m in ("rgb", "rgbd"))
    heights = {S.height_of(k) for k in S.IMAGE_FIELDS[task]}
    assert set(rgbd) - set(rgb) == heights and not heights & set(rgb)
    for key in rgb:  # every field of the RGB data, to the bit: the heights change no episode
        assert np.array_equal(rgb[key], rgbd[key]), key
    for key in heights:
        h = rgbd[key]
        assert h.dtype == np.uint8 and h.shape == (len(rgb[S.OBJECT_ID]), S.IMAGE_SIZE, S.IMAGE_SIZE)
        assert (h > 0).any() and (h == 0).any()  # the object stands on the table in its window


def test_the_modality_is_recorded_only_when_it_is_not_rgb(folders):
    record = {m: json.loads((folders[m] / "collect-grasp-train.json").read_text()) for m in S.MODALITIES}
    assert "modality" not in record["rgb"] and record["rgbd"]["modality"] == "rgbd"
    with pytest.raises(ValueError, match="--modality must be one of"):
        CollectConfig(task="grasp", n=1, modality="depth")


def test_the_height_crop_is_in_whole_millimetres_and_clipped():
    height = np.zeros((100, 100))
    height[:, 50:] = 0.0424  # right half of the frame: 42.4 mm
    height[:32, :] = 0.5  # a strip far above the clip, at the top of the window
    obs = overhead(height)
    h = crop_height(obs.camera, obs.height, np.array([0.0, 0.0]), 0.2)
    assert h.dtype == np.uint8 and h.shape == (S.IMAGE_SIZE, S.IMAGE_SIZE)
    assert h[32, 60] == 42 and h[32, 4] == 0  # image right is table +x, as in the RGB crop
    assert h[0, 4] == S.HEIGHT_MM_MAX  # image up is table +y, as in the RGB crop


def test_an_rgbd_network_reads_four_channels_and_its_checkpoint_says_so(tmp_path):
    net = MultiTaskNet("small", ("grasp",), head_norm=True, modality="rgbd").eval()
    assert net.tower[0].in_channels == 4
    with pytest.raises(RuntimeError):
        net.grasp(torch.zeros(2, 3, 64, 64))
    assert net.grasp(torch.zeros(2, 4, 64, 64)).shape == (2, S.N_ANGLES)
    back, _ = load(save(tmp_path / "m.safetensors", net, {}))
    assert back.modality == "rgbd" and all(torch.equal(a, b) for a, b in
                                           zip(net.state_dict().values(), back.state_dict().values(), strict=True))
    assert load(save(tmp_path / "plain.safetensors", MultiTaskNet("small", ("grasp",)), {}))[0].modality == "rgb"


def test_training_stacks_the_height_and_refuses_data_without_it(folders, tmp_path):
    cfg = TrainConfig(data=(str(folders["rgbd"]),), out=str(tmp_path / "r"), n_grasp=10, n_push=4, n_poke=4,
                      modality="rgbd")
    train, _, test = load_training_data(cfg)
    raw = load_task([folders["rgbd"]], "grasp", "test")
    assert train["grasp"]["images"].shape[1:] == (64, 64, 4) and train["push"]["end"].shape[1:] == (64, 64, 4)
    assert np.array_equal(test["grasp"]["images"], with_height(raw[S.PATCH], raw[S.height_of(S.PATCH)]))
    with pytest.raises(DatasetError, match="'patch_height', which --modality rgbd needs"):
        load_training_data(TrainConfig(data=(str(folders["rgb"]),), out=str(tmp_path / "s"), n_grasp=10,
                                       modality="rgbd"))
    # folders of both kinds: some shards lack the heights, which the reader refuses, naming the field
    with pytest.raises(DatasetError, match="grasp/train shards hold the field 'patch_height', the others not"):
        load_training_data(TrainConfig(data=(str(folders["rgb"]), str(folders["rgbd"])), out=str(tmp_path / "t"),
                                       n_grasp=10, modality="rgbd"))


def test_the_chooser_crops_the_height_it_was_trained_on(bar):
    obs = bar
    seen = []

    class Recorder(MultiTaskNet):
        def grasp(self, patches):
            seen.append(patches)
            return super().grasp(patches)

    torch.manual_seed(0)
    net = Recorder("small", ("grasp",), modality="rgbd").eval()
    action = GraspChooser(net, candidates=5)(obs, np.random.default_rng(0))
    x = seen[0]
    assert x.shape == (5, 4, 64, 64)
    assert np.allclose(x[:, 3].amax().item(), 50 / 255) and x[:, :3].abs().max() == 0  # black frame, 50 mm bar
    assert 0 <= action.angle_index < S.N_ANGLES
