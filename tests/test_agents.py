"""Agents trained elsewhere (lrprl.explain.agents): Stable-Baselines3 model zips and PyTorch modules by
import path, explained through SB3's own loader and checked against captum on SB3's own modules."""

import sys
import zipfile

import gymnasium as gym
import pytest
import torch
from captum.attr import InputXGradient
from helpers import no_renderer

from lrprl.envs import make_env
from lrprl.explain.agents import check_agents, load_agent
from lrprl.explain.relevance import explain
from lrprl.lrp import LRP, Epsilon
from lrprl.lrp.engine import explained_module

sb3 = pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def zips(tmp_path_factory):
    """A SAC trained for 150 steps on Walker2d-v5 (100 updates), and a fresh TD3 and PPO."""
    folder = tmp_path_factory.mktemp("sb3")
    env = gym.make("Walker2d-v5")

    def kwargs():  # (SB3 adds its own keys to policy_kwargs)
        return dict(policy_kwargs=dict(net_arch=[16, 16]), seed=0, device="cpu")

    sac = sb3.SAC("MlpPolicy", env, learning_starts=50, batch_size=32, **kwargs())
    sac.learn(150)
    models = {
        "sac": sac,
        "td3": sb3.TD3("MlpPolicy", env, **kwargs()),
        "ppo": sb3.PPO("MlpPolicy", env, n_steps=64, **kwargs()),
    }
    paths = {}
    for name, model in models.items():
        with torch.no_grad():  # (SB3 initialises PPO's biases at zero)
            for module in model.policy.modules():
                if isinstance(module, torch.nn.Linear):
                    module.bias.add_(0.1)
        paths[name] = folder / f"{name}.zip"
        model.save(paths[name])
        with torch.no_grad():  # the same agents without biases (LRP-0 = gradient × input)
            for module in model.policy.modules():
                if isinstance(module, torch.nn.Linear):
                    module.bias.zero_()
        paths[name + "-nobias"] = folder / f"{name}-nobias.zip"
        model.save(paths[name + "-nobias"])
    return paths


def sb3_mean(path, kind):
    """The agent's mean straight from SB3's own modules (the oracle's function)."""
    model = getattr(sb3, kind.upper()).load(path, device="cpu")
    p = model.policy
    if kind == "sac":
        return lambda obs: p.actor.mu(p.actor.latent_pi(obs))
    if kind == "td3":
        return lambda obs: p.actor.mu[:-1](obs)
    return lambda obs: p.action_net(p.mlp_extractor.policy_net(obs))


def walker_states(n=32):
    env = make_env("walker2d", obs="flat", seed=0)
    return env.rollout(n, break_when_any_done=False)


@pytest.mark.parametrize("kind", ["sac", "td3", "ppo"])
def test_an_sb3_agent_is_explained_at_its_mean_as_captum_sees_its_own_modules(zips, kind):
    td = walker_states()
    obs = td["observation"]
    for bias in (True, False):
        path = zips[kind] if bias else zips[kind + "-nobias"]
        actor, config, about = load_agent(str(path), "walker2d")
        assert about["kind"] == f"sb3-{kind}" and config["env"]["name"] == "walker2d"
        mean = sb3_mean(path, kind)
        with torch.no_grad():
            torch.testing.assert_close(actor(td.select("observation"))["loc"], mean(obs))
            squash = torch.tanh if kind != "ppo" else lambda x: x.clamp(-1, 1)
            torch.testing.assert_close(actor(td.select("observation"))["action"], squash(mean(obs)))
        graph = make_env("walker2d", obs="flat").entity_graph
        ex = LRP(actor, graph, Epsilon(0.0))(td)
        torch.testing.assert_close(ex.entities.sum(-1) + ex.absorbed, ex.output, rtol=1e-5, atol=1e-5)
        if bias:
            assert ex.absorbed.abs().max() > 1e-4  # the biases take their share
            continue
        assert ex.absorbed.abs().max() < 1e-4  # bias-free: relevance conserved per action
        if kind == "ppo":
            continue  # (tanh layers: LRP passes relevance through them, the gradient does not)
        for i in range(ex.output.shape[-1]):  # ReLU nets: LRP-0 = gradient × input, captum's
            expected = InputXGradient(mean).attribute(obs.clone(), target=i)
            torch.testing.assert_close(ex.inputs["observation"][i], expected, rtol=1e-4, atol=1e-5)


def test_explain_writes_a_report_for_sb3_agents(zips, tmp_path):
    report = explain(
        [], tmp_path / "out", episodes=1, agents=[str(zips["sac"]), str(zips["td3"])], env="walker2d"
    )
    assert [r["agent"] for r in report["per_run"]] == [str(zips["sac"]), str(zips["td3"])]
    assert [r["net"] for r in report["per_run"]] == ["sb3-sac", "sb3-td3"]
    assert all(r["explained"] == "pre-squash mean" for r in report["per_run"])
    assert (tmp_path / "out" / "heatmap.png").is_file()


def test_a_module_by_import_path(tmp_path, monkeypatch):
    (tmp_path / "my_agents.py").write_text(
        "import torch\n"
        "def walker():\n"
        "    torch.manual_seed(0)\n"
        "    return torch.nn.Sequential(torch.nn.Linear(17, 8), torch.nn.ReLU(), torch.nn.Linear(8, 6))\n"
        "def hopper_sized():\n"
        "    return torch.nn.Linear(11, 3)\n"
        "def not_a_module():\n"
        "    return 3\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    actor, _, about = load_agent("my_agents:walker", "walker2d")
    net, keys = explained_module(actor)
    assert keys == ["observation"] and about == {
        "kind": "torch",
        "explained": "pre-squash mean",
        "action": "tanh",
    }
    ex = LRP(actor, make_env("walker2d", obs="flat").entity_graph)(walker_states(4))
    assert ex.entities.shape == (4, 6, 7)
    with pytest.raises(ValueError, match="observation/action sizes are 11/None, walker2d's are 17/6"):
        load_agent("my_agents:hopper_sized", "walker2d")
    with pytest.raises(ValueError, match=r"not_a_module\(\) returned int, not an nn.Module"):
        load_agent("my_agents:not_a_module", "walker2d")
    with pytest.raises(ValueError, match="cannot import it"):
        load_agent("my_agents:nothing", "walker2d")
    sys.modules.pop("my_agents", None)


def test_wrong_agents_get_one_line(zips, tmp_path):
    with pytest.raises(ValueError, match="sizes are 17/6, hopper's are 11/3"):
        load_agent(str(zips["sac"]), "hopper")
    not_zip = tmp_path / "model.zip"
    not_zip.write_text("not a model")
    with pytest.raises(ValueError, match="not a zip file"):
        check_agents([str(not_zip)], "walker2d")
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model"):
        load_agent(str(other), "walker2d")
    with pytest.raises(ValueError, match="no such file"):
        check_agents([str(tmp_path / "missing.zip")], "walker2d")
    with pytest.raises(ValueError, match="robot=<name>"):
        check_agents([str(zips["sac"])], None)
    with pytest.raises(ValueError, match="package.module:factory"):
        check_agents(["just-a-name"], "walker2d")


def test_faithfulness_of_sb3_agents(zips, tmp_path):
    from lrprl.explain.faithfulness import faithfulness

    summary = faithfulness(
        [], tmp_path / "f", episodes=2, methods=["lrp_epsilon", "gradient_x_input"], references=["zero"],
        random_orders=1, max_states=20, pool=8, agents=[str(zips["ppo"])], robot="walker2d",
    )  # fmt: skip
    per_run = __import__("json").loads((tmp_path / "f" / "faithfulness.json").read_text())["per_run"]
    assert [r["agent"] for r in per_run] == [str(zips["ppo"])]
    assert per_run[0]["net"] == "sb3-ppo" and summary["env"] == "walker2d"


def test_an_sb3_agent_on_video(zips, tmp_path):
    """lrprl-video agent=model.zip robot=walker2d: one frame per step, the steps' relevance logged."""
    import imageio.v3 as iio

    from lrprl.explain.render import NoRenderer, render_episode
    from lrprl.runs.mcap_log import read_log

    try:
        info = render_episode(str(zips["sac"]), tmp_path / "video", "foot", 96, 128, robot="walker2d")
    except NoRenderer as e:
        no_renderer(str(e))
    video = iio.imread(tmp_path / "video" / "episode.mp4", index=None)
    assert len(video) == info["steps"] and info["frames"] is None
    assert len(read_log(tmp_path / "video" / "episode.mcap").topic("/relevance/step")) == info["steps"]
